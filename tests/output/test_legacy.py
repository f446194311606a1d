"""Run directories of earlier versions (tests/data/run_0.1.0: every record in fields.nc and
tracks.nc, before the per-record files) still open, render and resume: a resume continues
their files, bit for bit as a run of the whole length with this version, and a resume
from their earlier checkpoint cuts their files back to it."""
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


def cli(*args, cwd):
    import os
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "taichi_ice", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)


def copy(tmp_path, name="old"):
    run = tmp_path / name
    shutil.copytree(OLD, run)
    return run


def values(path):
    with xr.open_dataset(path, decode_times=False) as ds:
        return {k: ds[k].values for k in ds.variables}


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
    sets = [a for s in SETTINGS + ["time.duration=1800"] for a in ("--set", s)]
    r = cli("run", str(ROOT / "cases" / "ridging.toml"), "--out", str(straight), "--quiet",
            "--deterministic", *sets, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    for name in ("fields.nc", "tracks.nc", "particles.nc", "series_P.nc"):
        a, b = values(run / name), values(straight / name)
        assert a.keys() == b.keys(), name
        for k in a:
            assert np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f"), (name, k)
    with xr.open_dataset(run / "fields.nc", decode_times=False) as ds:
        assert ds.sizes["time"] == 7 and ds["time"].values[-1] == 1800.0   # (steps of 9 s)
        assert len(ds.attrs["history"].splitlines()) == 2      # the old line, then ours
    assert not (run / "records").exists()


def test_an_earlier_run_resumed_from_its_first_checkpoint_is_cut_back(tmp_path):
    run = copy(tmp_path)
    old = values(run / "fields.nc")
    (run / "checkpoints" / "restart_000000100.nc").unlink()    # resume at t = 450 s
    r = cli("run", "--resume", str(run), "--quiet", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    new = values(run / "fields.nc")
    for k in ("time", "thickness", "u", "concentration"):
        assert np.array_equal(old[k], new[k]), k


def test_a_damaged_record_stops_the_resume_with_one_line(tmp_path):
    run = copy(tmp_path)
    data = (run / "fields.nc").read_bytes()
    (run / "fields.nc").write_bytes(data[: len(data) // 3])
    r = cli("run", "--resume", str(run), "--quiet", cwd=tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    line = r.stderr.strip()
    assert len(line.splitlines()) == 1 and "fields.nc is unreadable" in line, line
