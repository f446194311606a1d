"""The command line: bad inputs get one line, exit code 2, no traceback, no output."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CASE = ROOT / "cases" / "ridging.toml"


def cli(*args, cwd):
    """The real command, in a child process."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "taichi_ice", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)


def cli_inprocess(*args, cwd, capsys, monkeypatch):
    """The same entry point in this process (bad inputs never reach Taichi): returns
    (exit code, stderr)."""
    from taichi_ice.driver.cli import main
    monkeypatch.chdir(cwd)
    try:
        code = main(list(args))
    except SystemExit as exc:       # argparse's own errors
        code = exc.code
    return code, capsys.readouterr().err


def write(tmp_path, text, name="case.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


GOOD = CASE.read_text()

BAD = {
    "missing file": (["run", "nope.toml"], "nope.toml"),
    "unknown --arch": (["run", str(CASE), "--arch", "tpu"], "tpu"),
    "--set without =": (["run", str(CASE), "--set", "wind.speed"], "KEY=VALUE"),
    "--set unknown key": (["run", str(CASE), "--set", "wind.spead=3"], "wind.spead"),
    "--set bad value": (["run", str(CASE), "--set", "time.dt=fast"], "time.dt"),
    "dt <= 0": (["run", str(CASE), "--set", "time.dt=0"], "time.dt"),
    "negative thickness": (["run", str(CASE), "--set", "ice.thickness=-0.1"], "ice.thickness"),
    "concentration > 1": (["run", str(CASE), "--set", "ice.concentration=1.5"],
                          "ice.concentration"),
    "concentration < 0": (["run", str(CASE), "--set", "ice.concentration=-0.5"],
                          "ice.concentration"),
    "grid does not divide": (["run", str(CASE), "--set", "grid.dx=300"], "grid.dx"),
    "particles per cell < 1": (["run", str(CASE), "--set", "particles.per_cell=0"],
                               "particles.per_cell"),
    "NaN": (["run", str(CASE), "--set", "wind.speed=nan"], "wind.speed"),
    "wrong type": (["run", str(CASE), "--set", 'wind.speed="fast"'], "wind.speed"),
    "unknown choice": (["run", str(CASE), "--set", "physics.strength=magic"],
                       "physics.strength"),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_input_one_line_exit_2_nothing_written(tmp_path, name, capsys, monkeypatch):
    args, needle = BAD[name]
    code, err = cli_inprocess(*args, "--out", str(tmp_path / "out"), cwd=tmp_path,
                              capsys=capsys, monkeypatch=monkeypatch)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert needle in lines[0]
    assert "allowed" in lines[0] or "expected" in lines[0] or "not found" in lines[0]
    assert not (tmp_path / "out").exists()
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("text,needle", [
    ("[domain\nlength_x = 1", "malformed TOML"),
    ("[domain]\nlength_z = 1.0\n", "domain.length_z"),
    ("[weather]\nx = 1\n", "weather"),
    ("[time]\ndt = -9.0\n", "time.dt"),
    ("[ice]\nthickness = -1.0\n", "ice.thickness"),
    ("[ice]\nconcentration = 2.0\n", "ice.concentration"),
    ("[grid]\ndx = 333.0\n", "grid.dx"),
    ("[particles]\nper_cell = 0\n", "particles.per_cell"),
    ("[particles]\nper_cell = 1.5\n", "particles.per_cell"),
    ("[wind]\nspeed = nan\n", "wind.speed"),
    ("[wind]\nspeed = \"strong\"\n", "wind.speed"),
    ("[time]\ndt = inf\n", "time.dt"),
])
def test_bad_case_file(tmp_path, text, needle, capsys, monkeypatch):
    case = write(tmp_path, text)
    code, err = cli_inprocess("run", str(case), cwd=tmp_path, capsys=capsys,
                              monkeypatch=monkeypatch)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and str(case) in lines[0], err
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("args", [["run", "nope.toml"], ["run", str(CASE), "--set", "x"],
                                  ["run", str(CASE), "--arch", "tpu"]])
def test_bad_input_from_the_real_command(tmp_path, args):
    """End to end in a child process: one line on stderr, exit 2, no traceback."""
    r = cli(*args, cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert r.stdout == "" and not (tmp_path / "runs").exists()


def test_run_writes_outputs(tmp_path):
    """A short run of the ridging case (in an 8 km basin): files, variables, units,
    summary."""
    import xarray as xr
    r = cli("run", str(CASE), "--set", "time.duration=900", "--set", "output.interval=450",
            "--set", "domain.length_x=8000", "--set", "domain.length_y=8000", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    out = tmp_path / "runs" / "ridging"
    with xr.open_dataset(out / "fields.nc") as ds:
        assert list(ds["time"].values) == [0.0, 450.0, 900.0]
        for name in ("thickness", "ice_thickness", "concentration", "u", "v"):
            assert ds[name].dims == ("time", "y", "x")
            assert ds[name].attrs["units"]
        assert ds["thickness"].attrs["standard_name"] == "sea_ice_thickness"
        assert ds["concentration"].attrs["standard_name"] == "sea_ice_area_fraction"
        assert ds.sizes["x"] == 20 and ds.sizes["y"] == 20
        assert float(ds["x"][0]) == 200.0
        assert ds["land_mask"].dims == ("y", "x") and int(ds["land_mask"].max()) == 0
    with xr.open_dataset(out / "particles.nc") as ps:
        assert ps.sizes["particle"] == 1600
        for name in ("x", "y", "u", "v", "mass", "ice_thickness", "concentration",
                     "smoothing_length"):
            assert name in ps
    summary = json.loads((out / "summary.json").read_text())
    for key in ("steps", "particles", "simulated_seconds", "wall_seconds",
                "particle_steps_per_second", "mass_initial", "mass_final", "arch",
                "taichi_version"):
        assert key in summary
    assert summary["steps"] == 100 and summary["simulated_seconds"] == 900.0
    assert summary["mass_final"] == summary["mass_initial"]
    assert (out / "thickness_0000.png").is_file() and (out / "profile.png").is_file()
    # pictures can be drawn again from the run directory alone
    r2 = cli("render", str(out), cwd=tmp_path)
    assert r2.returncode == 0, r2.stderr


def test_vulkan_and_f32_match_cpu_f64(tmp_path):
    """The ridging case (in the 8 km basin) for 90 s on vulkan (f32 and f64), on cpu in
    f32 and on cpu in f64: the same fields to f32 accuracy -- measured ~6e-5 of the maxima after 30 min,
    bounded here at 1e-3 -- and, in f64, vulkan and cpu to round-off (measured 1e-15 of
    the maxima after 15 min; bounded at 1e-9); vulkan f32 against cpu f32 to a few f32
    roundings."""
    import numpy as np
    import xarray as xr
    from conftest import FIXED_SOLVE_ARGS, _start
    _start("vulkan")        # skips (or fails under CI) without a Vulkan driver
    runs = {}
    for arch, fp in (("cpu", "f64"), ("cpu", "f32"), ("vulkan", "f32"), ("vulkan", "f64")):
        name = f"{arch}-{fp}"
        r = cli("run", str(CASE), "--arch", arch, "--fp", fp, "--set", "time.duration=90",
                "--set", "output.interval=45", "--set", "output.pictures=false",
                "--set", "domain.length_x=8000", "--set", "domain.length_y=8000",
                *FIXED_SOLVE_ARGS, "--out", str(tmp_path / name), cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        runs[name] = xr.open_dataset(tmp_path / name / "fields.nc")
        summary = json.loads((tmp_path / name / "summary.json").read_text())
        assert (summary["arch"], summary["fp"]) == (arch, fp)
    a = runs["cpu-f64"]
    speed = float(np.hypot(a["u"], a["v"]).max())
    for other, tol in (("cpu-f32", 1e-3), ("vulkan-f32", 1e-3), ("vulkan-f64", 1e-9)):
        b = runs[other]
        for name, scale in (("thickness", float(a["thickness"].max())),
                            ("concentration", 1.0), ("u", speed), ("v", speed)):
            diff = float(np.abs(a[name] - b[name]).max())
            assert diff <= tol * scale, (other, name, diff, scale)
    # same precision, other backend: vulkan f32 against cpu f32 differs by a few f32
    # roundings (measured 2e-7 of the thickness maximum, 8e-7 of the speed after 1 h of
    # the 8 km ridging basin; docs/determinism.md), bounded at 2e-5
    a, b = runs["cpu-f32"], runs["vulkan-f32"]
    for name, scale in (("thickness", float(a["thickness"].max())), ("concentration", 1.0),
                        ("u", speed), ("v", speed)):
        diff = float(np.abs(a[name] - b[name]).max())
        assert diff <= 2e-5 * scale, ("vulkan-f32 vs cpu-f32", name, diff, scale)


@pytest.mark.parametrize("code", [0, 2, 3])
def test_warnings_are_held_back_behind_the_one_line(code, capsys, monkeypatch):
    """Issue 18, fault 7: a NumPy RuntimeWarning printed before the one-line error.  A
    failed command prints its error line only; a successful one each distinct warning as
    one line (no source excerpt)."""
    import numpy as np

    from taichi_ice.driver import cli

    def command(args):
        for _ in range(3):                       # the same warning thrice: one line
            np.sum(np.array([1e308, 1e308]))     # RuntimeWarning: overflow
        return cli._fail("something was wrong", code) if code else 0

    monkeypatch.setattr(cli, "_cmd_render", command)
    assert cli.main(["render", "somewhere"]) == code
    err = capsys.readouterr().err.splitlines()
    if code:
        assert err == ["taichi-ice: error: something was wrong"]
    else:
        assert err == ["taichi-ice: warning: RuntimeWarning: overflow encountered in reduce"]
