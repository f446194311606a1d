"""Forcing files: wind and current series or fields, and initial-ice fields.

Readers for the files a case may name instead of constant forcing:

* :func:`read_wind_csv` -- a wind time series (speed, meteorological direction) in CSV;
* :func:`read_vector_netcdf` -- a gridded wind or current (u, v) field in NetCDF, steady or
  time-dependent, on an x/y grid in metres or a longitude/latitude grid in degrees;
* :func:`read_ice_netcdf` -- a gridded initial ice thickness and concentration.

Every file is checked when it is read (units, NaN/Inf, monotonic coordinates and times,
coverage of the run and of the model grid), and a bad file raises
:class:`taichi_ice.config.ConfigError` with one line naming the file, the case key and
what is allowed.  Times are float seconds since the run start; vectors point where the
air or water moves to (u east/x, v north/y), in m/s.

Units are those of UDUNITS-2 (through cf-units): a speed in ``km/h`` or ``cm s-1``, axes
in ``km``, times in ``milliseconds since ...`` are converted with UDUNITS' own factor.  A
few spellings keep the meaning they had before UDUNITS was used (``ms-1`` is m/s, not
per millisecond; ``fraction`` and ``""`` are concentrations; the degree spellings of
longitude and latitude).  CF times are decoded by cftime in the file's own calendar; a
calendar other than the real one (``noleap``, ``360_day``, ...) is put on the run's
clock by its date labels (:func:`read_vector_netcdf`).
"""
from __future__ import annotations

import csv
import functools
import math
import re
from bisect import bisect_right
from datetime import datetime, timedelta, timezone
from pathlib import Path

import numpy as np

from ..config import ConfigError

__all__ = ["SeriesForcing", "GriddedForcing", "read_wind_csv", "read_vector_netcdf",
           "read_ice_netcdf"]

TIME_TOL = 1e-6          # s: slack when checking that forcing covers [0, duration]
GRID_TOL = 1e-9          # relative slack when checking that a grid covers a point
KNOT = 1852.0 / 3600.0   # m/s: the international knot, as in UDUNITS
# |u|, |v| a file may give at a node the model uses (m/s): the ranges of wind.speed and
# current.speed; beyond them a value is a unit or fill-value mistake, not weather
SPEED_LIMIT = {"wind": 100.0, "current": 10.0}
THICKNESS_LIMIT = 100.0  # m: the range of ice.thickness

# The unit tables: spellings read as they always were, matched case-insensitively and
# before UDUNITS (which reads "ms-1" as per millisecond, is case-sensitive and knows no
# "mins" or "hrs"); UDUNITS converts any other unit of the quantity.
_SPEED_UNITS = {"m/s": 1.0, "m s-1": 1.0, "m s**-1": 1.0, "m.s-1": 1.0, "m s^-1": 1.0,
                "ms-1": 1.0, "meter second-1": 1.0, "meters second-1": 1.0,
                "metre second-1": 1.0, "metres second-1": 1.0, "meter/second": 1.0,
                "knot": KNOT, "knots": KNOT, "kt": KNOT, "kts": KNOT}
_SPEED_ALLOWED = "any UDUNITS speed (m/s, m s-1, km/h, cm s-1, knots, ...)"
_LENGTH_ALLOWED = "any UDUNITS length (m, km, ...)"
_TIME_ALLOWED = ("seconds since the run start or CF '<unit> since <date>', the unit any "
                 "UDUNITS time of fixed length (ms, s, minutes, hours, days, ...; not months "
                 "or years, whose length depends on the calendar)")
_DEG_UNITS = {"degree", "degrees", "deg"}
_METRE_UNITS = {"m": 1.0, "metre": 1.0, "metres": 1.0, "meter": 1.0, "meters": 1.0}
_LON_UNITS = dict.fromkeys(("degrees_east", "degree_east", "degrees_e", "degree_e",
                           "degreese", "degreee", "degrees", "degree", "deg"), 1.0)
_LAT_UNITS = dict.fromkeys(("degrees_north", "degree_north", "degrees_n", "degree_n",
                           "degreesn", "degreen", "degrees", "degree", "deg"), 1.0)
_TIME_FACTORS = {"s": 1.0, "sec": 1.0, "secs": 1.0, "second": 1.0, "seconds": 1.0,
                 "min": 60.0, "mins": 60.0, "minute": 60.0, "minutes": 60.0,
                 "h": 3600.0, "hr": 3600.0, "hrs": 3600.0, "hour": 3600.0, "hours": 3600.0,
                 "d": 86400.0, "day": 86400.0, "days": 86400.0}
_REAL_CALENDARS = {"standard", "gregorian", "proleptic_gregorian"}
# calendars put on the run's (real) clock by their date labels
_DATE_CALENDARS = {"julian", "noleap", "365_day", "all_leap", "366_day", "360_day"}
_CALENDARS_ALLOWED = ("standard, gregorian, proleptic_gregorian (real time), or julian, "
                      "noleap/365_day, all_leap/366_day, 360_day (mapped by date)")

# (names, CF standard names) of the u and v components, by kind
_VECTOR_VARS = {
    "wind": ((("u", "uas", "u10"), ("eastward_wind", "x_wind")),
             (("v", "vas", "v10"), ("northward_wind", "y_wind"))),
    "current": ((("u", "uo", "water_u"), ("eastward_sea_water_velocity",
                                          "sea_water_x_velocity")),
                (("v", "vo", "water_v"), ("northward_sea_water_velocity",
                                          "sea_water_y_velocity"))),
}
_THICKNESS_VAR = (("thickness", "sit", "hi", "ice_thickness"), ("sea_ice_thickness",))
_CONCENTRATION_VAR = (("concentration", "sic", "aice", "siconc"), ("sea_ice_area_fraction",))


# --------------------------------------------------------------------------- helpers

def _fail(path, key: str, what: str) -> ConfigError:
    """A one-line ConfigError ``<path> (<key>): <what>``."""
    return ConfigError(re.sub(r"\s*[\r\n]+\s*", " ", f"{path} ({key}): {what}"))


def _why(exc: BaseException) -> str:
    text = re.sub(r"\s+", " ", str(exc)).strip()
    if len(text) > 200:
        text = text[:197] + "..."
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _aware(start: datetime | None) -> datetime | None:
    """``start`` with a time zone (a naive start is taken as UTC)."""
    if start is not None and start.utcoffset() is None:
        return start.replace(tzinfo=timezone.utc)
    return start


def _when(t: float, start: datetime | None) -> str:
    """A model time for messages: an ISO datetime when the run has a calendar start."""
    if start is not None:
        try:
            return (start + timedelta(seconds=float(t))).isoformat(timespec="seconds")
        except (OverflowError, ValueError):
            pass
    return f"{t:g} s"


def _norm_unit(unit) -> str:
    return re.sub(r"\s+", " ", str(unit)).strip().lower()


@functools.lru_cache(maxsize=256)
def _udunits(units: str, target: str):
    """The cf-units Unit of ``units`` when UDUNITS-2 can convert it to ``target``, else
    None (unparsable, or another quantity)."""
    import cf_units
    try:
        unit = cf_units.Unit(units)
        return unit if unit.is_convertible(target) else None
    except (ValueError, TypeError):    # cf-units: "[UT_UNKNOWN] Failed to parse unit"
        return None


def unit_converter(units, target: str | None, spellings: dict | None = None):
    """A function taking float arrays in ``units`` to ``target`` units, or None.

    ``spellings`` (lower-case unit -> factor to ``target``) is tried first and matched
    case-insensitively: it keeps the meaning the readers gave those spellings before they
    used UDUNITS (``ms-1`` is m/s).  Any other unit that UDUNITS-2 (cf-units) can convert
    to ``target`` is converted with its factor and offset; ``target`` None allows only
    ``spellings``.
    """
    factor = (spellings or {}).get(_norm_unit(units))
    if factor is not None:
        return lambda values: values * factor
    if target is None:
        return None
    unit = _udunits(re.sub(r"\s+", " ", str(units)).strip(), target)
    if unit is None:
        return None
    return lambda values: unit.convert(values, target)


def _time_unit_seconds(word: str) -> float | None:
    """Seconds in one time unit (``ms``, ``minutes``, ``hrs``, ...), or None for a unit
    that is not a time, or whose length depends on the calendar: UDUNITS' month (a twelfth
    of its 365.242 day year) and its multiples."""
    factor = _TIME_FACTORS.get(_norm_unit(word))
    if factor is not None:
        return factor
    unit = _udunits(word.strip(), "s")
    if unit is None:
        return None
    seconds = float(unit.convert(1.0, "s"))
    months = seconds / float(_udunits("month", "s").convert(1.0, "s"))
    if months > 0.5 and abs(months - round(months)) < 1e-9 * months:
        return None
    return seconds


def _check_times(path, key, times: np.ndarray, start, what: str = "time",
                 records=None) -> None:
    """Times must be finite and strictly increasing.

    ``records`` numbers ``times`` in the file for the messages (default 0, 1, ...): the
    records kept when some were left out.
    """
    number = np.arange(times.size) if records is None else np.asarray(records)
    bad = np.flatnonzero(~np.isfinite(times))
    if bad.size:
        raise _fail(path, key, f"{what}[{number[bad[0]]}] = {times[bad[0]]}; allowed: "
                    "finite times")
    steps = np.diff(times)
    if steps.size and not (steps > 0).all():
        i = int(np.flatnonzero(steps <= 0)[0])
        a, b = number[i], number[i + 1]
        if steps[i] == 0:
            raise _fail(path, key, f"duplicate {what} {_when(times[i], start)} "
                        f"(records {a} and {b}); allowed: strictly increasing times")
        raise _fail(path, key, f"{what} not increasing: record {b} "
                    f"({_when(times[i + 1], start)}) comes after record {a} "
                    f"({_when(times[i], start)}); allowed: strictly increasing times")


def _check_cover(path, key, times: np.ndarray, start, duration: float) -> None:
    """A time-dependent forcing must cover [0, duration] within TIME_TOL."""
    if times[0] > TIME_TOL or times[-1] < duration - TIME_TOL:
        raise _fail(path, key, f"times {_when(times[0], start)} to {_when(times[-1], start)} "
                    f"do not cover the run {_when(0.0, start)} to {_when(duration, start)}")


def _covering_records(times: np.ndarray, duration: float) -> slice:
    """The records from the last at or before 0 to the first at or after ``duration``."""
    i0 = max(int(np.searchsorted(times, TIME_TOL, side="right")) - 1, 0)
    i1 = min(int(np.searchsorted(times, duration - TIME_TOL, side="left")), times.size - 1)
    return slice(i0, max(i1, i0 + 1) + 1)


def _bracket(times, t: float) -> tuple[int, float]:
    """Index k and weight a with t = (1 - a) times[k] + a times[k + 1] (clamped)."""
    k = min(max(bisect_right(times, t) - 1, 0), len(times) - 2)
    a = (t - times[k]) / (times[k + 1] - times[k])
    return k, min(max(a, 0.0), 1.0)


# --------------------------------------------------------------------------- CSV wind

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


# --------------------------------------------------------------------------- NetCDF grids

def _open(path, key):
    import xarray as xr
    p = Path(path)
    if not p.exists():
        raise _fail(path, key, "file not found")
    if not p.is_file():
        raise _fail(path, key, "not a file")
    from .netcdf3 import truncation
    try:
        cut = truncation(p)
    except OSError as e:
        raise _fail(path, key, f"cannot read ({e.strerror or e})") from None
    if cut:                  # a classic file's missing end would read as zeros
        raise _fail(path, key, cut)
    try:
        return xr.open_dataset(p, decode_times=False, decode_timedelta=False)
    except Exception as e:  # xarray/netCDF4/h5py raise many kinds for a bad file
        why = "no NetCDF reader recognises it" if "did not find a match" in str(e) else _why(e)
        raise _fail(path, key, f"cannot read as NetCDF ({why})") from None


class _Axis:
    """One horizontal coordinate of a file: ascending values, and whether it was flipped."""

    def __init__(self, name, dim, values, flip, label, unit):
        self.name, self.dim, self.values, self.flip = name, dim, values, flip
        self.label, self.unit = label, unit


def _find_coord(ds, names, stdnames):
    for name in ds.variables:
        var = ds[name]
        if str(name).lower() in names or var.attrs.get("standard_name") in stdnames:
            return str(name)
    return None


def _axes(ds, path, key, coords: str) -> tuple[_Axis, _Axis]:
    """The file's x and y (or lon and lat) axes, checked for the model's coordinates."""
    found = {
        "x": _find_coord(ds, ("x",), ("projection_x_coordinate",)),
        "y": _find_coord(ds, ("y",), ("projection_y_coordinate",)),
        "lon": _find_coord(ds, ("lon", "longitude"), ("longitude",)),
        "lat": _find_coord(ds, ("lat", "latitude"), ("latitude",)),
    }
    if coords == "xy":
        want, other = ("x", "y"), ("lon", "lat")
        need = "1-D coordinate variables x, y in m"
        model = "x/y in metres"
    else:
        want, other = ("lon", "lat"), ("x", "y")
        need = "1-D coordinate variables lon (or longitude), lat (or latitude) in degrees"
        model = "longitude/latitude"
    if not all(found[w] for w in want):
        if all(found[o] for o in other):
            kind = "x/y in metres" if coords == "lonlat" else "longitude/latitude"
            raise _fail(path, key, f"the file's grid is {kind} ({found[other[0]]}, "
                        f"{found[other[1]]}) but the case's grid is {model}; needed: {need}")
        raise _fail(path, key, f"no horizontal coordinates (variables: "
                    f"{', '.join(map(str, ds.variables)) or 'none'}); needed: {need}")
    axes = []
    for w in want:
        name = found[w]
        var = ds[name]
        if var.ndim != 1:
            raise _fail(path, key, f"coordinate '{name}' has dims {tuple(map(str, var.dims))}; "
                        f"needed: {need} (curvilinear grids are not supported)")
        units = var.attrs.get("units")
        unit = "m" if coords == "xy" else "deg"
        if coords == "xy":          # metres, from any UDUNITS length
            target, spellings, hint = "m", _METRE_UNITS, _LENGTH_ALLOWED
        elif w == "lon":            # degrees, in the spellings CF allows
            target, spellings, hint = None, _LON_UNITS, "degrees_east"
        else:
            target, spellings, hint = None, _LAT_UNITS, "degrees_north"
        convert = None if units is None else unit_converter(units, target, spellings)
        if convert is None:
            got = "no units attribute" if units is None else f"units {str(units)!r}"
            raise _fail(path, key, f"coordinate '{name}' has {got}; allowed: {hint}")
        try:
            values = convert(np.asarray(var.values, dtype=float))
        except Exception as e:  # non-numeric, or a read error in a damaged file
            raise _fail(path, key, f"cannot read coordinate '{name}' as numbers "
                        f"({_why(e)})") from None
        if values.size < 2:
            raise _fail(path, key, f"coordinate '{name}' has {values.size} value(s); needed: "
                        "at least 2")
        if not np.isfinite(values).all():
            i = int(np.flatnonzero(~np.isfinite(values))[0])
            raise _fail(path, key, f"coordinate '{name}'[{i}] = {values[i]}; allowed: finite")
        steps = np.diff(values)
        if (steps > 0).all():
            flip = False
        elif (steps < 0).all():
            flip, values = True, values[::-1].copy()
        else:
            i = int(np.flatnonzero(steps <= 0 if steps[0] > 0 else steps >= 0)[0])
            raise _fail(path, key, f"coordinate '{name}' is not strictly monotonic "
                        f"({name}[{i}] = {var.values[i]:g}, {name}[{i + 1}] = "
                        f"{var.values[i + 1]:g})")
        axes.append(_Axis(name, str(var.dims[0]), values, flip, w, unit))
    if axes[0].dim == axes[1].dim:
        raise _fail(path, key, f"coordinates '{axes[0].name}' and '{axes[1].name}' share the "
                    f"dimension '{axes[0].dim}'; needed: {need}")
    return axes[0], axes[1]


def _find_var(ds, path, key, spec, what: str) -> str:
    names, stdnames = spec
    for name in ds.data_vars:
        if ds[name].attrs.get("standard_name") in stdnames:
            return str(name)
    lower = {str(n).lower(): str(n) for n in ds.data_vars}
    for n in names:
        if n in lower:
            return lower[n]
    raise _fail(path, key, f"no {what} variable (variables: "
                f"{', '.join(map(str, ds.data_vars)) or 'none'}); allowed names: "
                f"{', '.join(names)} or standard_name {' or '.join(stdnames)}")


def _is_time_var(var) -> bool:
    units = _norm_unit(var.attrs.get("units", ""))
    return (str(var.name).lower() in ("time", "t") or var.attrs.get("standard_name") == "time"
            or var.attrs.get("axis") == "T" or " since " in f" {units} ")


def _layout(ds, path, key, name, xa: _Axis, ya: _Axis):
    """(time dim or None, time variable or None, {length-1 dims: 0}) of variable ``name``."""
    var = ds[name]
    dims = tuple(map(str, var.dims))
    expect = (f"(time, {ya.label}, {xa.label}) or ({ya.label}, {xa.label}), other dimensions "
              "of length 1")
    if xa.dim not in dims or ya.dim not in dims:
        raise _fail(path, key, f"variable '{name}' has dims {dims}; needed: {expect}")
    tdim, tvar, squeeze = None, None, {}
    for d in dims:
        if d in (xa.dim, ya.dim):
            continue
        size = var.sizes[d]
        if size == 1:           # a single time record, level, ...: steady, squeezed
            squeeze[d] = 0
            continue
        cand = None
        if d in ds.variables and ds[d].dims == (d,):
            cand = ds[d]
        else:
            for vname, v in ds.variables.items():
                if v.dims == (d,) and _is_time_var(ds[vname]):
                    cand = ds[vname]
                    break
        if tdim is None and cand is not None and _is_time_var(cand):
            tdim, tvar = d, cand
        else:
            raise _fail(path, key, f"variable '{name}' has dims {dims} (dimension '{d}' of "
                        f"length {size} is neither time nor {ya.label}/{xa.label}); needed: "
                        f"{expect}")
    return tdim, tvar, squeeze


def _decode_times(path, key, tvar, start: datetime | None) -> tuple[np.ndarray, dict]:
    """Seconds since the run start of a time coordinate, and the records without a time.

    Units ``<time unit> since <date>`` (any UDUNITS time of fixed length) are decoded by
    cftime in the variable's ``calendar``.  The real calendars (standard, gregorian,
    proleptic_gregorian) keep their elapsed time; the others are put on the run's clock by
    their date labels (year, month, ..., microsecond), as CMIP users align a model
    calendar (xarray's ``convert_calendar(..., align_on="date")``).  A record whose date
    the real calendar lacks (360_day's Feb 30, all_leap's Feb 29 of 2001) gets time NaN
    and is returned in the dict (record -> its date); :func:`_needed_records` decides
    whether the run needs it.  Plain units (no ``since``) are a time since the run start.
    Times are rounded to the microsecond (cftime's resolution), except plain seconds.
    """
    name = tvar.name
    try:
        values = np.asarray(tvar.values, dtype=float).ravel()
    except Exception as e:  # non-numeric, or a read error in a damaged file
        raise _fail(path, key, f"cannot read time variable '{name}' as numbers "
                    f"({_why(e)})") from None
    units = tvar.attrs.get("units")
    if units is None:
        raise _fail(path, key, f"time variable '{name}' has no units attribute; allowed: "
                    f"{_TIME_ALLOWED}")
    m = re.match(r"^\s*(.*?)\s+since\s+(.*?)\s*$", str(units), re.IGNORECASE)
    word, ref_text = (m.group(1), m.group(2)) if m else (str(units), None)
    seconds = _time_unit_seconds(word)
    if seconds is None:
        raise _fail(path, key, f"time variable '{name}' has units {units!r}; allowed: "
                    f"{_TIME_ALLOWED}")
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        raise _fail(path, key, f"time[{bad[0]}] = {values[bad[0]]}; allowed: finite times")
    if seconds == 1.0 and ref_text is None:
        return values, {}
    micro = seconds * 1e6          # integral for ms and longer units: no rounding error
    micro = round(micro) if abs(micro - round(micro)) < 1e-9 * micro else micro
    offsets = np.rint(values * micro)
    far = np.flatnonzero(np.abs(offsets) > 1e5 * 365.25 * 86400e6)   # int64 holds 292000 y
    if far.size:
        raise _fail(path, key, f"time[{far[0]}] = {values[far[0]]:g} {word}; allowed: times "
                    "within 100000 years of the reference date or run start")
    offsets = offsets.astype(np.int64)
    if ref_text is None:
        return offsets / 1e6, {}
    if start is None:
        raise _fail(path, key, f"times are calendar dates (units {units!r}) but the case has no "
                    "calendar start; set the start date or give time in seconds since the run "
                    "start")
    calendar = _norm_unit(tvar.attrs.get("calendar", "standard"))
    if calendar not in _REAL_CALENDARS | _DATE_CALENDARS:
        raise _fail(path, key, f"time variable '{name}' has calendar {calendar!r}; allowed: "
                    f"{_CALENDARS_ALLOWED}")
    import cftime
    micro_units = f"microseconds since {ref_text}"
    one = timedelta(microseconds=1)
    try:
        if calendar in _REAL_CALENDARS:      # elapsed time from the reference date
            ref = cftime.num2date(0, micro_units, calendar, only_use_cftime_datetimes=False,
                                  only_use_python_datetimes=True)
            ref = datetime(ref.year, ref.month, ref.day, ref.hour, ref.minute, ref.second,
                           ref.microsecond, tzinfo=timezone.utc)
            return ((ref - start) // one + offsets) / 1e6, {}
        dates = cftime.num2date(offsets, micro_units, calendar)
    except Exception as e:  # cftime raises ValueError and others for unparsable dates
        raise _fail(path, key, f"time variable '{name}' units {units!r}: cannot read the "
                    f"reference date ({_why(e)})") from None
    times = np.empty(values.size)
    missing = {}
    for k, d in enumerate(np.ravel(dates)):
        try:
            real = datetime(d.year, d.month, d.day, d.hour, d.minute, d.second,
                            d.microsecond, tzinfo=timezone.utc)
        except ValueError:                   # Feb 30, or Feb 29 of a common year
            times[k] = np.nan
            missing[k] = f"{d.isoformat()} ({calendar})"
        else:
            times[k] = ((real - start) // one) / 1e6
    return times, missing


def _needed_records(path, key, times: np.ndarray, missing: dict, start,
                    duration: float) -> slice:
    """The records a run of ``duration`` s needs, checked.

    Those from the last at or before the run start to the first at or after its end, in
    the file's order.  The records with a time (not in ``missing``) must increase and
    cover the run; a record in ``missing`` (a date the run's calendar lacks) is left out
    when the run does not need it, and an error when it does.
    """
    def refuse(k):
        raise _fail(path, key, f"time record {k} is {missing[k]}, not a date of the run's "
                    "(real, proleptic Gregorian) calendar, and the run needs it; allowed: "
                    "real dates for the records from the last at or before the run start to "
                    "the first at or after its end (other calendars are mapped by date)")

    present = np.flatnonzero(np.isfinite(times)) if missing else np.arange(times.size)
    if not present.size:
        refuse(min(missing))
    kept = times[present]
    _check_times(path, key, kept, start, records=present)
    if missing and (kept[-1] < duration - TIME_TOL or kept[0] > TIME_TOL):
        after = [k for k in missing if k > present[-1]]   # the run would need the nearest
        before = [k for k in missing if k < present[0]]
        if kept[-1] < duration - TIME_TOL and after:
            refuse(min(after))
        if kept[0] > TIME_TOL and before:
            refuse(max(before))
    _check_cover(path, key, kept, start, duration)
    span = present[_covering_records(kept, duration)]
    records = slice(int(span[0]), int(span[-1]) + 1)
    inside = [k for k in missing if records.start <= k < records.stop]
    if inside:
        refuse(min(inside))
    return records


def _units_converter(path, key, var, table: dict, allowed: str, what: str,
                     target: str | None = None):
    """The converter (:func:`unit_converter`) of a variable's units to ``target``."""
    units = var.attrs.get("units")
    if units is None:
        raise _fail(path, key, f"variable '{var.name}' ({what}) has no units attribute; "
                    f"allowed: {allowed}")
    convert = unit_converter(units, target, table)
    if convert is None:
        raise _fail(path, key, f"variable '{var.name}' ({what}) has units {str(units)!r}; "
                    f"allowed: {allowed}")
    return convert


def _load(path, key, var, tdim, xa: _Axis, ya: _Axis, squeeze: dict, records) -> np.ndarray:
    """Values of ``var`` as float64 (time, y, x) with ascending y and x."""
    if squeeze:
        var = var.isel(squeeze)
    if tdim is not None:
        var = var.isel({tdim: records}).transpose(tdim, ya.dim, xa.dim)
    else:
        var = var.transpose(ya.dim, xa.dim)
    try:
        data = np.asarray(var.values, dtype=np.float64)
    except Exception as e:  # a corrupt or non-numeric variable
        raise _fail(path, key, f"cannot read variable '{var.name}' ({_why(e)})") from None
    if tdim is None:
        data = data[None]
    if ya.flip:
        data = data[:, ::-1, :]
    if xa.flip:
        data = data[:, :, ::-1]
    return np.ascontiguousarray(data)


def _locate(path, key, xa: _Axis, ya: _Axis, px, py, lonlat: bool):
    """Flattened corner indices (4, n) and bilinear weights (4, n) of points px, py."""
    px = np.asarray(px, dtype=np.float64)
    py = np.asarray(py, dtype=np.float64)
    if px.shape != py.shape:
        raise ValueError(f"px and py differ in shape: {px.shape} and {py.shape}")
    fx, fy = px.ravel().copy(), py.ravel()
    x, y = xa.values, ya.values
    tolx = GRID_TOL * max(x[-1] - x[0], abs(x[0]), abs(x[-1]))
    toly = GRID_TOL * max(y[-1] - y[0], abs(y[0]), abs(y[-1]))
    if lonlat:  # the same longitude in another 360-degree range
        out = (fx < x[0] - tolx) | (fx > x[-1] + tolx)
        if out.any():
            shifted = x[0] + np.mod(fx[out] - x[0], 360.0)
            fx[out] = np.where(shifted <= x[-1] + tolx, shifted, fx[out])
    bad = ~((fx >= x[0] - tolx) & (fx <= x[-1] + tolx) & (fy >= y[0] - toly)
            & (fy <= y[-1] + toly))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        u = xa.unit
        raise _fail(path, key, f"the file's grid does not cover the model: point {k} at "
                    f"({xa.label}={px.ravel()[k]:.9g} {u}, {ya.label}={fy[k]:.9g} {u}) is "
                    f"outside {xa.label} [{x[0]:.9g}, {x[-1]:.9g}] {u}, {ya.label} "
                    f"[{y[0]:.9g}, {y[-1]:.9g}] {u}")
    fx = np.clip(fx, x[0], x[-1])
    fy = np.clip(fy, y[0], y[-1])
    i = np.clip(np.searchsorted(x, fx, side="right") - 1, 0, x.size - 2)
    j = np.clip(np.searchsorted(y, fy, side="right") - 1, 0, y.size - 2)
    wx = np.clip((fx - x[i]) / (x[i + 1] - x[i]), 0.0, 1.0)
    wy = np.clip((fy - y[j]) / (y[j + 1] - y[j]), 0.0, 1.0)
    nx = x.size
    base = j * nx + i
    idx = np.stack([base, base + 1, base + nx, base + nx + 1])
    w = np.stack([(1 - wx) * (1 - wy), wx * (1 - wy), (1 - wx) * wy, wx * wy])
    return idx, w, px.shape


def _node(xa: _Axis, ya: _Axis, flat: int) -> str:
    j, i = divmod(int(flat), xa.values.size)
    return (f"{xa.label}={xa.values[i]:.9g} {xa.unit}, {ya.label}={ya.values[j]:.9g} "
            f"{ya.unit}")


class _Prepared:
    __slots__ = ("component", "idx", "w", "shape", "cache")

    def __init__(self, component, idx, w, shape):
        self.component, self.idx, self.w, self.shape = component, idx, w, shape
        self.cache: dict[int, np.ndarray] = {}


class GriddedForcing:
    """A gridded vector field (u, v in m/s), bilinear in space and linear in time.

    Use :meth:`prepare` once per set of target points, then :meth:`at` every step.

    Attributes
    ----------
    times : np.ndarray
        Times (s since the run start) of the records kept: those covering [0, duration];
        one record for a steady field.
    source : str
        The file read.
    kind : str
        ``"wind"`` or ``"current"``.
    coords : str
        ``"xy"`` (metres) or ``"lonlat"`` (degrees).
    names : dict
        The file's variable names of the ``"u"`` and ``"v"`` components.
    extent : tuple
        (x0, x1, y0, y1) of the file's grid, in its coordinates.
    """

    def __init__(self, *, source, key, kind, coords, names, times, u, v, xaxis, yaxis,
                 start=None):
        self.source = str(source)
        self.key = key
        self.kind = kind
        self.coords = coords
        self.names = dict(names)
        self.times = np.asarray(times, dtype=float)
        self._t = self.times.tolist()
        self._data = {"u": u.reshape(u.shape[0], -1), "v": v.reshape(v.shape[0], -1)}
        self._x, self._y = xaxis, yaxis
        self._start = start
        self._prepared: dict[str, _Prepared] = {}
        self.extent = (xaxis.values[0], xaxis.values[-1], yaxis.values[0], yaxis.values[-1])

    @property
    def steady(self) -> bool:
        """True for a single record (the same field at all times)."""
        return len(self._t) == 1

    def prepare(self, name: str, px, py, component: str | None = None) -> None:
        """Precompute the interpolation of one component to a set of points.

        Parameters
        ----------
        name : str
            Label under which :meth:`at` finds these points (e.g. ``"u"``).
        px, py : array_like
            Point coordinates, of one shape, in the file's coordinates: metres, or
            degrees longitude/latitude.
        component : {"u", "v"}, optional
            The component wanted at these points; defaults to ``name`` when that is
            ``"u"`` or ``"v"``.

        Raises
        ------
        ConfigError
            A point outside the file's grid, or a NaN/Inf among the grid values any point
            needs over the records kept.
        """
        if component is None:
            component = name
        if component not in ("u", "v"):
            raise ValueError(f"component must be 'u' or 'v', not {component!r}")
        idx, w, shape = _locate(self.source, self.key, self._x, self._y, px, py,
                                self.coords == "lonlat")
        data = self._data[component]
        used = np.unique(idx)
        limit = SPEED_LIMIT[self.kind]
        for k in range(data.shape[0]):
            vals = data[k, used]
            good = np.abs(vals) <= limit            # False for NaN too
            if not good.all():
                node = int(used[np.flatnonzero(~good)[0]])
                point = int(np.flatnonzero((idx == node).any(axis=0))[0])
                when = "steady field" if self.steady else \
                    f"time {_when(self._t[k], self._start)}"
                where = _node(self._x, self._y, node)
                raise _fail(self.source, self.key, f"variable '{self.names[component]}' = "
                            f"{data[k, node]:.6g} m/s at {when}, grid node ({where}), needed by "
                            f"point {point}; allowed: finite values within +-{limit:g} m/s "
                            "around every model point")
        self._prepared[name] = _Prepared(component, idx, w, shape)

    def _record(self, p: _Prepared, k: int) -> np.ndarray:
        vals = p.cache.get(k)
        if vals is None:
            vals = np.einsum("ij,ij->j", self._data[p.component][k][p.idx], p.w)
            p.cache[k] = vals
        return vals

    def at(self, t: float, name: str) -> np.ndarray:
        """The component prepared as ``name`` at time ``t`` (s since the run start).

        Returns an array of the prepared points' shape (m/s); held constant outside
        the records' range.
        """
        try:
            p = self._prepared[name]
        except KeyError:
            raise KeyError(f"no points prepared as {name!r}; call prepare() first") from None
        if len(self._t) == 1:
            return self._record(p, 0).reshape(p.shape).copy()
        k, a = _bracket(self._t, float(t))
        v0, v1 = self._record(p, k), self._record(p, k + 1)
        if len(p.cache) > 2:
            for old in [j for j in p.cache if j not in (k, k + 1)]:
                del p.cache[old]
        return ((1.0 - a) * v0 + a * v1).reshape(p.shape)

    def __repr__(self) -> str:
        return (f"GriddedForcing({self.source!r}, {self.kind}, {self.coords}, "
                f"{len(self._t)} records)")


def _check_mode(kind, coords):
    if kind not in ("wind", "current"):
        raise ValueError(f"kind must be 'wind' or 'current', not {kind!r}")
    if coords not in ("xy", "lonlat"):
        raise ValueError(f"coords must be 'xy' or 'lonlat', not {coords!r}")


def read_vector_netcdf(path, key: str, kind: str, start: datetime | None, duration: float,
                       coords: str) -> GriddedForcing:
    """Read a gridded wind or current field from NetCDF.

    Parameters
    ----------
    path : str or Path
        NetCDF file with u and v components on dims (time, y, x) -- 1-D coordinates x, y
        in a length unit -- or (time, lat, lon) in degrees; without a time dim (or with one record)
        the field is steady.  Coordinates may descend.  Components are found by CF
        standard_name (``eastward_wind``/``northward_wind``, ``x_wind``/``y_wind``;
        ``eastward_sea_water_velocity``/..., ``sea_water_x_velocity``/...) or by name
        (wind: u/v, uas/vas, u10/v10; current: u/v, uo/vo, water_u/water_v); units any
        UDUNITS speed (m/s, ``cm s-1``, ``km/h``, knots, ...; ``ms-1`` is m/s), x and y
        any UDUNITS length (m, km, ...).  Time is CF ``<unit> since <date>`` or a plain
        time since the run start, the unit any UDUNITS time of fixed length (``ms``, s,
        minutes, hours, days, ...; months and years are refused, their length depends on
        the calendar).  Calendars standard, gregorian and proleptic_gregorian are real
        time; julian, noleap/365_day, all_leap/366_day and 360_day are put on the run's
        clock (the real calendar from ``start``) by their date labels: a record of
        2005-03-01 00:00 in any calendar is at 2005-03-01 00:00 UTC (like xarray's
        ``convert_calendar(align_on="date")``).  A record dated where the real calendar
        has no such day (360_day's Feb 30, all_leap's Feb 29 of a common year, julian's
        1900-02-29) is an error only when the run needs it -- when it lies among the
        records from the last at or before the run start to the first at or after its
        end, or is the nearest record beyond the real-dated ones where those stop short
        of the run -- and is otherwise left out with the other records the run does not
        need.  The records kept must increase strictly and cover the run.  Other
        dimensions must have length 1.
    key : str
        The case key naming the file, for messages.
    kind : {"wind", "current"}
    start : datetime or None
        The run start (timezone-aware), or None when the case has no calendar start.
    duration : float
        Run length in s; a field of several records must cover [0, duration].
    coords : {"xy", "lonlat"}
        The model grid's coordinates; the file's must match.

    Returns
    -------
    GriddedForcing
        Holding the records that cover the run.

    Raises
    ------
    ConfigError
        For a missing, unreadable or bad file.
    """
    _check_mode(kind, coords)
    start = _aware(start)
    (uspec, vspec) = _VECTOR_VARS[kind]
    ds = _open(path, key)
    with ds:
        xa, ya = _axes(ds, path, key, coords)
        what = "wind" if kind == "wind" else "sea water velocity"
        names = {"u": _find_var(ds, path, key, uspec, f"eastward {what}"),
                 "v": _find_var(ds, path, key, vspec, f"northward {what}")}
        layouts = {c: _layout(ds, path, key, n, xa, ya) for c, n in names.items()}
        tdim, tvar, _ = layouts["u"]
        vtdim = layouts["v"][0]
        if vtdim != tdim:
            raise _fail(path, key, f"variables '{names['u']}' and '{names['v']}' have "
                        f"different time dimensions ({tdim}, {vtdim})")
        to_ms = {c: _units_converter(path, key, ds[n], _SPEED_UNITS, _SPEED_ALLOWED,
                                     f"{c} component", "m/s") for c, n in names.items()}
        records = None
        if tdim is None:
            times = np.zeros(1)
        else:
            times, missing = _decode_times(path, key, tvar, start)
            if times.size != ds[names["u"]].sizes[tdim]:
                raise _fail(path, key, f"time variable '{tvar.name}' has {times.size} values "
                            f"but dimension '{tdim}' has {ds[names['u']].sizes[tdim]}")
            records = _needed_records(path, key, times, missing, start, duration)
            times = times[records]
        data = {c: to_ms[c](_load(path, key, ds[n], tdim, xa, ya, layouts[c][2], records))
                for c, n in names.items()}
    return GriddedForcing(source=path, key=key, kind=kind, coords=coords, names=names,
                          times=times, u=data["u"], v=data["v"], xaxis=xa, yaxis=ya,
                          start=start)


_THICKNESS_UNITS = {"m": 1.0, "metre": 1.0, "metres": 1.0, "meter": 1.0, "meters": 1.0,
                    "cm": 0.01, "centimetre": 0.01, "centimetres": 0.01, "centimeter": 0.01,
                    "centimeters": 0.01}
_FRACTION_UNITS = {"1": 1.0, "": 1.0, "fraction": 1.0, "%": 0.01, "percent": 0.01}


def _interp_finite(path, key, xa, ya, name, flat, idx, w, px, py) -> np.ndarray:
    """Bilinear interpolation from the finite corners only, weights renormalised."""
    vals = flat[idx]
    finite = np.isfinite(vals)
    wf = np.where(finite, w, 0.0)
    total = wf.sum(axis=0)
    nfin = finite.sum(axis=0)
    none = nfin == 0
    if none.any():
        k = int(np.flatnonzero(none)[0])
        u = xa.unit
        raise _fail(path, key, f"variable '{name}' has no finite value around point {k} at "
                    f"({xa.label}={np.ravel(px)[k]:.9g} {u}, {ya.label}={np.ravel(py)[k]:.9g} {u});"
                    " allowed: at least one finite grid value next to every water cell")
    # a point on a NaN node whose finite neighbours all have weight 0: their plain mean
    zero = total <= 0.0
    wf[:, zero] = finite[:, zero]
    total[zero] = nfin[zero]
    return (np.where(finite, vals, 0.0) * wf).sum(axis=0) / total


def read_ice_netcdf(path, key: str, coords: str, px, py) -> tuple[np.ndarray, np.ndarray]:
    """Read an initial ice thickness and concentration field and interpolate it to points.

    Parameters
    ----------
    path : str or Path
        NetCDF file with thickness (names thickness, sit, hi, ice_thickness, or
        standard_name sea_ice_thickness; units any UDUNITS length: m, cm, ...) and
        concentration (names
        concentration, sic, aice, siconc, or standard_name sea_ice_area_fraction; units
        ``1``/``""`` (fraction) or ``%``/``percent``) on dims (y, x) or (lat, lon), or with
        a length-1 time dimension.
    key : str
        The case key naming the file, for messages.
    coords : {"xy", "lonlat"}
        The model grid's coordinates; the file's must match.
    px, py : array_like
        Target points (water cells) in the file's coordinates, of one shape.

    Returns
    -------
    thickness, concentration : np.ndarray
        Of the points' shape: thickness >= 0 in m, concentration in [0, 1].  Bilinear;
        NaN corners are left out and the remaining weights renormalised.

    Raises
    ------
    ConfigError
        For a missing, unreadable or bad file, a point outside its grid or with no
        finite value around it, a negative thickness or a concentration outside [0, 1].
    """
    _check_mode("wind", coords)
    ds = _open(path, key)
    with ds:
        xa, ya = _axes(ds, path, key, coords)
        hname = _find_var(ds, path, key, _THICKNESS_VAR, "ice thickness")
        cname = _find_var(ds, path, key, _CONCENTRATION_VAR, "ice concentration")
        fields = {}
        for name, table, allowed, what, target in (
                (hname, _THICKNESS_UNITS, _LENGTH_ALLOWED, "ice thickness", "m"),
                (cname, _FRACTION_UNITS, "'1' or '' (fraction) or '%'/'percent'",
                 "ice concentration", None)):
            tdim, _, squeeze = _layout(ds, path, key, name, xa, ya)
            if tdim is not None:
                raise _fail(path, key, f"variable '{name}' has {ds[name].sizes[tdim]} time "
                            "records; allowed: one (an initial state)")
            convert = _units_converter(path, key, ds[name], table, allowed, what, target)
            fields[name] = convert(_load(path, key, ds[name], None, xa, ya, squeeze, None)[0])
    idx, w, shape = _locate(path, key, xa, ya, px, py, coords == "lonlat")
    h = _interp_finite(path, key, xa, ya, hname, fields[hname].ravel(), idx, w, px, py)
    a = _interp_finite(path, key, xa, ya, cname, fields[cname].ravel(), idx, w, px, py)
    u = xa.unit
    neg = np.flatnonzero(~((h >= 0.0) & (h <= THICKNESS_LIMIT)))
    if neg.size:
        k = int(neg[0])
        raise _fail(path, key, f"variable '{hname}' = {h[k]:.6g} m at point {k} "
                    f"({xa.label}={np.ravel(px)[k]:.9g} {u}, {ya.label}={np.ravel(py)[k]:.9g} "
                    f"{u}); allowed: thickness in [0, {THICKNESS_LIMIT:g}] m")
    off = np.flatnonzero((a < -1e-6) | (a > 1.0 + 1e-6))
    if off.size:
        k = int(off[0])
        raise _fail(path, key, f"variable '{cname}' = {a[k]:.6g} (as a fraction) at point {k} "
                    f"({xa.label}={np.ravel(px)[k]:.9g} {u}, {ya.label}={np.ravel(py)[k]:.9g} "
                    f"{u}); allowed: concentration in [0, 1] (or [0, 100] with units '%')")
    return h.reshape(shape), np.clip(a, 0.0, 1.0).reshape(shape)
