"""`taichi-ice render RUN --movie / --sheet / --format / --size / --dpi` on a synthetic run
directory (no model run: a fields.nc of a basin with a few records)."""
import shutil
import subprocess
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest
import xarray as xr

ROOT = Path(__file__).resolve().parents[2]


def synthetic_run(run_dir: Path, records: int, n: int = 24, case: str = "ridging") -> Path:
    """A run directory holding a fields.nc of ``records`` records on an n x n basin:
    ice moving east and piling up, NaN velocities where there is no ice."""
    from taichi_ice.config import load_case, to_toml
    cfg = load_case(ROOT / "cases" / f"{case}.toml", check_files=False)
    lx = cfg["domain"]["length_x"]
    x = (np.arange(n) + 0.5) * lx / n
    X, _ = np.meshgrid(x, x)
    th, conc, u = [], [], []
    for k in range(records):
        edge = lx * 0.5 * k / max(records - 1, 1)
        ice = X >= edge
        h = np.where(ice, 0.2 * lx / (lx - edge + 1e-9) * (0.5 + X / lx), 0.0)
        th.append(h)
        conc.append(ice * 1.0)
        u.append(np.where(ice, 0.05, np.nan))
    dims = ("time", "y", "x")
    ds = xr.Dataset({"thickness": (dims, np.array(th)), "concentration": (dims, np.array(conc)),
                     "u": (dims, np.array(u)), "v": (dims, np.zeros_like(np.array(u)))},
                    coords={"time": ("time", 3600.0 * np.arange(records), {"units": "s"}),
                            "x": x, "y": x},
                    attrs={"configuration": to_toml(cfg)})
    run_dir.mkdir(parents=True, exist_ok=True)
    ds.to_netcdf(run_dir / "fields.nc")
    return run_dir


def gif_frames(path: Path) -> int:
    from PIL import Image
    with Image.open(path) as im:
        return im.n_frames


def test_movie_gif_has_one_frame_per_record(tmp_path, capsys, monkeypatch):
    """Without ffmpeg on the PATH: an animated GIF through Pillow, one frame per record,
    each frame a different picture, and one line saying which writer."""
    from taichi_ice.driver.cli import main
    run = synthetic_run(tmp_path / "run", 6)
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))          # no ffmpeg
    assert main(["render", str(run), "--movie", "--fps", "5", "--quiet"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    gif = run / "movie_thickness.gif"
    assert out[-1] == str(gif)
    assert "Pillow" in out[0] and "6 frames" in out[0]
    assert gif_frames(gif) == 6
    from PIL import Image
    with Image.open(gif) as im:
        assert im.info["duration"] == 200 and im.info["loop"] == 0
        frames = []
        for k in range(6):
            im.seek(k)
            frames.append(np.asarray(im.convert("RGB"), float))
    from taichi_ice.viz.style import DEFAULT, map_size
    h = round(100 * map_size(DEFAULT, 1.0)[1])                   # a square basin's map
    assert all(f.shape[:2] == (h, 640) for f in frames)
    assert all(np.abs(frames[k + 1] - frames[k]).mean() > 0.1 for k in range(5))


@pytest.mark.skipif(shutil.which("ffmpeg") is None or shutil.which("ffprobe") is None,
                    reason="no ffmpeg/ffprobe on the PATH (the GIF test covers this machine)")
def test_movie_mp4_frame_count_by_ffprobe(tmp_path, capsys):
    from taichi_ice.driver.cli import main
    run = synthetic_run(tmp_path / "run", 7)
    assert main(["render", str(run), "--movie", "--quiet", "--size", "5x3.3"]) == 0
    mp4 = run / "movie_thickness.mp4"
    assert "ffmpeg" in capsys.readouterr().out
    res = subprocess.run(["ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0",
                          "-show_entries", "stream=nb_read_frames", "-of", "csv=p=0", str(mp4)],
                         capture_output=True, text=True, check=True)
    assert int(res.stdout.strip()) == 7


def test_sheet_and_still_options(tmp_path, capsys):
    """--sheet: one page, a panel per record; --size/--dpi set the pixels; a bad field,
    size or dpi: one line, exit 2."""
    from taichi_ice.driver.cli import main
    run = synthetic_run(tmp_path / "run", 5)
    assert main(["render", str(run), "--sheet", "--field", "concentration", "--dpi", "50"]) == 0
    sheet = run / "sheet_concentration.png"
    assert capsys.readouterr().out.split()[-1] == str(sheet)
    img = mpimg.imread(sheet)
    assert img.shape[0] == round(50 * (2.2 * 2 + 0.8))          # 3 x 2 panels, 50 dpi
    assert main(["render", str(run), "--sheet", "--field", "speed", "--dpi", "40"]) == 0
    assert mpimg.imread(run / "sheet_speed.png").shape[0] == round(40 * (2.2 * 2 + 0.8))
    for bad, word in ((["--field", "nothing"], "--field nothing"),
                      (["--size", "big"], "--size big"), (["--dpi", "0"], "--dpi 0")):
        assert main(["render", str(run), "--sheet", *bad]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and word in err[0] and "allowed" in err[0]


def test_render_stills_in_svg_at_size(tmp_path, capsys, cpu_arch):
    from taichi_ice.driver.cli import main
    run = synthetic_run(tmp_path / "run", 2)
    assert main(["render", str(run), "--format", "svg", "--size", "4x3"]) == 0
    printed = capsys.readouterr().out.split()
    assert str(run / "thickness_0001.svg") in printed
    svg = (run / "thickness_0001.svg").read_text()
    assert 'width="288pt" height="216pt"' in svg                  # 4 x 3 in at 72 pt/in
