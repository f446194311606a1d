"""The ensemble's description: the ``[ensemble]`` table, checked (:func:`load_ensemble`),
and the members drawn from it (:func:`members_of`), with their AR(1) wind perturbations
written as wind files (:func:`write_perturbations`).  Running them is
:mod:`taichi_ice.driver.ensemble`'s.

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
"""
from __future__ import annotations

import copy
import itertools
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import (SCHEMA, ConfigError, Key, _check_value, load_case, read_toml,
                      structure_key)
from ..schema import STRUCTURE

MAX_MEMBERS = 100000
PERCENTILES = (10.0, 50.0, 90.0)
# keys a member may not change: the grid, the output times and the calendar are the
# combined dataset's axes
FIXED_SECTIONS = ("case", "domain", "grid", "output")
FIXED_KEYS = (("time", "duration"), ("time", "start"), ("time", "dt"))
ENSEMBLE_KEYS = ("members", "seed", "perturb", "member", "pictures", "percentiles")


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


FIXED_STRUCTURE = ("name", "kind", "method")   # [[structure]] keys alike in every member


def _key(src: str, where: str, dotted: str, structures: tuple = ()) -> tuple[str, str, Key]:
    """(section, name, Key) of a case key the members may vary; ``structure.NAME.KEY``
    (a key of the case's ``[[structure]]`` NAME, one of ``structures``) gives
    ("structure", "NAME.KEY", Key)."""
    st = structure_key(dotted)
    if st is not None:
        name, key, spec = st
        if name not in structures or spec is None:
            raise EnsembleError(f"{src}: {where}: unknown case key '{dotted}'; allowed for a "
                                "structure: structure.NAME.KEY, NAME one of the case's "
                                f"[[structure]] ({', '.join(structures) or 'it has none'}),"
                                " KEY one of " + ", ".join(k for k in STRUCTURE
                                                           if k not in FIXED_STRUCTURE))
        if key in FIXED_STRUCTURE:   # name: the structure axis; kind, method: the variables
            raise EnsembleError(f"{src}: {where}: '{dotted}' cannot vary between members (the "
                                "combined dataset's structure axis and load variables); "
                                "allowed: the other keys of a [[structure]]")
        return "structure", f"{name}.{key}", spec
    parts = dotted.split(".")
    if len(parts) != 2 or parts[0] not in SCHEMA or parts[1] not in SCHEMA[parts[0]]:
        raise EnsembleError(f"{src}: {where}: unknown case key '{dotted}'; allowed: "
                            "SECTION.NAME of the case schema (docs/case-keys.md), e.g. wind.scale")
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


def _perturbation(src: str, dotted: str, spec, structures: tuple = ()) -> Perturbation:
    where = f"ensemble.perturb '{dotted}'"
    section, name, key = _key(src, where, dotted, structures)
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
    checked too (:func:`taichi_ice.config.load_case`).  Either may be a shipped case's
    name (``load_ensemble("bohai", "bohai_ensemble")``)."""
    from ..cases_data import resolve
    case = resolve(case)
    if ensemble_file is not None:
        ensemble_file = resolve(ensemble_file)
    base = load_case(case)                        # a bad case fails before anything else
    names = tuple(t["name"] for t in base["structure"])       # its [[structure]]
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
                            "(docs/ensembles.md)")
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
                _key(src, f"ensemble.member[{k}]", dotted, names)
            explicit.append(flat)
        n = len(explicit)
        given = members if members is not None else table.get("members")
        if given is not None:
            _int(src, "members", given, 1, MAX_MEMBERS)
            if given != n:
                raise EnsembleError(f"{src}: {given} members asked for but "
                                    f"{n} [[ensemble.member]] tables given; allowed: {n}")
    else:
        perts = [_perturbation(src, k, v, names)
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
