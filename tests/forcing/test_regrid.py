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
    ds = xr.Dataset({"thickness": (("y", "x"), np.full((12, 12), 0.1),
                                   {"units": "m", "standard_name": "sea_ice_thickness",
                                    "cell_methods": "area: mean where sea_ice"}),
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


# --------------------------------------------------------------------------- lonlat

def linear(lon0, lat0, a):
    """A field linear in longitude (wrapped to within 180 degrees of lon0) and latitude:
    bilinear interpolation on any longitude/latitude grid reproduces it exactly."""
    def f(lon, lat):
        dlon = np.mod(np.asarray(lon) - lon0 + 180.0, 360.0) - 180.0
        return a[0] + a[1] * dlon + a[2] * (np.asarray(lat) - lat0)
    return f


WU, WV = (6.0, 0.5, 0.3), (-2.0, 0.2, -0.4)


def own_grid(path, fu, fv, lon, lat, names=("u", "v"), kind="wind"):
    """The same field on 1-D lon/lat of the model's own cells' corners (float64)."""
    LAT, LON = np.meshgrid(lat, lon, indexing="ij")
    std = {"wind": ("eastward_wind", "northward_wind"),
           "current": ("eastward_sea_water_velocity", "northward_sea_water_velocity")}[kind]
    ds = xr.Dataset({n: (("lat", "lon"), f(LON, LAT), {"units": "m/s", "standard_name": s})
                     for n, f, s in zip(names, (fu, fv), std)},
                    coords={"lon": ("lon", lon, {"units": "degrees_east"}),
                            "lat": ("lat", lat, {"units": "degrees_north"})})
    ds.to_netcdf(path)
    return path


def curvilinear(path, fu, fv, lon0, lat0, frame, theta=30.0, step=0.2, n=(40, 44)):
    """A 2-D grid: a lattice turned by ``theta`` in longitude/latitude round (lon0, lat0);
    components eastward ("east"), or the grid's own with an ANGLE variable ("angle") or
    with x_wind standard names only ("grid")."""
    j, i = np.meshgrid(np.arange(n[0]) - n[0] / 2, np.arange(n[1]) - n[1] / 2,
                       indexing="ij")
    c, s = math.cos(math.radians(theta)), math.sin(math.radians(theta))
    lon = lon0 + step * (i * c - j * s)
    lat = lat0 + step * (i * s + j * c)
    e, nn = fu(lon, lat), fv(lon, lat)
    # the bearing of the i lines on the ground: d(lon, lat) = (c, s) degrees
    angle = np.arctan2(s, c * np.cos(np.radians(lat)))
    attrs = {"units": "m/s"}
    if frame == "east":
        u, v = e, nn
        std = ("eastward_wind", "northward_wind")
    else:
        u = e * np.cos(angle) + nn * np.sin(angle)            # turned by -angle
        v = -e * np.sin(angle) + nn * np.cos(angle)
        std = ("x_wind", "y_wind")
    data = {"u10": (("nj", "ni"), u, dict(attrs, standard_name=std[0])),
            "v10": (("nj", "ni"), v, dict(attrs, standard_name=std[1])),
            "TLON": (("nj", "ni"), np.mod(lon, 360.0), {"units": "degrees_east"}),
            "TLAT": (("nj", "ni"), lat, {"units": "degrees_north"})}
    if frame in ("angle", "cice"):
        data["ANGLE"] = (("nj", "ni"), angle, {"units": "radians"})
    if frame == "cice":       # CICE: T points first, the vectors on U points (ULON, ULAT)
        data = {"TLON": (("nj", "ni"), np.mod(lon - 0.1, 360.0), {"units": "degrees_east"}),
                "TLAT": (("nj", "ni"), lat - 0.1, {"units": "degrees_north"}),
                "ANGLET": (("nj", "ni"), angle + 0.3, {"units": "radians"}),
                "ULON": data.pop("TLON"), "ULAT": data.pop("TLAT"), **data}
        for n in ("u10", "v10"):
            data[n][2]["coordinates"] = "ULON ULAT"
    xr.Dataset(data).to_netcdf(path)
    return path


def model_faces(lon_min, lon_max, lat_min, lat_max, d=0.25):
    """Points of a lon/lat model: its x-faces (lon edges, lat centres)."""
    lon = lon_min + d * np.arange(round((lon_max - lon_min) / d) + 1)
    lat = lat_min + d * (np.arange(round((lat_max - lat_min) / d)) + 0.5)
    return np.meshgrid(lon, lat, indexing="ij")


DOMAINS = {"across 0": (-1.5, 1.5, 50.0, 51.5), "across 180": (178.0, 182.0, 64.0, 65.5)}


@pytest.mark.parametrize("domain", sorted(DOMAINS))
@pytest.mark.parametrize("layout", ["era5 0..360", "era5 -180..180", "era5 packed",
                                    "curvilinear east", "curvilinear angle",
                                    "curvilinear grid", "curvilinear cice",
                                    "curvilinear global"])
def test_lonlat_layouts_give_the_field_at_the_faces(tmp_path, domain, layout):
    """ERA5's 0 .. 359.5 and -180 .. 179.5 global layouts (periodic: the domain crosses
    their seam at 0 or 180 degrees) and 2-D grids give the field at the faces: exactly
    for a field linear in lon/lat (to 1e-9; int16 packing: to its step), on turned 2-D
    grids to their interpolation error."""
    lo0, lo1, la0, la1 = DOMAINS[domain]
    c0, c1 = 0.5 * (lo0 + lo1), 0.5 * (la0 + la1)
    fu, fv = linear(c0, c1, WU), linear(c0, c1, WV)
    X, Y = model_faces(lo0, lo1, la0, la1)
    if layout.startswith("era5"):
        p = era5(tmp_path / "f.nc", fu, fv, step=0.5, packed=layout.endswith("packed"),
                 west=-180.0 if "-180" in layout else 0.0)
        f = read_vector_netcdf(p, KEY, "wind", START_2005, 3600.0, "lonlat")
        assert f.grid.periodic
    elif layout == "curvilinear global":     # ERA5's nodes as 2-D arrays: periodic in i
        e = xr.open_dataset(era5(tmp_path / "e.nc", fu, fv, step=0.5)).load()
        LAT, LON = np.meshgrid(e.latitude.values, e.longitude.values, indexing="ij")
        ds = xr.Dataset({n: (("nj", "ni"), e[n].values[0], {"units": "m/s"})
                         for n in ("u10", "v10")})
        ds["nav_lon"] = (("nj", "ni"), LON, {"units": "degrees_east"})
        ds["nav_lat"] = (("nj", "ni"), LAT, {"units": "degrees_north"})
        ds.to_netcdf(tmp_path / "f.nc")
        f = read_vector_netcdf(tmp_path / "f.nc", KEY, "wind", None, 3600.0, "lonlat")
        assert f.grid.periodic
    else:
        p = curvilinear(tmp_path / "f.nc", fu, fv, c0, c1, layout.split()[1])
        f = read_vector_netcdf(p, KEY, "wind", None, 3600.0, "lonlat")
    u, v = plane_wind(f, X, Y)
    # int16: half its step (3e-3 m/s for this global range); a 2-D grid's cells are
    # solved on the plane tangent to the sphere, where a lattice in lon/lat is not quite
    # affine: 0.2 deg cells x their cos(lat) change (tan(lat) 0.2 pi/180 ~ 0.4 %) x the
    # gradient 0.5 m/s/deg ~ 4e-4 m/s at most
    tol = {"era5 packed": 2e-3}.get(layout, 4e-4 if "curvi" in layout else 1e-9)
    np.testing.assert_allclose(u, fu(X, Y), atol=tol)
    np.testing.assert_allclose(v, fv(X, Y), atol=tol)
    # the reader keeps the rows and columns it needs only, and two records at most
    assert f._window.size < 2000
    f.at(0.0, "u"), f.at(3600.0, "u")
    assert len(f._raw) <= 2


CU, CV = (0.2, 0.02, -0.01), (-0.1, 0.01, 0.02)      # m/s, per degree


def cmems(path, fu, fv, lon=(-3.0, 3.0), lat=(48.0, 53.0), step=1 / 12, nan_box=None):
    """A CMEMS-layout current: uo/vo (time, depth, latitude, longitude), a depth of length
    1, hours since 1950-01-01, daily records, NaN over land (the product's own coast: the
    land mask at its nodes) and in ``nan_box`` (lon0, lon1, lat0, lat1)."""
    from global_land_mask import globe
    lo = np.arange(lon[0], lon[1] + 1e-9, step)
    la = np.arange(lat[0], lat[1] + 1e-9, step)
    LAT, LON = np.meshgrid(la, lo, indexing="ij")
    land = globe.is_land(LAT, LON)
    if nan_box is not None:
        b = nan_box
        land |= (LON >= b[0]) & (LON <= b[1]) & (LAT >= b[2]) & (LAT <= b[3])
    hours = (np.datetime64("2005-01-01") - np.datetime64("1950-01-01")).astype(
        "timedelta64[h]").astype(float) + np.array([-24.0, 0.0, 24.0])
    data = {}
    for name, f, std in (("uo", fu, "eastward_sea_water_velocity"),
                         ("vo", fv, "northward_sea_water_velocity")):
        a = np.where(land, np.nan, f(LON, LAT)).astype(np.float32)
        data[name] = (("time", "depth", "latitude", "longitude"),
                      np.repeat(a[None, None], 3, axis=0),
                      {"units": "m s-1", "standard_name": std})
    ds = xr.Dataset(data, coords={
        "time": ("time", hours, {"units": "hours since 1950-01-01", "standard_name": "time",
                                 "calendar": "gregorian"}),
        "depth": ("depth", [0.494], {"units": "m", "positive": "down"}),
        "latitude": ("latitude", la, {"units": "degrees_north"}),
        "longitude": ("longitude", lo, {"units": "degrees_east"})})
    ds.to_netcdf(path, encoding={n: {"_FillValue": np.float32(1e20)} for n in ("uo", "vo")})
    return path, land


CHANNEL = (-1.5, 1.5, 49.5, 51.0)                 # the English Channel and Dover Strait


def channel_case(tmp_path, wind, current, **extra):
    from conftest import FIXED_SOLVE_TABLE
    from taichi_ice.config import load_case
    lo0, lo1, la0, la1 = CHANNEL
    cfg = {"domain": {"kind": "lonlat", "lon_min": lo0, "lon_max": lo1, "lat_min": la0,
                      "lat_max": la1},
           "grid": {"dlon": 0.25, "dlat": 0.25},
           "time": {"dt": 600.0, "duration": 1200.0, "start": "2005-01-01T00:00:00+00:00"},
           "ice": {"thickness": 0.1, "concentration": 0.5},
           "wind": {"file": str(wind)}, "current": {"file": str(current)},
           "output": {"pictures": False}, "solver": FIXED_SOLVE_TABLE}
    for k, v in extra.items():
        cfg.setdefault(k, {}).update(v)
    return load_case(cfg)


def channel_water_faces(tmp_path):
    """The x-faces of the Channel case that touch a water cell (the model's land)."""
    from taichi_ice.domain.lonlat import LonLatGeography
    cfg = channel_case(tmp_path, "", "")
    geo = LonLatGeography(cfg)
    water = geo.land == 0
    wu = np.zeros((water.shape[0] + 1, water.shape[1]), bool)
    wu[:-1] |= water
    wu[1:] |= water
    return wu


def corners_wet(land, X, Y, lon0=-3.0, lat0=48.0, step=1 / 12):
    i = np.floor((X - lon0) / step + 1e-9).astype(int)
    j = np.floor((Y - lat0) / step + 1e-9).astype(int)
    return ~(land[j, i] | land[j, i + 1] | land[j + 1, i] | land[j + 1, i + 1])


def test_cmems_current_with_nan_land_at_the_faces(tmp_path):
    """A CMEMS current with NaN (and _FillValue) over land on a coastal case: at the
    model's water faces, the values leave the land nodes out -- a field linear in lon/lat
    is exact where all four nodes are water and within its gradient x half a degree
    (forcing.fill_distance's 2 cells of 27.8 km) elsewhere; a patch of the model's sea
    that is land in the product takes the nearest water, and with a fill_distance
    shorter than that the file is refused with one line naming the point and the
    distance."""
    lo0, lo1, la0, la1 = CHANNEL
    fu, fv = linear(0.0, 50.0, CU), linear(0.0, 50.0, CV)
    grad = math.hypot(CU[1], CU[2])                    # m/s per degree (CV's is the same)
    p, land = cmems(tmp_path / "cmems.nc", fu, fv)
    X, Y = model_faces(lo0, lo1, la0, la1)
    water = channel_water_faces(tmp_path)
    wet = corners_wet(land, X, Y)
    assert (water & ~wet).any() and (water & wet).any()   # faces on the product's coast
    f = read_vector_netcdf(p, "current.file", "current", START_2005, 3600.0, "lonlat",
                           fill_distance=2.0, cell=27.8e3)
    f.prepare("u", X, Y, "u", water=water)
    f.prepare("v", X, Y, "v", water=water)
    u, v = f.at(1800.0, "u"), f.at(1800.0, "v")
    np.testing.assert_allclose(u[water & wet], fu(X, Y)[water & wet], atol=1e-6)
    np.testing.assert_allclose(v[water & wet], fv(X, Y)[water & wet], atol=1e-6)
    np.testing.assert_allclose(u[water], fu(X, Y)[water], atol=grad * 0.5)
    np.testing.assert_allclose(v[water], fv(X, Y)[water], atol=grad * 0.5)
    assert (u[~water] == 0).all()
    # the product's coast covers a patch of the model's sea: the nearest water fills it
    box = (-1.0, -0.55, 49.9, 50.35)
    q, boxland = cmems(tmp_path / "box.nc", fu, fv, nan_box=box)
    inside = (X > box[0]) & (X < box[1]) & (Y > box[2]) & (Y < box[3])
    assert (inside & water & ~corners_wet(boxland, X, Y)).any()
    f = read_vector_netcdf(q, "current.file", "current", START_2005, 3600.0, "lonlat",
                           fill_distance=2.0, cell=27.8e3)
    f.prepare("u", X, Y, "u", water=water)
    u = f.at(1800.0, "u")
    np.testing.assert_allclose(u[water], fu(X, Y)[water], atol=grad * 0.5)
    f = read_vector_netcdf(q, "current.file", "current", START_2005, 3600.0, "lonlat",
                           fill_distance=0.1, cell=27.8e3)
    with pytest.raises(ConfigError) as info:
        f.prepare("u", X, Y, "u", water=water)
    msg = str(info.value)
    assert "\n" not in msg and str(q) in msg and "(current.file)" in msg
    assert "forcing.fill_distance = 0.1 model cells" in msg, msg
    k = int(msg.split("around point ")[1].split()[0])
    assert inside.ravel()[k] and water.ravel()[k], msg
    # the distance named: to the nearest water node, in cells of 27.8 km
    dist = float(msg.split(" model cells away")[0].rsplit(" ", 1)[1])
    lon_k, lat_k = X.ravel()[k], Y.ravel()[k]
    LAT, LON = np.meshgrid(np.arange(48.0, 53.0 + 1e-9, 1 / 12),
                           np.arange(-3.0, 3.0 + 1e-9, 1 / 12), indexing="ij")
    # (great-circle distance by the haversine formula, an independent reference)
    h = (np.sin(np.radians(LAT - lat_k) / 2) ** 2 + np.cos(np.radians(LAT))
         * math.cos(math.radians(lat_k)) * np.sin(np.radians(LON - lon_k) / 2) ** 2)
    d = 2 * 6371.0e3 * np.arcsin(np.sqrt(h))
    assert dist == pytest.approx(d[~boxland].min() / 27.8e3, rel=1e-3)


@pytest.mark.slow
def test_lonlat_coastal_case_runs_alike_from_every_layout(tmp_path, cpu_arch):
    """The Channel case (crossing 0 degrees, coastal) driven by ERA5's 0 .. 359.5 and
    -180 .. 179.5 layouts and a turned 2-D grid (its own x/y components and ANGLE), with
    a CMEMS current with NaN land: the ice velocity of the same wind and current given on
    the model's own grid, to interpolation error."""
    from taichi_ice.core.model import Model
    lo0, lo1, la0, la1 = CHANNEL
    fu, fv = linear(0.0, 50.25, WU), linear(0.0, 50.25, WV)
    cu, cv = linear(0.0, 50.0, CU), linear(0.0, 50.0, CV)
    lon = np.arange(lo0 - 0.25, lo1 + 0.26, 0.25)
    lat = np.arange(la0 - 0.25, la1 + 0.26, 0.25)
    own_w = own_grid(tmp_path / "own_w.nc", fu, fv, lon, lat)
    own_c = own_grid(tmp_path / "own_c.nc", cu, cv, lon, lat, ("uo", "vo"), "current")
    files = {"era5 0..360": era5(tmp_path / "e0.nc", fu, fv, step=0.5),
             "era5 -180..180": era5(tmp_path / "e1.nc", fu, fv, step=0.5, west=-180.0),
             "curvilinear": curvilinear(tmp_path / "cv.nc", fu, fv, 0.0, 50.25, "angle")}
    cur, _ = cmems(tmp_path / "cmems.nc", cu, cv)

    def run(wind, current):
        m = Model(channel_case(tmp_path, wind, current))
        for _ in range(2):
            m.step()
        return m.grid.u.to_numpy(), m.grid.v.to_numpy(), m.grid.current_u.to_numpy()
    ref = run(own_w, own_c)
    assert np.abs(ref[0]).max() > 0.02
    for name, path in files.items():             # the wind: exact for a linear field
        got = run(path, own_c)
        tol = 1e-3 if name == "curvilinear" else 1e-7
        for a, b in zip(ref, got):
            np.testing.assert_allclose(b, a, atol=tol * np.abs(a).max(), err_msg=name)
    got = run(own_w, cur)                         # the current: within its coast's reach
    grad = math.hypot(CU[1], CU[2])
    for a, b in zip(ref, got):
        np.testing.assert_allclose(b, a, atol=grad * 0.5)


def test_lonlat_model_takes_era5_wind_and_cmems_current_on_its_faces(tmp_path, cpu_arch):
    """The Channel case (across 0 degrees) built from an ERA5 0 .. 359.5 wind (its seam in
    the domain) and a CMEMS current with NaN land: the grid's wind is the field at its
    faces, exactly (a linear field), and its current at the water faces within the
    coast's reach; land faces get 0."""
    from taichi_ice.core.model import Model
    fu, fv = linear(0.0, 50.25, WU), linear(0.0, 50.25, WV)
    cu, cv = linear(0.0, 50.0, CU), linear(0.0, 50.0, CV)
    wind = era5(tmp_path / "e0.nc", fu, fv, step=0.5)
    cur, land = cmems(tmp_path / "cmems.nc", cu, cv)
    m = Model(channel_case(tmp_path, wind, cur))
    (ux, uy), (vx, vy) = m.face_positions()
    wu, wv = m.face_water()
    g = m.grid
    np.testing.assert_allclose(g.wind_u.to_numpy()[wu], fu(ux, uy)[wu], atol=1e-9)
    np.testing.assert_allclose(g.wind_v.to_numpy()[wv], fv(vx, vy)[wv], atol=1e-9)
    grad = math.hypot(CU[1], CU[2])
    np.testing.assert_allclose(g.current_u.to_numpy()[wu], cu(ux, uy)[wu], atol=grad * 0.5)
    np.testing.assert_allclose(g.current_v.to_numpy()[wv], cv(vx, vy)[wv], atol=grad * 0.5)
    assert (g.current_u.to_numpy()[~wu] == 0).all() and (~wu).any()
    assert not corners_wet(land, ux, uy)[wu].all()        # faces on the product's coast


def test_a_current_whose_land_reaches_too_far_is_refused(tmp_path, capsys, monkeypatch):
    """forcing.fill_distance shorter than a water face's way to the product's water: one
    line naming the file, the point and the distance, exit 2, nothing written."""
    import tomli_w
    from taichi_ice.driver.cli import main
    fu, fv = linear(0.0, 50.0, CU), linear(0.0, 50.0, CV)
    cur, _ = cmems(tmp_path / "box.nc", fu, fv, nan_box=(-1.0, -0.55, 49.9, 50.35))
    cfg = {"domain": {"kind": "lonlat", "lon_min": CHANNEL[0], "lon_max": CHANNEL[1],
                      "lat_min": CHANNEL[2], "lat_max": CHANNEL[3]},
           "grid": {"dlon": 0.25, "dlat": 0.25},
           "time": {"dt": 600.0, "duration": 1200.0, "start": "2005-01-01T00:00:00+00:00"},
           "current": {"file": str(cur)}, "forcing": {"fill_distance": 0.1},
           "output": {"pictures": False}}
    case = tmp_path / "case.toml"
    case.write_text(tomli_w.dumps(cfg))
    out = tmp_path / "out"
    monkeypatch.chdir(tmp_path)
    code = main(["run", str(case), "--out", str(out), "--arch", "cpu"])
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1, err
    assert str(cur) in err and "(current.file)" in err and "around point" in err
    assert "model cells away; allowed: forcing.fill_distance = 0.1 model cells" in err
    assert not out.exists()


def test_points_prepared_before_the_window_grows_keep_their_values(tmp_path):
    """The reader's window grows when later points need other rows and columns: the
    points prepared before keep their values."""
    fu, fv = linear(40.0, 30.0, WU), linear(40.0, 30.0, WV)
    p = era5(tmp_path / "f.nc", fu, fv, step=1.0, hours=(0, 1, 2, 3))
    f = read_vector_netcdf(p, KEY, "wind", START_2005, 3 * 3600.0, "lonlat")
    X1, Y1 = np.meshgrid([10.2, 11.7], [20.3, 21.1])
    f.prepare("a", X1, Y1, "u")
    np.testing.assert_allclose(f.at(0.0, "a"), fu(X1, Y1), atol=1e-9)
    small = f._window.size
    X2, Y2 = np.meshgrid([60.5, 70.1], [40.3, 50.9])
    f.prepare("b", X2, Y2, "v")
    assert f._window.size > small
    np.testing.assert_allclose(f.at(9000.0, "a"), fu(X1, Y1), atol=1e-9)
    np.testing.assert_allclose(f.at(9000.0, "b"), fv(X2, Y2), atol=1e-9)
    f.prepare("none", X2, Y2, "u", water=np.zeros(X2.shape, bool))   # all land: zeros
    np.testing.assert_array_equal(f.at(9000.0, "none"), np.zeros(X2.shape))


def _refused(fn, path, match):
    with pytest.raises(ConfigError) as info:
        fn()
    msg = str(info.value)
    assert "\n" not in msg and str(path) in msg and f"({KEY})" in msg, msg
    assert match in msg, msg


def test_bad_grids_are_refused_in_one_line(tmp_path):
    """A grid_mapping naming no variable or no CRS, an angle in unknown units, a point
    outside a 2-D grid, x/y without a grid_mapping on a lonlat case, lon/lat on a basin."""
    fu, fv = linear(0.0, 50.0, WU), linear(0.0, 50.0, WV)
    own = arctic_xy_file(tmp_path / "own.nc", fu, fv, dx=400e3)
    ds = xr.open_dataset(own).load()
    ds["u"].attrs["grid_mapping"] = "nowhere"
    ds.to_netcdf(tmp_path / "gm.nc")
    _refused(lambda: read_vector_netcdf(tmp_path / "gm.nc", KEY, "wind", None, 1.0, "lonlat"),
             tmp_path / "gm.nc", "grid_mapping 'nowhere', which names no variable")
    ds = xr.open_dataset(own).load()
    ds["crs"].attrs = {"grid_mapping_name": "no_such_projection"}
    ds.to_netcdf(tmp_path / "crs.nc")
    _refused(lambda: read_vector_netcdf(tmp_path / "crs.nc", KEY, "wind", None, 1.0,
                                        "lonlat"), tmp_path / "crs.nc",
             "grid_mapping 'crs' is not a CRS pyproj can read")
    ds = xr.open_dataset(own).load().drop_vars("crs")
    for n in ("u", "v"):
        del ds[n].attrs["grid_mapping"]
    ds.to_netcdf(tmp_path / "plain.nc")
    _refused(lambda: read_vector_netcdf(tmp_path / "plain.nc", KEY, "wind", None, 1.0,
                                        "lonlat"), tmp_path / "plain.nc",
             "without a grid_mapping but the case's grid is longitude/latitude")
    cv = curvilinear(tmp_path / "cv.nc", fu, fv, 0.0, 50.0, "angle")
    ds = xr.open_dataset(cv).load()
    ds["ANGLE"].attrs["units"] = "gradians"
    ds.to_netcdf(tmp_path / "angle.nc")
    _refused(lambda: read_vector_netcdf(tmp_path / "angle.nc", KEY, "wind", None, 1.0,
                                        "lonlat"), tmp_path / "angle.nc",
             "angle variable 'ANGLE' has units 'gradians'; allowed: radians or degrees")
    f = read_vector_netcdf(cv, KEY, "wind", None, 1.0, "lonlat")
    _refused(lambda: f.prepare("u", [0.0, 9.0], [50.0, 50.0]), cv,
             "point 1 at (lon=9 deg, lat=50 deg) is in none of the cells of its 2-D TLON/TLAT")
    era = era5(tmp_path / "era5.nc", fu, fv)
    _refused(lambda: read_vector_netcdf(era, KEY, "wind", START_2005, 1.0, "xy"), era,
             "the file's grid is longitude/latitude (longitude, latitude) but the case's "
             "grid is x/y in metres")


@pytest.mark.slow
def test_a_month_of_hourly_era5_needs_the_memory_of_a_day():
    """tools/forcing_rss.py: the peak RSS of reading 30 days of hourly 0.25 deg ERA5 for
    the 25 km Arctic's faces is within 10 % of that of 1 day."""
    import importlib.util
    import tempfile
    from pathlib import Path
    tool = Path(__file__).resolve().parents[2] / "tools" / "forcing_rss.py"
    spec = importlib.util.spec_from_file_location("forcing_rss", tool)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    with tempfile.TemporaryDirectory() as tmp:
        one, month = mod.measure([1, 30], 0.25, 25000.0, Path(tmp))
    assert month["records"] == 721 and one["records"] == 25
    assert month["rss_mib"] <= 1.1 * one["rss_mib"], (one, month)
