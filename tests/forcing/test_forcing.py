"""Forcing files: wind CSV, gridded wind/current NetCDF and initial-ice NetCDF.

Good files are checked against values worked out by hand (a field linear in x, y and t is
reproduced exactly by bilinear-in-space, linear-in-time interpolation); bad files must
fail with a one-line ConfigError naming the file and the case key.  A file in other
UDUNITS units, or with times in another unit and calendar, must give the forcing of the
same data in m/s, metres and seconds.
"""
from datetime import datetime, timedelta, timezone

import numpy as np
import pytest
import xarray as xr

from taichi_ice.config import ConfigError
from taichi_ice.forcing.gridded import GriddedForcing, read_ice_netcdf, read_vector_netcdf
from taichi_ice.forcing.series import SeriesForcing, read_wind_csv
from taichi_ice.domain.lonlat import read_bathymetry

UTC = timezone.utc
CST = timezone(timedelta(hours=8))
START = datetime(2004, 1, 22, 0, 0, tzinfo=CST)
KEY = "wind.file"
KNOT = 1852.0 / 3600.0      # m/s, exactly (the international knot)


def expect_error(fn, path, key=KEY, match=None):
    with pytest.raises(ConfigError) as info:
        fn()
    msg = str(info.value)
    assert str(path) in msg and f"({key})" in msg, msg
    assert "\n" not in msg, msg
    if match is not None:
        assert match in msg, msg
    return msg


def write(tmp_path, text, name="wind.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


# --------------------------------------------------------------------------- CSV

def test_csv_iso_naive_times_take_start_offset(tmp_path):
    p = write(tmp_path, "# source: buoy 7, Bohai\n# note: hourly\n"
                        " Time , SPEED [m/s], Direction [degrees]\n"
                        "2004-01-22T00:00, 10, 0\n"
                        "# a comment between rows\n\n"
                        "2004-01-22T01:00, 10, 90\n")
    f = read_wind_csv(p, KEY, START, 3600.0)
    assert isinstance(f, SeriesForcing)
    assert f.source == str(p)
    assert f.metadata == {"source": "buoy 7, Bohai", "note": "hourly"}
    np.testing.assert_array_equal(f.times, [0.0, 3600.0])
    assert f.at(0.0) == pytest.approx((0.0, -10.0), abs=1e-12)      # from the north
    assert f.at(3600.0) == pytest.approx((-10.0, 0.0), abs=1e-12)   # from the east
    # the components are interpolated, not speed and direction
    assert f.at(1800.0) == pytest.approx((-5.0, -5.0), abs=1e-12)


def test_csv_iso_times_with_offsets(tmp_path):
    # 16:00Z on the 21st is midnight on the 22nd at +08:00
    p = write(tmp_path, "time,speed,direction\n"
                        "2004-01-21T16:00Z,4,180\n"
                        "2004-01-22T02:00+08:00,4,270\n"
                        "2004-01-21T20:00:00+00:00,8,270\n")
    f = read_wind_csv(p, KEY, START, 4 * 3600.0)
    np.testing.assert_allclose(f.times, [0.0, 7200.0, 14400.0])
    np.testing.assert_allclose(f.u, [0.0, 4.0, 8.0], atol=1e-12)
    np.testing.assert_allclose(f.v, [4.0, 0.0, 0.0], atol=1e-12)
    assert f.at(10800.0) == pytest.approx((6.0, 0.0), abs=1e-12)


def test_csv_numeric_seconds_knots_without_start(tmp_path):
    p = write(tmp_path, "time [s],speed [knots],direction [deg]\n"
                        "-60,10,270\n3600,20,270\n")
    f = read_wind_csv(p, KEY, None, 3000.0)
    u, v = f.at(-60.0)
    assert u == pytest.approx(10 * KNOT, rel=1e-12) and v == pytest.approx(0.0, abs=1e-12)
    u, v = f.at(1770.0)      # halfway
    assert u == pytest.approx(15 * KNOT, rel=1e-12) and v == pytest.approx(0.0, abs=1e-12)
    f = read_wind_csv(write(tmp_path, "time,speed [kt],direction\n0,1,45\n", "one.csv"),
                      KEY, None, 1e6)
    u, v = f.at(5e5)         # one row: steady
    assert u == pytest.approx(-KNOT / 2 ** 0.5, rel=1e-12) and v == pytest.approx(u)


def test_csv_udunits_speeds_equal_m_s(tmp_path):
    """A speed in any UDUNITS unit is the same wind as the same data in m/s."""
    rows = [("2004-01-22T00:00", 10.0, 0.0), ("2004-01-22T00:30", 2.5, 45.0),
            ("2004-01-22T01:00", 17.0, 300.0)]

    def series(unit, scale, name):
        text = f"time,speed [{unit}],direction\n" + "".join(
            f"{t},{speed * scale!r},{d}\n" for t, speed, d in rows)
        return read_wind_csv(write(tmp_path, text, name), KEY, START, 3600.0)

    ref = series("m/s", 1.0, "ms.csv")
    np.testing.assert_allclose(ref.u, [0.0, -2.5 / 2 ** 0.5, 17.0 * 3 ** 0.5 / 2], atol=1e-12)
    for unit, scale in (("km/h", 3.6), ("cm s-1", 100.0), ("m sec-1", 1.0), ("m/sec", 1.0),
                        ("knots", 1.0 / KNOT), ("ms-1", 1.0)):     # ms-1: m/s, as before
        got = series(unit, scale, "other.csv")
        np.testing.assert_array_equal(got.times, ref.times)
        np.testing.assert_allclose(got.u, ref.u, rtol=1e-12, atol=1e-14, err_msg=unit)
        np.testing.assert_allclose(got.v, ref.v, rtol=1e-12, atol=1e-14, err_msg=unit)


BAD_CSV = {
    "no column": ("time,speed\n0,1\n", "no column 'direction'"),
    "speed unit": ("time,speed [m s-2],direction\n0,1,0\n",
                   "[m s-2]; allowed: any UDUNITS speed"),      # an acceleration
    "speed unit unknown": ("time,speed [bananas],direction\n0,1,0\n", "[bananas]"),
    "speed unit empty": ("time,speed [],direction\n0,1,0\n", "unit []; allowed"),
    "direction unit": ("time,speed,direction [rad]\n0,1,0\n", "rad"),
    "nan speed": ("time,speed,direction\n0,1,0\n3600,nan,0\n", "column 'speed' line 3"),
    "negative speed": ("time,speed,direction\n0,-1,0\n3600,1,0\n", ">= 0"),
    "too fast": ("time,speed [km/h],direction\n0,360,0\n3600,361,0\n",
                 "column 'speed' line 3 = 100.278 m/s; allowed: at most 100 m/s"),
    "direction range": ("time,speed,direction\n0,1,400\n3600,1,0\n", "[0, 360]"),
    "empty cell": ("time,speed,direction\n0,1,\n3600,1,0\n", "column 'direction'"),
    "short row": ("time,speed,direction\n0,1\n3600,1,0\n", "no value for column"),
    "decreasing": ("time,speed,direction\n0,1,0\n3600,1,0\n1800,1,0\n", "not increasing"),
    "duplicate": ("time,speed,direction\n0,1,0\n0,2,0\n3600,1,0\n", "duplicate time"),
    "short": ("time,speed,direction\n0,1,0\n1800,1,0\n", "do not cover the run"),
    "late start": ("time,speed,direction\n10,1,0\n3600,1,0\n", "do not cover the run"),
    "bad date": ("time,speed,direction\n2004-01-22T00:00,1,0\n2004-13-22T00:00,1,0\n",
                 "ISO 8601"),
    "mixed": ("time,speed,direction\n2004-01-22T00:00,1,0\n3600,1,0\n", "ISO 8601"),
    "no rows": ("# nothing\ntime,speed,direction\n", "no data rows"),
    "empty": ("", "no header"),
}


@pytest.mark.parametrize("case", sorted(BAD_CSV))
def test_csv_bad(tmp_path, case):
    text, match = BAD_CSV[case]
    p = write(tmp_path, text)
    msg = expect_error(lambda: read_wind_csv(p, KEY, START, 3600.0), p, match=match)
    if case == "short":     # names both ranges as datetimes
        assert "2004-01-22T00:30:00+08:00" in msg and "2004-01-22T01:00:00+08:00" in msg


def test_csv_missing_unreadable_and_no_start(tmp_path):
    p = tmp_path / "absent.csv"
    expect_error(lambda: read_wind_csv(p, KEY, START, 1.0), p, match="not found")
    p = tmp_path / "binary.csv"
    p.write_bytes(b"\xff\xfe\x00\x81\x92")
    expect_error(lambda: read_wind_csv(p, KEY, START, 1.0), p, match="cannot read")
    p = write(tmp_path, "time,speed,direction\n2004-01-22T00:00,1,0\n")
    expect_error(lambda: read_wind_csv(p, KEY, None, 1.0), p, match="no calendar start")


# --------------------------------------------------------------------------- NetCDF vectors

def lin(a, x, y, t):
    return a[0] + a[1] * x + a[2] * y + a[3] * t


AU = (1.0, 2e-5, -3e-5, 1e-4)
AV = (-2.0, -1e-5, 4e-5, -2e-4)


def xy_file(path, times=(0.0, 3600.0, 7200.0), tunits="seconds", x=None, y=None,
            units="m s-1", names=("u", "v"), xy_units="m", **extra):
    x = np.linspace(0.0, 50e3, 6) if x is None else np.asarray(x, float)
    y = np.linspace(-20e3, 20e3, 5) if y is None else np.asarray(y, float)
    t = np.asarray(times, float)
    T, Y, X = np.meshgrid(t, y, x, indexing="ij")
    ds = xr.Dataset(
        {names[0]: (("time", "y", "x"), lin(AU, X, Y, T), {"units": units}),
         names[1]: (("time", "y", "x"), lin(AV, X, Y, T), {"units": units})},
        coords={"time": ("time", t, {"units": tunits}), "x": ("x", x, {"units": xy_units}),
                "y": ("y", y, {"units": xy_units})})
    for name, value in extra.items():
        ds[name] = value
    ds.to_netcdf(path)
    return path


def test_netcdf_xy_linear_field_is_exact(tmp_path):
    p = xy_file(tmp_path / "wind.nc")
    f = read_vector_netcdf(p, KEY, "wind", None, 7200.0, "xy")
    assert isinstance(f, GriddedForcing) and not f.steady
    rng = np.random.default_rng(1)
    ux, uy = rng.uniform(0, 50e3, (3, 7)), rng.uniform(-20e3, 20e3, (3, 7))
    vx, vy = rng.uniform(0, 50e3, 40), rng.uniform(-20e3, 20e3, 40)
    ux[0, 0], uy[0, 0] = 50e3, 20e3          # the outermost corner is inside
    f.prepare("u", ux, uy, "u")
    f.prepare("v", vx, vy, "v")
    f.prepare("v_at_u", ux, uy, "v")
    for t in (0.0, 900.0, 3600.0, 5000.0, 7200.0):
        got = f.at(t, "u")
        assert got.shape == (3, 7)
        np.testing.assert_allclose(got, lin(AU, ux, uy, t), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(f.at(t, "v"), lin(AV, vx, vy, t), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(f.at(t, "v_at_u"), lin(AV, ux, uy, t), rtol=1e-12,
                                   atol=1e-12)
    with pytest.raises(KeyError):
        f.at(0.0, "w")


def test_netcdf_lonlat_descending_lat_cf_hours(tmp_path):
    lon = np.linspace(117.0, 122.0, 11)
    lat = np.linspace(41.0, 37.0, 9)                  # descending
    hours = np.array([-3.0, -1.0, 2.0, 5.0, 8.0])     # since 2004-01-22 00:00 UTC
    T, Y, X = np.meshgrid(hours * 3600.0, lat, lon, indexing="ij")
    ds = xr.Dataset(
        {"u10": (("time", "lat", "lon"), lin(AU, X * 1e3, Y * 1e3, T), {"units": "m/s"}),
         "v10": (("time", "lat", "lon"), lin(AV, X * 1e3, Y * 1e3, T), {"units": "m s**-1"})},
        coords={"time": ("time", hours, {"units": "hours since 2004-01-22 00:00:00"}),
                "lat": ("lat", lat, {"units": "degrees_north"}),
                "lon": ("lon", lon, {"units": "degrees_east"})})
    p = tmp_path / "era.nc"
    ds.to_netcdf(p)
    start = datetime(2004, 1, 22, 8, 0, tzinfo=CST)   # = 00:00 UTC
    f = read_vector_netcdf(p, KEY, "wind", start, 4 * 3600.0, "lonlat")
    np.testing.assert_allclose(f.times, [-3600.0, 7200.0, 18000.0])   # only those needed
    px, py = np.array([117.0, 119.25, 121.9, 122.0]), np.array([37.0, 40.1, 38.3, 41.0])
    f.prepare("u", px, py)
    f.prepare("v", px, py)
    for t in (0.0, 7200.0, 10000.0, 14400.0):
        np.testing.assert_allclose(f.at(t, "u"), lin(AU, px * 1e3, py * 1e3, t), rtol=1e-12)
        np.testing.assert_allclose(f.at(t, "v"), lin(AV, px * 1e3, py * 1e3, t), rtol=1e-12)
    # the same longitude written in [-180, 180) and [0, 360) is the same point
    f.prepare("u2", px - 360.0, py, "u")
    np.testing.assert_allclose(f.at(0.0, "u2"), f.at(0.0, "u"))


def test_netcdf_steady_current_by_standard_name_in_knots(tmp_path):
    x = np.array([0.0, 1000.0, 2000.0])
    y = np.array([0.0, 500.0])
    ds = xr.Dataset(
        {"east": (("y", "x"), np.array([[1.0, 2, 3], [2, 3, 4]]),
                  {"units": "knots", "standard_name": "eastward_sea_water_velocity"}),
         "north": (("depth", "y", "x"), np.full((1, 2, 3), -2.0),
                   {"units": "kt", "standard_name": "northward_sea_water_velocity"})},
        coords={"x": ("x", x, {"units": "m"}), "y": ("y", y, {"units": "metres"}),
                "depth": ("depth", [0.5], {"units": "m"})})
    p = tmp_path / "current.nc"
    ds.to_netcdf(p)
    f = read_vector_netcdf(p, "ocean.current_file", "current", None, 1e9, "xy")
    assert f.steady and f.names == {"u": "east", "v": "north"}
    f.prepare("u", [500.0, 2000.0], [250.0, 0.0])
    f.prepare("v", [100.0], [100.0])
    for t in (0.0, 1e5):
        np.testing.assert_allclose(f.at(t, "u"), np.array([2.0, 3.0]) * KNOT, rtol=1e-12)
        np.testing.assert_allclose(f.at(t, "v"), [-2.0 * KNOT], rtol=1e-12)


def test_netcdf_single_record_and_seconds_since_start(tmp_path):
    p = xy_file(tmp_path / "one.nc", times=[12345.0], names=("uo", "vo"))
    f = read_vector_netcdf(p, KEY, "current", START, 1e6, "xy")   # one record: steady
    assert f.steady
    f.prepare("u", [10e3], [0.0])
    np.testing.assert_allclose(f.at(5e5, "u"), lin(AU, 10e3, 0.0, 12345.0))


def other_units(path, ref, speed, scale, times, tunits, calendar=None, names=("u", "v")):
    """The data of the file ``ref`` (m s-1, metres, seconds since the run start) in speed
    units ``speed`` (the same speed is ``scale`` of them), x and y in km and the times
    ``times`` in ``tunits`` (and ``calendar``)."""
    with xr.open_dataset(ref, decode_times=False) as ds:
        ds = ds.load()
    for n in names:
        ds[n] = (ds[n] * scale).assign_attrs(units=speed)
    ds["x"] = (ds["x"] / 1e3).assign_attrs(units="km")
    ds["y"] = (ds["y"] / 1e3).assign_attrs(units="km")
    ds["time"] = ("time", np.asarray(times, float),
                  {"units": tunits, **({"calendar": calendar} if calendar else {})})
    ds.to_netcdf(path)
    return path


# 2004-01-22 00:00 at +08:00 is 2004-01-21 16:00 UTC: the run's t = 0
MS_SINCE_JAN_1 = (20 * 86400.0 + 16 * 3600.0) * 1e3


@pytest.mark.parametrize("kind, names", [("wind", ("u", "v")), ("current", ("uo", "vo"))])
def test_netcdf_udunits_speeds_km_axes_ms_noleap_equal_m_s(tmp_path, kind, names):
    """cm s-1, km/h, m sec-1 and m/sec on x, y in km with times in milliseconds since a
    date of the noleap calendar: the same forcing as m s-1, metres and seconds."""
    t = np.array([-1800.0, 0.0, 3600.0, 7200.0, 9000.0])
    ref_path = xy_file(tmp_path / "ref.nc", times=t, names=names)
    ref = read_vector_netcdf(ref_path, KEY, kind, START, 7200.0, "xy")
    np.testing.assert_array_equal(ref.times, [0.0, 3600.0, 7200.0])
    rng = np.random.default_rng(2)
    px, py = rng.uniform(0, 50e3, 30), rng.uniform(-20e3, 20e3, 30)
    px[:2], py[:2] = [0.0, 50e3], [-20e3, 20e3]        # the grid's corners
    for speed, scale in (("cm s-1", 100.0), ("km/h", 3.6), ("m sec-1", 1.0), ("m/sec", 1.0)):
        p = other_units(tmp_path / "other.nc", ref_path, speed, scale,
                        MS_SINCE_JAN_1 + t * 1e3, "milliseconds since 2004-01-01 00:00:00",
                        "noleap", names)
        f = read_vector_netcdf(p, KEY, kind, START, 7200.0, "xy")
        np.testing.assert_array_equal(f.times, ref.times)
        assert f.extent == ref.extent == (0.0, 50e3, -20e3, 20e3)
        for g in (ref, f):
            g.prepare("u", px, py)
            g.prepare("v", px, py)
        for when in (0.0, 1000.0, 3600.0, 7200.0):
            for c in ("u", "v"):
                np.testing.assert_allclose(f.at(when, c), ref.at(when, c), rtol=1e-12,
                                           atol=1e-14, err_msg=f"{speed} {c}")
        np.testing.assert_allclose(ref.at(1000.0, "u"), lin(AU, px, py, 1000.0), rtol=1e-12)
        p.unlink()


def test_netcdf_plain_time_units_and_old_spellings(tmp_path):
    """Plain times (no "since") in any UDUNITS time unit are since the run start; the
    old spellings keep their meaning: ms-1 is m/s (UDUNITS: per millisecond), hrs."""
    t = np.array([0.0, 3600.0, 7200.0])
    for tunits, scale in (("ms", 1e3), ("milliseconds", 1e3), ("min", 1 / 60),
                          ("hrs", 1 / 3600), ("fortnights", 1 / (14 * 86400.0))):
        f = read_vector_netcdf(xy_file(tmp_path / f"{tunits}.nc", times=t * scale,
                                       tunits=tunits), KEY, "wind", None, 7200.0, "xy")
        np.testing.assert_allclose(f.times, t, rtol=1e-15, err_msg=tunits)
    ref = read_vector_netcdf(xy_file(tmp_path / "ref.nc"), KEY, "wind", None, 7200.0, "xy")
    f = read_vector_netcdf(xy_file(tmp_path / "ms-1.nc", units="ms-1"), KEY, "wind", None,
                           7200.0, "xy")
    for g in (ref, f):
        g.prepare("u", [1e3, 4e4], [2e3, -1e4])
    np.testing.assert_array_equal(f.at(1800.0, "u"), ref.at(1800.0, "u"))
    np.testing.assert_allclose(f.at(1800.0, "u"), lin(AU, np.array([1e3, 4e4]),
                                                      np.array([2e3, -1e4]), 1800.0), rtol=1e-12)


def test_netcdf_noleap_is_mapped_by_date(tmp_path):
    """noleap has no Feb 29: its Feb 28 and Mar 1 of 2004 are a day apart there, two on
    the run's clock, and the field in between is interpolated in real time."""
    days = np.array([0.0, 1.0, 2.0, 3.0])               # Feb 27, 28, Mar 1, 2 (noleap)
    ds = xr.Dataset({"u": (("time", "y", "x"), np.ones((4, 2, 2)) * days[:, None, None],
                           {"units": "m/s"}),
                     "v": (("time", "y", "x"), np.zeros((4, 2, 2)), {"units": "m/s"})},
                    coords={"time": ("time", days, {"units": "days since 2004-02-27",
                                                    "calendar": "noleap"}),
                            "x": ("x", [0.0, 1.0], {"units": "km"}),
                            "y": ("y", [0.0, 1.0], {"units": "km"})})
    p = tmp_path / "noleap.nc"
    ds.to_netcdf(p)
    start = datetime(2004, 2, 27, tzinfo=UTC)
    f = read_vector_netcdf(p, KEY, "wind", start, 4 * 86400.0, "xy")
    np.testing.assert_array_equal(f.times, np.array([0.0, 1.0, 3.0, 4.0]) * 86400.0)
    f.prepare("u", [500.0], [500.0])
    # real 2004-02-29 12:00: three quarters of the way from Feb 28 (1) to Mar 1 (2)
    np.testing.assert_allclose(f.at(2.5 * 86400.0, "u"), [1.75], rtol=1e-12)


def day360_file(path, days, calendar="360_day", ref="2005-01-01"):
    """Daily records (u = the record's number) in ``calendar``."""
    n = len(days)
    ds = xr.Dataset({"u": (("time", "y", "x"), np.arange(n)[:, None, None] * np.ones((n, 2, 2)),
                           {"units": "m/s"}),
                     "v": (("time", "y", "x"), np.zeros((n, 2, 2)), {"units": "m/s"})},
                    coords={"time": ("time", np.asarray(days, float),
                                     {"units": f"days since {ref}", "calendar": calendar}),
                            "x": ("x", [0.0, 1e3], {"units": "m"}),
                            "y": ("y", [0.0, 1e3], {"units": "m"})})
    ds.to_netcdf(path)
    return path


# 360_day days since 2005-01-01 of Feb 25 .. Mar 3: Feb 29 and Feb 30 are records 4 and 5
FEB25_MAR3 = np.arange(54.0, 63.0)


def test_netcdf_360_day_records_needed_exist(tmp_path):
    """The records a run needs on real dates are accepted, mapped by date; the file's
    Feb 29 and Feb 30 (2005 is a common year) are left out with the others not needed."""
    p = day360_file(tmp_path / "d360.nc", FEB25_MAR3)
    f = read_vector_netcdf(p, KEY, "wind", datetime(2005, 3, 1, 6, tzinfo=UTC), 1.5 * 86400.0,
                           "xy")
    np.testing.assert_array_equal(f.times, np.array([-0.25, 0.75, 1.75]) * 86400.0)
    f.prepare("u", [10.0], [20.0])
    np.testing.assert_allclose(f.at(0.0, "u"), [6.25], rtol=1e-12)  # Mar 1 06:00: record 6
    f = read_vector_netcdf(p, KEY, "wind", datetime(2005, 2, 25, tzinfo=UTC), 3 * 86400.0,
                           "xy")
    np.testing.assert_array_equal(f.times, np.arange(4) * 86400.0)


@pytest.mark.parametrize("start, duration, days, calendar, record, date", [
    # the run crosses the end of February: records 4, 5 (Feb 29, 30) lie between those it needs
    (datetime(2005, 2, 28, tzinfo=UTC), 86400.0, FEB25_MAR3, "360_day", 4, "2005-02-29"),
    (datetime(2005, 2, 28, 8, tzinfo=CST), 3600.0, FEB25_MAR3, "360_day", 4, "2005-02-29"),
    # the file stops at Feb 30: the first record after Feb 28 is needed to cover the end
    (datetime(2005, 2, 27, tzinfo=UTC), 1.5 * 86400.0, FEB25_MAR3[:6], "360_day", 4,
     "2005-02-29"),
    # all_leap has Feb 29 every year, 2005 not
    (datetime(2005, 2, 28, 12, tzinfo=UTC), 43200.0, np.arange(57.0, 61.0), "all_leap", 2,
     "2005-02-29"),
])
def test_netcdf_needed_date_missing_from_the_real_calendar(tmp_path, start, duration, days,
                                                           calendar, record, date):
    p = day360_file(tmp_path / "cal.nc", days, calendar)
    msg = expect_error(lambda: read_vector_netcdf(p, KEY, "wind", start, duration, "xy"), p,
                       match=f"time record {record} is {date}T00:00:00 ({calendar}), not a "
                             "date of the run's (real, proleptic Gregorian) calendar")
    assert "allowed: real dates for the records from the last at or before the run" in msg


def test_netcdf_calendars_refused_and_julian(tmp_path):
    for calendar in ("martian", "none"):
        p = day360_file(tmp_path / f"{calendar}.nc", [0.0, 1.0], calendar)
        expect_error(lambda: read_vector_netcdf(p, KEY, "wind", START, 3600.0, "xy"), p,
                     match=f"calendar '{calendar}'; allowed: standard, gregorian, "
                           "proleptic_gregorian (real time), or julian, noleap/365_day")
    # julian has a 1900-02-29, the real calendar not; its 1900-03-01 is the real
    # 1900-03-01 (by date, not the 13 days later its elapsed time would give)
    p = day360_file(tmp_path / "julian.nc", [58.0, 59.0, 60.0, 61.0], "julian", "1900-01-01")
    f = read_vector_netcdf(p, KEY, "wind", datetime(1900, 3, 1, tzinfo=UTC), 86400.0, "xy")
    np.testing.assert_array_equal(f.times, [0.0, 86400.0])
    expect_error(lambda: read_vector_netcdf(p, KEY, "wind", datetime(1900, 2, 28, tzinfo=UTC),
                                            86400.0, "xy"), p,
                 match="time record 1 is 1900-02-29T00:00:00 (julian)")


def bad_netcdf(tmp_path, case):
    p = tmp_path / f"{case}.nc"
    if case == "not netcdf":
        p.write_text("this is not a NetCDF file\n")
    elif case == "no v":
        xy_file(p, names=("u", "speed"))
    elif case == "units":
        xy_file(p, units="m s-2")            # an acceleration, not a speed
    elif case == "units unknown":
        xy_file(p, units="metres per sekond")
    elif case == "no units":
        xy_file(p)
        with xr.open_dataset(p) as ds:
            ds = ds.load()
        del ds["v"].attrs["units"]
        p.unlink()
        ds.to_netcdf(p)
    elif case == "xy units":
        xy_file(p, xy_units="km2")           # an area, not a length
    elif case == "short":
        xy_file(p, times=[0.0, 3000.0])
    elif case == "late":
        xy_file(p, times=[60.0, 3600.0, 7200.0])
    elif case == "decreasing":
        xy_file(p, times=[0.0, 7200.0, 3600.0])
    elif case == "duplicate":
        xy_file(p, times=[0.0, 0.0, 7200.0])
    elif case == "time units":
        xy_file(p, tunits="metres")          # a length, not a time
    elif case == "time unknown":
        xy_file(p, tunits="jiffies of bananas")
    elif case == "time months":
        xy_file(p, tunits="months since 2004-01-01")
    elif case == "time far":
        xy_file(p, times=[0.0, 1.0, 1e12], tunits="days since 2004-01-01")
    elif case == "x not monotonic":
        xy_file(p, x=[0.0, 1e4, 5e3, 3e4, 4e4, 5e4])
    elif case == "extra dim":
        xy_file(p, w=(("level", "time", "y", "x"), np.zeros((2, 3, 5, 6))))
        with xr.open_dataset(p) as ds:
            ds = ds.load()
        ds["u"] = ds["w"].copy().assign_attrs(units="m/s")
        p.unlink()
        ds.to_netcdf(p)
    elif case == "lonlat file":
        ds = xr.Dataset({"u": (("lat", "lon"), np.zeros((2, 2)), {"units": "m/s"}),
                         "v": (("lat", "lon"), np.zeros((2, 2)), {"units": "m/s"})},
                        coords={"lat": ("lat", [0.0, 1.0], {"units": "degrees_north"}),
                                "lon": ("lon", [0.0, 1.0], {"units": "degrees_east"})})
        ds.to_netcdf(p)
    return p


BAD_NC = {
    "not netcdf": "cannot read as NetCDF",
    "no v": "no northward wind variable",
    "units": "units 'm s-2'; allowed: any UDUNITS speed (m/s",
    "units unknown": "'metres per sekond'; allowed: any UDUNITS speed",
    "no units": "no units attribute",
    "xy units": "units 'km2'; allowed: any UDUNITS length (m, km",
    "short": "do not cover the run",
    "late": "do not cover the run",
    "decreasing": "not increasing",
    "duplicate": "duplicate time",
    "time units": "units 'metres'; allowed: seconds since the run start or CF",
    "time unknown": "'jiffies of bananas'",
    "time months": "not months or years",
    "time far": "time[2] = 1e+12 days; allowed: times within 100000 years",
    "x not monotonic": "not strictly monotonic",
    "extra dim": "'level' of length 2",
    "lonlat file": "longitude/latitude",
}


@pytest.mark.parametrize("case", sorted(BAD_NC))
def test_netcdf_bad(tmp_path, case):
    p = bad_netcdf(tmp_path, case)
    expect_error(lambda: read_vector_netcdf(p, KEY, "wind", None, 7200.0, "xy"), p,
                 match=BAD_NC[case])


def test_netcdf_missing_wrong_kind_and_no_start(tmp_path):
    p = tmp_path / "absent.nc"
    expect_error(lambda: read_vector_netcdf(p, KEY, "wind", None, 1.0, "xy"), p,
                 match="not found")
    p = xy_file(tmp_path / "xy.nc")
    expect_error(lambda: read_vector_netcdf(p, KEY, "wind", None, 1.0, "lonlat"), p,
                 match="x/y in metres")
    p = xy_file(tmp_path / "cf.nc", tunits="hours since 2004-01-22")
    expect_error(lambda: read_vector_netcdf(p, KEY, "wind", None, 1.0, "xy"), p,
                 match="no calendar start")


def test_netcdf_points_outside_and_nan(tmp_path):
    p = xy_file(tmp_path / "wind.nc")
    f = read_vector_netcdf(p, KEY, "wind", None, 7200.0, "xy")
    f.prepare("u", [50e3 * (1 + 1e-12)], [0.0])          # within the tolerance
    msg = expect_error(lambda: f.prepare("u", [1e3, 51e3], [0.0, 0.0]), p,
                       match="point 1 at (x=51000 m")
    assert "x [0, 50000] m" in msg
    with xr.open_dataset(p) as ds:
        ds = ds.load()
    ds["v"][2, 4, 5] = np.nan        # the last record, top-right corner
    ds["u"][0, 0, 0] = np.inf
    q = tmp_path / "nan.nc"
    ds.to_netcdf(q)
    f = read_vector_netcdf(q, KEY, "wind", START, 3600.0, "xy")   # last record not needed
    f.prepare("v", [49e3], [19e3])
    f = read_vector_netcdf(q, KEY, "wind", START, 7200.0, "xy")
    f.prepare("u", [49e3], [19e3])                       # far from the inf
    msg = expect_error(lambda: f.prepare("v", [1e3, 49e3], [0.0, 19e3]), q,
                       match="variable 'v' = nan")
    assert "2004-01-22T02:00:00+08:00" in msg and "x=50000 m, y=20000 m" in msg
    expect_error(lambda: f.prepare("u", [5e3], [-19e3]), q, match="variable 'u' = inf")


@pytest.mark.parametrize("kind, limit", [("wind", 100.0), ("current", 10.0)])
def test_netcdf_speeds_beyond_the_keys_range_are_refused(tmp_path, kind, limit):
    """A wind of 1e300 m/s (a fill value without _FillValue, say) ran into a non-finite
    state, exit 3; the speeds a file may give are wind.speed's and current.speed's."""
    with xr.open_dataset(xy_file(tmp_path / "w.nc")) as ds:
        ds = ds.load()
    ds["u"][1, 2, 3] = limit                        # allowed: the limit itself
    ds["v"][1, 2, 3] = -limit * (1 + 1e-9)          # not: just beyond it
    q = tmp_path / "fast.nc"
    ds.to_netcdf(q)
    f = read_vector_netcdf(q, KEY, kind, None, 7200.0, "xy")
    f.prepare("u", [30e3], [0.0])
    msg = expect_error(lambda: f.prepare("v", [1e3, 30e3], [0.0, 0.0]), q,
                       match=f"variable 'v' = {-limit:g} m/s at time 3600 s")
    assert f"allowed: finite values within +-{limit:g} m/s" in msg


# --------------------------------------------------------------------------- NetCDF ice

AH = (1.0, 1e-5, 2e-5)
AC = (0.5, 2e-6, -3e-6)


def ice_file(path, h=None, c=None, hunits="cm", cunits="%", time=False, lonlat=False):
    """sithick/siconc: SIMIP's thickness of the ice-covered part, read as it is."""
    x = np.linspace(0.0, 40e3, 5)
    y = np.linspace(0.0, 30e3, 4)
    Y, X = np.meshgrid(y, x, indexing="ij")
    h = (AH[0] + AH[1] * X + AH[2] * Y) * 100.0 if h is None else h
    c = (AC[0] + AC[1] * X + AC[2] * Y) * 100.0 if c is None else c
    dims = ("lat", "lon") if lonlat else ("y", "x")
    hv, cv = (dims, h, {"units": hunits}), (dims, c, {"units": cunits})
    if time:
        hv = (("time",) + dims, h[None], {"units": hunits})
        cv = (("time",) + dims, c[None], {"units": cunits})
    if lonlat:
        coords = {"lon": ("lon", x / 1e4, {"units": "degrees_east"}),
                  "lat": ("lat", y[::-1] / 1e4, {"units": "degrees_north"})}
        hv, cv = (hv[0], hv[1][..., ::-1, :], hv[2]), (cv[0], cv[1][..., ::-1, :], cv[2])
    else:
        coords = {"x": ("x", x, {"units": "m"}), "y": ("y", y, {"units": "m"})}
    ds = xr.Dataset({"sithick": hv, "siconc": cv}, coords=coords)
    if time:
        ds = ds.assign_coords(time=("time", [0.0], {"units": "days since 2000-01-01"}))
    ds.to_netcdf(path)
    return path


def test_ice_xy_linear_in_cm_and_percent(tmp_path):
    p = ice_file(tmp_path / "ice.nc", time=True)
    px = np.array([[0.0, 12e3], [40e3, 33.3e3]])
    py = np.array([[0.0, 7e3], [30e3, 21e3]])
    h, c = read_ice_netcdf(p, "ice.file", "xy", px, py)
    assert h.shape == c.shape == (2, 2)
    np.testing.assert_allclose(h, AH[0] + AH[1] * px + AH[2] * py, rtol=1e-12)
    np.testing.assert_allclose(c, AC[0] + AC[1] * px + AC[2] * py, rtol=1e-12)


def test_ice_thickness_in_any_udunits_length(tmp_path):
    Y, X = np.meshgrid(np.linspace(0.0, 30e3, 4), np.linspace(0.0, 40e3, 5), indexing="ij")
    metres = AH[0] + AH[1] * X + AH[2] * Y
    px, py = np.array([0.0, 12e3, 40e3]), np.array([0.0, 7e3, 30e3])
    # "M": the old spellings match in any case (UDUNITS would not read it)
    for unit, scale in (("mm", 1e3), ("km", 1e-3), ("inch", 1 / 0.0254), ("M", 1.0)):
        p = ice_file(tmp_path / f"{unit}.nc", h=metres * scale, hunits=unit)
        h, _ = read_ice_netcdf(p, "ice.file", "xy", px, py)
        np.testing.assert_allclose(h, AH[0] + AH[1] * px + AH[2] * py, rtol=1e-12,
                                   err_msg=unit)


def test_ice_lonlat_fraction_and_nan_corners(tmp_path):
    h = np.arange(20.0).reshape(4, 5)          # rows are y = 0, 1e4, 2e4, 3e4
    c = np.full((4, 5), 0.8)
    h[0, 1] = np.nan                           # corners of (0.5, 0.5): 0, nan, 5, 6
    c[0, 0] = c[0, 1] = c[1, 0] = np.nan
    c[3, 4] = 1.0 + 1e-9                       # tiny excess is clipped
    p = ice_file(tmp_path / "ice.nc", h=h, c=c, hunits="m", cunits="1", lonlat=True)
    hh, cc = read_ice_netcdf(p, "ice.file", "lonlat", [0.5, 2.0, 4.0], [0.5, 1.0, 3.0])
    np.testing.assert_allclose(hh, [(0 + 5 + 6) / 3, 7.0, 19.0])
    np.testing.assert_allclose(cc, [0.8, 0.8, 1.0])
    assert cc.max() <= 1.0


def test_ice_bad(tmp_path):
    key = "ice.file"
    p = ice_file(tmp_path / "ok.nc")
    expect_error(lambda: read_ice_netcdf(p, key, "xy", [41e3], [0.0]), p, key, "outside")
    expect_error(lambda: read_ice_netcdf(p, key, "lonlat", [0.0], [0.0]), p, key,
                 "x/y in metres")
    h = np.ones((4, 5))
    h[0, :2] = h[1, :2] = np.nan
    p = ice_file(tmp_path / "nan.nc", h=h, hunits="m")
    expect_error(lambda: read_ice_netcdf(p, key, "xy", [5e3], [5e3]), p, key,
                 "no finite value around point 0")
    p = ice_file(tmp_path / "neg.nc", h=-np.ones((4, 5)), hunits="m")
    expect_error(lambda: read_ice_netcdf(p, key, "xy", [5e3], [5e3]), p, key,
                 "allowed: thickness in [0, 100] m")
    # an absurd thickness overflowed the particle mass sum into a NumPy warning and a
    # non-finite run (exit 3); it is a bad input (issue 18, fault 7)
    p = ice_file(tmp_path / "huge.nc", h=np.full((4, 5), 1e300), hunits="m")
    expect_error(lambda: read_ice_netcdf(p, key, "xy", [5e3], [5e3]), p, key,
                 "'sithick' = 1e+300 m at point 0")
    p = ice_file(tmp_path / "thick.nc", h=np.full((4, 5), 100.0), hunits="m")
    assert read_ice_netcdf(p, key, "xy", [5e3], [5e3])[0][0] == 100.0
    p = ice_file(tmp_path / "conc.nc", c=np.full((4, 5), 1.5), cunits="1")
    expect_error(lambda: read_ice_netcdf(p, key, "xy", [5e3], [5e3]), p, key, "[0, 1]")
    p = ice_file(tmp_path / "units.nc", hunits="kg m-2")       # a mass per area
    expect_error(lambda: read_ice_netcdf(p, key, "xy", [5e3], [5e3]), p, key,
                 "units 'kg m-2'; allowed: any UDUNITS length")
    p = ice_file(tmp_path / "cunits.nc", cunits="kg")
    expect_error(lambda: read_ice_netcdf(p, key, "xy", [5e3], [5e3]), p, key,
                 "units 'kg'; allowed: '1' or ''")
    p = tmp_path / "two.nc"
    xr.Dataset({"sithick": (("time", "y", "x"), np.ones((2, 2, 2)), {"units": "m"}),
                "siconc": (("time", "y", "x"), np.ones((2, 2, 2)), {"units": "1"})},
               coords={"time": ("time", [0.0, 1.0], {"units": "days since 2000-01-01"}),
                       "x": ("x", [0.0, 1.0], {"units": "m"}),
                       "y": ("y", [0.0, 1.0], {"units": "m"})}).to_netcdf(p)
    expect_error(lambda: read_ice_netcdf(p, key, "xy", [0.5], [0.5]), p, key, "2 time")
    p = tmp_path / "noconc.nc"
    xr.Dataset({"hi": (("y", "x"), np.ones((2, 2)), {"units": "m"})},
               coords={"x": ("x", [0.0, 1.0], {"units": "m"}),
                       "y": ("y", [0.0, 1.0], {"units": "m"})}).to_netcdf(p)
    expect_error(lambda: read_ice_netcdf(p, key, "xy", [0.5], [0.5]), p, key,
                 "no ice concentration variable")
    p = tmp_path / "absent.nc"
    expect_error(lambda: read_ice_netcdf(p, key, "xy", [0.5], [0.5]), p, key, "not found")


# --------------------------------------------------------------------------- bathymetry

def test_bathymetry_depth_in_any_udunits_length(tmp_path):
    lon, lat = np.array([120.0, 120.5, 121.0]), np.array([38.0, 38.5])
    metres = np.array([[10.0, 20.0, 35.0], [-1.0, 50.0, 12.5]])      # (lat, lon)

    def bathymetry(name, depth, units):
        ds = xr.Dataset({"depth": (("lat", "lon"), depth, {"units": units})},
                        coords={"lon": ("lon", lon), "lat": ("lat", lat)})
        ds.to_netcdf(tmp_path / name)
        return str(tmp_path / name)

    for unit, scale in (("m", 1.0), ("km", 1e-3), ("ft", 1 / 0.3048)):
        got_lon, got_lat, depth = read_bathymetry(bathymetry(f"{unit}.nc", metres * scale,
                                                             unit))
        np.testing.assert_array_equal(got_lon, lon)
        np.testing.assert_array_equal(got_lat, lat)
        np.testing.assert_allclose(depth, metres.T, rtol=1e-12, err_msg=unit)
    p = bathymetry("pa.nc", metres, "Pa")
    with pytest.raises(ConfigError) as info:
        read_bathymetry(p)
    assert str(info.value) == (f"{p} (ocean.bathymetry): variable 'depth' has units 'Pa'; "
                               "allowed: any UDUNITS length (m, km, fathoms, ...)")
