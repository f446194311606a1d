"""Issue 36, part A: the run directory's rules (taichi_ice.output.rundir) -- where a run
may write, what it owns there, who holds it, which inputs it read -- and the paths and
files that used to end in a traceback.  One test per item; each names its item.

A bad input: one line, exit 2, nothing written.  A fault during a run: one line, exit 3,
the files already written stay readable."""
import errno
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from conftest import FIXED_SOLVE, ROOT
from taichi_ice.config import ConfigError

CASE = ROOT / "cases" / "ridging.toml"
# 10 steps of 9 s on an 8 km square: a run takes a second once the kernels are cached
TINY = ["domain.length_x=8000", "domain.length_y=8000", "time.duration=90",
        "output.interval=45", "output.pictures=false"] + FIXED_SOLVE
TINY_ARGS = [a for s in TINY for a in ("--set", s)]
LONG = "x" * 300                                # one path component over 255 bytes


def _cli(*args, cwd=ROOT, timeout=300):
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "taichi_ice", *map(str, args)], cwd=cwd,
                          env=env, capture_output=True, text=True, timeout=timeout)


def _one_line(text: str) -> str:
    line = text.strip()
    assert len(line.splitlines()) == 1 and "Traceback" not in line, text
    return line


def _main(capsys, *argv) -> tuple[int, str]:
    """The command line in this process: its exit code and its one stderr line."""
    from taichi_ice.driver import cli
    capsys.readouterr()
    code = cli.main([str(a) for a in argv])
    err = capsys.readouterr().err
    return code, (_one_line(err) if code else err)


def _tree(path):
    """Every file under ``path`` with its bytes (what 'nothing touched' compares)."""
    return {p.relative_to(path): p.read_bytes() for p in sorted(path.rglob("*"))
            if p.is_file()}


def _wind_csv(path, speed: float) -> None:
    path.write_text("time [s],speed [m/s],direction [degree]\n"
                    f"0.0,{speed},270.0\n100000.0,{speed},270.0\n")


STALE = ["thickness_0000.png", "thickness_0007.png", "shear.png", "profile.png",
         "series_P.png", "series_P.nc", "loads_pile.png", "particles_thickness.png",
         "summary.json", "tracks.nc"]                 # what an earlier run left


@pytest.fixture(scope="module")
def tiny_run(cpu_module, tmp_path_factory):
    """One finished tiny run with a wind file, made in an earlier run's directory that
    held the earlier run's pictures and series and a file of the user's (item 6 looks at
    what is left; the other tests copy the run)."""
    import taichi_ice
    base = tmp_path_factory.mktemp("tiny")
    wind, out = base / "wind.csv", base / "run"
    _wind_csv(wind, 10.0)
    out.mkdir()
    (out / ".taichi_ice_run").write_text("taichi_ice 0.1.0\n")
    for name in STALE:
        (out / name).write_bytes(b"an earlier run's")
    (out / "notes.txt").write_text("mine")
    taichi_ice.run(CASE, TINY + [f"wind.file={str(wind)!r}"], out=out).close()
    return out, wind


def test_item1_case_name_must_be_a_plain_name(tmp_path, capsys, monkeypatch):
    """Item 1: case.name = "/elsewhere/victim" wrote to that absolute path, and
    "../../outside" to runs/../../outside; now either is refused (exit 2, one line naming
    case.name) and nothing is written anywhere."""
    cwd = tmp_path / "a" / "b"
    cwd.mkdir(parents=True)
    monkeypatch.chdir(cwd)
    victim = tmp_path / "elsewhere" / "victim"
    for name, target in ((str(victim), victim), ("../../outside", tmp_path / "outside")):
        code, line = _main(capsys, "run", CASE, "--quiet", *TINY_ARGS, "--set",
                           f"case.name={name!r}")
        assert code == 2 and "case.name" in line and "not a plain name" in line, line
        assert not target.exists()
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["a", "b"]   # nothing written
    from taichi_ice.config import load_case
    for bad in (".", "..", "a\\b", "tab\there", "n" * 247):
        with pytest.raises(ConfigError, match="case.name"):
            load_case(CASE, {"case.name": bad})
    plain = "ridging 20 ms-1 \u00e9" + "n" * 228                # 246 bytes: allowed
    assert load_case(CASE, {"case.name": plain})["case"]["name"] == plain


def test_item2_a_folder_of_other_work_is_refused(tmp_path, capsys):
    """Item 2: --out other_work holding a foreign fields.nc, summary.json, series,
    tracks and checkpoints/ but no run marker ran (exit 0) and replaced or deleted them;
    now it is refused with one line, exit 2, every file as it was."""
    other = tmp_path / "other_work"
    (other / "checkpoints").mkdir(parents=True)
    rng = np.random.default_rng(36)
    for name in ("fields.nc", "summary.json", "series_P.nc", "tracks.nc",
                 "checkpoints/restart_000000010.nc"):
        (other / name).write_bytes(rng.bytes(64))
    before = _tree(other)
    code, line = _main(capsys, "run", CASE, "--out", other, "--quiet", *TINY_ARGS)
    assert code == 2 and "not a taichi_ice run directory" in line, line
    assert _tree(other) == before and not (other / ".taichi_ice_lock").exists()


ENSEMBLE = """
[ensemble]
members = 2
[ensemble.perturb]
"wind.speed" = [6.0, 14.0]
"""
# two members of 10 steps each, a 10 x 10 basin
SMALL_ENSEMBLE = """
[domain]
length_x = 8000.0
length_y = 8000.0
[grid]
dx = 800.0
[time]
dt = 9.0
duration = 90.0
[output]
interval = 45.0
pictures = false
[ice]
thickness = 0.3
concentration = 0.9
[wind]
speed = 10.0
direction = 270.0
""" + ENSEMBLE


def test_item3_an_ensemble_holds_its_directory(tmp_path, monkeypatch):
    """Item 3: a second ensemble into the --out of one that is running was not refused
    (it re-ran the first's members and deleted their files); now, while the first
    ensemble goes on (here: stopped where it writes its members' perturbations), a
    second `taichi-ice ensemble --out` into the same directory is refused with one line
    naming the holder, exit 2, and changes nothing there."""
    from taichi_ice.driver import ensemble
    case = tmp_path / "small.toml"
    case.write_text(SMALL_ENSEMBLE)
    out = tmp_path / "ens"
    seen = {}

    class Stop(Exception):
        pass

    def second_while_held(ens, members, out_):      # inside the first ensemble's work
        before = _tree(out_)
        seen["r"] = _cli("ensemble", case, "--out", out_, "--quiet", "--workers", 1,
                         "--dashboard", "none")
        seen["same"] = _tree(out_) == before
        raise Stop
    monkeypatch.setattr(ensemble, "write_perturbations", second_while_held)
    with pytest.raises(Stop):
        ensemble.run_ensemble(ensemble.load_ensemble(case), out)
    r = seen["r"]
    line = _one_line(r.stderr)
    assert r.returncode == 2, line
    assert f"in use by the ensemble of pid {os.getpid()} on " in line, line
    assert seen["same"] and not (out / "members").exists()    # the second wrote nothing


def test_item4_records_deleted_during_a_run_stop_it(cpu_arch, tmp_path, capsys):
    """Item 4: deleting records/ during a run ended with exit 0 and a fields.nc without
    the early times (an ensemble took a member's short time axis the same way); now the
    combine finds the records missing and stops with one line naming them, exit 3, and
    the records written after the deletion stay readable."""
    import xarray as xr

    from taichi_ice.config import load_case
    from taichi_ice.driver import cli
    from taichi_ice.driver.schedules import Callback
    from taichi_ice.driver.simulation import Simulation

    class Vandal(Simulation):                        # rm -r records/ at step 5 (t = 45 s)
        def _callbacks(self, *args):
            before, after = super()._callbacks(*args)
            after.append(Callback("vandal", lambda: self.model.steps == 5,
                                  lambda: (self.writer.flush(),
                                           shutil.rmtree(self.out / "records"))))
            return before, after

    out = tmp_path / "run"
    cfg = load_case(CASE, TINY + ["output.interval=18"])       # records at 0, 18, ..., 90 s
    capsys.readouterr()
    assert cli._finish(Vandal(cfg, out), out) == 3
    line = _one_line(capsys.readouterr().err)
    assert "3 of the 6 fields records" in line and "t = 0 to 36 s" in line, line
    assert "records/fields_00000000.nc to fields_00000002.nc" in line, line
    assert not (out / "fields.nc").exists()            # not made without them
    left = sorted((out / "records").glob("fields_*.nc"))
    assert [p.name for p in left] == [f"fields_{k:08d}.nc" for k in (3, 4, 5)]
    for p, t in zip(left, (54.0, 72.0, 90.0)):
        with xr.open_dataset(p, decode_times=False) as ds:
            assert float(ds["time"][0]) == t


def test_item5_a_changed_input_stops_the_resume(tiny_run, tmp_path, capsys):
    """Item 5: a forcing file changed between a run and its --resume was used silently;
    now inputs.json holds each input's size and SHA-256, and a resume whose wind.file
    changed is refused (one line naming it, exit 2, the run's files untouched) unless
    --allow-changed-inputs (in --help and the README), with which it goes on."""
    import hashlib
    import json

    from taichi_ice.driver import cli
    from taichi_ice.driver.simulation import Simulation
    src, wind = tiny_run
    rows = json.loads((src / "inputs.json").read_text())
    assert rows["wind.file"] == {"path": str(wind), "size": wind.stat().st_size,
                                 "sha256": hashlib.sha256(wind.read_bytes()).hexdigest()}
    run = tmp_path / "run"
    shutil.copytree(src, run)
    original = wind.read_bytes()
    try:
        _wind_csv(wind, 25.0)                         # changed after the run
        before = _tree(run)
        code, line = _main(capsys, "run", "--resume", run, "--quiet", "--set",
                           "time.duration=180")
        assert code == 2 and "wind.file" in line and "changed since the run" in line, line
        assert "--allow-changed-inputs" in line and str(wind) in line
        assert _tree(run) == before
        with pytest.raises(ConfigError, match="wind.file"):
            Simulation.resume(run, ["time.duration=180"])
        sim = Simulation.resume(run, ["time.duration=180"], allow_changed_inputs=True)
        assert "wind.file" in sim.changed_inputs and sim.cfg["time"]["duration"] == 180.0
    finally:
        wind.write_bytes(original)
    with pytest.raises(SystemExit):
        cli.main(["run", "--help"])
    assert "--allow-changed-inputs" in capsys.readouterr().out
    assert "--allow-changed-inputs" in (ROOT / "README.md").read_text()


def test_item6_a_new_run_removes_the_earlier_runs_pictures(tiny_run):
    """Item 6: a second run into an earlier run's directory left that run's pictures
    beside the new data; now a new run (not a resume) removes what an earlier run wrote
    there, pictures included, and leaves the user's other files alone."""
    out = tiny_run[0]
    assert not [n for n in STALE if (out / n).exists() and n != "summary.json"]
    assert (out / "summary.json").read_bytes() != b"an earlier run's"
    assert (out / "notes.txt").read_text() == "mine" and (out / "fields.nc").is_file()


def test_item10_a_path_component_over_255_bytes_is_one_line(tmp_path, capsys):
    """Item 10: a path component over 255 bytes (--out, the case path, --resume, render,
    wind.file, ensemble --out) ended in `OSError: File name too long` (ensemble --out:
    exit 3); now each is one line and exit 2, naming the option or key."""
    ens_case = tmp_path / "ens.toml"
    ens_case.write_text(CASE.read_text() + ENSEMBLE)
    long = tmp_path / LONG
    for argv, what in (
            (("run", CASE, "--out", long, "--quiet"), "--out"),
            (("run", tmp_path / f"{LONG}.toml"), "case file"),
            (("run", "--resume", long), "--resume"),
            (("render", long), "render"),
            (("run", CASE, "--set", f"wind.file='{long}.csv'"), "wind.file"),
            (("ensemble", ens_case, "--out", long, "--quiet"), "--out")):
        code, line = _main(capsys, *argv)
        assert code == 2 and what in line and "255" in line, (argv[:2], line)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ens.toml"]


def test_item11_a_read_only_run_directory_is_one_line(tiny_run, tmp_path, capsys,
                                                      monkeypatch):
    """Item 11: --resume and render of a read-only run directory ended in `OSError:
    Read-only file system`; now each is one line and exit 2 (the directory is a bad
    input), and nothing in it changes.  The tests run as root, which chmod does not stop,
    so the read-only file system is simulated: os.open of a file in the directory for
    writing fails with EROFS, as the kernel's would (checked by hand with a read-only
    bind mount too)."""
    run = tmp_path / "run"
    shutil.copytree(tiny_run[0], run)
    (run / ".taichi_ice_lock").unlink(missing_ok=True)
    real_open = os.open
    writing = os.O_WRONLY | os.O_RDWR | os.O_CREAT

    def read_only(path, flags, *args, **kw):
        if flags & writing and str(run) in os.fsdecode(os.fspath(path)):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), path)
        return real_open(path, flags, *args, **kw)
    monkeypatch.setattr(os, "open", read_only)
    before = _tree(run)
    for argv in (("run", "--resume", run, "--quiet", "--set", "time.duration=180"),
                 ("render", run)):
        code, line = _main(capsys, *argv)
        assert code == 2 and "Read-only file system" in line and str(run) in line, line
    assert _tree(run) == before


def test_item12_render_of_a_fields_nc_of_random_bytes_is_one_line(tmp_path, capsys):
    """Item 12: render of a directory whose fields.nc is random bytes ended in
    `OSError: NetCDF: Unknown file format`; now one line naming the file, exit 2."""
    run = tmp_path / "run"
    run.mkdir()
    (run / ".taichi_ice_run").write_text("taichi_ice 0.1.0\n")
    (run / "fields.nc").write_bytes(np.random.default_rng(12).bytes(4096))
    code, line = _main(capsys, "render", run)
    assert code == 2 and "fields.nc" in line and "not a taichi_ice output file" in line, line
    assert sorted(p.name for p in run.iterdir()) == [".taichi_ice_run", "fields.nc"]


def test_where_this_lives_one_module_below_driver_and_forcing():
    """The run directory's rules are one module, taichi_ice.output.rundir, which imports
    nothing of driver/ or forcing/; runs, resumes, ensembles, render and the in-memory
    inputs use it, and forcing/inputs.py no longer imports driver/simulation.py."""
    from test_layout import PACKAGE, import_edges
    graph = import_edges(PACKAGE)
    rundir = "taichi_ice.output.rundir"
    assert not [m for m in graph[rundir] if m.startswith(("taichi_ice.driver",
                                                           "taichi_ice.forcing"))]
    assert "taichi_ice.driver.simulation" not in graph["taichi_ice.forcing.inputs"]
    for user in ("forcing.inputs", "driver.simulation", "driver.ensemble", "driver.cli",
                 "driver.worker"):
        assert rundir in graph[f"taichi_ice.{user}"], user
