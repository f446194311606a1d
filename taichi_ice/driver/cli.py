"""Command line: ``taichi-ice run CASE.toml [--out DIR] [--arch A] [--set KEY=VALUE]...``,
``taichi-ice run --resume RUN_DIR``, ``taichi-ice render RUN_DIR`` and ``taichi-ice
ensemble CASE.toml [--members N] [--scheduler ADDRESS] [--workers N] [--out DIR]``
and ``taichi-ice keys [--markdown]``.

Every user error (bad case, bad option, unavailable backend) is one line on stderr and
exit code 2, checked before any output directory is created; a run that goes non-finite
stops with one line and exit code 3.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "false")   # keep stdout for results
os.environ.setdefault("TI_LOG_LEVEL", "warn")

from ..backend import ARCHS, FP, BackendError
from ..config import ConfigError, load_case

EXIT_USAGE, EXIT_RUNTIME = 2, 3


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2 (argparse prints usage as well)
        message = message.replace(" (choose from ", "; allowed: ").rstrip(")")
        self.exit(EXIT_USAGE, f"taichi-ice: error: {message}\n")


def version_line() -> str:
    """``taichi_ice X, Taichi Y, Python Z``, read from the installed distributions: Taichi
    is not imported (that costs a second and prints its banner)."""
    import platform
    from importlib import metadata

    from .. import __version__
    try:
        taichi = metadata.version("taichi")
    except metadata.PackageNotFoundError:
        taichi = "not installed"
    return f"taichi_ice {__version__}, Taichi {taichi}, Python {platform.python_version()}"


EXIT_CODES = """exit codes:
  0    done
  2    a bad input: case file, key, value, option, missing data file, unavailable
       backend (one line on stderr, nothing written)
  3    a fault during the run: non-finite state, a particle too fast, a failed solve with
       solver.stop_unconverged, a disk full (one line; the files written stay whole, the
       last checkpoint is named)
  130  interrupted (Ctrl-C); 143: terminated (SIGTERM)"""

MAIN_EPILOG = f"""examples:
  taichi-ice cases                              the shipped cases, one line each
  taichi-ice run ridging                        run one by name (writes runs/ridging/)
  taichi-ice run cases/ridging.toml --set wind.speed=20 --out runs/w20
  taichi-ice run --resume runs/w20 --set time.duration=144000
  taichi-ice cases copy bohai mycase            a case and its input files, to edit
  taichi-ice keys solver                        what the [solver] keys mean

{EXIT_CODES}

documentation: the docs/ folder of the source (README.md, docs/cli.md, docs/cases.md,
docs/case-keys.md); `taichi-ice keys` prints the case-key reference."""

RUN_EPILOG = f"""examples:
  taichi-ice run ridging                          a shipped case, by name
  taichi-ice run mycase.toml --out runs/a --set time.duration=3600 --set output.interval=600
  taichi-ice run cases/bohai.toml --arch vulkan --fp f32
  taichi-ice run --resume runs/a --set time.duration=7200   continue, extend

Output intervals must be whole numbers of time.dt.  --set takes any key of
`taichi-ice keys`, its value as TOML (a bare word is a string: --set solver.method=jfnk).

{EXIT_CODES}"""


def _parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="taichi-ice",
                 description="Sea-ice dynamics with the modified particle-in-cell method.",
                 epilog=MAIN_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--version", action="version", version=version_line(),
                    help="print the taichi_ice, Taichi and Python versions and exit")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)
    run = sub.add_parser("run", help="run a case file", epilog=RUN_EPILOG,
                         formatter_class=argparse.RawDescriptionHelpFormatter)
    run.add_argument("case", nargs="?", help="case file (TOML) or the name of a shipped case "
                                             "(taichi-ice cases); not with --resume")
    run.add_argument("--out", help="run directory (default: runs/<case name>/)")
    run.add_argument("--resume", metavar="RUN_DIR",
                     help="continue the run in RUN_DIR from its newest checkpoint, appending "
                          "to its outputs; --set time.duration=... extends a finished run")
    run.add_argument("--allow-changed-inputs", action="store_true",
                     help="with --resume: continue although an input file (wind.file, "
                          "ice.file, ...) changed since the run started (refused otherwise)")
    run.add_argument("--deterministic", action="store_true",
                     help="bit-identical results across runs and CPU thread counts "
                          "(solver.deterministic = true)")
    run.add_argument("--arch", default="cpu", choices=ARCHS, help="Taichi backend")
    run.add_argument("--fp", choices=FP, help="float precision (default: f64 on cpu, "
                                              "f32 on GPU backends)")
    run.add_argument("--threads", type=int, help="CPU threads (cpu backend; at most 4 "
                                                 "per core)")
    run.add_argument("--force", action="store_true",
                     help="run even where the case's memory estimate exceeds the memory "
                          "available")
    run.add_argument("--quiet", action="store_true",
                     help="no progress bar (there is none anyway when stderr is not a "
                          "terminal)")
    run.add_argument("--set", dest="overrides", action="append", default=[],
                     metavar="KEY=VALUE", help="override a case key, value as TOML "
                                               "(e.g. --set wind.speed=20; a structure's: "
                                               "--set structure.NAME.diameter=4)")
    ens = sub.add_parser("ensemble", help="run an ensemble or parameter sweep of a case "
                                          "on a Dask cluster ([ensemble] table)")
    ens.add_argument("case", help="case file (TOML) with an [ensemble] table")
    ens.add_argument("--ensemble", dest="ensemble_file", metavar="FILE",
                     help="read the [ensemble] table from FILE instead of the case file")
    ens.add_argument("--members", type=int, help="number of members (replaces "
                                                 "ensemble.members)")
    ens.add_argument("--scheduler", metavar="ADDRESS",
                     help="a running dask.distributed scheduler (e.g. tcp://10.0.0.5:8786); "
                          "default: a LocalCluster of --workers processes on this machine")
    ens.add_argument("--workers", type=int, help="LocalCluster worker processes (default: "
                                                 "one per GPU with --arch cuda, else 2 or the "
                                                 "cores, whichever is fewer)")
    ens.add_argument("--threads", type=int, help="CPU threads of each worker's Taichi "
                                                 "(default: the cores shared out)")
    ens.add_argument("--arch", default="cpu", choices=ARCHS, help="Taichi backend of the "
                                                                  "workers")
    ens.add_argument("--fp", choices=FP, help="float precision (default: f64 on cpu, f32 "
                                              "on GPU backends)")
    ens.add_argument("--out", help="ensemble directory (default: runs/<case name>_ensemble/)")
    ens.add_argument("--dashboard", default=":8787", metavar="ADDRESS",
                     help="LocalCluster dashboard address (default :8787; 'none': no "
                          "dashboard)")
    ens.add_argument("--quiet", action="store_true", help="no progress bar")
    ren = sub.add_parser("render", help="draw the pictures of a finished run again")
    ren.add_argument("run_dir", help="run directory holding fields.nc")
    ren.add_argument("--arch", default="cpu", choices=ARCHS,
                     help="Taichi backend of the particle splats")
    cas = sub.add_parser("cases", help="list the shipped cases (run one by name: "
                                        "taichi-ice run ridging)")
    cas_sub = cas.add_subparsers(dest="action", parser_class=_Parser)
    cp = cas_sub.add_parser("copy", help="copy a shipped case and its input files into a "
                                         "folder, to edit (nothing is overwritten)")
    cp.add_argument("name", help="a shipped case (taichi-ice cases lists them)")
    cp.add_argument("dir", help="folder to copy it into (made if missing)")
    ren.add_argument("--movie", action="store_true",
                     help="a movie of --field over every record: MP4 through ffmpeg when it "
                          "is on the PATH, else an animated GIF through Pillow")
    ren.add_argument("--sheet", action="store_true",
                     help="a contact sheet: every record of --field on one page")
    ren.add_argument("--field", default="thickness",
                     help="field of --movie and --sheet (default thickness; any field of "
                          "fields.nc, or speed)")
    ren.add_argument("--fps", type=float, default=4.0, help="movie frames per second (4)")
    ren.add_argument("--dpi", type=int, default=100, help="pictures' dots per inch (100)")
    ren.add_argument("--size", default="6.4x5.4", metavar="WxH",
                     help="pictures' size in inches (default 6.4x5.4)")
    ren.add_argument("--format", default="png", choices=("png", "pdf", "svg"),
                     help="file format of the still pictures (png)")
    ren.add_argument("--quiet", action="store_true", help="no progress bar")
    keys = sub.add_parser("keys", help="print every case key: unit, default, allowed values")
    keys.add_argument("only", nargs="?", metavar="SECTION|KEY",
                      help="only this section (e.g. solver) or key (e.g. solver.method)")
    keys.add_argument("--markdown", action="store_true",
                      help="as Markdown tables (the text of docs/case-keys.md)")
    return ap


def _fail(message: str, code: int = EXIT_USAGE) -> int:
    print(f"taichi-ice: error: {message}", file=sys.stderr)
    return code


def _cmd_run(args) -> int:
    from .. import backend
    from ..output.rundir import check_path, check_run_dir
    from .simulation import Simulation
    try:
        backend.check_threads(args.threads, "--threads")
    except BackendError as exc:
        return _fail(str(exc))
    progress = sys.stderr.isatty() and not args.quiet
    if args.resume is not None:
        return _resume(args, progress)
    if args.case is None:
        return _fail("run: a case file or --resume RUN_DIR is required")
    if args.allow_changed_inputs:
        return _fail("--allow-changed-inputs: a new run reads its inputs as they are; "
                     "allowed: with --resume RUN_DIR only")
    overrides = args.overrides + (["solver.deterministic=true"] if args.deterministic else [])
    try:
        check_path(args.case, "case file")
        cfg = load_case(args.case, overrides)
    except ConfigError as exc:
        return _fail(str(exc))
    if not args.force:                  # before anything is allocated
        from ..core import memory
        try:
            memory.check(cfg, args.arch, args.fp or backend.default_fp(args.arch), args.case)
        except ConfigError as exc:
            return _fail(str(exc))
    out = Path(args.out) if args.out else Path("runs") / cfg["case"]["name"]
    try:
        check_run_dir(out)
    except ConfigError as exc:
        return _fail(str(exc))
    try:                                # a bad --out is a bad input: exit 2, before the run
        near = out.absolute()               # (nothing made yet: the run makes it)
        while not near.exists():
            near = near.parent
        if not near.is_dir():
            raise NotADirectoryError(20, f"{near} is not a directory")
        if not os.access(near, os.W_OK | os.X_OK):
            raise PermissionError(13, "Permission denied")
    except OSError as exc:
        return _fail(f"--out {out}: cannot create or write it ({exc.strerror or exc}); "
                     "allowed: a directory this user can write")
    try:
        backend.init(args.arch, args.fp, threads=args.threads)
    except BackendError as exc:
        return _fail(str(exc))
    try:
        sim = Simulation(cfg, out, progress=progress)
    except ConfigError as exc:          # found while building the model (e.g. no ice)
        return _fail(f"{args.case}: {exc}")
    return _finish(sim, out)


def _resume(args, progress: bool) -> int:
    from .. import backend
    from ..output.checkpoint import CheckpointError, latest
    from ..output.rundir import RUN_MARKER, DirectoryLock, check_inputs, check_path
    from .simulation import Simulation
    run_dir = Path(args.resume)
    try:
        check_path(run_dir, "--resume")
    except ConfigError as exc:
        return _fail(str(exc))
    if args.case is not None or args.out is not None:
        return _fail("--resume RUN_DIR continues that run in place; allowed: no case file "
                     "and no --out with it")
    if args.deterministic:
        return _fail("--deterministic: a resumed run keeps the setting of the run it "
                     "continues; allowed: leave it out with --resume")
    if not (run_dir / RUN_MARKER).is_file():
        return _fail(f"--resume {run_dir}: not a taichi_ice run directory (no {RUN_MARKER})")
    try:
        check_inputs(run_dir, allow=args.allow_changed_inputs)     # before anything
    except ConfigError as exc:
        return _fail(str(exc))
    try:
        with DirectoryLock(run_dir):        # a run going there: say so first
            pass
    except ConfigError as exc:          # in use, or cannot be written (read-only)
        return _fail(f"--resume {exc}")
    try:
        found = latest(run_dir)
    except CheckpointError as exc:
        return _fail(str(exc))
    try:
        backend.init(args.arch, args.fp or found[1]["fp"], threads=args.threads)
    except BackendError as exc:
        return _fail(str(exc))
    try:
        sim = Simulation.resume(run_dir, args.overrides, progress=progress, found=found,
                                allow_changed_inputs=args.allow_changed_inputs)
    except (ConfigError, CheckpointError) as exc:
        return _fail(str(exc))
    except Exception as exc:  # noqa: BLE001 -- whatever the restart file holds: one line
        msg = " ".join(str(exc).split())[:300]
        return _fail(f"--resume {run_dir}: cannot continue from {found[0].name} "
                     f"({type(exc).__name__}: {msg})")
    return _finish(sim, run_dir)


def _finish(sim, out: Path) -> int:
    from ..output.checkpoint import CheckpointError
    from ..output.records import RecordsLost
    from .simulation import SimulationError
    try:
        sim.run()
    except (SimulationError, RecordsLost) as exc:
        return _fail(str(exc), EXIT_RUNTIME)
    except (CheckpointError, ConfigError) as exc:     # (ConfigError: --out in use)
        return _fail(str(exc))
    except OSError as exc:              # disk full, directory removed under the run
        kept = sim.last_checkpoint or (sim.restart[0] if sim.restart else None)
        after = (f"the last checkpoint, {kept}, is left as it was (--resume {out} goes on "
                 "from it)" if kept is not None else "no checkpoint was written yet (start "
                 "the run again)")
        return _fail(f"{out}: cannot write the run's files ({exc.strerror or exc}); {after}",
                     EXIT_RUNTIME)
    cfg = sim.cfg
    s = sim.summary
    print(f"{cfg['case']['name']}: {s['steps']} steps, {s['particles']} particles, "
          f"{s['wall_seconds']:.1f} s wall, {s['particle_steps_per_second']:.3g} "
          f"particle-steps/s -> {out}")
    return 0


def _cmd_ensemble(args) -> int:
    from .ensemble import load_ensemble, run_ensemble
    from .. import backend
    for name in ("members", "workers", "threads"):
        value = getattr(args, name)
        if value is not None and value < 1:
            return _fail(f"--{name} {value}: allowed: an integer >= 1")
    try:                                # each worker's Taichi starts this many; the
        backend.check_threads(args.threads, "--threads")    # LocalCluster, processes
        backend.check_threads(args.workers, "--workers")
    except BackendError as exc:
        return _fail(str(exc))
    if args.scheduler is not None and args.workers is not None:
        return _fail("--workers starts a LocalCluster; allowed: --workers or --scheduler, "
                     "not both")
    from ..output.rundir import check_path
    try:
        check_path(args.case, "case file")
        if args.ensemble_file is not None:
            check_path(args.ensemble_file, "--ensemble")
        ens = load_ensemble(args.case, args.ensemble_file, args.members)
    except ConfigError as exc:
        return _fail(str(exc))
    name = ens.base["case"]["name"]
    out = Path(args.out) if args.out else Path("runs") / f"{name}_ensemble"
    dashboard = None if args.dashboard.lower() == "none" else args.dashboard
    try:
        res = run_ensemble(ens, out, scheduler=args.scheduler, workers=args.workers,
                           arch=args.arch, fp=args.fp, threads=args.threads,
                           progress=not args.quiet, dashboard=dashboard)
    except ConfigError as exc:
        return _fail(str(exc))
    except OSError as exc:
        return _fail(f"{out}: cannot write the ensemble's files ({exc.strerror or exc})",
                     EXIT_RUNTIME)
    done = len(res.records) - len(res.failed)
    for r in res.failed:
        over = ", ".join(f"{k}={v!r}" for k, v in (r.get("overrides") or {}).items())
        print(f"taichi-ice: member {ens.label(r['index'])} failed ({over}): {r.get('error')}",
              file=sys.stderr)
    skipped = sum(1 for r in res.records if r.get("skipped"))
    print(f"{name}: {done} of {len(res.records)} members done"
          + (f" ({skipped} from an earlier run)" if skipped else "")
          + (f", {len(res.failed)} failed" if res.failed else "") + f" -> {out}")
    return EXIT_RUNTIME if res.failed else 0


def _render_options(args):
    """The pictures' FigureOptions from --size, --dpi and --format, or an error line."""
    from ..viz.style import FigureOptions
    try:
        w, h = (float(v) for v in args.size.lower().split("x"))
        if not (0.5 <= w <= 100 and 0.5 <= h <= 100):
            raise ValueError
    except ValueError:
        return None, f"--size {args.size}: allowed: WxH in inches, each 0.5 to 100"
    if not 10 <= args.dpi <= 2000:
        return None, f"--dpi {args.dpi}: allowed: 10 to 2000"
    if not 0.1 <= args.fps <= 120:
        return None, f"--fps {args.fps:g}: allowed: 0.1 to 120"
    return FigureOptions(size=(w, h), dpi=args.dpi, fmt=args.format), None


def _not_output(path: Path, exc: Exception) -> int:
    """The one line for a fields.nc that cannot be read as this package's (random bytes,
    cut, another program's), whatever its reader raised."""
    msg = " ".join(str(exc).split())[:300]
    return _fail(f"{path}: not a taichi_ice output file ({type(exc).__name__}: {msg}); "
                 "allowed: a run directory written by taichi-ice run")


def _cmd_render(args) -> int:
    from ..config import tomllib
    from ..output.rundir import DirectoryLock, check_path
    from ..output.result import open_fields, stream_paths
    run_dir = Path(args.run_dir)
    path = run_dir / "fields.nc"
    opts, err = _render_options(args)
    if err:
        return _fail(err)
    try:
        check_path(run_dir, "render")
        paths = stream_paths(run_dir, "fields")
        if not paths:
            return _fail(f"{path}: not found, nor record files in records/; allowed: a run "
                         "directory written by taichi-ice run")
        path = paths[0]
        frames = args.movie or args.sheet           # read one record at a time there
        if not frames:
            with open_fields(run_dir, decode_times=False) as ds:
                ds = ds.load()
            cfg = load_case(tomllib.loads(ds.attrs["configuration"]), check_files=False)
    except ConfigError as exc:
        return _fail(str(exc))
    except (OSError, KeyError, ValueError, RuntimeError) as exc:
        return _not_output(path, exc)
    try:
        with DirectoryLock(run_dir, "render"):      # no run writing there meanwhile
            if frames:
                return _render_frames(args, path, opts)
            return _render_held(args, run_dir, ds, cfg, opts)
    except ConfigError as exc:          # in use, or cannot be written (read-only)
        return _fail(f"render {exc}")
    except OSError as exc:
        return _fail(f"render {run_dir}: cannot write its pictures ({exc.strerror or exc})",
                     EXIT_RUNTIME)


def _render_held(args, run_dir: Path, ds, cfg: dict, opts) -> int:
    from .. import backend
    from ..viz.render import load_particles, render_run
    try:
        backend.init(args.arch)
    except BackendError as exc:
        return _fail(str(exc))
    ppath, particles = run_dir / "particles.nc", None
    if ppath.is_file():
        try:
            particles = load_particles(ppath)
        except (OSError, KeyError, ValueError, RuntimeError) as exc:
            msg = " ".join(str(exc).split())[:300]
            return _fail(f"{ppath}: unreadable; expected a particles.nc written by "
                         f"taichi-ice run ({type(exc).__name__}: {msg})")
    try:
        drawn = render_run(ds, cfg, run_dir, particles, opts)
    except OSError as exc:
        return _fail(f"render {run_dir}: cannot write its pictures ({exc.strerror or exc})",
                     EXIT_RUNTIME)
    for p in drawn:
        print(p)
    return 0


def _render_frames(args, path: Path, opts) -> int:
    """``render --movie`` / ``--sheet``: the records read one at a time."""
    from ..config import tomllib
    from ..output.result import open_fields
    from ..viz.movie import contact_sheet, write_movie
    try:
        ds = open_fields(Path(args.run_dir), decode_times=False)
        cfg = load_case(tomllib.loads(ds.attrs["configuration"]), check_files=False)
    except ConfigError as exc:
        return _fail(str(exc))
    except (OSError, KeyError, ValueError, RuntimeError) as exc:
        return _not_output(path, exc)
    with ds:
        usable = [k for k, v in ds.data_vars.items() if "time" in v.dims and v.ndim == 3]
        if args.field not in usable + (["speed"] if "u" in ds and "v" in ds else []):
            return _fail(f"--field {args.field}: not in {path.name}; allowed: "
                         + ", ".join(usable + (["speed"] if "u" in ds else [])))
        if args.movie:
            print(write_movie(ds, cfg, Path(args.run_dir), args.field, args.fps, opts,
                              progress=not args.quiet))
        if args.sheet:
            print(contact_sheet(ds, cfg, Path(args.run_dir), args.field, opts))
    return 0


def _warning_lines(caught) -> list[str]:
    """One line per distinct warning: ``taichi-ice: warning: <Category>: <message>``."""
    out = []
    for w in caught:
        text = " ".join(str(w.message).split())
        line = f"taichi-ice: warning: {w.category.__name__}: {text}"
        if line not in out:
            out.append(line)
    return out


def _cmd_keys(args) -> int:
    from ..config import SCHEMA
    from .keys import markdown, text
    if args.markdown:
        if args.only is not None:
            return _fail("keys --markdown prints the whole reference; allowed: no "
                         "SECTION|KEY with it")
        print(markdown(SCHEMA), end="")
        return 0
    try:
        print(text(SCHEMA, only=args.only), end="")
    except ValueError as exc:
        return _fail(str(exc))
    return 0


def _cmd_cases(args) -> int:
    from .. import cases_data
    if args.action == "copy":
        try:
            written = cases_data.copy(args.name, args.dir)
        except ConfigError as exc:
            return _fail(str(exc))
        for p in written:
            print(p)
        return 0
    names = cases_data.names()
    width = max(map(len, names))
    for name in names:
        print(f"{name:<{width}}  {cases_data.description(name)}")
    return 0


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread: handled as Ctrl-C is (the files already
    written stay whole; ``--resume`` goes on from the last checkpoint)."""


def _on_sigterm(signum, frame):
    raise Terminated()


def main(argv: list[str] | None = None) -> int:
    """Run a command.  Python warnings (a NumPy overflow on an absurd input, say) are held
    back: after a failure the one-line error is all that is printed, after a success each
    distinct warning is one line on stderr, without the source excerpt Python adds.
    Ctrl-C and SIGTERM stop it with one line (exit codes 130 and 143, 128 + the signal)."""
    import signal
    import threading
    import warnings
    args = _parser().parse_args(argv)
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if main_thread else None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        try:
            code = {"run": _cmd_run, "render": _cmd_render,
                    "ensemble": _cmd_ensemble, "keys": _cmd_keys,
                    "cases": _cmd_cases}[args.command](args)
        except Terminated:
            code = _fail("terminated (SIGTERM)", 128 + signal.SIGTERM)
        except KeyboardInterrupt:
            code = _fail("interrupted", 130)
        finally:
            if main_thread:
                signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)
    if code == 0:
        for line in _warning_lines(caught):
            print(line, file=sys.stderr)
    return code


def entry() -> None:
    """The ``taichi-ice`` command.  A failed command leaves at once after its one line:
    Taichi's exit handler would write its offline kernel cache, and when other runs
    write theirs at the same moment it prints a lock warning after the error."""
    code = main()
    if code:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    from .. import backend
    backend.shut_down_quietly()         # (the same cache, written after a success)
    sys.exit(code)


if __name__ == "__main__":
    entry()
