"""Forcing files: a wind time series in CSV.

:func:`read_wind_csv` reads a wind time series (speed, meteorological direction) into a
:class:`SeriesForcing`, uniform in space and linear in time between records.  The file is
checked when it is read, as :mod:`taichi_ice.forcing.units` describes for every forcing
file: a bad one raises :class:`taichi_ice.config.ConfigError` with one line naming the
file, the case key and what is allowed.
"""
from __future__ import annotations

import csv
import math
import re
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from .units import (SPEED_LIMIT, _DEG_UNITS, _SPEED_ALLOWED, _SPEED_UNITS, _aware, _bracket,
                    _check_cover, _check_times, _fail, _norm_unit, _why, unit_converter)

__all__ = ["SeriesForcing", "read_wind_csv"]


class SeriesForcing:
    """A spatially uniform vector time series, linear in time between records.

    Attributes
    ----------
    times : np.ndarray
        Record times in s since the run start, strictly increasing.
    u, v : np.ndarray
        Components (m/s) the air moves toward: u east/x, v north/y.
    source : str
        The file read.
    metadata : dict
        ``# key: value`` comment lines of the file.
    """

    def __init__(self, times, u, v, source: str = "", metadata: dict | None = None):
        self.times = np.asarray(times, dtype=float)
        self.u = np.asarray(u, dtype=float)
        self.v = np.asarray(v, dtype=float)
        self.source = str(source)
        self.metadata = dict(metadata or {})
        self._t = self.times.tolist()
        self._u = self.u.tolist()
        self._v = self.v.tolist()

    @property
    def steady(self) -> bool:
        """True for a single record (the same vector at all times)."""
        return len(self._t) == 1

    def at(self, t: float) -> tuple[float, float]:
        """(u, v) in m/s at time ``t`` (s since the run start).

        Linear in time in u and v; held constant outside the records' range.
        """
        if len(self._t) == 1:
            return self._u[0], self._v[0]
        k, a = _bracket(self._t, float(t))
        return ((1.0 - a) * self._u[k] + a * self._u[k + 1],
                (1.0 - a) * self._v[k] + a * self._v[k + 1])

    def __repr__(self) -> str:
        return f"SeriesForcing({self.source!r}, {len(self._t)} records)"


_HEADER = re.compile(r"^([^\[\]]*?)\s*(?:\[([^\[\]]*)\])?$")


def _parse_header(path, key, row: list[str], lineno: int) -> tuple[dict, dict]:
    """Column index and unit by lower-case name."""
    cols, units = {}, {}
    for i, cell in enumerate(row):
        m = _HEADER.match(cell.strip())
        if not m or not m.group(1):
            raise _fail(path, key, f"header line {lineno}: cannot read column name {cell!r}; "
                        "allowed: name or 'name [unit]'")
        name = m.group(1).strip().lower()
        if name in cols:
            raise _fail(path, key, f"header line {lineno}: column '{name}' appears twice")
        cols[name] = i
        units[name] = None if m.group(2) is None else re.sub(r"\s+", " ", m.group(2)).strip()
    missing = [c for c in ("time", "speed", "direction") if c not in cols]
    if missing:
        raise _fail(path, key, f"header line {lineno}: no column {', '.join(map(repr, missing))}; "
                    "needed: time, speed, direction")
    return cols, units


def _parse_iso(text: str, start: datetime) -> float:
    """Seconds from ``start`` to an ISO 8601 datetime; naive ones take start's UTC offset."""
    s = text.strip()
    if s[-1:] in ("Z", "z"):
        s = s[:-1] + "+00:00"
    dt = datetime.fromisoformat(s)
    if dt.utcoffset() is None:
        dt = dt.replace(tzinfo=timezone(start.utcoffset()))
    return (dt - start).total_seconds()


def read_wind_csv(path, key: str, start: datetime | None, duration: float) -> SeriesForcing:
    """Read a wind time series from CSV.

    Parameters
    ----------
    path : str or Path
        CSV file with a header row naming the columns ``time``, ``speed`` and
        ``direction`` (case-insensitive; optional unit in brackets: ``speed [m/s]``,
        ``[km/h]``, ``[knots]`` or any other UDUNITS speed, ``direction [degree]``,
        ``time [s]``).  Lines starting with
        ``#`` are comments; ``# key: value`` ones fill :attr:`SeriesForcing.metadata`.
        ``time`` is ISO 8601 datetimes (naive ones take the UTC offset of ``start``) or
        numbers, seconds since the run start.  ``speed`` >= 0; ``direction`` in [0, 360]
        degrees, where the wind blows from (0 from north, 90 from east).
    key : str
        The case key naming the file, for messages (e.g. ``"wind.file"``).
    start : datetime or None
        The run start (timezone-aware), or None when the case has no calendar start.
    duration : float
        Run length in s; a series of several records must cover [0, duration].

    Returns
    -------
    SeriesForcing
        u = -speed sin(direction), v = -speed cos(direction).  A single record is
        a steady wind.

    Raises
    ------
    ConfigError
        For a file that is missing, unreadable or breaks any of the rules above.
    """
    start = _aware(start)
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise _fail(path, key, "file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise _fail(path, key, f"cannot read the file ({_why(e)})") from None

    metadata: dict[str, str] = {}
    cols = units = None
    rows: list[tuple[int, list[str]]] = []
    for lineno, line in enumerate(text.splitlines(), 1):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            body = stripped.lstrip("#").strip()
            name, sep, value = body.partition(":")
            if sep and name.strip():
                metadata[name.strip()] = value.strip()
            continue
        try:
            row = next(csv.reader([line]))
        except csv.Error as e:
            raise _fail(path, key, f"line {lineno}: {_why(e)}") from None
        if cols is None:
            cols, units = _parse_header(path, key, row, lineno)
        else:
            rows.append((lineno, row))
    if cols is None:
        raise _fail(path, key, "no header row; needed: a row naming time, speed, direction")
    if not rows:
        raise _fail(path, key, "no data rows after the header")

    speed_unit, dir_unit, time_unit = units["speed"], units["direction"], units["time"]
    to_ms = unit_converter("m/s" if speed_unit is None else speed_unit, "m/s", _SPEED_UNITS)
    if to_ms is None:
        raise _fail(path, key, f"column 'speed' unit [{speed_unit}]; allowed: {_SPEED_ALLOWED}")
    if dir_unit is not None and _norm_unit(dir_unit) not in _DEG_UNITS:
        raise _fail(path, key, f"column 'direction' unit [{dir_unit}]; allowed: degree, "
                    "degrees or deg")
    if time_unit is not None and _norm_unit(time_unit) not in ("s", "second", "seconds"):
        raise _fail(path, key, f"column 'time' unit [{time_unit}]; allowed: s (seconds since "
                    "the run start) or no unit")

    def cell(lineno, row, name):
        i = cols[name]
        if i >= len(row):
            raise _fail(path, key, f"line {lineno}: {len(row)} fields, no value for column "
                        f"'{name}'")
        return row[i].strip()

    def number(lineno, row, name, lo, hi, allowed):
        raw = cell(lineno, row, name)
        try:
            x = float(raw)
        except ValueError:
            x = None
        if x is None or not math.isfinite(x) or x < lo or x > hi:
            raise _fail(path, key, f"column '{name}' line {lineno} = {raw!r}; allowed: {allowed}")
        return x

    first = cell(*rows[0], "time")
    try:
        float(first)
        numeric = True
    except ValueError:
        numeric = False
    if not numeric and time_unit is not None:
        raise _fail(path, key, f"column 'time' has unit [{time_unit}] but line {rows[0][0]} "
                    f"is {first!r}; allowed: numbers of seconds with [s]")
    if not numeric and start is None:
        raise _fail(path, key, f"times are datetimes (line {rows[0][0]}: {first!r}) but the "
                    "case has no calendar start; give times as seconds since the run start "
                    "or set the start date")

    times, speeds, directions = [], [], []
    for lineno, row in rows:
        if numeric:
            t = number(lineno, row, "time", -math.inf, math.inf,
                       "a finite number of seconds since the run start, like the first row")
        else:
            raw = cell(lineno, row, "time")
            try:
                t = _parse_iso(raw, start)
            except (ValueError, OverflowError):
                raise _fail(path, key, f"column 'time' line {lineno} = {raw!r}; allowed: an "
                            "ISO 8601 datetime like 2004-01-22T13:40 or 2004-01-22T13:40+08:00"
                            ", like the first row") from None
        speeds.append(number(lineno, row, "speed", 0.0, math.inf, "a finite number >= 0 "
                             f"({speed_unit or 'm/s'})"))
        directions.append(math.radians(number(lineno, row, "direction", 0.0, 360.0, "a number "
                                              "in [0, 360] (degrees, where the wind blows from)")))
        times.append(t)
    speeds = to_ms(np.array(speeds, dtype=float)).tolist()
    fast = [k for k, s in enumerate(speeds) if not s <= SPEED_LIMIT["wind"]]
    if fast:
        lineno = rows[fast[0]][0]
        raise _fail(path, key, f"column 'speed' line {lineno} = {speeds[fast[0]]:.6g} m/s; "
                    f"allowed: at most {SPEED_LIMIT['wind']:g} m/s (the range of wind.speed)")
    u = [-s * math.sin(d) + 0.0 for s, d in zip(speeds, directions)]
    v = [-s * math.cos(d) + 0.0 for s, d in zip(speeds, directions)]

    times = np.array(times)
    _check_times(path, key, times, start)
    if times.size > 1:
        _check_cover(path, key, times, start, duration)
    return SeriesForcing(times, u, v, source=str(path), metadata=metadata)
