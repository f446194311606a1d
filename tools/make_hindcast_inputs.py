"""Write the STAND-IN ERA5 winds and CMEMS currents of ``cases/arctic_hindcast.toml``.

Nothing can be downloaded where this package is built and tested, so these files stand in
for the real ones, in the layouts the producers publish, and are read through the same
``wind.file`` / ``current.file`` readers the real files go through.  docs/forcing.md gives
the requests that fetch the real ones (cdsapi, copernicusmarine); they replace these
files without a change to the case.

    python tools/make_hindcast_inputs.py [--out cases/arctic_hindcast] [--start 2024-04-01]
        [--days 30] [--res 0.25] [--current-res 0.25] [--lat-min 45] [--packed]

Layouts (``ncdump -h`` of the files says the rest):

* ``era5_u10v10.nc`` -- ERA5 hourly single levels (``reanalysis-era5-single-levels``,
  ``10m_u_component_of_wind``, ``10m_v_component_of_wind``) as the new CDS (since
  September 2024) writes its NetCDF4: dims ``(valid_time, latitude, longitude)``;
  ``valid_time`` int64 ``seconds since 1970-01-01``, calendar ``proleptic_gregorian``;
  ``latitude`` double, descending (90 down to ``--lat-min``; the CDS's ``area`` cut of
  its global 90 .. -90), ``stored_direction = "decreasing"``; ``longitude`` double 0 ..
  360 - res; the scalar coordinate ``number`` (int64, ``realization``) and ``expver``
  (a string per valid_time, "0001"); ``u10``/``v10`` float32 with ``_FillValue`` NaN,
  units ``m s**-1``, ``standard_name = "unknown"`` (as the CDS writes them; a reader
  goes by the names), ``coordinates = "number valid_time latitude longitude expver"``
  and the GRIB_* attributes of cfgrib.  ``--packed``: ``u10``/``v10`` int16 with
  ``scale_factor``, ``add_offset``, ``_FillValue`` and ``missing_value`` -32767, packed
  from each variable's range as ECMWF's older NetCDF files are (offset at mid-range,
  the range over ``2^16 - 4`` steps: values from -32766 to 32766, never the fill value).
  One record a chunk, zlib.
* ``cmems_uo_vo.nc`` -- the global Copernicus Marine analysis and forecast
  (GLOBAL_ANALYSISFORECAST_PHY_001_024, dataset
  ``cmems_mod_glo_phy-cur_anfc_0.083deg_P1D-m``, daily means) as ``copernicusmarine
  subset`` writes it for a depth range holding only the top level: dims ``(time, depth,
  latitude, longitude)`` with ``depth`` of length 1 (0.494025 m, positive down);
  ``time`` double ``hours since 1950-01-01`` (gregorian), a record at 00:00 of each day;
  ``latitude`` and ``longitude`` float32, 1-D, ascending, longitude -180 .. 180 - res;
  ``uo``/``vo`` float32, units ``m s-1``, standard names
  ``eastward_sea_water_velocity`` / ``northward_sea_water_velocity``, NaN (the
  ``_FillValue``) over land: the nodes that ``global_land_mask.is_land`` calls land, the
  mask the model's own land comes from (``taichi_ice.domain.arctic.land_mask``).  The
  product's own grid is 1/12 degree (``--current-res 0.0833333333``); the default 1/4
  degree keeps the file small, in the same layout.

Both files hold records from ``--start`` (00:00 UTC) to ``--start + --days`` inclusive:
hourly winds, daily currents.

The weather (deterministic; every number below is a round value, not fitted to a year).
Winds are built on the EPSG:3413 plane of the Arctic domain from Gaussian-pressure
vortices (``taichi_ice.domain.arctic.ArcticWind``'s profile: tangential speed
``V (r/R) exp((1 - (r/R)^2)/2)``, peak V at r = R, the geostrophic wind of a Gaussian low
or high), turned 20 degrees across the isobars towards low pressure, then rotated to
eastward/northward components at each node (EPSG:3413's meridians: east is
``(cos a, sin a)`` in the plane, north ``(-sin a, cos a)``, ``a = lon + 45 deg``):

* four semi-permanent centres (:data:`CENTRES`), the winter pattern of sea-level-pressure
  climatologies: the Beaufort High (76 N 150 W, R = 800 km, V = 8 m/s), the Icelandic
  Low (63 N 30 W, 900 km, 10 m/s), the Aleutian Low (52 N 175 W, 900 km, 9 m/s) and the
  Siberian High (60 N 100 E, 1200 km, 6 m/s), each breathing as ``V (1 - a + a cos(2 pi
  t / T))`` with its own a (0.2-0.3) and T (7.5-13 days);
* nine travelling lows (:data:`LOWS`; 14-17 m/s at 500-600 km, moving at 7-9 m/s, a
  few days each, one starting every ~3 days along the Atlantic and Pacific storm tracks:
  Norwegian, Greenland, Barents, Kara, Labrador, Bering and East Siberian Seas), each
  moving along the straight line in the plane from its start to its end at its track
  speed, its strength V times a smoothstep ramp over the first and the last quarter of
  its track (none before it starts or after it ends).

Over the Arctic domain's sea cells (sampled every 100 km, daily over the 30 days) the
wind's median is 3-5.5 m/s, its 90th percentile 5-14 m/s, its maximum 8-24 m/s: a calm
day under the Beaufort High, a storm's day, as observed winds go.

The currents (daily): a Beaufort Gyre (an anticyclonic vortex of the same profile at 75 N
150 W, R = 500 km, V = 0.06 m/s x (1 + 0.2 cos(2 pi t / 30 days))) plus a
Transpolar Drift, a jet along the plane's straight line from 78 N 150 E (the East
Siberian shelf) over the pole to 80 N 0 E (Fram Strait), 0.08 m/s x (1 + 0.25 sin(2 pi t
/ 20 days)) on its axis, Gaussian across it (e-folding 250 km) and beyond its ends
(300 km).  The lows repeat every 30 days (each has ended before its day 30), so longer
spans stay continuous.
"""
from __future__ import annotations

import argparse
import datetime as dt
import math
from pathlib import Path

import numpy as np

ERA5_NAME, CMEMS_NAME = "era5_u10v10.nc", "cmems_uo_vo.nc"
CASE_DIR = Path(__file__).resolve().parents[1] / "cases" / "arctic_hindcast"
DAY = 86400.0
PERIOD = 30 * DAY                  # the pattern repeats
INFLOW_DEG = 20.0                  # cross-isobar turning of the surface wind
PACK_FILL = -32767                 # int16 _FillValue and missing_value of ECMWF's packing

# semi-permanent centres: (lat, lon, V m/s, R m, sense (+1 low, -1 high), modulation
# amplitude, modulation period s): the Beaufort High, the Icelandic and Aleutian Lows, the
# Siberian High (the winter pattern of sea-level-pressure climatologies)
CENTRES = (
    (76.0, -150.0, 8.0, 800e3, -1.0, 0.2, 7.5 * DAY),      # Beaufort High
    (63.0, -30.0, 10.0, 900e3, 1.0, 0.3, 9.0 * DAY),       # Icelandic Low
    (52.0, -175.0, 9.0, 900e3, 1.0, 0.3, 11.0 * DAY),      # Aleutian Low
    (60.0, 100.0, 6.0, 1200e3, -1.0, 0.2, 13.0 * DAY),     # Siberian High
)
# travelling lows: (start day, start lat, lon, end lat, lon, track speed m/s, V m/s, R m)
LOWS = (
    (0.5, 68.0, 0.0, 85.0, 110.0, 9.0, 17.0, 550e3),       # Norwegian Sea -> Eurasian Basin
    (3.5, 58.0, -60.0, 80.0, -75.0, 7.0, 14.0, 500e3),     # Labrador Sea -> Baffin Bay
    (6.0, 60.0, -175.0, 76.0, -135.0, 7.0, 15.0, 500e3),   # Bering Sea -> Beaufort Sea
    (9.5, 70.0, -10.0, 82.0, 60.0, 8.0, 16.0, 550e3),      # Greenland Sea -> Franz Josef Land
    (13.0, 72.0, 35.0, 79.0, 130.0, 8.0, 17.0, 550e3),     # Barents -> Laptev Sea
    (17.0, 75.0, -5.0, 86.0, -100.0, 8.0, 16.0, 600e3),    # Greenland Sea over the pole
    (20.5, 65.0, 170.0, 80.0, 170.0, 7.0, 14.0, 500e3),    # East Siberian Sea, northwards
    (23.0, 72.0, 65.0, 74.0, -170.0, 9.0, 17.0, 550e3),    # Kara Sea -> Chukchi Sea
    (26.0, 66.0, 5.0, 78.0, 40.0, 8.0, 16.0, 500e3),       # Norwegian Sea -> Barents Sea
)
RAMP = 0.25        # share of a low's track over which it deepens (and, at the end, fills)
# Beaufort Gyre: (lat, lon, V m/s, R m, modulation amplitude, period s)
GYRE = (75.0, -150.0, 0.06, 500e3, 0.2, 30 * DAY)
# Transpolar Drift: (start lat, lon, end lat, lon, axis speed m/s, width m, end taper m,
# modulation amplitude, period s)
DRIFT = (78.0, 150.0, 80.0, 0.0, 0.08, 250e3, 300e3, 0.25, 20 * DAY)


def _project(lon, lat):
    from taichi_ice.domain.arctic import project
    return project(lon, lat)


def _vortex(X, Y, cx, cy, speed, radius, sense, turn_deg):
    """(u, v) in the plane of a Gaussian-pressure vortex (arctic._vortex_np); sense +1
    cyclonic (counter-clockwise), -1 anticyclonic."""
    from taichi_ice.domain.arctic import _vortex_np
    return _vortex_np(X - cx, Y - cy, speed, radius, sense, math.cos(math.radians(turn_deg)),
                      math.sin(math.radians(turn_deg)))


def _smoothstep(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


def low_centres(t: float):
    """[(Xc, Yc, V)] of the lows alive at time t (s from the start), V with the envelope."""
    t = t % PERIOD
    out = []
    for day0, lat0, lon0, lat1, lon1, track, speed, radius in LOWS:
        x0, y0 = (float(c) for c in _project(lon0, lat0))
        x1, y1 = (float(c) for c in _project(lon1, lat1))
        length = math.hypot(x1 - x0, y1 - y0)
        s = (t - day0 * DAY) * track / length
        if 0.0 < s < 1.0:
            out.append((x0 + s * (x1 - x0), y0 + s * (y1 - y0),
                        speed * _smoothstep(s / RAMP) * _smoothstep((1.0 - s) / RAMP),
                        radius))
    return out


def plane_wind(X, Y, t: float):
    """10 m wind (u, v) in m/s along the EPSG:3413 plane's X, Y at projected (X, Y) (m),
    t seconds after the start."""
    u = w = 0.0
    for lat, lon, v, r, sense, amp, per in CENTRES:
        cx, cy = (float(c) for c in _project(lon, lat))
        du, dw = _vortex(X, Y, cx, cy, v * (1.0 - amp + amp * math.cos(2 * math.pi * t / per)),
                         r, sense, INFLOW_DEG)
        u, w = u + du, w + dw
    for cx, cy, speed, radius in low_centres(t):
        du, dw = _vortex(X, Y, cx, cy, speed, radius, 1.0, INFLOW_DEG)
        u, w = u + du, w + dw
    return u, w


def plane_current(X, Y, t: float):
    """Surface current (u, v) in m/s along the plane's X, Y, t s after the start."""
    lat, lon, v, r, amp, per = GYRE
    gx, gy = (float(c) for c in _project(lon, lat))
    u, w = _vortex(X, Y, gx, gy, v * (1.0 + amp * math.cos(2 * math.pi * t / per)), r,
                   -1.0, 0.0)
    lat0, lon0, lat1, lon1, speed, width, taper, amp, per = DRIFT
    x0, y0 = (float(c) for c in _project(lon0, lat0))
    x1, y1 = (float(c) for c in _project(lon1, lat1))
    length = math.hypot(x1 - x0, y1 - y0)
    ex, ey = (x1 - x0) / length, (y1 - y0) / length
    along = (X - x0) * ex + (Y - y0) * ey
    across = -(X - x0) * ey + (Y - y0) * ex
    beyond = np.maximum(np.maximum(-along, along - length), 0.0)
    jet = (speed * (1.0 + amp * math.sin(2 * math.pi * t / per))
           * np.exp(-(across / width) ** 2 - (beyond / taper) ** 2))
    return u + jet * ex, w + jet * ey


def to_east_north(u, v, lon):
    """Plane (X, Y) components -> eastward, northward at longitude lon (degrees)."""
    a = np.radians(np.asarray(lon, float) + 45.0)      # EPSG:3413's central meridian 45 W
    c, s = np.cos(a), np.sin(a)
    return u * c + v * s, -u * s + v * c


class Nodes:
    """A file's 1-D latitude and longitude, their mesh, projected coordinates, land."""

    def __init__(self, lat, lon):
        self.lat, self.lon = np.asarray(lat, float), np.asarray(lon, float)
        self.LON, self.LAT = np.meshgrid(self.lon, self.lat)          # (lat, lon)
        self.X, self.Y = _project(self.LON, self.LAT)

    def wind(self, t):
        return to_east_north(*plane_wind(self.X, self.Y, t), self.LON)

    def current(self, t):
        return to_east_north(*plane_current(self.X, self.Y, t), self.LON)

    def land(self):
        from taichi_ice.domain.arctic import land_mask
        return land_mask(self.LON, self.LAT).astype(bool)


def _axis(lo, hi, res, descending=False):
    n = int(round((hi - lo) / res))
    if abs(lo + n * res - hi) > 1e-6 * res:
        raise SystemExit(f"--res {res}: ({hi} - {lo}) is not a whole number of steps")
    values = lo + res * np.arange(n + 1)
    return values[::-1].copy() if descending else values


def era5_nodes(res, lat_min, lat_max=90.0) -> Nodes:
    n_lon = int(round(360.0 / res))
    if abs(n_lon * res - 360.0) > 1e-6:
        raise SystemExit(f"--res {res}: 360 is not a whole number of steps")
    return Nodes(_axis(lat_min, lat_max, res, descending=True), res * np.arange(n_lon))


def cmems_nodes(res, lat_min, lat_max=90.0) -> Nodes:
    n_lon = int(round(360.0 / res))
    if abs(n_lon * res - 360.0) > 1e-6 * res:
        raise SystemExit(f"--current-res {res}: 360 is not a whole number of steps")
    return Nodes(_axis(lat_min, lat_max, res), -180.0 + res * np.arange(n_lon))


GRIB_COMMON = {
    "GRIB_dataType": "an", "GRIB_typeOfLevel": "surface", "GRIB_stepUnits": 1,
    "GRIB_stepType": "instant", "GRIB_gridType": "regular_ll", "GRIB_uvRelativeToGrid": 0,
    "GRIB_NV": 0, "GRIB_cfName": "unknown",
    "GRIB_gridDefinitionDescription": "Latitude/Longitude Grid",
    "GRIB_iScansNegatively": 0, "GRIB_jPointsAreConsecutive": 0,
    "GRIB_jScansPositively": 0, "GRIB_missingValue": 3.4028234663852886e38,
    "GRIB_units": "m s**-1", "GRIB_surface": 0.0,
}
ERA5_VARS = {"u10": (165, "10 metre U wind component", "10u"),
             "v10": (166, "10 metre V wind component", "10v")}


def write_era5(path: Path, start: dt.datetime, days: float, res: float, lat_min: float,
               packed: bool = False, lat_max: float = 90.0) -> None:
    """ERA5 10 m winds, hourly from ``start`` to ``start + days`` (see the module)."""
    import netCDF4
    nodes = era5_nodes(res, lat_min, lat_max)
    hours = int(round(days * 24))
    t_rel = 3600.0 * np.arange(hours + 1)
    epoch = int((start - dt.datetime(1970, 1, 1, tzinfo=dt.timezone.utc)).total_seconds())
    ranges = None
    if packed:       # ECMWF packs each variable from its range: a first pass for it
        lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
        for t in t_rel:
            for k, c in enumerate(nodes.wind(t)):
                lo[k], hi[k] = min(lo[k], c.min()), max(hi[k], c.max())
        ranges = list(zip(lo, hi))
    tmp = path.with_name(path.name + ".tmp")
    with netCDF4.Dataset(tmp, "w", format="NETCDF4") as nc:
        nc.createDimension("valid_time", len(t_rel))
        nc.createDimension("latitude", nodes.lat.size)
        nc.createDimension("longitude", nodes.lon.size)
        number = nc.createVariable("number", "i8", ())
        number.setncatts({"long_name": "ensemble member numerical id", "units": "1",
                          "standard_name": "realization"})
        number.assignValue(0)
        vt = nc.createVariable("valid_time", "i8", ("valid_time",))
        vt.setncatts({"long_name": "time", "standard_name": "time",
                      "units": "seconds since 1970-01-01", "calendar": "proleptic_gregorian"})
        vt[:] = epoch + t_rel.astype(np.int64)
        lat = nc.createVariable("latitude", "f8", ("latitude",), fill_value=np.nan)
        lat.setncatts({"units": "degrees_north", "standard_name": "latitude",
                       "long_name": "latitude", "stored_direction": "decreasing"})
        lat[:] = nodes.lat
        lon = nc.createVariable("longitude", "f8", ("longitude",), fill_value=np.nan)
        lon.setncatts({"units": "degrees_east", "standard_name": "longitude",
                       "long_name": "longitude"})
        lon[:] = nodes.lon
        expver = nc.createVariable("expver", str, ("valid_time",))
        expver.long_name = "Experiment Version"
        expver[:] = np.array(["0001"] * len(t_rel), dtype=object)
        out = {}
        for k, (name, (param, long_name, short)) in enumerate(ERA5_VARS.items()):
            dims, chunks = ("valid_time", "latitude", "longitude"), (1, nodes.lat.size,
                                                                     nodes.lon.size)
            if packed:
                var = nc.createVariable(name, "i2", dims, fill_value=np.int16(PACK_FILL),
                                        zlib=True, complevel=1, chunksizes=chunks)
                lo, hi = ranges[k]
                scale = (hi - lo) / (2 ** 16 - 4) if hi > lo else 1.0
                var.setncatts({"scale_factor": scale, "add_offset": 0.5 * (hi + lo),
                               "missing_value": np.int16(PACK_FILL)})
            else:
                var = nc.createVariable(name, "f4", dims, fill_value=np.float32(np.nan),
                                        zlib=True, complevel=1, chunksizes=chunks)
            var.setncatts({"GRIB_paramId": param, **GRIB_COMMON,
                           "GRIB_numberOfPoints": nodes.lat.size * nodes.lon.size,
                           "GRIB_Nx": nodes.lon.size, "GRIB_Ny": nodes.lat.size,
                           "GRIB_cfVarName": name, "GRIB_name": long_name,
                           "GRIB_shortName": short,
                           "GRIB_iDirectionIncrementInDegrees": res,
                           "GRIB_jDirectionIncrementInDegrees": res,
                           "GRIB_latitudeOfFirstGridPointInDegrees": nodes.lat[0],
                           "GRIB_latitudeOfLastGridPointInDegrees": nodes.lat[-1],
                           "GRIB_longitudeOfFirstGridPointInDegrees": nodes.lon[0],
                           "GRIB_longitudeOfLastGridPointInDegrees": nodes.lon[-1],
                           "long_name": long_name, "units": "m s**-1",
                           "standard_name": "unknown",
                           "coordinates": "number valid_time latitude longitude expver"})
            var.set_auto_maskandscale(True)      # netCDF4 packs with the attributes above
            out[name] = var
        for i, t in enumerate(t_rel):
            u, v = nodes.wind(t)
            out["u10"][i] = u
            out["v10"][i] = v
        nc.setncatts({
            "GRIB_centre": "ecmf",
            "GRIB_centreDescription": "European Centre for Medium-Range Weather Forecasts",
            "GRIB_subCentre": 0, "Conventions": "CF-1.7",
            "institution": "European Centre for Medium-Range Weather Forecasts",
            "history": "STAND-IN written by tools/make_hindcast_inputs.py (taichi_ice) in the "
                       "layout of the Copernicus Climate Data Store's NetCDF4 ERA5 files; "
                       "an analytic weather pattern, NOT ERA5 data",
        })
    tmp.replace(path)


def write_cmems(path: Path, start: dt.datetime, days: int, res: float, lat_min: float,
                lat_max: float = 90.0) -> None:
    """CMEMS daily-mean surface currents from ``start`` to ``start + days`` (module)."""
    import netCDF4
    nodes = cmems_nodes(res, lat_min, lat_max)
    land = nodes.land()
    ref = dt.datetime(1950, 1, 1, tzinfo=dt.timezone.utc)
    t_rel = DAY * np.arange(int(days) + 1)
    tmp = path.with_name(path.name + ".tmp")
    with netCDF4.Dataset(tmp, "w", format="NETCDF4") as nc:
        nc.createDimension("time", len(t_rel))
        nc.createDimension("depth", 1)
        nc.createDimension("latitude", nodes.lat.size)
        nc.createDimension("longitude", nodes.lon.size)
        depth = nc.createVariable("depth", "f4", ("depth",))
        depth.setncatts({"units": "m", "standard_name": "depth", "long_name": "Depth",
                         "positive": "down", "axis": "Z", "unit_long": "Meters",
                         "valid_min": np.float32(0.494025), "valid_max": np.float32(0.494025)})
        depth[:] = 0.494025
        lat = nc.createVariable("latitude", "f4", ("latitude",))
        lat.setncatts({"units": "degrees_north", "standard_name": "latitude",
                       "long_name": "Latitude", "axis": "Y", "unit_long": "Degrees North",
                       "valid_min": np.float32(nodes.lat[0]),
                       "valid_max": np.float32(nodes.lat[-1])})
        lat[:] = nodes.lat
        lon = nc.createVariable("longitude", "f4", ("longitude",))
        lon.setncatts({"units": "degrees_east", "standard_name": "longitude",
                       "long_name": "Longitude", "axis": "X", "unit_long": "Degrees East",
                       "valid_min": np.float32(nodes.lon[0]),
                       "valid_max": np.float32(nodes.lon[-1])})
        lon[:] = nodes.lon
        time = nc.createVariable("time", "f8", ("time",))
        time.setncatts({"units": "hours since 1950-01-01", "standard_name": "time",
                        "long_name": "Time", "axis": "T", "calendar": "gregorian",
                        "unit_long": "Hours Since 1950-01-01"})
        time[:] = ((start - ref).total_seconds() + t_rel) / 3600.0
        out = {}
        for name, std, long_name in (("uo", "eastward_sea_water_velocity", "Eastward velocity"),
                                     ("vo", "northward_sea_water_velocity",
                                      "Northward velocity")):
            var = nc.createVariable(name, "f4", ("time", "depth", "latitude", "longitude"),
                                    fill_value=np.float32(np.nan), zlib=True, complevel=1,
                                    chunksizes=(1, 1, nodes.lat.size, nodes.lon.size))
            var.setncatts({"units": "m s-1", "standard_name": std, "long_name": long_name,
                           "unit_long": "Meters per second", "cell_methods": "area: mean",
                           "valid_min": np.float32(-5.0), "valid_max": np.float32(5.0)})
            out[name] = var
        for i, t in enumerate(t_rel):
            for name, c in zip(("uo", "vo"), nodes.current(t)):
                out[name][i, 0] = np.where(land, np.nan, c).astype(np.float32)
        nc.setncatts({
            "Conventions": "CF-1.8",
            "title": "daily mean fields from Global Ocean Physics Analysis and Forecast "
                     "updated Daily",
            "institution": "Mercator Ocean International",
            "source": "MERCATOR GLO12",
            "product": "GLOBAL_ANALYSISFORECAST_PHY_001_024",
            "history": "STAND-IN written by tools/make_hindcast_inputs.py (taichi_ice) in the "
                       "layout of copernicusmarine subset's output for "
                       "cmems_mod_glo_phy-cur_anfc_0.083deg_P1D-m; an analytic current, NOT "
                       "CMEMS data",
        })
    tmp.replace(path)


def _start(text: str) -> dt.datetime:
    try:
        d = dt.datetime.fromisoformat(text)
    except ValueError:
        raise SystemExit(f"--start {text!r}: allowed: an ISO date, e.g. 2024-04-01") from None
    return d.replace(tzinfo=dt.timezone.utc) if d.tzinfo is None else d


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=CASE_DIR,
                    help="folder (default: the repository's cases/arctic_hindcast, where the "
                         "case looks)")
    ap.add_argument("--start", type=_start, default=_start("2024-04-01"),
                    help="first record, UTC (default 2024-04-01, the case's time.start)")
    ap.add_argument("--days", type=float, default=30.0,
                    help="span in days (default 30); the currents take whole days")
    ap.add_argument("--res", type=float, default=0.25,
                    help="ERA5 grid step, degrees (default 0.25, ERA5's own)")
    ap.add_argument("--current-res", type=float, default=0.25,
                    help="CMEMS grid step, degrees (default 0.25; the product's 1/12)")
    ap.add_argument("--lat-min", type=float, default=45.0,
                    help="southern latitude cut, degrees (default 45: the Arctic domain "
                         "reaches 49.9 N at its corners)")
    ap.add_argument("--packed", action="store_true",
                    help="ERA5 winds as int16 with scale_factor/add_offset (older ERA5 "
                         "NetCDF) instead of float32 (the new CDS)")
    ap.add_argument("--only", choices=("wind", "current"), default=None)
    args = ap.parse_args(argv)
    if not 0.0 <= args.lat_min < 90.0:
        raise SystemExit(f"--lat-min {args.lat_min}: allowed: 0 <= lat-min < 90")
    if args.days <= 0:
        raise SystemExit(f"--days {args.days}: allowed: > 0")
    args.out.mkdir(parents=True, exist_ok=True)
    if args.only in (None, "wind"):
        write_era5(args.out / ERA5_NAME, args.start, args.days, args.res, args.lat_min,
                   packed=args.packed)
    if args.only in (None, "current"):
        write_cmems(args.out / CMEMS_NAME, args.start, math.ceil(args.days), args.current_res,
                    args.lat_min)


if __name__ == "__main__":
    main()
