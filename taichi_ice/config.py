"""Case files: TOML loading, the checks and ``--set`` overrides.

A case is a TOML file of tables (``[domain]``, ``[grid]``, ...).  Every key a case may use
is declared once in :data:`SCHEMA` (:mod:`taichi_ice.schema`) with its type, default, unit
and allowed range; loading fills the defaults, rejects unknown keys and checks every value,
so that a bad case fails with one line naming the file, the key and what is allowed before
any work starts.  Nothing in a case file is executed: it is parsed with :mod:`tomllib` and
checked here.

A leaf of the import graph: of the package it imports only modules that do not import it
back, directly or indirectly (the schema, the error, the domain keys' checks and derived
extent (:mod:`taichi_ice.domain.keys`), the variable registry, the tidal constituents).
``SCHEMA`` and ``Key`` are importable from here too: this is the public entry to cases.
"""
from __future__ import annotations

import copy
import math
import re
try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib
from pathlib import Path
from typing import Any

from .domain import keys as domain_keys
from .domain.keys import EARTH_RADIUS, OMEGA, divides, origin  # noqa: F401 (re-exported)
from .errors import ConfigError
from .schema import EDGES, FILE_KEYS, SCHEMA, STRUCTURE, Key


def _check_value(src: str, section: str, name: str, key: Key, value: Any) -> Any:
    where = f"{src}: key '{section}.{name}'"
    if key.kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where} = {value!r} has the wrong type; allowed: {key.allowed()}")
        return value
    if key.kind is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where} = {value!r} has the wrong type; allowed: {key.allowed()}")
        if key.choices and value not in key.choices:
            raise ConfigError(f"{where} = {value!r} is not allowed; allowed: {key.allowed()}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{where} = {value!r} has the wrong type; allowed: {key.allowed()}")
    if key.kind is int:
        if isinstance(value, float):
            if not value.is_integer():
                raise ConfigError(f"{where} = {value!r} is not an integer; "
                                  f"allowed: {key.allowed()}")
            value = int(value)
    else:
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{where} = {value!r} is not a finite number; "
                              f"allowed: {key.allowed()}")
    bad = ((key.lo is not None and (value < key.lo or (key.open_lo and value == key.lo)))
           or (key.hi is not None and (value > key.hi or (key.open_hi and value == key.hi))))
    if bad:
        raise ConfigError(f"{where} = {value!r} is out of range; allowed: {key.allowed()}")
    return value


def structure_key(dotted: str) -> tuple[str, str, Key | None] | None:
    """(structure name, key, its :data:`STRUCTURE` entry or None) of a key
    ``structure.NAME.KEY`` (the name may hold dots: the key is the last part); None for
    a key of the other sections."""
    if not dotted.startswith("structure."):
        return None
    name, _, key = dotted[len("structure."):].rpartition(".")
    return name, key, STRUCTURE.get(key)


def _bad_structure_key(what: str) -> ConfigError:
    return ConfigError(f"{what}: a structure's key is structure.NAME.KEY, NAME that of a "
                       "[[structure]] of the case, KEY one of: " + ", ".join(STRUCTURE))


def _parse_override(item: str) -> tuple[str, str, Any]:
    """``SECTION.NAME=VALUE`` as (section, name, value); ``structure.NAME.KEY=VALUE`` as
    ("structure", "NAME.KEY", value)."""
    if "=" not in item:
        raise ConfigError(f"--set '{item}': expected KEY=VALUE, e.g. --set wind.speed=20")
    path, raw = item.split("=", 1)
    path = path.strip()
    st = structure_key(path)
    if st is not None:
        name, key, spec = st
        if not name or spec is None:
            raise _bad_structure_key(f"--set '{item}'")
        return "structure", f"{name}.{key}", _toml_value(item, raw, spec)
    parts = path.split(".")
    if len(parts) != 2 or not all(parts):
        raise ConfigError(f"--set '{item}': the key must be SECTION.NAME, e.g. wind.speed")
    section, name = parts
    if section not in SCHEMA:
        raise ConfigError(f"--set '{item}': unknown section '{section}'; allowed: "
                          + ", ".join(SCHEMA))
    if name not in SCHEMA[section]:
        raise ConfigError(f"--set '{item}': unknown key '{path}'; allowed in [{section}]: "
                          + ", ".join(SCHEMA[section]))
    return section, name, _toml_value(item, raw, SCHEMA[section][name])


def _toml_value(item: str, raw: str, key: Key) -> Any:
    """The TOML value of ``--set`` text ``raw`` (a bare word for a string key)."""
    try:
        return tomllib.loads(f"v = {raw.strip()}")["v"]
    except (tomllib.TOMLDecodeError, RecursionError):
        if key.kind is not str:
            raise ConfigError(f"--set '{item}': '{raw}' is not a TOML value; "
                              f"allowed: {key.allowed()}") from None
        return raw.strip()


def read_toml(path: Path, what: str) -> dict:
    """The tables of a TOML file; a missing, unreadable or malformed file is one line."""
    src = str(path)
    if not Path(path).is_file():
        raise ConfigError(f"{src}: {what} not found")
    try:                                # (utf-8-sig: a byte-order mark, as editors on
        text = Path(path).read_text(encoding="utf-8-sig")     # Windows write, is dropped)
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{src}: malformed TOML: {exc}") from None
    except RecursionError:              # tomllib parses nested arrays recursively
        raise ConfigError(f"{src}: malformed TOML: arrays or tables nested too deep; "
                          "allowed: a case's flat tables of keys") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{src}: cannot read: {exc}") from None


def load_case(case: str | Path | dict, overrides: list[str] | dict | None = None,
              check_files: bool = True, exact_times: bool = True) -> dict:
    """Read and check a case.

    Parameters
    ----------
    case : path of a TOML case file, the name of a shipped case (``"ridging"``, see
        :mod:`taichi_ice.cases_data`), or a dict of the same shape.
    overrides : ``["section.key=value", ...]`` (values parsed as TOML) or a dict
        ``{"section.key": value}``; ``structure.NAME.KEY`` sets key KEY of the
        ``[[structure]]`` named NAME.
    check_files : resolve the file keys and check that the files exist (False when
        re-reading the configuration stored in an output file, e.g. to redraw it).
    exact_times : refuse output intervals that are not whole numbers of time steps
        (:data:`SCHEDULE_KEYS`); False (and with ``check_files`` False) for the stored
        configuration of a run an earlier version wrote, whose records fell at the first
        step past each time.

    Returns
    -------
    dict: every section and key of :data:`SCHEMA`, defaults filled in, values checked;
    ``case.name`` set (from the file name when not given).
    """
    if isinstance(case, dict):
        src, raw, stem = "case", copy.deepcopy(case), "case"
        base = Path.cwd()
    else:
        from .cases_data import resolve
        path = resolve(case)                # a shipped case's name: its file
        src, stem = str(path), path.stem
        base = path.resolve().parent
        raw = read_toml(path, "case file")
        if not any(t for t in raw.values()):    # (an empty file would run the defaults)
            raise ConfigError(f"{src}: the case file sets no keys; allowed: a case with "
                              "its tables, e.g. [domain], [grid], [time] (see cases/)")

    cfg: dict[str, dict[str, Any]] = {s: {k: v.default for k, v in keys.items()}
                                      for s, keys in SCHEMA.items()}
    raw.pop("ensemble", None)       # the ensemble command's table (taichi_ice.driver.ensemble)
    structures = raw.pop("structure", [])       # [[structure]]: an array of tables
    for section, table in raw.items():
        if section not in SCHEMA:
            raise ConfigError(f"{src}: unknown section '[{section}]'; allowed: "
                              + ", ".join(SCHEMA) + ", ensemble, [[structure]]")
        if not isinstance(table, dict):
            raise ConfigError(f"{src}: '{section}' must be a table ([{section}])")
        for name, value in table.items():
            if name not in SCHEMA[section]:
                raise ConfigError(f"{src}: unknown key '{section}.{name}'; allowed in "
                                  f"[{section}]: " + ", ".join(SCHEMA[section]))
            if value is None and SCHEMA[section][name].default is None:
                continue            # an optional key left out (a resolved dict has them)
            cfg[section][name] = _check_value(src, section, name, SCHEMA[section][name], value)

    if isinstance(overrides, dict):
        items = [(*k.split(".", 1), v) for k, v in overrides.items()]
        for item in items:
            st = structure_key(".".join(map(str, item[:-1])))
            if st is not None:
                if not st[0] or st[2] is None:
                    raise _bad_structure_key(f"override '{item[0]}.{item[1]}'")
            elif len(item) != 3 or item[0] not in SCHEMA or item[1] not in SCHEMA[item[0]]:
                raise ConfigError(f"override: unknown key '{'.'.join(map(str, item[:-1]))}'")
    else:
        items = [_parse_override(o) for o in overrides or []]
    structures = _override_structures(structures, [i for i in items if i[0] == "structure"])
    items = [i for i in items if i[0] != "structure"]
    for section, name, value in items:
        cfg[section][name] = _check_value("--set", section, name, SCHEMA[section][name], value)

    if not cfg["case"]["name"]:
        cfg["case"]["name"] = stem
    _check_name(src, cfg["case"]["name"])
    given = {(s, k) for s, t in raw.items() for k in t} | {(s, k) for s, k, _ in items}
    domain_keys.derive(src, cfg, given)            # a lonlat domain's extent in metres
    if cfg["grid"]["dy"] is None:
        cfg["grid"]["dy"] = cfg["grid"]["dx"]
    _coriolis_from_latitude(src, cfg, given)
    for section, name in FILE_KEYS:
        value = cfg[section][name]
        if value and check_files:
            path = Path(value).expanduser()
            path = path if path.is_absolute() else base / path
            try:
                found = path.is_file()
            except OSError as exc:          # e.g. a name over 255 bytes
                raise ConfigError(f"{src}: key '{section}.{name}' = {value!r}: cannot be "
                                  f"looked up ({exc.strerror or exc}); allowed: a path of "
                                  "names of at most 255 bytes, relative to the case "
                                  "file") from None
            if not found:
                make = cfg["case"]["inputs"]
                raise ConfigError(f"{src}: key '{section}.{name}' = {value!r}: file not found "
                                  f"(looked for {path}); allowed: a path relative to the case file"
                                  + (f"; the case's files are written by: {make}" if make
                                     else ""))
            cfg[section][name] = str(path)
    _check_consistency(src, cfg)
    if exact_times and check_files:
        check_schedules(src, cfg)
    cfg["structure"] = _check_structures(src, cfg, structures)
    return cfg


NAME_BYTES = 255 - len("_ensemble")    # runs/<name>_ensemble/ is one file name


def _check_name(src: str, name: str) -> None:
    """``case.name`` names the default run directory, ``runs/<name>/``: a plain name, which
    stays one directory entry under runs/ (``--out`` is the one way to write elsewhere)."""
    if (not name or name in (".", "..") or "/" in name or "\\" in name
            or any(ord(c) < 32 or ord(c) == 127 for c in name)):
        raise ConfigError(f"{src}: key 'case.name' = {name!r}: not a plain name; allowed: a "
                          "name without '/', '\\' or control characters, not '.' or '..' "
                          "(--out chooses where a run writes)")
    size = len(name.encode("utf-8", "surrogatepass"))
    if size > NAME_BYTES:
        raise ConfigError(f"{src}: key 'case.name' is {size} bytes long; allowed: at most "
                          f"{NAME_BYTES} bytes (it names the run directory)")


SCHEDULE_KEYS = ("interval", "checkpoint_interval", "series_interval", "loads_interval",
                 "particle_interval")
"""The ``[output]`` intervals in model time: the fields, restart files, point series, loads
and particle tracks (0, where allowed: every step, or none)."""


def check_schedules(src: str, cfg: dict) -> None:
    """Each output interval a whole number of time steps, so that records fall at exactly
    the times asked for (the clock moves by ``time.dt``; a writer writes at the first step
    at or past its time): one line naming the keys otherwise, with the nearest allowed
    values.  (Refused rather than a shortened step before each output time: the particle
    method's steps stay all alike.)"""
    dt = cfg["time"]["dt"]
    for name in SCHEDULE_KEYS:
        every = cfg["output"][name]
        if every > 0 and not divides(every, dt):
            n = every / dt
            near = sorted({max(1, math.floor(n)) * dt, max(1, math.ceil(n)) * dt})
            raise ConfigError(
                f"{src}: key 'output.{name}' = {every:g} s is not a whole number of time "
                f"steps (time.dt = {dt:g} s; records would fall at the first step past each "
                f"time, {math.ceil(n - 1e-9) * dt:g} s for the first); allowed: a multiple of "
                "time.dt, e.g. " + " or ".join(f"{v:g}" for v in near))


def _override_structures(tables, items: list):
    """The ``[[structure]]`` tables with the overrides ("structure", "NAME.KEY", value)
    set (the tables are checked after, as given in the case)."""
    if not items or not isinstance(tables, list):
        return tables                   # (not an array of tables: _check_structures says)
    tables = [dict(t) if isinstance(t, dict) else t for t in tables]
    names = [str(t.get("name")) for t in tables if isinstance(t, dict)]
    for _, dotted, value in items:
        name, key = dotted.rsplit(".", 1)
        hits = [t for t in tables if isinstance(t, dict) and t.get("name") == name]
        if not hits:
            raise ConfigError(f"--set structure.{dotted}: the case has no [[structure]] "
                              f"named {name!r}; allowed: "
                              + (", ".join(names) or "none (the case has no [[structure]])"))
        value = _check_value("--set", "structure", dotted, STRUCTURE[key], value)
        for t in hits:
            t[key] = value
    return tables


def _coriolis_from_latitude(src: str, cfg: dict, given: set) -> None:
    """``physics.latitude`` sets ``physics.coriolis`` = 2 Omega sin(latitude)."""
    ph = cfg["physics"]
    if ph["latitude"] is None:
        return
    f = 2.0 * OMEGA * math.sin(math.radians(ph["latitude"]))
    if ("physics", "coriolis") in given and not math.isclose(ph["coriolis"], f, rel_tol=1e-9,
                                                            abs_tol=1e-15):
        raise ConfigError(f"{src}: keys 'physics.coriolis' and 'physics.latitude' both give "
                          "the Coriolis parameter; allowed: one of them")
    ph["coriolis"] = f


def start_datetime(cfg: dict, src: str = "case"):
    """``time.start`` as a timezone-aware :class:`datetime.datetime`, or None."""
    import datetime as _dt
    text = cfg["time"]["start"].strip()
    if not text:
        return None
    try:
        when = _dt.datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        raise ConfigError(f"{src}: key 'time.start' = {text!r} is not an ISO 8601 date-time; "
                          "allowed: e.g. 2004-01-22T13:40:00+08:00") from None
    if when.tzinfo is None:
        raise ConfigError(f"{src}: key 'time.start' = {text!r} has no UTC offset; allowed: "
                          "an ISO 8601 date-time with its offset, e.g. +08:00 or Z")
    try:                                # the output's times are in UTC, start to end
        utc = when.astimezone(_dt.timezone.utc)
        utc + _dt.timedelta(seconds=cfg["time"]["duration"])
    except OverflowError:
        raise ConfigError(f"{src}: key 'time.start' = {text!r}: the run (time.duration = "
                          f"{cfg['time']['duration']:g} s) does not fit in the calendar's "
                          "years 1 to 9999 (UTC); allowed: a date-time within them") from None
    return when


MAX_STEPS = 1e9             # a run of more steps is a typo (duration = 1e308, dt = 1e-300)
FILE_NAME_BYTES = 255       # the longest file name of the usual file systems (bytes)


_POINT = re.compile(r"^\s*([A-Za-z0-9_.\-]+)\s*@\s*([-+0-9.eE]+)\s*,\s*([-+0-9.eE]+)\s*$")


def parse_points(text: str, src: str = "case") -> list:
    """``"NAME@X,Y; NAME2@X,Y"`` -> [(name, X, Y)]: degrees (lon, lat) on a lonlat grid,
    projected metres otherwise."""
    out = []
    for item in [t for t in text.split(";") if t.strip()]:
        m = _POINT.match(item)
        if not m:
            raise ConfigError(f"{src}: key 'output.series' item {item.strip()!r}; allowed: "
                              "NAME@X,Y separated by ';' (e.g. JZ20-2@121.35,40.5)")
        out.append((m.group(1), float(m.group(2)), float(m.group(3))))
    names = [p[0] for p in out]
    for name in names:
        check_file_name(src, "output.series", name, ("series_{}_ensemble.png",
                                                     "series_{}.nc.tmp"))
    if len(set(names)) != len(names):
        raise ConfigError(f"{src}: key 'output.series' repeats a point name; allowed: "
                          "distinct names")
    return out


def check_file_name(src: str, key: str, name: str, patterns: tuple) -> None:
    """Refuse a name whose files (``patterns``, ``{}`` the name) would be longer than
    :data:`FILE_NAME_BYTES`: found at the end of a run otherwise, when they are written."""
    longest = max((p.format(name) for p in patterns), key=lambda f: len(f.encode()))
    size = len(longest.encode())
    if size > FILE_NAME_BYTES:
        raise ConfigError(f"{src}: key '{key}' name {name[:20]!r}... is {len(name.encode())} "
                          f"bytes: it names {longest[:12]}... of {size} bytes; allowed: a "
                          f"name of at most {len(name.encode()) - size + FILE_NAME_BYTES} bytes")


def _check_consistency(src: str, cfg: dict) -> None:
    d, g, t, p = cfg["domain"], cfg["grid"], cfg["time"], cfg["particles"]
    chosen = [w.strip() for w in cfg["output"]["fields"].split(",") if w.strip()]
    if chosen:
        from .output.registry import FIELD_VARS
        bad = [w for w in chosen if w not in FIELD_VARS]
        if bad:
            raise ConfigError(f"{src}: key 'output.fields': unknown variable {bad[0]!r}; "
                              "allowed: comma-separated names of " + ", ".join(FIELD_VARS))
    for axis, length, step in (("x", "length_x", "dx"), ("y", "length_y", "dy")):
        if not divides(d[length], g[step]):
            raise ConfigError(f"{src}: key 'grid.{step}' = {g[step]:g} does not divide "
                              f"domain.{length} = {d[length]:g}; allowed: a whole fraction of it")
    nx, ny = round(d["length_x"] / g["dx"]), round(d["length_y"] / g["dy"])
    if nx < 4 or ny < 4:
        raise ConfigError(f"{src}: the grid has nx x ny = {nx} x {ny} cells; allowed: at "
                          "least 4 x 4 "
                          "(grid.dx, grid.dy against domain.length_x, domain.length_y)")
    if nx * ny > 50_000_000:
        raise ConfigError(f"{src}: the grid has {nx * ny} cells; allowed: at most 5e7")
    if t["dt"] > t["duration"]:
        raise ConfigError(f"{src}: key 'time.dt' = {t['dt']:g} exceeds time.duration = "
                          f"{t['duration']:g}; allowed: 0 < dt <= duration (s)")
    if t["duration"] / t["dt"] > MAX_STEPS:
        raise ConfigError(f"{src}: keys 'time.duration' = {t['duration']:g} and 'time.dt' = "
                          f"{t['dt']:g} make {t['duration'] / t['dt']:.3g} steps; allowed: "
                          f"at most {MAX_STEPS:g} steps")
    domain_keys.check(src, cfg)                    # what the other keys ask of the domain
    start_datetime(cfg, src)
    parse_points(cfg["output"]["series"], src)
    tide = cfg["tide"]
    edges = [e.strip() for e in tide["open_boundary"].split(",") if e.strip()]
    bad = [e for e in edges if e not in EDGES]
    if bad or len(set(edges)) != len(edges):
        raise ConfigError(f"{src}: key 'tide.open_boundary' = {tide['open_boundary']!r}; "
                          "allowed: distinct names among " + ", ".join(EDGES) + ", comma-separated")
    if not cfg["ice"]["enabled"] and not tide["enabled"]:
        raise ConfigError(f"{src}: key 'ice.enabled' = false needs tide.enabled = true; "
                          "allowed: something to simulate")
    if tide["enabled"]:
        if cfg["current"]["file"] or cfg["current"]["speed"] > 0.0:
            key = "current.file" if cfg["current"]["file"] else "current.speed"
            key = "current.kind" if cfg["current"]["kind"] == "gyre" else key
            raise ConfigError(f"{src}: keys '{key}' and 'tide.enabled' both give the "
                              "current; allowed: one of them")
        from .ocean.constituents import CONSTITUENTS
        names = [c.strip().lower() for c in tide["constituents"].split(",") if c.strip()]
        unknown = [c for c in names if c.upper() not in CONSTITUENTS]
        if tide["file"] and (not names or unknown):
            raise ConfigError(f"{src}: key 'tide.constituents' = {tide['constituents']!r}; "
                              "allowed: comma-separated names among "
                              + ", ".join(c.lower() for c in CONSTITUENTS))
        if tide["file"] and not cfg["time"]["start"]:
            raise ConfigError(f"{src}: key 'tide.file' needs time.start (the tidal phases "
                              "are Greenwich phases of a calendar date)")
    if cfg["wind"]["file"] and cfg["wind"]["kind"] != "uniform":
        raise ConfigError(f"{src}: key 'wind.file' is set with wind.kind = "
                          f"{cfg['wind']['kind']!r}; allowed: wind.kind = 'uniform' (the default)")
    if cfg["solver"]["deterministic"] and cfg["solver"]["p2g"] in ("atomic", "block"):
        raise ConfigError(f"{src}: key 'solver.p2g' = {cfg['solver']['p2g']!r} cannot give a "
                          "deterministic run (float atomics add in any order); allowed with "
                          "solver.deterministic: 'auto', 'serial' or 'tiles'")
    ice = cfg["ice"]
    if ice["pattern"] != "uniform":
        if ice["file"]:
            raise ConfigError(f"{src}: keys 'ice.pattern' and 'ice.file' both give the "
                              "initial ice; allowed: one of them")
    if cfg["current"]["kind"] == "gyre":
        if cfg["current"]["file"]:
            raise ConfigError(f"{src}: keys 'current.kind' = 'gyre' and 'current.file' both "
                              "give the current; allowed: one of them")
    if cfg["physics"]["transport"] == "eulerian" and cfg["output"]["particle_interval"] > 0:
        raise ConfigError(f"{src}: key 'output.particle_interval' needs particles; allowed "
                          "with physics.transport = 'eulerian': 0")
    if p["smoothing_min"] > p["smoothing_max"]:
        raise ConfigError(f"{src}: key 'particles.smoothing_min' exceeds "
                          "particles.smoothing_max; allowed: min <= max")


_NAME = re.compile(r"^[A-Za-z0-9_.\-]+$")


def _check_structures(src: str, cfg: dict, tables) -> list:
    """The ``[[structure]]`` tables (:data:`STRUCTURE`), each checked and with its
    defaults: a unique file-safe name, a kind, a position in the domain's coordinates
    and inside it, and a geometry the load formulas take (taichi_ice.loads)."""
    if isinstance(tables, dict):
        tables = [tables]
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise ConfigError(f"{src}: 'structure' must be an array of tables ([[structure]])")
    out, names = [], set()
    pos_keys = domain_keys.point_keys(cfg)
    extent = domain_keys.point_extent(cfg)
    for i, table in enumerate(tables):
        sec = f"structure[{i}]"
        st = {k: v.default for k, v in STRUCTURE.items()}
        for name, value in table.items():
            if name not in STRUCTURE:
                raise ConfigError(f"{src}: unknown key '{sec}.{name}'; allowed in "
                                  "[[structure]]: " + ", ".join(STRUCTURE))
            if value is None and STRUCTURE[name].default is None:
                continue
            st[name] = _check_value(src, sec, name, STRUCTURE[name], value)
        for req in ("name", "kind"):
            if st[req] is None:
                raise ConfigError(f"{src}: key '{sec}.{req}' is missing; allowed: "
                                  f"{STRUCTURE[req].allowed()}")
        name = st["name"]
        if not _NAME.match(name):
            raise ConfigError(f"{src}: key '{sec}.name' = {name!r}; allowed: letters, digits "
                              "and _ . - (it names loads_<name>.nc)")
        check_file_name(src, f"{sec}.name", name, ("loads_{}_ensemble.png",
                                                   "loads_{}.nc.tmp"))
        if name in names:
            raise ConfigError(f"{src}: key 'structure.name' = {name!r} is repeated; allowed: "
                              "a distinct name for each structure")
        names.add(name)
        other = [k for k in ("x", "y", "lon", "lat") if k not in pos_keys and st[k] is not None]
        missing = [k for k in pos_keys if st[k] is None]
        if other or missing:
            raise ConfigError(f"{src}: {sec}: the position is given by "
                              f"{' and '.join(pos_keys)} on this domain; allowed: both of "
                              f"them{', not ' + ', '.join(other) if other else ''}")
        for k, (lo, hi) in zip(pos_keys, extent):
            if not lo <= st[k] <= hi:
                raise ConfigError(f"{src}: key '{sec}.{k}' = {st[k]:g} is outside the "
                                  f"domain; allowed: {lo:g} to {hi:g}")
        _check_geometry(src, sec, st)
        out.append(st)
    return out


def _check_geometry(src: str, sec: str, st: dict) -> None:
    """What the load formulas need of a structure's keys beyond their ranges."""
    if st["kind"] != "cone":
        return
    a, mu = math.radians(st["angle"]), st["friction"]
    if not mu < math.tan(a) < (1.0 / mu if mu > 0 else math.inf):
        raise ConfigError(f"{src}: key '{sec}.friction' = {mu:g} with angle = "
                          f"{st['angle']:g}; allowed: friction < tan(angle) < 1 / friction")
    if st["method"] == "croasdale" and st["rubble_angle"] >= st["angle"]:
        raise ConfigError(f"{src}: key '{sec}.rubble_angle' = {st['rubble_angle']:g}; "
                          f"allowed: below the cone angle {st['angle']:g} degrees")
    if st["method"] == "ralston":
        if st["top_diameter"] >= st["diameter"]:
            raise ConfigError(f"{src}: key '{sec}.top_diameter' = {st['top_diameter']:g}; "
                              f"allowed: below structure.diameter = {st['diameter']:g} m")
        g = (math.sin(a) + a / math.cos(a)) / (0.5 * math.pi * math.sin(a) ** 2
                                               + 2.0 * mu * a * math.cos(a))
        if g * mu >= 1.0:
            raise ConfigError(f"{src}: key '{sec}.friction' = {mu:g} with angle = "
                              f"{st['angle']:g}: Ralston's 1 - g mu = {1 - g * mu:.3g}; "
                              "allowed: a lower friction or a steeper cone")


def grid_shape(cfg: dict) -> tuple[int, int]:
    """(nx, ny) of a checked configuration."""
    return (round(cfg["domain"]["length_x"] / cfg["grid"]["dx"]),
            round(cfg["domain"]["length_y"] / cfg["grid"]["dy"]))


def to_toml(cfg: dict) -> str:
    """The resolved configuration as TOML text (stored in the output files), written by
    tomli-w: every string escaped as TOML wants it (a new line, a control character),
    so that ``--resume`` and ``render`` read it back."""
    import tomli_w
    def kept(table):
        return {k: v for k, v in table.items() if v is not None}
    return tomli_w.dumps({section: [kept(t) for t in table] if isinstance(table, list)
                          else kept(table) for section, table in cfg.items()})
