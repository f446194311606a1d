"""Issue 36, items 7-9 and 13-20: resources, tracebacks turned into one line, and the
smaller faults.  A bad input is one line, exit code 2, nothing written; the commands run
in this process behind a guard that fails the test if they reach Taichi (so that the old
code, which accepted these inputs, fails here instead of starting a run)."""
import errno
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from conftest import FIXED_SOLVE, ROOT
from taichi_ice import backend
from taichi_ice.config import load_case

CASE = ROOT / "cases" / "ridging.toml"


class ReachedTaichi(AssertionError):
    pass


def _guard(monkeypatch):
    """backend.init (and ti.init beneath it) raise: a command that should have stopped
    at its checks fails the test instead of starting threads or allocating."""
    def boom(*args, **kwargs):
        raise ReachedTaichi(f"reached backend.init{args}{kwargs}")
    monkeypatch.setattr(backend, "init", boom)


def _cli(tmp_path, capsys, monkeypatch, *args):
    """(exit code, stderr) of the command in this process, guarded."""
    from taichi_ice.driver.cli import main
    _guard(monkeypatch)
    monkeypatch.chdir(tmp_path)
    try:
        code = main([str(a) for a in args])
    except SystemExit as exc:           # argparse's own errors
        code = exc.code
    return code, capsys.readouterr().err


def _one_line(code, err, needle, expect=2):
    assert code == expect, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert needle in lines[0], lines[0]
    return lines[0]


def _nothing_written(tmp_path, out):
    assert not out.exists()
    assert not (tmp_path / "runs").exists()


# ------------------------------------------------------------------------ resources

def test_item7_threads_are_bounded_by_the_cores(tmp_path, capsys, monkeypatch):
    """Item 7: --threads beyond 4 x the cores is refused in one line (run and ensemble,
    and an ensemble's --workers) before Taichi or a cluster starts; backend.init refuses
    it too, before ti.init."""
    limit = 4 * (os.cpu_count() or 1)
    out = tmp_path / "out"
    for n in (limit + 1, 100000):
        code, err = _cli(tmp_path, capsys, monkeypatch, "run", CASE, "--threads", n,
                         "--out", out)
        line = _one_line(code, err, f"--threads {n}")
        assert f"1 to {limit}" in line
    _nothing_written(tmp_path, out)
    import taichi_ice.driver.ensemble as ensemble

    def no_cluster(*a, **k):
        raise ReachedTaichi("the ensemble started")
    monkeypatch.setattr(ensemble, "run_ensemble", no_cluster)
    case = tmp_path / "ens.toml"
    case.write_text(CASE.read_text() + '\n[ensemble]\nmembers = 2\n[ensemble.perturb]\n'
                    '"wind.speed" = [6.0, 14.0]\n')
    for opt in ("--threads", "--workers"):      # (a LocalCluster of processes)
        code, err = _cli(tmp_path, capsys, monkeypatch, "ensemble", case, opt,
                         limit + 1, "--out", out)
        _one_line(code, err, f"{opt} {limit + 1}")
    _nothing_written(tmp_path, out)
    monkeypatch.undo()                  # the real backend.init, with ti.init guarded
    import taichi as ti
    monkeypatch.setattr(backend, "_state", {})
    monkeypatch.setattr(ti, "init", lambda **kw: (_ for _ in ()).throw(ReachedTaichi(kw)))
    with pytest.raises(backend.BackendError, match=f"1 to {limit}"):
        backend.init("cpu", threads=100000)
    backend.check_threads(limit)        # the bound itself is allowed


HUGE = ["--set", "domain.length_x=2800000", "--set", "domain.length_y=2800000",
        "--set", "particles.per_cell=16"]  # 4.9e7 cells, 1.25e10 particles: TBs


def test_item8_a_case_larger_than_memory_is_refused(tmp_path, capsys, monkeypatch):
    """Item 8: a grid and particle count beyond the memory available is one line naming
    the estimate and the memory available, before anything is allocated; --force goes
    on (to the backend here, which the guard stops)."""
    out = tmp_path / "out"
    code, err = _cli(tmp_path, capsys, monkeypatch, "run", CASE, *HUGE, "--out", out)
    line = _one_line(code, err, "needs about")
    from taichi_ice.core import memory
    est = memory.estimate(load_case(CASE, [s for s in HUGE if s != "--set"]), "f64")
    assert est["particles"] == 7000 * 7000 * 256
    assert f"{(est['device'] + est['host']) / 1e9:.3g} GB" in line
    assert "GB is available" in line
    assert "--force" in line
    _nothing_written(tmp_path, out)
    # the case: a 13.5 GB grid, refused where less is available
    monkeypatch.setattr(memory, "available_bytes", lambda: 8 * 10**9)
    code, err = _cli(tmp_path, capsys, monkeypatch, "run", CASE, "--set",
                     "domain.length_x=2800000", "--set", "particles.per_cell=16",
                     "--out", out)
    assert "8 GB is available" in _one_line(code, err, "needs about")
    _nothing_written(tmp_path, out)
    with pytest.raises(ReachedTaichi):
        _cli(tmp_path, capsys, monkeypatch, "run", CASE, *HUGE, "--force", "--out", out)
    _nothing_written(tmp_path, out)


def _field_bytes(root) -> int:
    """Bytes of every Taichi field reachable from ``root`` through the package's
    objects (the grid, particles, solver, tide model, ...)."""
    import taichi as ti
    seen, total, stack = set(), 0, [root]
    while stack:
        o = stack.pop()
        if id(o) in seen:
            continue
        seen.add(id(o))
        if isinstance(o, ti.Field):
            total += (4 if o.dtype in (ti.f32, ti.i32) else 8) * int(np.prod(o.shape))
        elif isinstance(o, dict):
            stack.extend(o.values())
        elif isinstance(o, (list, tuple)):
            stack.extend(o)
        elif type(o).__module__.startswith("taichi_ice") and hasattr(o, "__dict__"):
            stack.extend(vars(o).values())
    return total


@pytest.mark.parametrize("extra", [
    ["solver.method='jfnk'", "solver.jfnk_krylov=8"],
    ["solver.method='mevp'", "physics.seabed_stress=true"],
    ["physics.transport='eulerian'"],
])
def test_item8_memory_estimate_matches_a_built_model(cpu_arch, extra):
    """Item 8: the estimate's device part (fields per particle and per cell, from their
    declarations) is within 10 % of the fields a small model really allocates; the
    host part (NumPy) was measured once (core/memory.py) and is not re-measured here."""
    from taichi_ice.core import memory
    from taichi_ice.core.model import Model
    over = ["grid.dx=2000", "grid.dy=2000", "particles.per_cell=3"] + FIXED_SOLVE + extra
    cfg = load_case(CASE, over)
    m = Model(cfg)
    est = memory.estimate(cfg, backend.current()["fp"])
    real = _field_bytes(m)
    if m.particles is not None:
        assert est["particles"] == m.particles.n       # every cell seeded here
    assert 0.9 * real <= est["device"] <= 1.1 * real, (est, real)


def test_item9_more_than_1e9_steps_are_refused(tmp_path, capsys, monkeypatch):
    """Item 9: duration = 1e308 or dt = 1e-300 is one line naming both keys; 1e9 steps
    exactly are allowed."""
    out = tmp_path / "out"
    for key in ("time.duration=1e308", "time.dt=1e-300"):
        code, err = _cli(tmp_path, capsys, monkeypatch, "run", CASE, "--set", key,
                         "--out", out)
        line = _one_line(code, err, "time.duration")
        assert "time.dt" in line and "at most 1e+09 steps" in line
    _nothing_written(tmp_path, out)
    cfg = load_case(CASE, ["time.dt=9", "time.duration=9e9"])
    assert cfg["time"]["duration"] / cfg["time"]["dt"] == 1e9


# ------------------------------------------------------- tracebacks into one line

def test_item13_deeply_nested_brackets_are_one_line(tmp_path, capsys, monkeypatch):
    """Item 13: 100,000 nested brackets, in the case file or a --set value: one line
    naming the file (or the --set), no RecursionError."""
    out = tmp_path / "out"
    deep = "[" * 100000 + "]" * 100000
    case = tmp_path / "deep.toml"
    case.write_text(f"[wind]\nspeed = {deep}\n")
    code, err = _cli(tmp_path, capsys, monkeypatch, "run", case, "--out", out)
    assert str(case) in _one_line(code, err, "nested too deep")
    code, err = _cli(tmp_path, capsys, monkeypatch, "run", CASE, "--set",
                     f"wind.speed={deep}", "--out", out)
    _one_line(code, err, "--set 'wind.speed=[[[")
    _nothing_written(tmp_path, out)


def test_item14_a_start_date_out_of_the_calendar_is_a_case_error(tmp_path, capsys,
                                                                 monkeypatch):
    """Item 14: year 1 at +01:00 is year 0 in UTC, and a run ending after 9999 cannot be
    dated: one line at the case check, no directory (before: OverflowError mid-start)."""
    out = tmp_path / "out"
    for start in ("0001-01-01T00:00:00+01:00", "9999-12-31T23:00:00Z"):
        code, err = _cli(tmp_path, capsys, monkeypatch, "run", CASE, "--set",
                         f'time.start="{start}"', "--out", out)
        assert start in _one_line(code, err, "time.start")
    _nothing_written(tmp_path, out)
    assert load_case(CASE, ['time.start="0001-01-01T01:00:00+01:00"'])  # UTC midnight


def test_item15_names_whose_files_are_too_long_are_refused(tmp_path, capsys,
                                                           monkeypatch):
    """Item 15: a 300-character structure or point name would name a file of more than
    255 bytes (loads_<name>.nc, series_<name>_ensemble.png): refused at the case
    check, with the longest name allowed; that name itself passes."""
    out = tmp_path / "out"
    structure = ('\n[[structure]]\nname = "{}"\nkind = "vertical"\nx = 9000.0\n'
                 'y = 11000.0\ndiameter = 2.0\n')
    case = tmp_path / "long.toml"
    case.write_text(CASE.read_text() + structure.format("S" * 300))
    code, err = _cli(tmp_path, capsys, monkeypatch, "run", case, "--out", out)
    line = _one_line(code, err, "structure[0].name")
    longest = int(line.rsplit("at most ", 1)[1].split()[0])
    assert longest == 255 - len("loads__ensemble.png")
    code, err = _cli(tmp_path, capsys, monkeypatch, "run", CASE, "--set",
                     f'output.series="{"P" * 300}@5000,5000"', "--out", out)
    assert "at most 235 bytes" in _one_line(code, err, "output.series")
    _nothing_written(tmp_path, out)
    case.write_text(CASE.read_text() + structure.format("S" * longest))
    assert load_case(case, ['output.series="' + "P" * 235 + '@5000,5000"'])


# ------------------------------------------------------------------------ smaller

def test_item16_sigterm_is_one_line_and_exit_143(tmp_path):
    """Item 16: SIGTERM stops the command as Ctrl-C does, with one line and exit code
    143 (128 + 15); here it arrives where the backend would start."""
    script = (
        "import os, signal, sys, time\n"
        "from taichi_ice import backend\n"
        "def term(*a, **k):\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "    time.sleep(30)\n"
        "backend.init = term\n"
        "from taichi_ice.driver.cli import entry\n"
        f"sys.argv = ['taichi-ice', 'run', {str(CASE)!r}, '--out', {str(tmp_path / 'o')!r}]\n"
        "entry()\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                       env=env, timeout=120)
    assert r.returncode == 128 + signal.SIGTERM, (r.returncode, r.stderr)
    _one_line(r.returncode, r.stderr, "terminated (SIGTERM)", expect=143)


def test_item17_a_byte_order_mark_is_accepted(tmp_path):
    """Item 17: a case file saved with a UTF-8 byte-order mark reads as without it."""
    plain = tmp_path / "plain.toml"
    plain.write_text(CASE.read_text(), encoding="utf-8")
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + CASE.read_bytes())
    assert load_case(bom) == load_case(plain)


@pytest.mark.parametrize("text", ["", "# only a comment\n\n", "[domain]\n[time]\n"])
def test_item18_a_case_file_without_keys_is_refused(tmp_path, capsys, monkeypatch, text):
    """Item 18: an empty case file (or one of comments or empty tables) would run the
    20-hour defaults: one line naming the file."""
    out = tmp_path / "out"
    case = tmp_path / "empty.toml"
    case.write_text(text)
    code, err = _cli(tmp_path, capsys, monkeypatch, "run", case, "--out", out)
    assert str(case) in _one_line(code, err, "sets no keys")
    _nothing_written(tmp_path, out)


class _FullDisk:
    """A simulation whose run stops on a full disk, after ``checkpoint`` (or none)."""

    def __init__(self, checkpoint=None, restart=None):
        self.last_checkpoint, self.restart = checkpoint, restart

    def run(self):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def test_item19_a_full_disk_names_the_checkpoint_kept_if_any(tmp_path, capsys):
    """Item 19: a full disk before any checkpoint does not claim one was kept; with one
    (or the one a resume started from), it is named."""
    from taichi_ice.driver.cli import _finish
    out = tmp_path / "run"
    assert _finish(_FullDisk(), out) == 3
    line = _one_line(3, capsys.readouterr().err, "No space left on device", expect=3)
    assert "no checkpoint was written" in line and "left as it was" not in line
    kept = out / "checkpoints" / "restart_000010.nc"
    assert _finish(_FullDisk(checkpoint=kept), out) == 3
    assert f"the last checkpoint, {kept}, is left as it was" in capsys.readouterr().err
    assert _finish(_FullDisk(restart=(kept, {})), out) == 3       # a resume: its start
    assert f"{kept}, is left as it was" in capsys.readouterr().err


def test_item19_an_ensemble_failure_is_printed_once_with_its_cause(tmp_path, capsys):
    """Item 19: a member's failure is printed once (in the summary, not also as it
    happens), and a member whose fields hold fewer output times than the ensemble's
    says so rather than 'times differ'."""
    # the member's fields: 2 of the ensemble's 3 output times (a cut combined file)
    import xarray as xr
    from taichi_ice.driver.worker import write_part
    member = tmp_path / "member"
    member.mkdir()
    xr.Dataset({"thickness": (("time", "y", "x"), np.zeros((2, 4, 4)))},
               coords={"time": [0.0, 600.0]}).to_netcdf(member / "fields.nc")
    why = write_part(str(tmp_path / "store.zarr"), 0, str(member), [0.0, 600.0, 1200.0],
                     None, [])
    assert "hold 2 of the ensemble's 3 output times" in why and "differ" not in why
    why = write_part(str(tmp_path / "store.zarr"), 0, str(member), [0.0, 900.0], None, [])
    assert why == "its output times differ from the ensemble's"

    # a failure is printed once, at the end with its overrides (not also as it happens)
    import taichi_ice.driver.ensemble as ensemble
    from taichi_ice.driver.cli import _cmd_ensemble, _parser

    class Failed:
        key = "m0"

        def done(self):
            return True

        def result(self):
            raise RuntimeError("fields.nc: NetCDF: HDF error")

    def fake_run(ens, out, **kw):
        records = {}
        ensemble._follow(None, {Failed(): 0}, records, {0: "0", 1: "1"}, False,
                         lambda s: print(f"taichi-ice: {s}", file=sys.stderr))
        records[1] = {"index": 1, "status": "failed", "error": "not combined: cut short"}
        return ensemble.Result(out, [records[0], records[1]], None, None, [], None)
    case = tmp_path / "ens.toml"
    case.write_text(CASE.read_text() + '\n[ensemble]\nmembers = 2\n[ensemble.perturb]\n'
                    '"wind.speed" = [6.0, 14.0]\n')
    args = _parser().parse_args(["ensemble", str(case), "--out", str(tmp_path / "e")])
    mp = pytest.MonkeyPatch()
    mp.setattr(ensemble, "run_ensemble", fake_run)
    try:
        assert _cmd_ensemble(args) == 3
    finally:
        mp.undo()
    err = capsys.readouterr().err
    assert err.count("NetCDF: HDF error") == 1, err
    assert err.count("cut short") == 1, err
    assert "taichi-ice: member 000 failed" in err, err


def test_item20_taichi_warnings_do_not_reach_the_user(tmp_path):
    """Item 20: an f64 array copied into an f32 field (an f64 checkpoint resumed with
    --fp f32) prints no five-line Taichi precision warning, and a successful command
    whose kernel cache another process has locked (ticache.lock) prints nothing of
    Taichi's on stderr; the values are NumPy's float32 rounding."""
    cache = tmp_path / "cache"
    script = (
        "from taichi_ice.driver import cli\n"       # (first: no Taichi banner)
        "import numpy as np\n"
        "import taichi as ti\n"
        "from taichi_ice import backend\n"
        "def main(argv=None):\n"
        "    backend.init('cpu', 'f32')\n"
        "    f = ti.field(float, 4)\n"
        "    f.from_numpy(np.arange(4) / 3.0)\n"
        "    @ti.kernel\n"
        "    def scale(v: float):\n"
        "        for i in f:\n"
        "            f[i] = v * f[i]\n"
        "    scale(2.0)\n"
        "    print(repr(f.to_numpy().tolist()))\n"
        "    return 0\n"
        "cli.main = main\n"
        "cli.entry()\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
               TI_OFFLINE_CACHE_FILE_PATH=str(cache))      # a new cache: all compiled
    prog = tmp_path / "prog.py"                 # (Taichi reads a kernel's source file)
    prog.write_text(script)
    want = repr((np.float32(2.0) * (np.arange(4) / 3.0).astype(np.float32)).tolist())
    first = subprocess.run([sys.executable, str(prog)], capture_output=True, text=True,
                           env=env, timeout=300)
    assert first.returncode == 0 and first.stdout.strip() == want, first.stderr
    assert first.stderr.strip() == "", first.stderr
    assert (cache / "ticache.tcb").is_file(), sorted(cache.rglob("*"))
    (cache / "ticache.lock").write_text("")    # another process holds the cache
    prog.write_text(script.replace("v * f[i]", "f[i] * v"))   # a new kernel to cache
    r = subprocess.run([sys.executable, str(prog)], capture_output=True, text=True,
                       env=env, timeout=300)
    assert r.returncode == 0 and r.stdout.strip() == want, r.stderr
    assert r.stderr.strip() == "", r.stderr
