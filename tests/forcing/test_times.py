"""CF time axes in any unit and calendar that cftime decodes, reference dates from year 1
included (issue 33, item 4).

Each axis is decoded by :func:`taichi_ice.forcing.units._decode_times` and compared with
the model times worked out independently by cftime: the file's dates (``num2date``) as
seconds since the run start, by ``date2num`` in the file's calendar for the real calendars
(standard, proleptic_gregorian: elapsed time), and by the dates' labels on the real
calendar for the others (noleap, 360_day, julian: mapped by date).
"""
from datetime import datetime, timedelta, timezone

import cftime
import numpy as np
import pytest
import xarray as xr

from taichi_ice.config import ConfigError
from taichi_ice.forcing.gridded import read_vector_netcdf
from taichi_ice.forcing.units import _decode_times

UTC = timezone.utc
START = datetime(2021, 3, 1, 6, tzinfo=UTC)
KEY = "wind.file"


def axis(values, units, calendar=None):
    attrs = {"units": units}
    if calendar is not None:
        attrs["calendar"] = calendar
    return xr.DataArray(np.asarray(values, dtype=float), dims="time", name="time",
                        attrs=attrs)


def expected_real(values, units, calendar, start=START):
    """Seconds from ``start`` to each date of the file, elapsed in the file's calendar."""
    dates = cftime.num2date(values, units, calendar)
    since = f"seconds since {start.astimezone(UTC):%Y-%m-%d %H:%M:%S}"
    return np.asarray(cftime.date2num(dates, since, calendar), dtype=float)


def expected_by_date(values, units, calendar, start=START):
    """Seconds from ``start`` to each date's label on the real (proleptic) calendar."""
    dates = cftime.num2date(values, units, calendar)
    real = [cftime.datetime(d.year, d.month, d.day, d.hour, d.minute, d.second,
                            d.microsecond, calendar="proleptic_gregorian") for d in dates]
    since = f"seconds since {start.astimezone(UTC):%Y-%m-%d %H:%M:%S}"
    return np.asarray(cftime.date2num(real, since, "proleptic_gregorian"), dtype=float)


def hours_since_year_1(start=START, n=4, step=6.0):
    """NCEP/NCAR reanalysis' axis: hours since 1-1-1 00:00:0.0, standard calendar."""
    first = cftime.date2num(cftime.datetime(start.year, start.month, start.day,
                                            calendar="standard"),
                            "hours since 1-1-1 00:00:0.0", "standard")
    return first + step * np.arange(n)


def test_ncep_hours_since_year_1_standard_calendar():
    units = "hours since 1-1-1 00:00:0.0"
    values = hours_since_year_1()
    assert values[0] > 1.7e7                       # NCEP's own magnitude
    times, missing = _decode_times("f.nc", KEY, axis(values, units, "standard"), START)
    assert missing == {}
    # the first record is midnight of the start's day: 6 h before a 06:00 start
    np.testing.assert_array_equal(times, expected_real(values, units, "standard"))
    np.testing.assert_array_equal(times, [-21600.0, 0.0, 21600.0, 43200.0])


def test_ncep_layout_drives_a_gridded_wind(tmp_path):
    """The whole reader takes NCEP's axis (it refused it: 'illegal calendar or reference
    date for python datetime'): the records the run needs, on the run's clock."""
    values = hours_since_year_1()
    x = np.array([0.0, 1e4])
    u = 5.0 + np.arange(4)[:, None, None] * np.ones((4, 2, 2))      # 5, 6, 7, 8 m/s
    p = tmp_path / "ncep.nc"
    xr.Dataset({"uwnd": (("time", "y", "x"), u, {"units": "m/s",
                                                  "standard_name": "eastward_wind"}),
                "vwnd": (("time", "y", "x"), 0 * u, {"units": "m/s",
                                                      "standard_name": "northward_wind"})},
               coords={"time": ("time", values, {"units": "hours since 1-1-1 00:00:0.0",
                                                 "calendar": "standard"}),
                       "x": ("x", x, {"units": "m"}), "y": ("y", x, {"units": "m"})}
               ).to_netcdf(p)
    f = read_vector_netcdf(p, KEY, "wind", START, 21600.0, "xy")
    np.testing.assert_array_equal(f.times, [0.0, 21600.0])     # the records it needs


@pytest.mark.parametrize("units, calendar", [
    ("days since 1950-01-01", "standard"),
    ("days since 1950-01-01 00:00:00", "gregorian"),
    ("seconds since 1970-01-01 00:00:00", "proleptic_gregorian"),
    ("hours since 1-1-1 00:00:0.0", "proleptic_gregorian"),
    ("minutes since 1900-01-01 00:00:00 +03:00", "standard"),
    ("hours since 1-1-1 00:00:0.0", None),          # CF's default: standard
])
def test_real_calendars_elapsed_time(units, calendar):
    ref = cftime.datetime(2021, 3, 1, calendar=calendar or "standard")
    first = cftime.date2num(ref, units, calendar or "standard")
    step = {"days": 0.25, "seconds": 21600.0, "hours": 6.0, "minutes": 360.0}[units.split()[0]]
    values = first + step * np.arange(5)
    times, missing = _decode_times("f.nc", KEY, axis(values, units, calendar), START)
    assert missing == {}
    np.testing.assert_allclose(times, expected_real(values, units, calendar or "standard"),
                               rtol=0, atol=1e-6)
    np.testing.assert_allclose(np.diff(times), 21600.0, rtol=0, atol=1e-6)


@pytest.mark.parametrize("units, calendar", [
    ("days since 1850-01-01", "noleap"),
    ("days since 1-1-1", "365_day"),
    ("hours since 1-1-1 00:00:0.0", "360_day"),
    ("days since 1960-01-01", "360_day"),
    ("hours since 1-1-1 00:00:0.0", "julian"),
    ("seconds since 2000-01-01", "julian"),
])
def test_model_calendars_by_date(units, calendar):
    # dates around the start, each a real date too (March)
    ref = cftime.datetime(2021, 3, 1, calendar=calendar)
    first = cftime.date2num(ref, units, calendar)
    step = {"days": 0.25, "hours": 6.0, "seconds": 21600.0}[units.split()[0]]
    values = first + step * np.arange(6)
    times, missing = _decode_times("f.nc", KEY, axis(values, units, calendar), START)
    assert missing == {}
    np.testing.assert_allclose(times, expected_by_date(values, units, calendar), rtol=0,
                               atol=1e-6)
    np.testing.assert_allclose(times, -21600.0 + 21600.0 * np.arange(6), rtol=0, atol=1e-6)


def test_360_day_feb_30_is_left_for_the_needed_records_check():
    units, calendar = "days since 1-1-1", "360_day"
    first = cftime.date2num(cftime.datetime(2021, 2, 29, calendar=calendar), units, calendar)
    times, missing = _decode_times("f.nc", KEY, axis(first + np.arange(3.0), units,
                                                     calendar), START)
    assert sorted(missing) == [0, 1]               # Feb 29, Feb 30 (360_day)
    assert "2021-02-30" in missing[1]
    np.testing.assert_allclose(times[2], expected_by_date([first + 2], units, calendar)[0])


def test_start_in_another_time_zone():
    start = datetime(2021, 3, 1, 14, tzinfo=timezone(timedelta(hours=8)))   # 06:00 UTC
    units = "hours since 1-1-1 00:00:0.0"
    values = hours_since_year_1()
    times, _ = _decode_times("f.nc", KEY, axis(values, units, "standard"), start)
    np.testing.assert_array_equal(times, [-21600.0, 0.0, 21600.0, 43200.0])


def test_months_and_unknown_calendars_still_refused():
    with pytest.raises(ConfigError, match="months"):
        _decode_times("f.nc", KEY, axis([0.0, 1.0], "months since 1-1-1", "standard"), START)
    with pytest.raises(ConfigError, match="calendar 'lunar'"):
        _decode_times("f.nc", KEY, axis([0.0, 1.0], "days since 1-1-1", "lunar"), START)
