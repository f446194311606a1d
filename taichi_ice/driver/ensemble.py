"""Ensembles and parameter sweeps of one case, run on a Dask cluster.

The ``[ensemble]`` table of a case file (or of a file of its own) says how the members
differ from the case::

    [ensemble]
    members = 16
    seed = 2004

    [ensemble.perturb]
    "wind.scale" = "normal(1.0, 0.15)"          # a random draw per member
    "physics.drag_air" = "uniform(0.0012, 0.0018)"
    "physics.zeta_max" = [5.0e5, 1.0e6]         # a sweep: every value, in turn
    "wind.perturbation" = "ar1(1.5, 21600)"     # a time-correlated wind perturbation

or lists the members' overrides one by one (``[[ensemble.member]]`` tables of
``"section.key" = value``).  Member ``i`` draws from ``numpy.random.default_rng([seed,
i])``, so its values depend on the seed, its index and the table only: not on the number
of members, of workers, or on which machine runs it.  Lists combine as a full factorial
(the last list varies fastest), repeated ``members / product`` times.

:func:`run_ensemble` runs the members on a ``dask.distributed`` cluster (a
:class:`~dask.distributed.LocalCluster` of processes, or the scheduler at an address).
A worker process keeps one backend (the requested one; on a LocalCluster with GPUs, its
own GPU) and runs its members one after another into ``OUT/members/NNN/`` (ordinary run
directories), resetting Taichi after each to free its fields (:func:`_release`).  After the
members, the workers write their parts of ``OUT/ensemble.zarr`` (a ``member`` dimension,
the perturbed values as coordinates; a failed member's part stays missing, NaN), and the
driver writes ``OUT/statistics.nc`` (ensemble mean, spread and percentiles of thickness
and concentration) and a picture of each output point with the ensemble spread.
"""
from __future__ import annotations

import copy
import itertools
import json
import math
import os
import re
import sys
import threading
import time as _time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import SCHEMA, ConfigError, Key, _check_value, load_case, read_toml

MARKER = ".taichi_ice_ensemble"
MAX_MEMBERS = 100000
PERCENTILES = (10.0, 50.0, 90.0)
# keys a member may not change: the grid, the output times and the calendar are the
# combined dataset's axes
FIXED_SECTIONS = ("case", "domain", "grid", "output")
FIXED_KEYS = (("time", "duration"), ("time", "start"), ("time", "dt"))
ENSEMBLE_KEYS = ("members", "seed", "perturb", "member", "pictures", "percentiles")
STAT_VARS = ("thickness", "concentration")


class EnsembleError(ConfigError):
    """A bad ensemble description or output directory; one line for the user."""


@dataclass
class Perturbation:
    """One perturbed key: ``kind`` normal (mean, sd), uniform (lo, hi), list (values) or
    ar1 (sd in m/s, correlation time in s, record interval in s)."""
    section: str
    name: str
    kind: str
    params: tuple

    @property
    def key(self) -> str:
        return f"{self.section}.{self.name}"


@dataclass
class Member:
    index: int
    overrides: dict                     # "section.key" -> value (as given to load_case)
    values: dict = field(default_factory=dict)   # perturbed key -> value, for coordinates


@dataclass
class Ensemble:
    case: Path                          # the case file (absolute)
    base: dict                          # the case's configuration, checked
    source: str                         # where the [ensemble] table came from
    table: dict                         # the table as read
    seed: int
    perturbations: list
    explicit: list | None               # [[ensemble.member]] overrides, or None
    n_members: int
    pictures: bool = False
    percentiles: tuple = PERCENTILES

    def width(self) -> int:
        return max(3, len(str(self.n_members - 1)))

    def label(self, i: int) -> str:
        return f"{i:0{self.width()}d}"


# --------------------------------------------------------------------------- parsing

_CALL = re.compile(r"^\s*(normal|uniform|ar1)\s*\((.*)\)\s*$", re.IGNORECASE)


def _flat(src: str, where: str, table) -> dict:
    """``{"section.key": value}`` from quoted dotted keys or nested tables."""
    if not isinstance(table, dict):
        raise EnsembleError(f"{src}: '{where}' must be a table of \"section.key\" = value")
    out = {}
    for k, v in table.items():
        if isinstance(v, dict) and "." not in k:
            for name, value in v.items():
                out[f"{k}.{name}"] = value
        else:
            out[k] = v
    return out


def _key(src: str, where: str, dotted: str) -> tuple[str, str, Key]:
    parts = dotted.split(".")
    if len(parts) != 2 or parts[0] not in SCHEMA or parts[1] not in SCHEMA[parts[0]]:
        raise EnsembleError(f"{src}: {where}: unknown case key '{dotted}'; allowed: "
                            "SECTION.NAME of the case schema (README), e.g. wind.scale")
    section, name = parts
    if section in FIXED_SECTIONS or (section, name) in FIXED_KEYS:
        raise EnsembleError(f"{src}: {where}: '{dotted}' cannot vary between members (the "
                            "grid, the output times and the calendar are the combined "
                            "dataset's axes); allowed: keys outside [case], [domain], [grid], "
                            "[output] and time.dt, time.duration, time.start")
    return section, name, SCHEMA[section][name]


def _numbers(src: str, where: str, text: str, n: int) -> tuple:
    try:
        vals = tuple(float(t) for t in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise EnsembleError(f"{src}: {where}: expected {n} finite numbers in the brackets")
    return vals


def _perturbation(src: str, dotted: str, spec) -> Perturbation:
    where = f"ensemble.perturb '{dotted}'"
    section, name, key = _key(src, where, dotted)
    if isinstance(spec, list):
        if not spec:
            raise EnsembleError(f"{src}: {where}: an empty list; allowed: one value or more")
        values = tuple(_check_value(src, section, name, key, v) for v in spec)
        return Perturbation(section, name, "list", values)
    m = _CALL.match(spec) if isinstance(spec, str) else None
    allowed = ("allowed: \"normal(mean, sd)\", \"uniform(lo, hi)\", a list of values, or, "
               "for wind.perturbation, \"ar1(sd, correlation_time[, interval])\"")
    if m is None:
        raise EnsembleError(f"{src}: {where} = {spec!r}; {allowed}")
    kind, args = m.group(1).lower(), m.group(2)
    if kind == "ar1":
        if (section, name) != ("wind", "perturbation"):
            raise EnsembleError(f"{src}: {where}: ar1() perturbs a forcing series; allowed "
                                "only for wind.perturbation")
        n = len(args.split(","))
        sd, tau, *rest = _numbers(src, where, args, n if n in (2, 3) else 2)
        interval = rest[0] if rest else min(3600.0, tau / 4.0)
        if sd < 0 or tau <= 0 or interval <= 0:
            raise EnsembleError(f"{src}: {where}: ar1(sd, correlation_time, interval) needs "
                                "sd >= 0 (m/s), correlation_time > 0 (s), interval > 0 (s)")
        return Perturbation(section, name, kind, (sd, tau, interval))
    if key.kind is not float:
        raise EnsembleError(f"{src}: {where}: {kind}() draws numbers but '{dotted}' is "
                            f"{key.allowed()}; allowed: a list of values")
    a, b = _numbers(src, where, args, 2)
    if kind == "normal" and b < 0:
        raise EnsembleError(f"{src}: {where}: normal(mean, sd) needs sd >= 0")
    if kind == "uniform" and not a < b:
        raise EnsembleError(f"{src}: {where}: uniform(lo, hi) needs lo < hi")
    return Perturbation(section, name, kind, (a, b))


def _int(src: str, name: str, value, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise EnsembleError(f"{src}: key 'ensemble.{name}' = {value!r}; allowed: an integer "
                            f">= {lo} and <= {hi}")
    return value


def load_ensemble(case: str | Path, ensemble_file: str | Path | None = None,
                  members: int | None = None) -> Ensemble:
    """Read and check the ``[ensemble]`` table of ``case`` (or of ``ensemble_file``);
    ``members`` (``--members``) replaces ``ensemble.members``.  The case itself is
    checked too (:func:`taichi_ice.config.load_case`)."""
    case = Path(case)
    base = load_case(case)                        # a bad case fails before anything else
    src = str(ensemble_file if ensemble_file is not None else case)
    raw = read_toml(Path(src), "ensemble file")
    if ensemble_file is not None:
        extra = sorted(set(raw) - {"ensemble"})
        if extra:
            raise EnsembleError(f"{src}: unknown table '[{extra[0]}]'; allowed in an "
                                "ensemble file: [ensemble]")
    table = raw.get("ensemble")
    if not isinstance(table, dict):
        raise EnsembleError(f"{src}: no [ensemble] table; allowed: ensemble.members, "
                            "ensemble.seed and [ensemble.perturb] or [[ensemble.member]] "
                            "(README, Ensembles)")
    for k in table:
        if k not in ENSEMBLE_KEYS:
            raise EnsembleError(f"{src}: unknown key 'ensemble.{k}'; allowed in [ensemble]: "
                                + ", ".join(ENSEMBLE_KEYS))
    seed = _int(src, "seed", table.get("seed", 0), 0, 2**63 - 1)
    pictures = table.get("pictures", False)
    if not isinstance(pictures, bool):
        raise EnsembleError(f"{src}: key 'ensemble.pictures' = {pictures!r}; allowed: true "
                            "or false (the members' PNGs)")
    pct = table.get("percentiles", list(PERCENTILES))
    if (not isinstance(pct, list) or not pct or not all(
            isinstance(q, (int, float)) and not isinstance(q, bool) and 0 <= q <= 100
            for q in pct)):
        raise EnsembleError(f"{src}: key 'ensemble.percentiles' = {pct!r}; allowed: a "
                            "list of numbers in [0, 100]")
    if "perturb" in table and "member" in table:
        raise EnsembleError(f"{src}: [ensemble.perturb] and [[ensemble.member]] together; "
                            "allowed: one of them")
    perts, explicit = [], None
    if "member" in table:
        rows = table["member"]
        if not isinstance(rows, list) or not rows or not all(isinstance(r, dict) for r in rows):
            raise EnsembleError(f"{src}: 'ensemble.member' must be [[ensemble.member]] tables")
        explicit = []
        for k, row in enumerate(rows):
            flat = _flat(src, f"ensemble.member[{k}]", row)
            for dotted in flat:
                _key(src, f"ensemble.member[{k}]", dotted)
            explicit.append(flat)
        n = len(explicit)
        given = members if members is not None else table.get("members")
        if given is not None:
            _int(src, "members", given, 1, MAX_MEMBERS)
            if given != n:
                raise EnsembleError(f"{src}: {given} members asked for but "
                                    f"{n} [[ensemble.member]] tables given; allowed: {n}")
    else:
        perts = [_perturbation(src, k, v)
                 for k, v in _flat(src, "ensemble.perturb", table.get("perturb", {})).items()]
        if not perts:
            raise EnsembleError(f"{src}: [ensemble] perturbs nothing; allowed: "
                                "[ensemble.perturb] keys or [[ensemble.member]] tables")
        sweep = math.prod(len(p.params) for p in perts if p.kind == "list")
        random_ = any(p.kind != "list" for p in perts)
        n = members if members is not None else table.get("members")
        where = "--members" if members is not None else "ensemble.members"
        if n is None:
            if random_:
                raise EnsembleError(f"{src}: random perturbations need ensemble.members (or "
                                    "--members N)")
            n = sweep
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_MEMBERS:
            raise EnsembleError(f"{src}: {where} = {n!r}; allowed: an integer >= 1 and <= "
                                f"{MAX_MEMBERS}")
        if n % sweep:
            raise EnsembleError(f"{src}: {where} = {n} with a sweep of {sweep} combinations; "
                                f"allowed: a multiple of {sweep}")
    return Ensemble(case.resolve(), base, src, copy.deepcopy(table), seed, perts, explicit, n,
                    pictures, tuple(sorted({float(q) for q in pct})))


# --------------------------------------------------------------------------- members

def ar1_series(rng, sd: float, tau: float, interval: float, duration: float):
    """A stationary AR(1) (discrete Ornstein-Uhlenbeck) vector series: record times
    0, interval, ... past ``duration``; each component has standard deviation ``sd``
    and autocorrelation exp(-lag / tau)."""
    n = int(math.ceil(duration / interval - 1e-9)) + 1
    phi = math.exp(-interval / tau)
    noise = rng.standard_normal((n, 2))
    x = np.empty((n, 2))
    x[0] = sd * noise[0]
    q = sd * math.sqrt(max(0.0, 1.0 - phi * phi))
    for k in range(1, n):
        x[k] = phi * x[k - 1] + q * noise[k]
    return np.arange(n) * interval, x[:, 0], x[:, 1]


def write_wind_series(path: Path, times, du, dv, comment: str) -> None:
    """The perturbation as a wind.file CSV (time in s, speed, direction from); written
    whole through a temporary name."""
    speed = np.hypot(du, dv)
    direction = np.degrees(np.arctan2(-np.asarray(du), -np.asarray(dv))) % 360.0
    lines = [f"# {comment}", "time [s],speed [m/s],direction [degree]"]
    lines += [f"{t!r},{s!r},{d!r}" for t, s, d in zip(map(float, times), map(float, speed),
                                                      map(float, direction))]
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def members_of(ens: Ensemble) -> list[Member]:
    """Every member's overrides, drawn.  An ar1 perturbation's override is the name of
    its file (``NNN_wind.csv``; :func:`write_perturbations` writes it), its series is in
    ``values["_series"]``."""
    if ens.explicit is not None:
        return [Member(i, dict(over), dict(over)) for i, over in enumerate(ens.explicit)]
    duration = ens.base["time"]["duration"]
    lists = [p for p in ens.perturbations if p.kind == "list"]
    combos = list(itertools.product(*[p.params for p in lists])) or [()]
    result = []
    for i in range(ens.n_members):
        rng = np.random.default_rng([ens.seed, i])
        combo = dict(zip((p.key for p in lists), combos[i % len(combos)]))
        over, values = {}, {}
        for p in ens.perturbations:
            if p.kind == "list":
                values[p.key] = over[p.key] = combo[p.key]
            elif p.kind == "normal":
                values[p.key] = over[p.key] = float(rng.normal(*p.params))
            elif p.kind == "uniform":
                values[p.key] = over[p.key] = float(rng.uniform(*p.params))
            else:                                   # ar1: a file per member
                t, du, dv = ar1_series(rng, *p.params, duration)
                values["wind_perturbation_rms"] = float(np.sqrt(np.mean(du ** 2 + dv ** 2)))
                values["_series"] = (t, du, dv)
                values["_ar1"] = p.params
                over[p.key] = f"{ens.label(i)}_wind.csv"
        result.append(Member(i, over, values))
    return result


def write_perturbations(ens: Ensemble, members: list, out: Path) -> None:
    """Write the members' ar1 series to ``out/perturbations/`` and point their
    ``wind.perturbation`` there (an absolute path: workers read it)."""
    for m in members:
        if "_series" not in m.values:
            continue
        path = out / "perturbations" / m.overrides["wind.perturbation"]
        path.parent.mkdir(parents=True, exist_ok=True)
        sd, tau, _ = m.values["_ar1"]
        write_wind_series(path, *m.values["_series"], f"wind perturbation of member "
                          f"{m.index}: ar1(sd = {sd:g} m/s, correlation time = {tau:g} s), "
                          f"seed {ens.seed}")
        m.overrides["wind.perturbation"] = str(path.resolve())


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    if isinstance(exc, ConfigError) or type(exc).__name__ in ("SimulationError",
                                                              "CheckpointError"):
        return text
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


# --------------------------------------------------------------------------- worker side

_RUN_LOCK = threading.Lock()       # a worker with several threads runs one member at a time


def _gpu_slot(job: dict) -> None:
    """On a LocalCluster with GPUs: worker k takes GPU k mod n (before Taichi starts)."""
    from .. import backend
    if job["arch"] != "cuda" or not job.get("gpus") or backend.current() \
            or "CUDA_VISIBLE_DEVICES" in os.environ:
        return
    try:
        from distributed import get_worker
        name = get_worker().name
    except (ImportError, ValueError):
        return
    if isinstance(name, int):
        os.environ["CUDA_VISIBLE_DEVICES"] = str(name % job["gpus"])


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=1, default=str) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def run_member(job: dict) -> dict:
    """Run one member in this worker process (a Dask task): Taichi is initialised on the
    first call, the run goes to ``job["out"]``; its record ``member.json`` says done or
    failed.  A run killed half-way (its directory has no record) continues from its
    newest checkpoint when that belongs to the same configuration."""
    os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "false")
    os.environ.setdefault("TI_LOG_LEVEL", "warn")
    with _RUN_LOCK:
        t0 = _time.perf_counter()
        out = Path(job["out"])
        record = {"index": job["index"], "overrides": job.get("recorded", job["overrides"]),
                  "status": "failed",
                  "host": _host(), "pid": os.getpid()}
        restarted = out.is_dir() and any(out.iterdir())
        try:
            from .. import backend
            from ..output import checkpoint
            from ..config import to_toml
            from .simulation import Simulation
            _gpu_slot(job)
            backend.init(job["arch"], job["fp"], threads=job.get("threads"))
            overrides = dict(job["overrides"])
            if not job["pictures"]:
                overrides["output.pictures"] = False
            cfg = load_case(job["case"], overrides)
            sim = None
            if restarted:
                try:
                    path, head = checkpoint.latest(out)
                    if head["configuration"] == to_toml(cfg):
                        sim = Simulation(cfg, out, restart=(path, head))
                        record["resumed_from"] = path.name
                except (checkpoint.CheckpointError, KeyError, OSError):
                    sim = None
            if sim is None:
                sim = Simulation(cfg, out)
            sim.run()
            record.update(status="done", summary=sim.summary)
            del sim
        except Exception as exc:        # reported as the member's failure, others go on
            record["error"] = _one_line(exc)
        finally:
            _release()
        record["restarted"] = restarted
        record["wall_seconds"] = _time.perf_counter() - t0
        if out.is_dir():
            _write_json(out / "member.json", record)
        return record


def probe_backend(job: dict) -> str | None:
    """Initialise Taichi on a worker as a member would; None, or why it cannot."""
    from .. import backend
    with _RUN_LOCK:
        try:
            _gpu_slot(job)
            backend.init(job["arch"], job["fp"], threads=job.get("threads"))
        except Exception as exc:
            return _one_line(exc)
        finally:
            _release()
    return None


def _release() -> None:
    """Free a member's Taichi fields (``ti.reset``: Taichi frees fields no other way);
    the next member initialises the same backend again and finds its kernels in the
    offline cache, as after :func:`taichi_ice.backend.restart`."""
    from .. import backend
    backend.reset()


def _host() -> str:
    import socket
    return socket.gethostname()


def write_part(store: str, index: int, run_dir: str, times: list, series_times: list | None,
               stations: list) -> str | None:
    """Write member ``index``'s fields (and point series) into its region of the
    combined Zarr store (a Dask task, on any worker that sees ``run_dir``); None, or why
    the member cannot join."""
    try:
        part = _member_dataset(Path(run_dir), stations)
    except (OSError, ValueError, KeyError) as exc:
        return f"its output cannot be read ({_one_line(exc)})"
    for dim, ref, what in (("time", times, "output"), ("series_time", series_times,
                                                       "point-series")):
        if ref is not None and (part.sizes.get(dim) != len(ref) or not np.array_equal(
                _seconds(part[dim]), np.asarray(ref, float))):
            return f"its {what} times differ from the ensemble's"
    keep = [v for v in part.data_vars if "time" in part[v].dims or "series_time" in part[v].dims]
    part = part[keep].drop_vars([c for c in part.coords], errors="ignore")
    part = part.expand_dims(member=1)
    part.to_zarr(store, region={"member": slice(index, index + 1)}, mode="r+",
                 zarr_format=2, consolidated=False)
    return None


def _seconds(t) -> np.ndarray:
    """Times as float seconds (since 0 or since the first, for datetimes: only their
    spacing and identity matter here)."""
    v = np.asarray(t.values)
    if np.issubdtype(v.dtype, np.datetime64):
        return (v - np.datetime64("1970-01-01")).astype("timedelta64[ms]").astype(float) / 1e3
    return v.astype(float)


def _member_dataset(run_dir: Path, stations: list):
    """The fields of a member, with its point series (``series_<var>`` on
    (station, series_time)) joined."""
    import xarray as xr

    from ..output.result import open_fields
    with open_fields(run_dir) as ds:              # (also with output.combine = false)
        ds = ds.load()
    if stations:
        parts = []
        for name in stations:
            with xr.open_dataset(run_dir / f"series_{name}.nc") as s:
                s = s.load()
            keep = [v for v in s.data_vars if s[v].dims == ("time",)]
            parts.append(s[keep].drop_vars([c for c in s.coords if c != "time"]))
        ser = xr.concat(parts, dim="station").rename({"time": "series_time"})
        ser = ser.assign_coords(station=("station", np.array(stations, dtype=object),
                                         {"long_name": "output point (output.series)"}))
        ser = ser.rename({v: f"series_{v}" for v in ser.data_vars})
        ds = ds.merge(ser, compat="override", combine_attrs="override")   # fields' attrs
    return ds


# --------------------------------------------------------------------------- driver side

@dataclass
class Result:
    out: Path
    records: list                       # per member: index, status, overrides, error
    store: Path | None
    statistics: Path | None
    pictures: list
    dashboard: str | None

    @property
    def failed(self) -> list:
        return [r for r in self.records if r["status"] != "done"]


def check_out_dir(out: Path) -> None:
    from .simulation import check_own_dir
    check_own_dir(out, MARKER, "ensemble")


def _same(a, b) -> bool:
    return json.dumps(a, sort_keys=True, default=str) == json.dumps(b, sort_keys=True,
                                                                    default=str)


def _previous(run_dir: Path) -> dict | None:
    path = run_dir / "member.json"
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def gpu_count() -> int:
    """NVIDIA GPUs here (``nvidia-smi -L``), 0 when none or no driver tool."""
    import shutil
    import subprocess
    if shutil.which("nvidia-smi") is None:
        return 0
    try:
        r = subprocess.run(["nvidia-smi", "-L"], capture_output=True, text=True, timeout=20)
    except (OSError, subprocess.SubprocessError):
        return 0
    return sum(1 for line in r.stdout.splitlines() if line.startswith("GPU "))


def run_ensemble(ens: Ensemble, out: str | Path, scheduler: str | None = None,
                 workers: int | None = None, arch: str = "cpu", fp: str | None = None,
                 threads: int | None = None, progress: bool = False,
                 dashboard: str | None = ":8787", retries: int = 2, echo=None) -> Result:
    """Run the members of ``ens`` on Dask and combine them.

    Parameters
    ----------
    out : the ensemble directory (new, empty or an earlier run of the same ensemble:
        members already done are kept, not run again).
    scheduler : address of a running ``dask.distributed`` scheduler; None starts a
        LocalCluster of ``workers`` processes (default: the GPUs with ``arch="cuda"``,
        else 2 or the cores, whichever is fewer), ``threads`` CPU threads each.
    progress : draw one progress bar (members done, running, failed) on stderr.
    dashboard : LocalCluster dashboard address (None: no dashboard).
    retries : Dask retries of a member whose task raised (a worker that dies has its
        member rescheduled by the scheduler in any case).
    echo : callable for one-line messages (the dashboard address); default: stderr.
    """
    from .. import backend
    echo = echo or (lambda s: print(s, file=sys.stderr, flush=True))
    out = Path(out)
    check_out_dir(out)
    fp = fp or backend.default_fp(arch)
    members = members_of(ens)
    dirs = [out / "members" / ens.label(m.index) for m in members]
    for m, d in zip(members, dirs):             # a different ensemble's members: refuse
        prev = _previous(d)
        if prev is not None and not _same(prev.get("overrides"), _comparable(m)):
            raise EnsembleError(f"{d}: that member was run with other overrides "
                                f"({json.dumps(prev.get('overrides'))}); allowed: the same "
                                "ensemble again, or a new --out")
    out.mkdir(parents=True, exist_ok=True)
    (out / MARKER).write_text("taichi_ice ensemble\n")
    write_perturbations(ens, members, out)
    records: dict[int, dict] = {}
    for m, d in zip(members, dirs):
        try:
            load_case(ens.case, m.overrides)
        except ConfigError as exc:               # a bad drawn value: the member fails
            records[m.index] = {"index": m.index, "overrides": _comparable(m),
                                "status": "failed", "error": str(exc)}
            continue
        prev = _previous(d)
        if prev is not None and prev.get("status") == "done":
            records[m.index] = dict(prev, skipped=True)
    todo = [m for m in members if m.index not in records]
    _save_index(out, ens, members, records)

    from distributed import Client, LocalCluster
    import logging
    cluster = None
    gpus = gpu_count() if arch == "cuda" else 0
    if scheduler is None:
        n = workers or (gpus if gpus else min(2, os.cpu_count() or 1))
        if threads is None and arch == "cpu":
            threads = max(1, (os.cpu_count() or 1) // n)
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=dashboard, silence_logs=logging.ERROR)
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout="30s")
        except (OSError, TimeoutError) as exc:
            raise EnsembleError(f"--scheduler {scheduler}: cannot connect ({_one_line(exc)}); "
                                "allowed: the address a dask scheduler prints, e.g. "
                                "tcp://10.0.0.5:8786") from None
    link = None
    try:
        link = _dashboard(client) if dashboard is not None or cluster is None else None
        if link:
            echo(f"dask dashboard: {link}")
        job0 = {"case": str(ens.case), "arch": arch, "fp": fp, "threads": threads,
                "gpus": gpus, "pictures": ens.pictures}
        if todo and not client.scheduler_info().get("workers"):
            echo(f"waiting for workers to join the scheduler at {client.scheduler.address}")
        if todo:                                 # an unusable backend: one line, not N
            why = client.submit(probe_backend, job0, pure=False).result()
            if why:
                raise EnsembleError(f"--arch {arch}: {why}")
        futures = {}
        for m in todo:
            job = dict(job0, index=m.index, overrides=m.overrides, recorded=_comparable(m),
                       out=str(dirs[m.index].resolve()))
            futures[client.submit(run_member, job, key=f"taichi-ice-member-{ens.label(m.index)}"
                                  f"-{os.getpid()}-{_time.time_ns()}", pure=False,
                                  retries=retries)] = m.index
        _follow(client, futures, records, {m.index: ens.label(m.index) for m in members},
                progress and sys.stderr.isatty(), echo)
        for m in members:                       # a task lost with its worker: no record
            if not records[m.index].get("overrides"):
                records[m.index]["overrides"] = _comparable(m)
        _save_index(out, ens, members, records)
        store = stats = None
        pics: list = []
        done = [i for i in sorted(records) if records[i]["status"] == "done"]
        if done:
            store, stats, pics = _combine(client, ens, members, records, dirs, out)
        _save_index(out, ens, members, records)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return Result(out, [records[m.index] for m in members], store, stats, pics, link)


def _comparable(m: Member) -> dict:
    """A member's overrides as recorded (the ar1 file's name is a path under out)."""
    return {k: (Path(v).name if k == "wind.perturbation" and v else v)
            for k, v in m.overrides.items()}


def _dashboard(client) -> str | None:
    try:
        import bokeh  # noqa: F401   the dashboard needs it
    except ImportError:
        return None
    try:
        if "dashboard" not in client.scheduler_info().get("services", {}):
            return None
        return client.dashboard_link
    except (KeyError, AttributeError, ValueError, OSError):
        return None


def _follow(client, futures: dict, records: dict, labels: dict, progress: bool, echo) -> None:
    """Wait for the member tasks: one progress bar (done, running, failed) on a terminal,
    else a line per member."""
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(labels), initial=sum(r["status"] == "done"
                                                  for r in records.values()),
                   unit="member", desc="ensemble", dynamic_ncols=True)
    pending = dict(futures)
    try:
        while pending:
            finished = [f for f in pending if f.done()]
            for f in finished:
                i = pending.pop(f)
                try:
                    rec = f.result()
                except Exception as exc:            # retries spent, or the worker died
                    rec = {"index": i, "status": "failed",       # too often
                           "error": f"the member's task failed: {_one_line(exc)}"}
                records[i] = rec
                if bar is not None:
                    if rec["status"] == "done":
                        bar.update(1)
                elif rec["status"] == "done":
                    echo(f"member {labels[i]} done in {rec.get('wall_seconds', 0):.1f} s")
                else:
                    echo(f"member {labels[i]} failed: {rec.get('error')}")
            if bar is not None:
                try:
                    busy = {k for keys in client.processing().values() for k in keys}
                except Exception:                   # the scheduler is busy restarting
                    busy = set()
                running = sum(1 for f in pending if f.key in busy)
                failed = sum(r["status"] != "done" for r in records.values())
                bar.set_postfix_str(f"running {running}, failed {failed}", refresh=True)
            if pending:
                _time.sleep(0.25)
    finally:
        if bar is not None:
            bar.close()


def _save_index(out: Path, ens: Ensemble, members: list, records: dict) -> None:
    """``ensemble.json``: the case, the table, and every member's overrides and state."""
    rows = []
    for m in members:
        r = records.get(m.index, {})
        rows.append({"index": m.index, "directory": f"members/{ens.label(m.index)}",
                     "overrides": _comparable(m), "status": r.get("status", "pending"),
                     "error": r.get("error"), "wall_seconds": r.get("wall_seconds")})
    _write_json(out / "ensemble.json", {"case": str(ens.case), "source": ens.source,
                                        "seed": ens.seed, "ensemble": ens.table,
                                        "members": rows})


def _coordinates(ens: Ensemble, members: list) -> dict:
    """The perturbed values, one coordinate per key (``section_name``)."""
    base = ens.base
    keys = []
    for m in members:
        for k in m.values:
            if not k.startswith("_") and k not in keys:
                keys.append(k)
    coords = {}
    for k in keys:
        if "." in k:
            section, name = k.split(".")
            vals = [m.values.get(k, base[section][name]) for m in members]
            attrs = {"long_name": f"case key {k} of the member", "case_key": k}
            unit = SCHEMA[section][name].unit
            if unit:
                attrs["units"] = unit
        else:
            vals = [m.values.get(k, np.nan) for m in members]
            attrs = {"long_name": "RMS of the member's wind perturbation", "units": "m s-1"}
        arr = np.asarray(vals)
        if arr.dtype.kind in "US":
            arr = arr.astype(object)
        coords[k.replace(".", "_")] = ("member", arr, attrs)
    return coords


def _combine(client, ens: Ensemble, members: list, records: dict, dirs: list, out: Path):
    """The combined Zarr store (template by the driver, parts by the workers), the
    statistics and the point-series pictures."""
    import dask.array as da
    import xarray as xr
    first = min(i for i in records if records[i]["status"] == "done")
    from ..output.points import parse_points
    stations = [p[0] for p in parse_points(ens.base["output"]["series"])]
    tmpl = _member_dataset(dirs[first], stations)
    n = len(members)
    store = out / "ensemble.zarr"
    data = {}
    for v in tmpl.data_vars:
        var = tmpl[v]
        if "time" not in var.dims and "series_time" not in var.dims:
            data[v] = var                       # static fields: mask, crs, ...
            continue
        shape = (n,) + var.shape
        per = max(1, int(var.size // max(1, var.sizes.get("time", var.sizes.get("series_time",
                                                                                  1)))))
        t_chunk = max(1, min(var.shape[0], (4 << 20) // max(1, per)))
        chunks = (1, t_chunk) + var.shape[1:]
        dtype = var.dtype if var.dtype.kind == "f" else np.float64
        data[v] = (("member",) + var.dims,
                   da.full(shape, np.nan, chunks=chunks, dtype=dtype), var.attrs)
    coords = {k: c for k, c in tmpl.coords.items()}
    coords["member"] = ("member", np.arange(n, dtype=np.int32),
                        {"long_name": "ensemble member (OUT/members/NNN)"})
    coords.update(_coordinates(ens, members))
    attrs = dict(tmpl.attrs)
    attrs.update(title=f"{attrs.get('title', ens.case.stem)}: ensemble of {n} members",
                 ensemble_source=ens.source, ensemble_seed=ens.seed,
                 ensemble_table=json.dumps(ens.table, default=str))
    ds = xr.Dataset(data, coords=coords, attrs=attrs)
    for v in ds.data_vars:
        ds[v].encoding = {}
        if ds[v].dtype.kind == "f":
            ds[v].encoding["_FillValue"] = np.nan
    series = _ar1(members)
    if series is not None:
        ds = ds.assign(series)
    ds = _status_vars(ds, members, records)
    import shutil
    if store.exists():
        shutil.rmtree(store)                    # rebuilt whole from the member runs
    ds.to_zarr(store, mode="w", compute=False, zarr_format=2, consolidated=True)
    times = _seconds(tmpl["time"]).tolist()
    stimes = _seconds(tmpl["series_time"]).tolist() if "series_time" in tmpl.dims else None
    futs = {client.submit(write_part, str(store.resolve()), i, str(dirs[i].resolve()),
                          times, stimes, stations, pure=False, retries=2): i
            for i in sorted(records) if records[i]["status"] == "done"}
    for f, i in futs.items():
        try:
            why = f.result()
        except Exception as exc:
            why = f"writing its part failed ({_one_line(exc)})"
        if why:
            records[i] = dict(records[i], status="failed", error=f"not combined: {why}")
    _status_vars(ds, members, records)[["member_status", "member_error"]].to_zarr(
        store, mode="r+", region={"member": slice(0, n)}, zarr_format=2)
    import zarr
    zarr.consolidate_metadata(str(store))
    stats, pics = _statistics(store, out, stations, ens.percentiles)
    return store, stats, pics


def _ar1(members: list):
    rows = [m.values.get("_series") for m in members]
    if not any(r is not None for r in rows):
        return None
    t = next(r for r in rows if r is not None)[0]
    du = np.full((len(members), len(t)), np.nan)
    dv = du.copy()
    for k, r in enumerate(rows):
        if r is not None:
            du[k], dv[k] = r[1], r[2]
    a = {"units": "m s-1"}
    return {"wind_perturbation_u": (("member", "perturbation_time"), du,
                                    dict(a, long_name="wind perturbation, x component")),
            "wind_perturbation_v": (("member", "perturbation_time"), dv,
                                    dict(a, long_name="wind perturbation, y component")),
            "perturbation_time": ("perturbation_time", t,
                                  {"units": "s", "long_name": "time since the run start"})}


def _status_vars(ds, members: list, records: dict):
    status = np.array([records.get(m.index, {}).get("status", "failed") for m in members],
                      dtype=object)
    error = np.array([records.get(m.index, {}).get("error") or "" for m in members],
                     dtype=object)
    return ds.assign(member_status=("member", status, {"long_name": "done or failed"}),
                     member_error=("member", error,
                                   {"long_name": "why the member failed (empty: it did not)"}))


def _statistics(store: Path, out: Path, stations: list, percentiles: tuple):
    """``statistics.nc``: mean, spread (standard deviation, ddof = 1) and percentiles over
    the members that finished; and ``series_<point>_ensemble.png``."""
    import xarray as xr
    from ..output.fields import write_netcdf
    ds = xr.open_zarr(store, decode_times=False)
    ok = ds["member_status"].load() == "done"
    sub = ds.isel(member=np.flatnonzero(ok.values))
    q = np.asarray(percentiles, float)
    data = {}
    names = [v for v in STAT_VARS if v in sub] + [f"series_{v}" for v in STAT_VARS
                                                   if f"series_{v}" in sub]
    for v in names:
        x = sub[v].load()
        a = {k: x.attrs[k] for k in ("units", "standard_name", "grid_mapping") if k in x.attrs}
        long = x.attrs.get("long_name", v)
        data[f"{v}_mean"] = x.mean("member", skipna=False).assign_attrs(
            a, long_name=f"ensemble mean of {long}", cell_methods="member: mean")
        data[f"{v}_spread"] = x.std("member", ddof=1 if x.sizes["member"] > 1 else 0,
                                    skipna=False).assign_attrs(
            {k: a[k] for k in a if k != "standard_name"},
            long_name=f"ensemble spread (standard deviation) of {long}",
            cell_methods="member: standard_deviation")
        data[f"{v}_percentile"] = x.quantile(q / 100.0, "member", skipna=False).rename(
            quantile="percentile").assign_coords(percentile=q).assign_attrs(
            {k: a[k] for k in a if k != "standard_name"},
            long_name=f"ensemble percentiles of {long}", cell_methods="member: percentile")
    st = xr.Dataset(data)
    st["percentile"].attrs.update(units="percent", long_name="percentile over the members")
    st.attrs = {k: v for k, v in ds.attrs.items() if k != "ensemble_table"}
    st.attrs.update(ensemble_members=int(ok.sum()), ensemble_members_total=int(ds.sizes["member"]))
    path = out / "statistics.nc"
    write_netcdf(path, st)
    pics = [_series_picture(sub, st, k, name, out) for k, name in enumerate(stations)]
    return path, pics


def _series_picture(sub, st, k: int, name: str, out: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t = np.asarray(sub["series_time"].values, float)
    hours = (t - t[0]) / 3600.0 if t.size else t
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 5.5), sharex=True, dpi=100)
    for ax, v, scale, unit in ((axes[0], "thickness", 100.0, "cm"),
                               (axes[1], "concentration", 1.0, "")):
        x = sub[f"series_{v}"].isel(station=k).values * scale
        for row in x:
            ax.plot(hours, row, color="0.6", lw=0.6)
        pct = st[f"series_{v}_percentile"].isel(station=k).values * scale
        ax.fill_between(hours, pct[0], pct[-1], color="C0", alpha=0.25,
                        label=f"{st['percentile'].values[0]:g}-{st['percentile'].values[-1]:g} "
                              "percentile")
        ax.plot(hours, st[f"series_{v}_mean"].isel(station=k).values * scale, color="C0",
                lw=2, label="ensemble mean")
        ax.set_ylabel(f"{v} ({unit})" if unit else v)
        ax.legend(fontsize=8, loc="best")
    axes[1].set_xlabel("hours from the start")
    fig.suptitle(f"{name}: {sub.sizes['member']} members")
    fig.tight_layout()
    path = out / f"series_{name}_ensemble.png"
    fig.savefig(path)
    plt.close(fig)
    return path
