"""Run directories of earlier versions (tests/data/run_0.1.0: every record in fields.nc and
tracks.nc, before the per-record files) still open, render and resume: a resume continues
their files as a run of the whole length with this version, and a resume from their
earlier checkpoint cuts their files back to it.

What the earlier version wrote is kept byte for byte.  What this version computes is
compared with the earlier one's numbers to 1e-12 of each variable's largest value, not bit
for bit: issue 20's SPH density sums the same terms in the same order, but over runs of
bins that start elsewhere, and LLVM's fast-math may split such a sum into partial sums
differently (measured: at most 4e-15 relative in the particles' density after 100 steps
of this case).  A restart of this version's own runs stays bit for bit
(tests/output/test_restart.py)."""
import shutil
import subprocess
import sys

import numpy as np
import xarray as xr

from conftest import ROOT

OLD = ROOT / "tests" / "data" / "run_0.1.0"
SETTINGS = ["domain.length_x=4000", "domain.length_y=2000", "output.interval=300",
            "output.checkpoint_interval=450", "output.particle_interval=300",
            "output.series=P@2000,1000", "output.pictures=false"]


def cli_env():
    import os
    return dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def cli(*args, cwd):
    env = cli_env()
    return subprocess.run([sys.executable, "-m", "taichi_ice", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)


def copy(tmp_path, name="old"):
    run = tmp_path / name
    shutil.copytree(OLD, run)
    return run


def values(path, units=None):
    """The file's arrays; with a dict ``units``, also each variable's units into it."""
    with xr.open_dataset(path, decode_times=False) as ds:
        if units is not None:
            units.update({k: ds[k].attrs.get("units", "") for k in ds.variables})
        return {k: ds[k].values for k in ds.variables}


def close(a, b, scale=None, rtol=1e-12):
    """Equal, or floats within ``rtol`` of ``scale`` (default: the larger array's largest
    magnitude)."""
    if a.dtype.kind != "f":
        return np.array_equal(a, b)
    if scale is None:
        scale = max(float(np.nanmax(np.abs(a), initial=0.0)),
                    float(np.nanmax(np.abs(b), initial=0.0)))
    return a.shape == b.shape and bool(np.all((np.isnan(a) == np.isnan(b)) & (
        np.isnan(a) | (np.abs(a - b) <= rtol * scale))))


def compare(path_a, path_b) -> None:
    """Every variable of two files: velocities (m s-1) against the file's largest speed
    (the cross-wind component is round-off noise, 1e-6 of it, in this case), the solver's
    residuals to 1e-6 (where an iterative solve stops moves with the last bits of its
    start), the rest against their own largest magnitude."""
    units = {}
    a, b = values(path_a, units), values(path_b)
    name = path_a.name
    assert a.keys() == b.keys(), name
    velocity = [k for k in a if units[k] == "m s-1"]
    speed = max([float(np.nanmax(np.abs(a[k]), initial=0.0)) for k in velocity], default=0.0)
    for k in a:
        if k.startswith("solver_"):
            ok = close(a[k], b[k], rtol=1e-6)
        elif k in velocity:
            ok = close(a[k], b[k], scale=speed)
        else:
            ok = close(a[k], b[k])
        assert ok, (name, k)


def test_an_earlier_run_opens_and_renders(tmp_path):
    import taichi_ice
    run = copy(tmp_path)
    res = taichi_ice.open_run(run)
    assert res.fields.sizes["time"] == 4 and res.tracks.sizes["obs"] == 4
    assert res.summary["steps"] == 100 and set(res.series) == {"P"}
    res.close()
    r = cli("render", str(run), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (run / "thickness_0003.png").stat().st_size > 5000


def test_an_earlier_run_resumes_as_one_run_of_this_version(tmp_path):
    """Extended from 900 s to 1800 s: fields.nc and tracks.nc gain the new records, and
    every variable equals a straight run of 1800 s with this version."""
    run = copy(tmp_path)
    r = cli("run", "--resume", str(run), "--quiet", "--set", "time.duration=1800",
            cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    straight = tmp_path / "straight"
    # its records every 300 s with steps of 9 s fell at the first step past each time,
    # which a new run refuses (config.check_schedules); load_case(exact_times=False) reads
    # such a case as that version did
    code = ("import sys; from taichi_ice import backend; from taichi_ice.config import "
            "load_case; from taichi_ice.driver.simulation import Simulation; "
            "backend.init('cpu'); Simulation(load_case(sys.argv[1], sys.argv[3:], "
            "exact_times=False), sys.argv[2]).run()")
    r = subprocess.run([sys.executable, "-c", code, str(ROOT / "cases" / "ridging.toml"),
                        str(straight), *SETTINGS, "time.duration=1800",
                        "solver.deterministic=true"], cwd=tmp_path, capture_output=True,
                       text=True, timeout=600,
                       env=cli_env())
    assert r.returncode == 0, r.stderr
    old = values(OLD / "fields.nc")
    for name in ("fields.nc", "tracks.nc", "particles.nc", "series_P.nc"):
        compare(run / name, straight / name)
    resumed = values(run / "fields.nc")
    for k in ("thickness", "u", "concentration"):     # the earlier records, as written
        assert np.array_equal(resumed[k][:4], old[k], equal_nan=True), k
    with xr.open_dataset(run / "fields.nc", decode_times=False) as ds:
        assert ds.sizes["time"] == 7 and ds["time"].values[-1] == 1800.0   # (steps of 9 s)
        assert len(ds.attrs["history"].splitlines()) == 2      # the old line, then ours
    assert not (run / "records").exists()


def test_an_earlier_run_resumed_from_its_first_checkpoint_is_cut_back(tmp_path):
    run = copy(tmp_path)
    old = values(run / "fields.nc")
    shutil.copy(run / "fields.nc", tmp_path / "fields_old.nc")
    (run / "checkpoints" / "restart_000000100.nc").unlink()    # resume at t = 450 s
    r = cli("run", "--resume", str(run), "--quiet", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    new = values(run / "fields.nc")
    t = old["time"]
    kept = t <= 450.0                                  # up to the checkpoint: as written
    for k in ("time", "thickness", "u", "concentration"):
        assert np.array_equal(old[k][kept], new[k][kept], equal_nan=True), k
    compare(tmp_path / "fields_old.nc", run / "fields.nc")   # after it: this version's


def test_a_damaged_record_stops_the_resume_with_one_line(tmp_path):
    run = copy(tmp_path)
    data = (run / "fields.nc").read_bytes()
    (run / "fields.nc").write_bytes(data[: len(data) // 3])
    r = cli("run", "--resume", str(run), "--quiet", cwd=tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    line = r.stderr.strip()
    assert len(line.splitlines()) == 1 and "fields.nc is unreadable" in line, line
