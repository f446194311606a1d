"""Checkpoints, exact restart, kill-and-resume and determinism, with the real command.

As CICE's exact-restart test: a run of T, and a run of T/2 restarted for T/2 more, end in
the same state bit for bit (every field of the grid, the particles and their cell lists,
compared through the final restart files, plus particles.nc, fields.nc, tracks.nc and a
point series), here with the halves on 1 thread and the reference on 2, so that the same
test shows the bits do not depend on the thread count.  A run killed with SIGKILL -- at
any moment, or in the middle of writing a record -- leaves readable files with every
completed record, and resumes to the same state.  The case has more particles than the serial
threshold (``SERIAL_CELLS // 4``), so the particle loops run in parallel, and uses the
tiled P2G of large CPU runs.
"""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import netCDF4
import numpy as np
import pytest
import xarray as xr

from conftest import FIXED_SOLVE

ROOT = Path(__file__).resolve().parents[2]
CASE = ROOT / "cases" / "ridging.toml"
T = 1800.0
SETTINGS = ["domain.length_x=8000", "domain.length_y=8000", "particles.per_cell=4",
            f"time.duration={T}", "output.interval=450", "output.checkpoint_interval=450",
            "output.particle_interval=450", "output.series=P@4000,4000",
            "output.pictures=false", 'solver.p2g="tiles"', "solver.reorder_interval=7"]


def command(*args):
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return [sys.executable, "-m", "taichi_ice", *args], env


def cli(*args, cwd):
    cmd, env = command(*args)
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)


def run_case(out, *extra, threads=2, cwd):
    sets = [a for s in SETTINGS + list(extra) for a in ("--set", s)]
    r = cli("run", str(CASE), "--out", str(out), "--quiet", "--deterministic", "--threads",
            str(threads), *sets, cwd=cwd)
    assert r.returncode == 0, r.stderr
    return r


def state(run_dir) -> dict:
    """Every array of the newest restart file (the complete model state), by group."""
    from taichi_ice.output import checkpoint
    path, _ = checkpoint.latest(run_dir)
    out = {}
    with netCDF4.Dataset(path) as nc:
        for gname, grp in nc.groups.items():
            for vname, var in grp.variables.items():
                out[f"{gname}/{vname}"] = np.ma.getdata(var[...])
        out["scalars"] = nc.getncattr("scalars")
    return out


def assert_same_state(a, b):
    assert a.keys() == b.keys()
    differ = [k for k in a if not np.array_equal(    # NaN: a point series without tide
        a[k], b[k], equal_nan=np.asarray(a[k]).dtype.kind == "f")]
    assert not differ, f"differ: {differ[:8]}"


def assert_same_outputs(a, b):
    for name in ("particles.nc", "fields.nc", "tracks.nc", "series_P.nc"):
        with xr.open_dataset(a / name, decode_times=False) as x, \
                xr.open_dataset(b / name, decode_times=False) as y:
            assert x.sizes == y.sizes, name
            for v in x.data_vars:
                assert np.array_equal(x[v].values, y[v].values, equal_nan=True), (name, v)
            if "time" in x:
                assert np.array_equal(x["time"].values, y["time"].values), name


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    """The uninterrupted reference run, on 2 threads."""
    base = tmp_path_factory.mktemp("restart")
    run_case(base / "full", cwd=base)
    return base / "full"


def test_run_writes_checkpoints_and_keeps_two(full):
    files = sorted((full / "checkpoints").glob("restart_*.nc"))
    assert [f.name for f in files] == ["restart_000000150.nc", "restart_000000200.nc"]
    assert not list((full / "checkpoints").glob("*.tmp"))
    with xr.open_dataset(full / "fields.nc", decode_times=False) as ds:
        assert ds["time"].values.tolist() == [0.0, 450.0, 900.0, 1350.0, 1800.0]


def test_outputs_are_cf_clean(full, cf):
    """The basin's files (fields, particles, tracks, a point series) follow CF-1.8."""
    from cfcheck import assert_run_is_cf_clean, assert_tracks_follow_particles
    from taichi_ice.config import load_case
    assert_run_is_cf_clean(full, ["fields.nc", "particles.nc", "tracks.nc", "series_P.nc"],
                           cf, calendar=False)
    cfg = load_case(CASE, SETTINGS)
    assert_tracks_follow_particles(full, cfg, 6400, downwind_x=True)


def test_exact_restart_on_another_thread_count(full, tmp_path):
    """T/2, then --resume with --set time.duration = T: the same bits as one run of T.
    Both halves run on 1 thread and the reference on 2, so the same comparison shows
    that a run does not depend on the thread count (the issue's determinism test)."""
    half = tmp_path / "half"           # (the halves write on the background thread)
    run_case(half, f"time.duration={T / 2}", "output.background=true", threads=1,
             cwd=tmp_path)
    with xr.open_dataset(half / "fields.nc", decode_times=False) as ds:
        assert ds["time"].values.tolist() == [0.0, 450.0, 900.0]
    r = cli("run", "--resume", str(half), "--quiet", "--threads", "1", "--set",
            f"time.duration={T}", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert_same_state(state(full), state(half))
    assert_same_outputs(full, half)
    assert "resumed from restart_000000100.nc" in (half / "run.log").read_text()


def test_resume_refuses_physics_changes(full, tmp_path):
    r = cli("run", "--resume", str(full), "--set", "wind.speed=5", cwd=tmp_path)
    assert r.returncode == 2 and "wind.speed" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    r = cli("run", "--resume", str(tmp_path), cwd=tmp_path)       # not a run directory
    assert r.returncode == 2 and "not a taichi_ice run directory" in r.stderr


@pytest.mark.parametrize("lost", ["fields.nc", "tracks.nc"])
def test_resume_refuses_when_records_before_the_checkpoint_are_gone(full, tmp_path, lost):
    """A combined file deleted after the run: resuming would start it again at the
    checkpoint's time, silently without the records before it; it stops with one line
    and touches nothing."""
    import shutil
    run = tmp_path / "run"
    shutil.copytree(full, run)
    (run / lost).unlink()
    before = sorted(p.name for p in run.rglob("*"))
    r = cli("run", "--resume", str(run), "--quiet", "--set", f"time.duration={2 * T}",
            cwd=tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    line = r.stderr.strip()
    assert len(line.splitlines()) == 1 and "hold 0 of the 5 records" in line, line
    assert sorted(p.name for p in run.rglob("*")) == before


def test_killed_run_resumes_to_the_same_state(full, tmp_path):
    """SIGKILL once the first checkpoint is there: the files left are readable, and
    --resume ends in the uninterrupted run's state."""
    out = tmp_path / "killed"
    sets = [a for s in SETTINGS for a in ("--set", s)]
    cmd, env = command("run", str(CASE), "--out", str(out), "--quiet", "--deterministic",
                       "--threads", "2", *sets)
    child = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE)
    deadline = time.time() + 300
    while not list((out / "checkpoints").glob("restart_*.nc")) and time.time() < deadline:
        assert child.poll() is None, child.stderr.read().decode()
        time.sleep(0.05)
    time.sleep(0.3)                          # somewhere in the steps after the checkpoint
    assert child.poll() is None, "the run ended before it could be killed"
    child.send_signal(signal.SIGKILL)
    child.wait()
    assert child.returncode == -signal.SIGKILL
    for path in [*out.glob("*.nc"), *(out / "checkpoints").glob("restart_*.nc"),
                 *(out / "records").glob("*.nc")]:
        with netCDF4.Dataset(path):          # whole files only: no half-written NetCDF
            pass
    r = cli("run", "--resume", str(out), "--quiet", "--threads", "2", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert_same_state(state(full), state(out))
    assert_same_outputs(full, out)


MID_RECORD = """
import sys, time
from taichi_ice.driver import cli
from taichi_ice.output import fields as output
put = output.FieldLayout.put
def slow_put(self, nc, k, rec):
    if rec["time"] >= 900.0:                 # the third record: half of it, then wait
        nc["time"][k] = rec["time"]
        nc[self.names[0]][k] = rec[self.names[0]]
        nc.sync()
        print("mid-record", file=sys.stderr, flush=True)
        time.sleep(600)
    put(self, nc, k, rec)
output.FieldLayout.put = slow_put
sys.exit(cli.main(sys.argv[1:]))
"""


def test_run_killed_in_the_middle_of_a_record_keeps_the_others_and_resumes(full, tmp_path):
    """SIGKILL while the third record of fields.nc is half written: the two before it open
    at once, through taichi_ice.open_run and through xr.open_mfdataset of the record
    files, and --resume ends in the uninterrupted run's state and files."""
    import taichi_ice
    out = tmp_path / "mid"
    script = tmp_path / "mid.py"
    script.write_text(MID_RECORD)
    sets = [a for s in SETTINGS for a in ("--set", s)]
    _, env = command()
    child = subprocess.Popen([sys.executable, str(script), "run", str(CASE), "--out", str(out),
                              "--quiet", "--deterministic", "--threads", "2", *sets],
                             cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True)
    said = ""
    for line in child.stderr:
        said += line
        if line.strip() == "mid-record":
            break
    child.send_signal(signal.SIGKILL)
    child.wait()
    assert "mid-record" in said, said
    assert len(list((out / "records").glob("fields_*.nc.tmp"))) == 1   # the half record
    res = taichi_ice.open_run(out, decode_times=False)
    assert res.fields["time"].values.tolist() == [0.0, 450.0]
    assert res.tracks["time"].values[0].tolist() == [0.0, 450.0]
    assert np.isfinite(res.fields["thickness"].values).all()
    res.close()
    with xr.open_mfdataset(str(out / "records" / "fields_*.nc"), data_vars="minimal",
                           decode_times=False) as ds:
        assert ds.sizes["time"] == 2 and ds["land_mask"].dims == ("y", "x")
    r = cli("run", "--resume", str(out), "--quiet", "--threads", "2", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "resumed from restart_000000050.nc" in (out / "run.log").read_text()
    assert not (out / "records").exists()            # combined: fields.nc, tracks.nc
    assert_same_state(state(full), state(out))
    assert_same_outputs(full, out)


NAN_SCRIPT = """
import sys
from taichi_ice.driver import cli
from taichi_ice.core import model
from taichi_ice.forcing import sources
orig = model.Model.update_forcing
def poisoned(self):
    orig(self)
    if self.time >= {t_bad}:           # the wind turns to NaN: as a broken forcing would
        sources.uniform_wind(self.grid, float("nan"), 0.0)
model.Model.update_forcing = poisoned
sys.exit(cli.main(sys.argv[1:]))
"""


def test_nan_in_forcing_stops_with_exit_3_and_a_good_checkpoint(tmp_path):
    from taichi_ice.output import checkpoint
    out = tmp_path / "nan"
    t_bad = 1000.0
    script = tmp_path / "poison.py"
    script.write_text(NAN_SCRIPT.format(t_bad=t_bad))
    sets = [a for s in SETTINGS + FIXED_SOLVE + ["solver.check_interval=5"]
            for a in ("--set", s)]
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    r = subprocess.run([sys.executable, str(script), "run", str(CASE), "--out", str(out),
                        "--quiet", *sets], cwd=tmp_path, env=env, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 3, r.stderr
    line = r.stderr.strip()
    assert len(line.splitlines()) == 1 and "Traceback" not in line
    assert "non-finite particle u" in line and "step 115" in line and "t = 1035 s" in line
    assert "the grid velocity U is non-finite on" in line      # where, on the grid
    assert "restart_000000100.nc" in line        # the last good checkpoint, named
    path, head = checkpoint.latest(out)
    assert path.name == "restart_000000100.nc"
    assert head["scalars"]["model"]["time"] == 900.0
    with netCDF4.Dataset(path) as nc:
        for name in ("grid", "particles"):         # (the series' ssh is NaN: no tide)
            for var in nc.groups[name].variables.values():
                if var.dtype.kind == "f":
                    assert np.isfinite(np.ma.getdata(var[...])).all(), var.name
    with xr.open_dataset(out / "fields.nc", decode_times=False) as ds:
        assert ds["time"].values.tolist() == [0.0, 450.0, 900.0]


def test_damaged_newest_checkpoint_falls_back(full, tmp_path):
    """A restart file cut short (a disk that filled up, a copy interrupted) is skipped
    for the one before; with none readable, one line says so."""
    import shutil

    from taichi_ice.output import checkpoint
    run = tmp_path / "run"
    shutil.copytree(full, run)
    files = sorted((run / "checkpoints").glob("restart_*.nc"))
    data = files[-1].read_bytes()
    files[-1].write_bytes(data[: len(data) // 2])
    path, head = checkpoint.latest(run)
    assert path == files[0] and head["scalars"]["model"]["steps"] == 150
    files[0].write_bytes(b"not a netcdf file")
    with pytest.raises(checkpoint.CheckpointError) as err:
        checkpoint.latest(run)
    msg = str(err.value)
    assert "\n" not in msg and "restart_000000200.nc" in msg and "restart_000000150.nc" in msg
    r = cli("run", "--resume", str(run), cwd=tmp_path)
    assert r.returncode == 2 and "no checkpoint" in r.stderr and "Traceback" not in r.stderr


def test_a_write_that_fails_stops_with_one_line_and_keeps_what_was_written(tmp_path):
    """A file-size limit (as a full disk: the write fails inside HDF5, which netCDF4
    reports as a RuntimeError) stops the run with one line and exit 3; the records and
    the restart file written before it stay whole, and no temporary is left."""
    import resource
    out = tmp_path / "full"
    sets = [a for s in SETTINGS + FIXED_SOLVE for a in ("--set", s)]
    cmd, env = command("run", str(CASE), "--out", str(out), "--quiet", *sets)

    def limit():                  # writes past 400 kB fail with EFBIG instead of a signal
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (400_000, 400_000))
    r = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True,
                       timeout=600, preexec_fn=limit)
    assert r.returncode == 3, r.stderr
    line = r.stderr.strip()
    assert len(line.splitlines()) == 1 and "Traceback" not in line, line
    assert "cannot write the run's files" in line and "failed" in line, line
    assert not list(out.rglob("*.tmp"))
    import taichi_ice
    with taichi_ice.open_run(out, decode_times=False) as res:
        assert res.fields.sizes["time"] >= 1
        assert np.isfinite(res.fields["thickness"].values).all()
