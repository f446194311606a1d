"""Gridded wind and current on every domain, from the grids producers publish (issue 33).

The files are written here in the exact layouts of ERA5 (``valid_time``, ``latitude``
descending 90 .. -90, ``longitude`` 0 .. 359.x; float32 or int16 packed with scale_factor
and add_offset), of CMEMS (``uo``/``vo`` with a depth of length 1, ``hours since
1950-01-01``, NaN over land), of a 2-D curvilinear grid and of a projected grid with a CF
grid_mapping.  References are independent of the reader: the EPSG:3413 plane's local east
from the polar-stereographic formula (it is at lon + 45 degrees from the x axis), and
analytic fields evaluated at the faces' own longitudes and latitudes.
"""
import math

import numpy as np
import pytest
import xarray as xr

from taichi_ice.config import ConfigError
from taichi_ice.forcing.gridded import read_vector_netcdf

KEY = "wind.file"
ARCTIC_CRS = "EPSG:3413"
LON_CENTRAL = -45.0          # EPSG:3413's central meridian: the plane's -y axis


def era5(path, u, v, step=2.5, packed=False, west=0.0, hours=(0, 1, 2)):
    """An ERA5-layout global file: u, v functions of (lon, lat) in degrees (float32)."""
    lat = np.arange(90.0, -90.0 - 1e-9, -step)                  # descending, as ERA5
    lon = west + np.arange(0.0, 360.0 - 1e-9, step)             # 0 .. 357.5 or -180 ..
    LAT, LON = np.meshgrid(lat, lon, indexing="ij")
    t = np.asarray(hours, np.int64) * 3600 + 1_104_537_600       # 2005-01-01 on
    data = {}
    for name, f, long in (("u10", u, "10 metre U wind component"),
                          ("v10", v, "10 metre V wind component")):
        arr = np.broadcast_to(f(LON, LAT), LAT.shape).astype(np.float32)
        data[name] = (("valid_time", "latitude", "longitude"),
                      np.repeat(arr[None], len(hours), axis=0),
                      {"units": "m s**-1", "long_name": long})
    ds = xr.Dataset(data, coords={
        "valid_time": ("valid_time", t, {"units": "seconds since 1970-01-01",
                                         "calendar": "proleptic_gregorian",
                                         "standard_name": "time"}),
        "latitude": ("latitude", lat, {"units": "degrees_north", "standard_name": "latitude"}),
        "longitude": ("longitude", lon, {"units": "degrees_east",
                                         "standard_name": "longitude"}),
        "number": ((), 0), "expver": ("valid_time", ["0001"] * len(hours))})
    enc = {}
    if packed:                                    # as ERA5's int16 files
        for name in ("u10", "v10"):
            lo, hi = float(ds[name].min()), float(ds[name].max())
            scale = max(hi - lo, 1e-3) / 65000.0
            enc[name] = {"dtype": "int16", "scale_factor": scale,
                         "add_offset": 0.5 * (hi + lo), "_FillValue": np.int16(-32767)}
    ds.to_netcdf(path, encoding=enc)
    return path


START_2005 = __import__("datetime").datetime(2005, 1, 1, tzinfo=__import__(
    "datetime").timezone.utc)


def east_angle(lon):
    """Direction of the local east on the EPSG:3413 plane, radians from its x axis
    (polar stereographic: x = rho sin(lon - lon0), y = -rho cos(lon - lon0), so
    d(x, y)/d(lon) points at lon - lon0)."""
    return np.radians(np.asarray(lon) - LON_CENTRAL)


def arctic_points(lons, lat=75.0):
    from pyproj import Transformer
    tr = Transformer.from_crs("EPSG:4326", ARCTIC_CRS, always_xy=True)
    return tr.transform(np.asarray(lons, float), np.full(len(lons), lat))


def plane_wind(f, X, Y, **kw):
    f.prepare("u", X, Y, "u", **kw)
    f.prepare("v", X, Y, "v", **kw)
    return f.at(1800.0, "u"), f.at(1800.0, "v")


LONS = [-135.0, -45.0, 45.0, 135.0]


@pytest.mark.parametrize("packed", [False, True])
def test_arctic_eastward_era5_wind_points_along_the_local_east(tmp_path, packed):
    """A uniform 10 m/s eastward wind in a global ERA5 file, on the Arctic's plane, points
    along the local east at -135, -45, 45 and 135 degrees, with its speed."""
    p = era5(tmp_path / "era5.nc", lambda lo, la: 10.0 + 0 * lo, lambda lo, la: 0 * lo,
             packed=packed)
    f = read_vector_netcdf(p, KEY, "wind", START_2005, 7200.0, "xy", crs=ARCTIC_CRS)
    X, Y = arctic_points(LONS)
    u, v = plane_wind(f, X, Y)
    got = np.arctan2(v, u)
    off = np.degrees(np.angle(np.exp(1j * (got - east_angle(LONS)))))
    np.testing.assert_allclose(off, 0.0, atol=0.01)
    np.testing.assert_allclose(np.hypot(u, v), 10.0, rtol=1e-3)


def arctic_xy_file(path, lon_fn_u, lon_fn_v, dx=100e3):
    """A file on the model's own EPSG:3413 grid with its CF grid_mapping: x/y components
    of the eastward/northward wind (lon_fn_u, lon_fn_v of lon, lat)."""
    from pyproj import CRS, Transformer
    x = np.arange(-3.3e6, 3.3e6 + 1, dx)
    y = np.arange(-3.3e6, 3.3e6 + 1, dx)
    Y, X = np.meshgrid(y, x, indexing="ij")
    lon, lat = Transformer.from_crs(ARCTIC_CRS, "EPSG:4326", always_xy=True).transform(X, Y)
    e, n = lon_fn_u(lon, lat), lon_fn_v(lon, lat)
    a = east_angle(lon)                          # east's direction from the x axis
    ux = e * np.cos(a) - n * np.sin(a)
    uy = e * np.sin(a) + n * np.cos(a)
    gm = CRS(ARCTIC_CRS).to_cf()
    ds = xr.Dataset({"u": (("y", "x"), ux, {"units": "m/s", "standard_name": "x_wind",
                                           "grid_mapping": "crs"}),
                     "v": (("y", "x"), uy, {"units": "m/s", "standard_name": "y_wind",
                                           "grid_mapping": "crs"}),
                     "crs": ((), 0, gm)},
                    coords={"x": ("x", x, {"units": "m",
                                           "standard_name": "projection_x_coordinate"}),
                            "y": ("y", y, {"units": "m",
                                           "standard_name": "projection_y_coordinate"})})
    ds.to_netcdf(path)
    return path


def test_arctic_own_grid_file_with_grid_mapping_equals_the_era5_file(tmp_path):
    """The same wind (10 m/s east + a gentle north wind varying with longitude) as an
    ERA5 global file and as x/y components on the model's EPSG:3413 grid: the same wind
    on the faces to interpolation error."""
    def fu(lo, la):
        return 10.0 + 0 * lo

    def fv(lo, la):
        return 2.0 * np.cos(np.radians(la))
    era = era5(tmp_path / "era5.nc", fu, fv, step=0.5)
    own = arctic_xy_file(tmp_path / "own.nc", fu, fv, dx=50e3)
    X, Y = np.meshgrid(np.linspace(-2.5e6, 2.5e6, 11), np.linspace(-2.5e6, 2.5e6, 9))
    a = plane_wind(read_vector_netcdf(era, KEY, "wind", START_2005, 7200.0, "xy",
                                      crs=ARCTIC_CRS), X, Y)
    b = plane_wind(read_vector_netcdf(own, KEY, "wind", None, 7200.0, "xy",
                                      crs=ARCTIC_CRS), X, Y)
    for ga, gb in zip(a, b):
        np.testing.assert_allclose(ga, gb, atol=0.02)
    # a file on the model's plane without grid_mapping is the model's own x/y: unturned
    ds = xr.open_dataset(own).load()
    for n in ("u", "v"):
        del ds[n].attrs["grid_mapping"]
    ds = ds.drop_vars("crs")
    ds.to_netcdf(tmp_path / "plain.nc")
    c = plane_wind(read_vector_netcdf(tmp_path / "plain.nc", KEY, "wind", None, 7200.0, "xy",
                                      crs=ARCTIC_CRS), X, Y)
    for gb, gc in zip(b, c):
        np.testing.assert_allclose(gb, gc, rtol=1e-6, atol=1e-6)


def thin_ice_file(path):
    """Thin, loose ice (10 cm, 30 %) over the whole Arctic plane: free drift."""
    x = np.linspace(-3.3e6, 3.3e6, 12)
    ds = xr.Dataset({"thickness": (("y", "x"), np.full((12, 12), 0.1), {"units": "m"}),
                     "concentration": (("y", "x"), np.full((12, 12), 0.3), {"units": "1"})},
                    coords={"x": ("x", x, {"units": "m"}), "y": ("y", x, {"units": "m"})})
    ds.to_netcdf(path)
    return path


def arctic_model(tmp_path, wind_file, start="2005-01-01T00:00:00+00:00"):
    from conftest import FIXED_SOLVE
    from pathlib import Path
    from taichi_ice.config import load_case
    from taichi_ice.core.model import Model
    case = Path(__file__).resolve().parents[2] / "cases" / "arctic.toml"
    cfg = load_case(case, FIXED_SOLVE + [
        "grid.dx=200000", "particles.per_cell=2", "time.dt=3600", "time.duration=7200",
        f"time.start={start!r}", f"wind.kind='uniform'", f"wind.file={str(wind_file)!r}",
        f"ice.file={str(thin_ice_file(tmp_path / 'ice.nc'))!r}", "physics.coriolis=0.0"])
    return Model(cfg)


def cell_velocity(m):
    u, v = m.grid.u.to_numpy(), m.grid.v.to_numpy()
    return 0.5 * (u[1:] + u[:-1]), 0.5 * (v[:, 1:] + v[:, :-1])


def test_arctic_free_drift_follows_the_local_east(tmp_path, cpu_arch):
    """On the Arctic domain an ERA5 eastward wind (int16 packed) drives thin, loose ice
    (free drift, no Coriolis) along the local east at -135, -45, 45 and 135 degrees (to 2
    degrees), away from the coasts (whose land faces hold the ice back)."""
    from taichi_ice.domain.arctic import lonlat
    era = era5(tmp_path / "era5.nc", lambda lo, la: 10.0 + 0 * lo, lambda lo, la: 0 * lo,
               packed=True)
    m = arctic_model(tmp_path, era)
    for _ in range(2):
        m.step()
    p = m.particles.to_numpy(("x", "y", "u", "v"))
    lon, lat = lonlat(p["x"] + m.grid.x_origin, p["y"] + m.grid.y_origin)
    off = np.degrees(np.angle(np.exp(1j * (np.arctan2(p["v"], p["u"]) - east_angle(lon)))))
    land = np.pad(m.land_mask, 1, constant_values=1)       # no land (or wall) next to it
    coast = np.zeros(m.land_mask.shape, bool)
    for di in (0, 1, 2):
        for dj in (0, 1, 2):
            coast |= land[di:di + m.grid.nx, dj:dj + m.grid.ny] == 1
    i = (p["x"] // m.grid.dx).astype(int)
    j = (p["y"] // m.grid.dy).astype(int)
    for want, sea in zip(LONS, (76.0, 86.0, 81.0, 80.0)):   # Beaufort, north of Greenland,
        near = ~coast[i, j] & (np.abs(lat - sea) < 3.0) & \
            (np.abs(np.angle(np.exp(1j * np.radians(lon - want)))) < np.radians(10.0))
        assert near.sum() >= 4, want                          # Barents, Laptev
        assert np.hypot(p["u"], p["v"])[near].min() > 0.05, want
        assert np.abs(off[near]).max() < 2.0, (want, off[near])


@pytest.mark.slow
def test_arctic_free_drift_of_the_own_grid_file_equals_the_era5_file(tmp_path, cpu_arch):
    """The ice velocity of two steps of free drift: the ERA5 file and the same wind as x/y
    components on the model's EPSG:3413 grid (with grid_mapping), to 1 % of its speed."""
    era = era5(tmp_path / "era5.nc", lambda lo, la: 10.0 + 0 * lo, lambda lo, la: 0 * lo,
               packed=True)
    own = arctic_xy_file(tmp_path / "own.nc", lambda lo, la: 10.0 + 0 * lo,
                         lambda lo, la: 0 * lo, dx=100e3)
    got = []
    for f in (era, own):
        m = arctic_model(tmp_path, f)
        for _ in range(2):
            m.step()
        got.append(cell_velocity(m))
    water = m.land_mask == 0
    (u1, v1), (u2, v2) = got
    scale = np.abs(u1[water]).max()
    assert scale > 0.05
    np.testing.assert_allclose(u2[water], u1[water], atol=0.01 * scale)
    np.testing.assert_allclose(v2[water], v1[water], atol=0.01 * scale)
