"""A simulation runs a model to its stop time and writes output on a schedule.

The model only knows how to take a step (:mod:`taichi_ice.core.model`); the simulation owns
the clock, the output schedule (``output.interval`` seconds of simulated time, plus the
initial and final states), the writers of the run directory, a NaN check, and the
summary.
"""
from __future__ import annotations

import math
import time as _time
from pathlib import Path

import numpy as np
import taichi as ti

from .. import __version__, backend
from ..config import to_toml
from ..core.model import Model
from ..output import checkpoint
from ..output.fields import (FieldSeries, TrackSeries, grid_snapshot, particles_dataset,
                             solver_record, write_particles, write_summary)
from ..output.result import RunResult, decoded, open_run
from ..output.variables import field_names, global_attrs
from ..output.rundir import (LOCK, RUN_MARKER, DirectoryLock, check_inputs,  # noqa: F401
                             check_own_dir, check_run_dir, claim, record_inputs)
from .schedules import Callback, Interval, StepInterval


class SimulationError(RuntimeError):
    """The run stopped on a non-finite state; the message is one line."""


def _log(path: Path, text: str) -> None:
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(text.rstrip("\n") + "\n")


class Simulation:
    """Run ``cfg`` to ``time.duration``.

    Parameters
    ----------
    cfg : a checked configuration.
    out : run directory (created), or None to keep the output in memory only.
    progress : draw a progress bar on stderr (simulated time, ETA, particle-steps/s).
    restart : (path, header) of a checkpoint of ``out`` to continue from
        (:meth:`resume` finds it).
    """

    def __init__(self, cfg: dict, out: str | Path | None = None, progress: bool = False,
                 restart: tuple | None = None):
        self.cfg = cfg
        self.progress = progress
        self.out = Path(out) if out is not None else None
        self.restart = restart
        self.model = Model(cfg)
        from ..output.points import PointSeries, parse_points
        points = parse_points(cfg["output"]["series"])
        self.series = PointSeries(self.model, points) if points else None
        from ..output.loads import StructureLoads
        self.loads = StructureLoads(self.model, cfg) if cfg["structure"] else None
        dt = cfg["time"]["dt"]
        self.n_steps = max(1, math.ceil(cfg["time"]["duration"] / dt - 1e-9))
        self.interval = cfg["output"]["interval"]
        self.attrs = global_attrs(cfg)
        self.field_names = field_names(self.model, cfg["output"]["fields"])
        self.last_checkpoint: Path | None = None
        self.changed_inputs: str | None = None  # resumed with --allow-changed-inputs: why
        self._unconverged_seen = 0              # unconverged solves already reported
        self._solver_warned = False

    @classmethod
    def resume(cls, run_dir: str | Path, overrides: list | None = None,
               progress: bool = False, found: tuple | None = None,
               allow_changed_inputs: bool = False) -> "Simulation":
        """The simulation of ``run_dir`` continued from its newest valid checkpoint
        (``found``: :func:`checkpoint.latest`'s answer, when the caller has it already);
        ``overrides`` may change only :data:`checkpoint.RESUME_KEYS` (``time.duration``
        extends a finished run).  An input file that changed since the run started
        (:func:`taichi_ice.output.rundir.check_inputs`) is refused unless
        ``allow_changed_inputs``.  Call after :func:`backend.init`."""
        from ..config import ConfigError, _parse_override, load_case, tomllib
        path, head = found or checkpoint.latest(run_dir)
        items = [_parse_override(o) for o in overrides or []]
        for section, name, _ in items:
            if (section, name) not in checkpoint.RESUME_KEYS:
                raise ConfigError(f"--set {section}.{name}: cannot change on --resume (the "
                                  "saved state depends on it); allowed: " + ", ".join(
                                      f"{a}.{b}" for a, b in checkpoint.RESUME_KEYS))
        try:
            stored = tomllib.loads(head["configuration"])
        except tomllib.TOMLDecodeError as exc:   # (written by an earlier version)
            raise checkpoint.CheckpointError(
                f"--resume {run_dir}: {path.name}: its stored configuration is not valid "
                f"TOML ({exc}); allowed: a restart file whose case text reads back (start "
                "the run again)") from None
        cfg = load_case(stored, overrides, exact_times=False)   # (as an earlier version ran it)
        t = head["scalars"]["model"]["time"]
        if cfg["time"]["duration"] < t * (1.0 - 1e-12):
            if ("time", "duration") not in {(a, b) for a, b, _ in items}:
                raise ConfigError(f"--resume {run_dir}: the run is finished (its last "
                                  f"step ended at t = {t:g} s, past time.duration = "
                                  f"{cfg['time']['duration']:g} s); allowed: --set "
                                  f"time.duration=... above {t:g} to extend it")
            raise ConfigError(f"--set time.duration={cfg['time']['duration']:g}: the "
                              f"checkpoint is at t = {t:g} s; allowed: a duration >= {t:g} s")
        changed = check_inputs(run_dir, allow=allow_changed_inputs)
        sim = cls(cfg, run_dir, progress, restart=(path, head))
        sim.changed_inputs = changed            # logged, and recorded anew, by the run
        return sim

    def run(self) -> RunResult:
        """Run to the end; returns its output (:class:`taichi_ice.output.result.RunResult`): the
        run directory's files, opened lazily, or the same datasets in memory.  The run
        holds its directory (:class:`DirectoryLock`) while it writes."""
        if self.out is None:
            return self._run()
        if self.restart is None:
            check_run_dir(self.out)             # before the lock: nothing made in a refused one
        with DirectoryLock(self.out):
            return self._run()

    def _run(self) -> RunResult:
        m, out = self.model, self.out
        o = self.cfg["output"]
        schedule = {"next_out": self.interval, "next_series": 0.0, "next_loads": 0.0,
                    "next_track": o["particle_interval"], "next_checkpoint":
                    o["checkpoint_interval"], "mass_initial": m.particle_mass(),
                    "wall_seconds": 0.0}
        keep_until = None
        if self.restart is not None:
            path, head = self.restart
            checkpoint.restore(path, m, head, self.series, self.loads)
            self._unconverged_seen = m.solver_stats["unconverged"]
            schedule.update(head["schedule"])
            if o["checkpoint_interval"] != head["schedule"].get("checkpoint_every"):
                schedule["next_checkpoint"] = m.time + o["checkpoint_interval"]
            keep_until = m.time
            for stale in (out / checkpoint.DIRNAME).glob("*.tmp"):
                stale.unlink()                  # left by a run killed while writing
        elif out is not None:
            check_run_dir(out)
            claim(out)                          # marked, and an earlier run's files gone
            record_inputs(out, self.cfg)        # for --resume to check
            self._start_log()
        schedule["checkpoint_every"] = o["checkpoint_interval"]
        from ..output.records import Writer
        self.writer = Writer(background=o["background"] and out is not None)
        counts = schedule.get("records", {}) if self.restart is not None else {}
        fields = FieldSeries(m, out, self.attrs, keep_until=keep_until,
                             names=self.field_names, writer=self.writer,
                             expect=counts.get("fields"))
        tracks = None
        if o["particle_interval"] > 0 and m.particles is not None:
            tracks = TrackSeries(m, out, self.attrs, keep_until=keep_until,
                                 stride=o["particle_stride"], writer=self.writer,
                                 expect=counts.get("tracks"))
        self._series = (fields, tracks)
        if self.restart is not None and self.changed_inputs:
            _log(out / "run.log", f"warning: --allow-changed-inputs: {self.changed_inputs}")
            record_inputs(out, self.cfg)        # what the run goes on with
        if self.restart is not None:            # (after the output checked out)
            _log(out / "run.log", f"resumed from {self.restart[0].name} at step {m.steps} "
                                  f"(t = {m.time:g} s) on {backend.current().get('arch')} "
                                  f"{backend.current().get('fp')}, run to t = "
                                  f"{self.cfg['time']['duration']:g} s")
        t0 = _time.perf_counter()
        bar = None
        if self.progress:
            from tqdm.auto import tqdm      # a widget in a notebook, text in a terminal
            bar = tqdm(total=self.n_steps, initial=min(m.steps, self.n_steps), unit="step",
                       leave=False, dynamic_ncols=True, desc=self.cfg["case"]["name"])
        before, after = self._callbacks(schedule, fields, tracks, t0)
        try:
            if self.restart is None:
                fields.append(0.0, {**grid_snapshot(m), **solver_record(m)})
                if tracks is not None:
                    tracks.append(0.0)
            while True:
                for callback in before:
                    callback()
                if m.steps >= self.n_steps:
                    break
                m.step()
                self._solver_check()
                if bar is not None:
                    self._progress(bar)
                for callback in after:
                    callback()
            if out is not None and (self.last_checkpoint is None
                                    or self.last_checkpoint != checkpoint.path_for(out, m.steps)):
                self._checkpoint(schedule, t0)        # the end: a finished run can be extended
            ti.sync()
            self.writer.flush()
            if o["combine"]:
                self._combine(fields, tracks)
        except SimulationError:
            self.writer.flush()             # the last good checkpoint is on disk
            if o["combine"]:                # a stop on a bad state: the records up to it
                self._combine(fields, tracks)
            raise
        finally:
            self.writer.close()
            if bar is not None:
                bar.close()
        wall = schedule["wall_seconds"] + _time.perf_counter() - t0
        mass0 = schedule["mass_initial"]
        n = m.particles.n if m.particles is not None else 0
        self.summary = {
            "case": self.cfg["case"]["name"],
            "steps": m.steps,
            "particles": n,
            "grid": [m.grid.ny, m.grid.nx],         # in the files' order of dimensions:
            "grid_dims": ["y", "x"],                # ny, nx (cells)
            "cell_size": [m.grid.dy, m.grid.dx],   # dy, dx (m)
            "simulated_seconds": m.time,
            "wall_seconds": wall,
            "output_wait_seconds": self.writer.waited,
            "particle_steps_per_second": n * m.steps / wall if wall > 0 else 0.0,
            "mass_initial": mass0,
            "mass_final": m.particle_mass(),
            "grid_mass_final": m.grid_mass(),
            "arch": backend.current().get("arch"),
            "fp": backend.current().get("fp"),
            "deterministic": m.deterministic,
            "taichi_version": ".".join(map(str, ti.__version__)),
            "taichi_ice_version": __version__,
        }
        if m.solver is not None:
            st = m.solver_stats
            self.summary["solver"] = {
                "method": m.solver.name, "tolerance": self.cfg["solver"]["tolerance"],
                "max_iterations": m.solver.max_iterations, "solves": st["solves"],
                "iterations_mean": st["iterations"] / max(st["solves"], 1),
                "iterations_max": st["iterations_max"],
                "relative_residual_max": st["relative_max"],
                "residual_max": st["residual_max"], "unconverged": st["unconverged"],
                "free_drift_starts": st.get("free_drift_starts", 0)}
        if self.restart is not None:
            self.summary["resumed_from"] = self.restart[0].name
        pds = particles_dataset(m, self.attrs) if m.particles is not None else None
        if out is None:
            return RunResult(
                fields=decoded(fields.dataset()),
                particles=decoded(pds) if pds is not None else None,
                tracks=decoded(tracks.dataset()) if tracks is not None else None,
                series={k: decoded(v) for k, v in self.series.datasets(self.attrs).items()}
                if self.series is not None else {},
                loads={k: decoded(v) for k, v in self.loads.datasets(self.attrs).items()}
                if self.loads is not None else {},
                summary=self.summary)
        if out is not None:
            if pds is not None:
                write_particles(out / "particles.nc", pds)
            if self.series is not None:
                self.series.write(out, self.attrs)
            if self.loads is not None:
                self.loads.write(out, self.attrs)
            write_summary(out / "summary.json", self.summary)
            _log(out / "run.log",
                 f"finished: {m.steps} steps, {self.summary['simulated_seconds']:g} s simulated "
                 f"in {wall:.2f} s wall ({self.summary['particle_steps_per_second']:.4g} "
                 f"particle-steps/s); mass {mass0:.9g} -> {self.summary['mass_final']:.9g} kg")
            if self.cfg["output"]["pictures"]:
                from ..viz.render import PARTICLE_FIELDS, render_run
                from ..output.result import open_fields
                with open_fields(out, decode_times=False) as ds:
                    render_run(ds, self.cfg, out,
                               particles=None if pds is None else
                               {k: pds[k].values for k in PARTICLE_FIELDS if k in pds})
            del pds
        return open_run(out)

    @staticmethod
    def _combine(fields, tracks) -> None:
        """fields.nc and tracks.nc of the record files (no-ops in memory)."""
        fields.finish()
        if tracks is not None:
            tracks.finish()

    def _solver_check(self) -> None:
        """After a step: stop (solver.stop_unconverged) or note in run.log the first
        momentum solve that did not converge; later ones are summed up once per output
        record (:meth:`_solver_window`), so the log stays short."""
        m = self.model
        if m.solver is None or m.solver_stats["unconverged"] == self._unconverged_seen:
            return
        self._unconverged_seen = m.solver_stats["unconverged"]
        res, cfg = m.last_unconverged, self.cfg["solver"]
        what = (f"step {m.steps} (t = {m.time:g} s): the {m.solver.name} momentum solve did "
                f"not converge in {res.iterations} iterations (residual {res.final:.3g} "
                f"m/s, {res.relative:.3g} of its initial {res.initial:.3g}; "
                f"solver.tolerance = {cfg['tolerance']:g}, solver.residual_floor = "
                f"{cfg['residual_floor']:g})")
        if cfg["stop_unconverged"]:
            raise SimulationError(f"{what} -- raise solver.iterations or choose another "
                                  f"solver.method{self._kept()}")
        if not self._solver_warned and self.out is not None:
            self._solver_warned = True
            _log(self.out / "run.log", f"warning: {what}; later ones are counted at each "
                                       "output record")

    def _solver_window(self) -> dict:
        """The solver diagnostics of this record, and a run.log line if some solves since
        the previous record did not converge."""
        rec = solver_record(self.model)
        if rec.get("solver_unconverged") and self.out is not None:
            m = self.model
            _log(self.out / "run.log",
                 f"warning: t = {m.time:g} s: {rec['solver_unconverged']} momentum solves "
                 f"since the previous record did not converge (most iterations "
                 f"{rec['solver_iterations']}, worst relative residual "
                 f"{rec['solver_residual']:.3g})")
        return rec

    def _callbacks(self, schedule: dict, fields, tracks, t0: float) -> tuple[list, list]:
        """The run's writers and checks on their schedules (:mod:`.schedules`): those
        before a step -- the point series -- and those after one, in this order: the
        guard, the fields, the tracks, the restart file.  The schedules in model time
        keep their next times in ``schedule``, which every restart file stores (the structure
        loads: ``next_loads``, as the point series' ``next_series``)."""
        m, o, out = self.model, self.cfg["output"], self.out
        eps = 1e-6 * m.dt
        last = lambda: m.steps == self.n_steps                     # noqa: E731

        def due(key: str, every: float):
            on = Interval(key, every)
            return lambda: on.due(schedule, m.time, eps)

        def sampled(series, key: str, every: float):    # its times (and the end), once a time
            def when():
                if series.times and series.times[-1] >= m.time - eps:
                    return False
                if m.time >= schedule[key] - eps or m.steps >= self.n_steps:
                    schedule[key] += every
                    return True
                return False
            return when

        before, after = [], []
        if self.series is not None:
            before.append(Callback("series", sampled(self.series, "next_series",
                                                     o["series_interval"]), self.series.sample))
        if self.loads is not None:
            before.append(Callback("loads", sampled(self.loads, "next_loads",
                                                    o["loads_interval"]), self.loads.sample))
        guard = StepInterval(self.cfg["solver"]["check_interval"], m.steps)
        after.append(Callback("guard", lambda: guard.due(m.steps, last()), self._guard))

        def write_fields():
            snap = grid_snapshot(m)
            self._check_finite(snap)
            snap.update(self._solver_window())
            fields.append(m.time, snap)
        out_due = due("next_out", self.interval)
        after.append(Callback("fields", lambda: out_due() or last(), write_fields))
        if tracks is not None:
            after.append(Callback("tracks", due("next_track", o["particle_interval"]),
                                  lambda: tracks.append(m.time)))
        if out is not None:
            after.append(Callback("checkpoint", due("next_checkpoint", o["checkpoint_interval"]),
                                  lambda: self._checkpoint(schedule, t0)))
        return before, after

    def _progress(self, bar) -> None:
        m = self.model
        bar.update(1)
        if m.steps % 10 == 0 or m.steps == self.n_steps:
            rate = bar.format_dict.get("rate") or 0.0
            n = m.particles.n if m.particles is not None else 0
            bar.set_postfix_str(f"t = {m.time / 3600:.2f} h, "
                                f"{rate * n:.3g} particle-steps/s", refresh=False)

    def _guard(self) -> None:
        """Stop with one line on a non-finite or too fast particle; the line names the
        last good checkpoint, which is left as it is."""
        m = self.model
        msg = m.check_particles(self.cfg["solver"]["cfl_max"])
        if msg:
            raise SimulationError(f"step {m.steps} (t = {m.time:g} s): {msg}{self._kept()}")

    def _kept(self) -> str:
        if self.last_checkpoint is None:
            return ""
        return f"; last good checkpoint: {self.last_checkpoint}"

    def _checkpoint(self, schedule: dict, t0: float) -> None:
        self._guard()                 # a checkpoint is written only of a good state
        m = self.model
        u, v = m.grid.u.to_numpy(), m.grid.v.to_numpy()
        if not (np.isfinite(u).all() and np.isfinite(v).all()):
            raise SimulationError(f"step {m.steps} (t = {m.time:g} s): non-finite grid "
                                  f"velocity{self._kept()}")
        state = dict(schedule, wall_seconds=schedule["wall_seconds"] + _time.perf_counter() - t0)
        fields, tracks = self._series           # the records up to here, for --resume
        state["records"] = {"fields": fields.written,
                            "tracks": tracks.written if tracks is not None else 0}
        self.last_checkpoint = checkpoint.write(self.out, m, state, self.series, self.attrs,
                                                writer=self.writer, loads=self.loads)

    def _start_log(self) -> None:
        import datetime as _dt
        import platform
        state = backend.current()
        m = self.model
        lines = [f"# taichi_ice run log, started {_dt.datetime.now(_dt.timezone.utc):%Y-%m-%dT%H:%M:%SZ}",
                 f"taichi_ice {__version__}, taichi {'.'.join(map(str, ti.__version__))}, "
                 f"numpy {np.__version__}, python {platform.python_version()}",
                 f"backend: {state.get('arch')} {state.get('fp')}"
                 + (f", {state['threads']} threads" if state.get("threads") else ""),
                 f"grid nx x ny = {m.grid.nx} x {m.grid.ny} cells of dx x dy = {m.grid.dx:g} "
                 f"x {m.grid.dy:g} m" + (" (not square: the particles start on a lattice as "
                                        "anisotropic, their smoothing length follows the "
                                        "mean spacing, sqrt(dx dy) / per_cell)"
                                        if m.grid.dx != m.grid.dy else "")
                 + f", particles {m.particles.n if m.particles is not None else 0}, "
                 f"{self.n_steps} steps of {m.dt:g} s", "", "# configuration",
                 to_toml(self.cfg).rstrip(), ""]
        (self.out / "run.log").write_text("\n".join(lines) + "\n", encoding="utf-8")

    def _check_finite(self, snap: dict) -> None:
        for name, arr in snap.items():
            bad = ~np.isfinite(arr)
            if bad.any():
                j, i = np.argwhere(bad)[0]
                raise SimulationError(
                    f"non-finite {name} at step {self.model.steps} (t = {self.model.time:g} s), "
                    f"cell x = {(i + 0.5) * self.model.grid.dx:g} m, "
                    f"y = {(j + 0.5) * self.model.grid.dy:g} m{self._kept()}")
