"""tools/make_hindcast_inputs.py writes the layouts it claims (ERA5 from the new CDS,
float32 and int16 packed; CMEMS daily currents with NaN land), its values are the
analytic pattern turned to eastward/northward by the projection's own geometry, and
cases/arctic_hindcast.toml runs from its files (at 200 km, a day; slow layer)."""
import datetime as dt
import importlib.util
import os
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

from conftest import FIXED_SOLVE_ARGS, ROOT

spec = importlib.util.spec_from_file_location("make_hindcast_inputs",
                                              ROOT / "tools" / "make_hindcast_inputs.py")
tool = importlib.util.module_from_spec(spec)
spec.loader.exec_module(tool)

CASE = ROOT / "cases" / "arctic_hindcast.toml"
START = dt.datetime(2024, 4, 1, tzinfo=dt.timezone.utc)
RES, LAT_MIN = 2.0, 46.0


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Both variants for 1 day: 25 hourly winds, 2 daily currents, on a 2-degree grid."""
    out = tmp_path_factory.mktemp("hindcast")
    common = ["--days", "1", "--res", str(RES), "--current-res", str(RES),
              "--lat-min", str(LAT_MIN)]
    tool.main(["--out", str(out / "float"), *common])
    tool.main(["--out", str(out / "packed"), *common, "--packed", "--only", "wind"])
    return out


def _raw(path):
    return xr.open_dataset(path, decode_times=False, mask_and_scale=False)


def test_era5_layout_is_the_new_cds(files):
    ds = _raw(files / "float" / tool.ERA5_NAME)
    for name in ("u10", "v10"):
        var = ds[name]
        assert var.dims == ("valid_time", "latitude", "longitude")
        assert var.dtype == np.float32 and np.isnan(var.attrs["_FillValue"])
        assert var.attrs["units"] == "m s**-1"
        assert var.encoding["coordinates"] == "number valid_time latitude longitude expver"
    assert ds.u10.attrs["long_name"] == "10 metre U wind component"
    assert ds.u10.attrs["GRIB_paramId"] == 165 and ds.v10.attrs["GRIB_paramId"] == 166
    t = ds.valid_time
    assert t.dtype == np.int64
    assert t.attrs["units"] == "seconds since 1970-01-01"
    assert t.attrs["calendar"] == "proleptic_gregorian"
    epoch = dt.datetime(1970, 1, 1, tzinfo=dt.timezone.utc)
    assert t.values[0] == (START - epoch).total_seconds()
    assert np.all(np.diff(t.values) == 3600) and t.size == 25           # hourly, both ends
    lat, lon = ds.latitude.values, ds.longitude.values
    assert lat.dtype == lon.dtype == np.float64
    assert lat[0] == 90.0 and lat[-1] == LAT_MIN and np.all(np.diff(lat) == -RES)
    assert ds.latitude.attrs["stored_direction"] == "decreasing"
    assert lon[0] == 0.0 and lon[-1] == 360.0 - RES and np.all(np.diff(lon) == RES)
    assert ds.number.dims == () and ds.number.dtype == np.int64 and int(ds.number) == 0
    assert ds.number.attrs["standard_name"] == "realization"
    assert ds.expver.dims == ("valid_time",) and set(ds.expver.values) == {"0001"}


def test_era5_packed_is_int16_within_half_a_step_of_the_float_file(files):
    raw = _raw(files / "packed" / tool.ERA5_NAME)
    ref = xr.open_dataset(files / "float" / tool.ERA5_NAME)
    dec = xr.open_dataset(files / "packed" / tool.ERA5_NAME)
    for name in ("u10", "v10"):
        var = raw[name]
        assert var.dtype == np.int16
        assert var.attrs["_FillValue"] == var.attrs["missing_value"] == -32767
        scale, offset = var.attrs["scale_factor"], var.attrs["add_offset"]
        # the offset at mid-range, the range over 2^16 - 4 steps (clear of the fill)
        values = ref[name].values
        assert scale == pytest.approx((values.max() - values.min()) / 65532, rel=1e-6)
        assert offset == pytest.approx(0.5 * (values.max() + values.min()), rel=1e-6)
        assert int(np.abs(var.values).max()) == 32766      # the range used, the fill clear
        # half a packing step, plus float32's rounding of the reference (< 2e-6 at 20 m/s)
        assert np.abs(dec[name].values - values).max() <= 0.5 * scale + 1e-5


def test_winds_are_the_plane_pattern_turned_to_east_and_north(files):
    """The file's eastward/northward components, set against the pattern's plane
    components projected on east and north found by differencing pyproj's EPSG:3413
    (not the tool's own angle)."""
    ds = xr.open_dataset(files / "float" / tool.ERA5_NAME)
    from pyproj import Transformer
    fwd = Transformer.from_crs("EPSG:4326", "EPSG:3413", always_xy=True)
    LON, LAT = np.meshgrid(ds.longitude.values, ds.latitude.values)
    keep = LAT < 89.0                  # (east is undefined at the pole itself)
    X, Y = fwd.transform(LON, LAT)
    d = 1e-4

    def unit(dlon, dlat):
        x1, y1 = fwd.transform(LON + dlon, LAT + dlat)
        x0, y0 = fwd.transform(LON - dlon, LAT - dlat)
        n = np.hypot(x1 - x0, y1 - y0)
        with np.errstate(invalid="ignore"):          # 0 / 0 at the pole, left out
            return (x1 - x0) / n, (y1 - y0) / n

    ex, ey = unit(d, 0.0)
    nx, ny = unit(0.0, d)
    for k in (0, 7, 24):
        u, v = tool.plane_wind(X, Y, 3600.0 * k)
        east, north = u * ex + v * ey, u * nx + v * ny
        assert np.abs(ds.u10.values[k] - east)[keep].max() < 1e-4
        assert np.abs(ds.v10.values[k] - north)[keep].max() < 1e-4
    speed = np.hypot(ds.u10.values, ds.v10.values)
    assert 10.0 < speed.max() < 30.0            # a storm, not a hurricane


def test_cmems_layout_daily_with_nan_land(files):
    ds = _raw(files / "float" / tool.CMEMS_NAME)
    from global_land_mask import globe
    for name, std in (("uo", "eastward_sea_water_velocity"),
                      ("vo", "northward_sea_water_velocity")):
        var = ds[name]
        assert var.dims == ("time", "depth", "latitude", "longitude")
        assert var.dtype == np.float32 and var.attrs["units"] == "m s-1"
        assert var.attrs["standard_name"] == std
    assert ds.depth.size == 1 and ds.depth.attrs["positive"] == "down"
    t = ds.time
    assert t.attrs["units"] == "hours since 1950-01-01"
    hours = (START - dt.datetime(1950, 1, 1, tzinfo=dt.timezone.utc)).total_seconds() / 3600
    np.testing.assert_array_equal(t.values, [hours, hours + 24])
    lat, lon = ds.latitude.values, ds.longitude.values
    assert lat.ndim == lon.ndim == 1 and np.all(np.diff(lat) > 0) and np.all(np.diff(lon) > 0)
    assert lat[0] == LAT_MIN and lat[-1] == 90.0 and lon[0] == -180.0
    assert lon[-1] == 180.0 - RES
    LON, LAT = np.meshgrid(lon.astype(float), lat.astype(float))
    land = globe.is_land(LAT, LON)
    assert 0.2 < land.mean() < 0.6
    for name in ("uo", "vo"):
        values = ds[name].values[:, 0]
        assert np.isnan(values[:, land]).all() and np.isfinite(values[:, ~land]).all()
    speed = np.hypot(ds.uo.values, ds.vo.values)
    assert 0.05 < np.nanmax(speed) < 0.2


@pytest.fixture(scope="module")
def fine(tmp_path_factory):
    """Six hours of winds and a day of currents on a 0.5-degree grid."""
    out = tmp_path_factory.mktemp("fine")
    tool.main(["--out", str(out), "--days", "0.25", "--res", "0.5", "--current-res", "0.5",
               "--lat-min", str(LAT_MIN)])
    return out


def _read_on_the_plane(path, kind, points, t, water=None):
    """The package's reader of wind.file / current.file, on Arctic-plane points."""
    from taichi_ice.forcing.gridded import read_vector_netcdf
    data = read_vector_netcdf(path, f"{kind}.file", kind, START, 6 * 3600.0, "xy",
                              crs="EPSG:3413", fill_distance=2.0, cell=100e3)
    try:
        for c in ("u", "v"):
            data.prepare(c, *points, water=water)
        return data.at(t, "u"), data.at(t, "v")
    finally:
        data.close()


def test_the_files_reach_the_arctic_plane_as_the_pattern(fine):
    from taichi_ice.domain.arctic import land_mask, lonlat
    """Read by the package's own reader onto the Arctic domain's plane (EPSG:3413, whose
    x axis turns with longitude), the ERA5-layout winds and the CMEMS-layout currents are
    the pattern's plane components to the interpolation error of the 0.5-degree grid;
    the currents at open-ocean points away from the coast (the NaN land filled)."""
    x = np.linspace(-3.1e6, 3.1e6, 32)
    X, Y = np.meshgrid(x, x, indexing="ij")
    t = 3 * 3600.0                                    # a record's time: space error only
    u, v = _read_on_the_plane(fine / tool.ERA5_NAME, "wind", (X, Y), t)
    ur, vr = tool.plane_wind(X, Y, t)
    err = np.hypot(u - ur, v - vr)
    # (measured: 7e-4 of the RMS wind, 0.014 m/s at most, against winds up to 11 m/s)
    assert np.sqrt(np.mean(err ** 2)) < 0.003 * np.sqrt(np.mean(ur ** 2 + vr ** 2))
    assert err.max() < 0.05
    lon, lat = lonlat(X, Y)
    near = np.zeros(X.shape, bool)                  # any land within ~100 km
    for dx in (-1e5, 0.0, 1e5):
        for dy in (-1e5, 0.0, 1e5):
            near |= land_mask(*lonlat(X + dx, Y + dy)).astype(bool)
    water = land_mask(lon, lat) == 0
    u, v = _read_on_the_plane(fine / tool.CMEMS_NAME, "current", (X, Y), 0.0, water=water)
    ur, vr = tool.plane_current(X, Y, 0.0)
    open_sea = water & ~near
    assert open_sea.sum() > 250
    err = np.hypot(u - ur, v - vr)[open_sea]
    assert err.max() < 0.001            # m/s, against up to 0.08 (measured: 6e-4)
    assert np.isfinite(u[water]).all() and np.isfinite(v[water]).all()


def cli(*args, cwd):
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "taichi_ice", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)


def test_missing_file_names_the_tool(tmp_path):
    wind = tmp_path / "none.nc"
    proc = cli("run", str(CASE), "--out", str(tmp_path / "out"), "--set",
               f"wind.file={str(wind)!r}", cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "wind.file" in lines[0] and "file not found" in lines[0]
    assert "tools/make_hindcast_inputs.py" in lines[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_case_runs_from_the_files(files, tmp_path):
    """(Slow: 40 s here, most of it the model's kernels compiling; the default layer has
    the files read onto the plane above.)  A day of the hindcast at 200 km from the
    2-degree files: it runs, and the ice
    moves under the files' wind and current, at a free-drift-like speed."""
    out = tmp_path / "run"
    args = ["run", str(CASE), "--out", str(out), "--set", "grid.dx=200000.0",
            "--set", "particles.per_cell=2", "--set", "time.duration=86400.0",
            "--set", "time.dt=3600.0", "--set", "output.pictures=false",
            "--set", f"wind.file={str(files / 'float' / tool.ERA5_NAME)!r}",
            "--set", f"current.file={str(files / 'float' / tool.CMEMS_NAME)!r}",
            *FIXED_SOLVE_ARGS]
    proc = cli(*args, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    with xr.open_dataset(out / "fields.nc") as ds:
        u, v = ds["u"].values[-1], ds["v"].values[-1]
        speed = np.hypot(u, v)
        assert np.isfinite(speed[np.isfinite(u)]).all()
        assert 0.01 < np.nanmax(speed) < 1.0
