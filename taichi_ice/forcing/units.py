"""Units, times and the checks shared by the forcing readers.

The readers of the files a case may name instead of constant forcing are
:mod:`taichi_ice.forcing.series` (a wind time series in CSV) and
:mod:`taichi_ice.forcing.gridded` (wind, current and initial-ice fields in NetCDF); this
module is what they share, and imports neither.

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
clock by its date labels (:func:`taichi_ice.forcing.gridded.read_vector_netcdf`).

Here: the unit tables and :func:`unit_converter` (the bathymetry reader of
:mod:`taichi_ice.domain.lonlat` uses it too), the decoding of CF times with their
calendars, the checks of record times and of the run's cover, the ranges a value may
take, and the one-line error.
"""
from __future__ import annotations

import functools
import re
from bisect import bisect_right
from datetime import datetime, timedelta, timezone

import numpy as np

from ..config import ConfigError

__all__ = ["unit_converter"]

TIME_TOL = 1e-6          # s: slack when checking that forcing covers [0, duration]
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

_THICKNESS_UNITS = {"m": 1.0, "metre": 1.0, "metres": 1.0, "meter": 1.0, "meters": 1.0,
                    "cm": 0.01, "centimetre": 0.01, "centimetres": 0.01, "centimeter": 0.01,
                    "centimeters": 0.01}
_FRACTION_UNITS = {"1": 1.0, "": 1.0, "fraction": 1.0, "%": 0.01, "percent": 0.01}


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


# --------------------------------------------------------------------------- CF times

def _decode_times(path, key, tvar, start: datetime | None) -> tuple[np.ndarray, dict]:
    """Seconds since the run start of a time coordinate, and the records without a time.

    Units ``<time unit> since <date>`` (any UDUNITS time of fixed length) are decoded by
    cftime in the variable's ``calendar``, the reference date any that cftime reads (from
    year 1: NCEP/NCAR's ``hours since 1-1-1 00:00:0.0``, in the standard calendar Julian
    before 1582-10-15 as in UDUNITS).  The real calendars (standard, gregorian,
    proleptic_gregorian) keep their elapsed time, counted in cftime's dates; the others are put on the run's clock by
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
    far = np.flatnonzero(np.abs(values * micro) > 1e5 * 365.25 * 86400e6)  # int64: 292000 y
    if far.size:
        raise _fail(path, key, f"time[{far[0]}] = {values[far[0]]:g} {word}; allowed: times "
                    "within 100000 years of the reference date or run start")
    offsets = _microseconds(values, micro)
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
            # in cftime's own dates, which reach back to year 1 (the standard calendar is
            # Julian before 1582-10-15, as UDUNITS and NCEP's "hours since 1-1-1" have it);
            # the run's start is a real date, the same in every real calendar after 1582
            ref = cftime.num2date(0, micro_units, calendar)
            utc = start.astimezone(timezone.utc)
            begin = cftime.datetime(utc.year, utc.month, utc.day, utc.hour, utc.minute,
                                    utc.second, utc.microsecond, calendar=calendar)
            return (offsets - (begin - ref) // one) / 1e6, {}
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


def _microseconds(values: np.ndarray, micro) -> np.ndarray:
    """``values`` times ``micro`` microseconds as int64, exact for whole values: a whole
    part and a fraction, so that 2e7 hours since year 1 (6e16 microseconds, past float64's
    2^53) lose nothing to the product's rounding."""
    if not isinstance(micro, int):
        return np.rint(values * micro).astype(np.int64)
    whole = np.floor(values)
    return whole.astype(np.int64) * micro + np.rint((values - whole) * micro).astype(np.int64)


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
