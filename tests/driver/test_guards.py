"""Guards of a run: the output directory, the particle CFL / NaN check, and run.log."""
import subprocess
import sys

import pytest

from conftest import FIXED_SOLVE, ROOT
from taichi_ice.config import ConfigError
from taichi_ice.driver.simulation import RUN_MARKER, check_run_dir

SMALL = ["domain.length_x=8000", "domain.length_y=8000", "time.duration=1800",
         "output.interval=900", "output.pictures=false"] + FIXED_SOLVE


def _run(*args):
    return subprocess.run([sys.executable, "-m", "taichi_ice", "run",
                           str(ROOT / "cases" / "ridging.toml"), *args],
                          capture_output=True, text=True, cwd=ROOT)


def test_out_must_be_new_empty_or_a_run(tmp_path):
    check_run_dir(tmp_path / "new")
    (tmp_path / "empty").mkdir()
    check_run_dir(tmp_path / "empty")
    other = tmp_path / "thesis"
    other.mkdir()
    (other / "chapter1.tex").write_text("precious")
    with pytest.raises(ConfigError, match="not a taichi_ice run directory"):
        check_run_dir(other)
    (tmp_path / "afile").write_text("x")
    with pytest.raises(ConfigError, match="not a directory"):
        check_run_dir(tmp_path / "afile")
    run = tmp_path / "run"
    run.mkdir()
    (run / RUN_MARKER).write_text("taichi_ice")
    (run / "fields.nc").write_text("old")
    check_run_dir(run)


def test_cli_refuses_a_foreign_out_dir_and_reruns_into_its_own(cpu_arch, tmp_path):
    other = tmp_path / "thesis"
    other.mkdir()
    (other / "chapter1.tex").write_text("precious")
    r = _run("--out", str(other), *[a for s in SMALL for a in ("--set", s)])
    assert r.returncode == 2 and "not a taichi_ice run directory" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert sorted(p.name for p in other.iterdir()) == ["chapter1.tex"]
    out = tmp_path / "run"
    for _ in range(2):                                   # a run directory may be rerun
        r = _run("--out", str(out), *[a for s in SMALL for a in ("--set", s)])
        assert r.returncode == 0, r.stderr
    log = (out / "run.log").read_text()
    assert "taichi_ice" in log and "backend: cpu f64" in log and "[physics]" in log
    assert "finished: 200 steps" in log and "particle-steps/s" in log
    assert (out / RUN_MARKER).is_file()


def test_particle_moving_too_far_stops_the_run(cpu_arch, tmp_path):
    """A time step far too long for the drift: exit 3, one line naming step, time,
    particle, location and the key to change -- at step 1 with the default
    solver.check_interval of 10 too (the first check_interval steps are all checked: by
    step 10 the ice may have stopped and the guard would see nothing)."""
    args = [a for s in SMALL + ["time.dt=600", "output.interval=600", "wind.speed=30"]
            for a in ("--set", s)]
    r = _run("--out", str(tmp_path / "run"), *args)
    assert r.returncode == 3, r.stderr
    line = r.stderr.strip()
    assert len(line.splitlines()) == 1 and "Traceback" not in line
    assert "step 1 (t = 600 s)" in line and "cells in one step" in line
    assert "solver.cfl_max" in line and "x = " in line


def test_a_description_with_new_lines_and_control_characters_resumes_and_renders(tmp_path):
    """The stored configuration is TOML written by tomli-w, so a case.description with a
    new line and a BEL reads back: --resume and render work (issue 18, fault 1)."""
    out = tmp_path / "run"
    args = [a for s in SMALL + ['case.description="two\\nlines and a \\u0007"']
            for a in ("--set", s)]
    r = _run("--out", str(out), *args)
    assert r.returncode == 0, r.stderr
    r = subprocess.run([sys.executable, "-m", "taichi_ice", "run", "--resume", str(out),
                        "--quiet", "--set", "time.duration=2700"], capture_output=True,
                       text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    import xarray as xr
    with xr.open_dataset(out / "fields.nc") as ds:
        assert ds.attrs["comment"] == "two\nlines and a \u0007"
        assert float(ds["time"][-1]) == 2700.0
    r = subprocess.run([sys.executable, "-m", "taichi_ice", "render", str(out)],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr


def test_progress_bar_shows_time_and_rate(cpu_arch, capsys):
    from taichi_ice.config import load_case
    from taichi_ice.driver.simulation import Simulation
    cfg = load_case(ROOT / "cases" / "ridging.toml", SMALL)
    Simulation(cfg, None, progress=True).run()
    err = capsys.readouterr().err
    assert "particle-steps/s" in err and "t = 0." in err and "/200" in err


def test_case_and_forcing_files_are_data():
    """Nothing read from a case, forcing or output file is executed: the package has no
    eval, exec, pickle or unsafe YAML (TOML goes through tomllib, files through netCDF4,
    xarray and the csv module)."""
    import re
    from pathlib import Path
    root = Path(__file__).resolve().parents[2] / "taichi_ice"
    pattern = re.compile(r"\b(eval|exec)\s*\(|\bpickle\b|allow_pickle\s*=\s*True|yaml\.load\b|"
                         r"\bmarshal\b|__import__\s*\(")
    hits = [f"{path.name}:{n}" for path in root.rglob("*.py")
            for n, line in enumerate(path.read_text().splitlines(), 1)
            if pattern.search(line.split("#", 1)[0])]
    assert not hits, hits


def test_a_run_holds_its_directory(tmp_path):
    """While a run writes its directory, a second run into it and a --resume of it are
    refused with one line naming the holder, and touch nothing; the first run ends as if
    alone (issue 18, fault 4)."""
    import time
    out = tmp_path / "run"
    args = [a for s in SMALL + ["time.duration=36000", "output.interval=3600"]
            for a in ("--set", s)]
    first = subprocess.Popen([sys.executable, "-m", "taichi_ice", "run",
                              str(ROOT / "cases" / "ridging.toml"), "--out", str(out),
                              "--quiet", *args], cwd=ROOT, stderr=subprocess.PIPE,
                             stdout=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while not (out / "records").is_dir() and time.time() < deadline:
        assert first.poll() is None, first.stderr.read()
        time.sleep(0.05)
    stamps = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()}
    second = _run("--out", str(out), *args)
    again = subprocess.run([sys.executable, "-m", "taichi_ice", "run", "--resume", str(out)],
                           capture_output=True, text=True, cwd=ROOT)
    busy = first.poll() is None
    assert first.wait(timeout=300) == 0, first.stderr.read()
    assert busy, "the first run ended before the others tried"
    for r in (second, again):
        line = r.stderr.strip()
        assert r.returncode == 2 and len(line.splitlines()) == 1, line
        assert f"in use by the run of pid {first.pid} on " in line, line
    for p, t in stamps.items():               # the others touched nothing (the first did)
        assert not p.exists() or p.stat().st_mtime_ns >= t
    import xarray as xr
    with xr.open_dataset(out / "fields.nc", decode_times=False) as ds:
        assert ds.sizes["time"] == 11 and float(ds["time"][-1]) == 36000.0
    # free again once the first has ended
    assert _run("--out", str(out), *args[:-4]).returncode == 0


def test_an_out_that_cannot_be_made_is_a_bad_input(tmp_path):
    """--out under a file: exit 2 and one line, no checkpoint named (issue 18, 7)."""
    (tmp_path / "file").write_text("x")
    args = [a for s in SMALL for a in ("--set", s)]
    r = _run("--out", str(tmp_path / "file" / "run"), *args)
    line = r.stderr.strip()
    assert r.returncode == 2 and len(line.splitlines()) == 1, line
    assert "cannot create or write it" in line and "checkpoint" not in line, line


def test_resuming_a_finished_run_without_an_extension_says_so(tmp_path):
    """A finished run whose last step ended past time.duration, resumed with no --set:
    one line that says it is finished, not a --set the user never gave (issue 18, 7)."""
    out = tmp_path / "run"
    args = [a for s in SMALL + ["time.duration=1000"] for a in ("--set", s)]   # 112 x 9 s
    assert _run("--out", str(out), *args).returncode == 0
    r = subprocess.run([sys.executable, "-m", "taichi_ice", "run", "--resume", str(out)],
                       capture_output=True, text=True, cwd=ROOT)
    line = r.stderr.strip()
    assert r.returncode == 2 and len(line.splitlines()) == 1, line
    assert "the run is finished" in line and "--set time.duration=1000" not in line, line
