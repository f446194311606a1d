"""Geography of an idealised Arctic case: grid, land, March-like ice and an idealised wind.

The model plane is EPSG:3413 (NSIDC Sea Ice Polar Stereographic North: WGS 84 ellipsoid,
polar stereographic with true scale at 70 N, central meridian 45 W, which is the negative
Y axis; 135 E is the positive Y axis, 45 E the positive X axis; the pole is (0, 0)).
Seen from above the North Pole the (X, Y) plane is right-handed, so counter-clockwise in
the plane is cyclonic.  A model coordinate x in [0, nx dx] is the projected easting
X = x_min + x, likewise Y = y_min + y, in metres; distances and winds are taken in the
projected plane (its scale factor is 1 at 70 N, ~0.97 at the pole, ~1.03 at 60 N).
Arrays are indexed [i, j] with i along x, as on :class:`taichi_ice.grid.Grid`.
"""

import math
from functools import lru_cache

import numpy as np
import taichi as ti

CRS_LONLAT, CRS_MODEL = "EPSG:4326", "EPSG:3413"


@lru_cache(maxsize=None)
def _transformer(inverse: bool):
    from pyproj import Transformer
    src, dst = (CRS_MODEL, CRS_LONLAT) if inverse else (CRS_LONLAT, CRS_MODEL)
    return Transformer.from_crs(src, dst, always_xy=True)


def project(lon, lat):
    """(lon, lat) in degrees (EPSG:4326) -> projected (X, Y) in metres (EPSG:3413)."""
    return _transformer(False).transform(np.asarray(lon, float), np.asarray(lat, float))


def lonlat(X, Y):
    """Projected (X, Y) in metres (EPSG:3413) -> (lon, lat) in degrees, lon in [-180, 180]."""
    return _transformer(True).transform(np.asarray(X, float), np.asarray(Y, float))


def cell_centres(x_min, y_min, nx, ny, dx, dy):
    """Projected (X, Y) of the cell centres ((i + 1/2) dx, (j + 1/2) dy), shape (nx, ny)."""
    X = x_min + (np.arange(nx) + 0.5) * dx
    Y = y_min + (np.arange(ny) + 0.5) * dy
    return np.meshgrid(X, Y, indexing="ij")


def land_mask(lon, lat) -> np.ndarray:
    """1 on land, 0 on ocean (int8), sampled at the given points (pass cell centres: a
    cell is land when its centre is).  Source: ``global_land_mask.is_land``, the 1 km
    (1/120 degree) GLOBE land/ocean mask; lakes mostly count as land.  That package wants
    lon in [-180, 180] (it raises outside), so lon is wrapped; lat is clipped to +-90
    against round-off of the inverse projection.  Note :meth:`Grid.set_mask` takes the
    opposite convention (1 water): pass ``1 - land_mask(...)``."""
    from global_land_mask import globe
    lon = (np.asarray(lon, float) + 180.0) % 360.0 - 180.0
    lat = np.clip(np.asarray(lat, float), -90.0, 90.0)
    return np.asarray(globe.is_land(lat, lon), dtype=np.int8)


def edge_latitude(lon, edge_lat=56.0, atlantic_lat=77.0, atlantic_lon=15.0,
                  atlantic_halfwidth=90.0):
    """Latitude (deg) of the March-like ice edge as a smooth function of longitude:
    ``edge_lat + (atlantic_lat - edge_lat) cos(90 deg * dlon / atlantic_halfwidth)^2`` for
    |dlon| < atlantic_halfwidth, ``edge_lat`` elsewhere, dlon = lon - atlantic_lon.

    The numbers are read by eye off the NSIDC March median ice extent (1981-2010): on the
    Pacific and Canadian side the ice reaches ~55-60 N (Bering Sea ~57-60 N, Labrador
    coast ~53-56 N, Hudson Bay fully covered), hence ``edge_lat = 56``; warm Atlantic
    inflow keeps the Norwegian Sea and the southern Barents Sea open, the edge lying at
    ~75-77 N between Svalbard and Novaya Zemlya, hence a bump peaking at ``atlantic_lat
    = 77`` N at ``atlantic_lon = 15`` E (the Norwegian Atlantic Current / West Spitsbergen
    Current).  With these defaults the edge is ~75.6 N at 0 E (Fram Strait, 79 N, is
    covered), ~74.5 N at 35 E, ~70 N at 20 W and 50 E, ~66.5 N at 30 W (Denmark Strait)
    and 60 E, ~61 N at 45 W (south of Cape Farewell open).  Ignored: the Baltic, Okhotsk
    and the East Greenland ice tongue, which a smooth function of longitude cannot hold."""
    dlon = (np.asarray(lon, float) - atlantic_lon + 180.0) % 360.0 - 180.0
    c = np.cos(np.radians(np.clip(dlon * 90.0 / atlantic_halfwidth, -90.0, 90.0)))
    return edge_lat + (atlantic_lat - edge_lat) * c * c


def ice_cover(lon, lat, **edge) -> np.ndarray:
    """True where lat >= :func:`edge_latitude` (keywords ``edge_lat``, ``atlantic_lat``,
    ``atlantic_lon``, ``atlantic_halfwidth`` as there).  Geographic only: land is not
    removed (combine with :func:`land_mask`)."""
    return np.asarray(lat, float) >= edge_latitude(lon, **edge)


def ice_concentration(lon, lat, c_edge=0.9, margin_deg=1.5, **edge) -> np.ndarray:
    """Concentration N: 1 in the pack, ramping linearly down to ``c_edge`` = 0.9 at the
    edge over the ``margin_deg`` = 1.5 deg (~170 km) of latitude south of the pack, 0
    outside the ice cover.  ~100-200 km is the usual width of the winter marginal ice
    zone; 0.9 keeps the March pack near compact (round numbers, not fitted)."""
    d = np.asarray(lat, float) - edge_latitude(lon, **edge)
    n = c_edge + (1.0 - c_edge) * np.clip(d / margin_deg, 0.0, 1.0)
    return np.where(d >= 0.0, n, 0.0)


def ice_thickness(lon, lat, X, Y, h_base=1.2, h_bump=3.3, bump_lat=85.0, bump_lon=-70.0,
                  bump_radius=800e3, h_edge=0.5, taper_deg=3.0, **edge) -> np.ndarray:
    """Ice thickness h_i (m, of the ice, not the cell mean N h_i); 0 outside the cover.

    Pack: ``h_base + h_bump exp(-d^2 / bump_radius^2)``, d the projected distance to
    (``bump_lat``, ``bump_lon``) = (85 N, 70 W), north of Ellesmere Island.  The pattern is
    that of the Bourke & Garrett (1987) submarine-sonar climatology and later ICESat
    winter fields: thickest, ~4-5 m (here 4.5 m), against north Greenland and the Canadian
    Archipelago where the Beaufort Gyre and the Transpolar Drift pile the ice up; ~3 m at
    the pole (here 3.3 m, 540 km away), ~2 m across the central Arctic (here 2.3 m at
    80 N 20 W, 1.7 m at 85 N 110 E); ~1-1.5 m on the Siberian shelves, where the ice is
    first-year (here 1.2 m; also ~1.3 m in the southern Beaufort Sea, thinner than
    observed there, a limit of a single bump).  Towards the edge
    the thickness tapers linearly to ``h_edge`` = 0.5 m, the thin young ice of the
    marginal seas, over the last ``taper_deg`` = 3 deg (~330 km) of latitude."""
    bx, by = project(bump_lon, bump_lat)
    d2 = (np.asarray(X, float) - bx) ** 2 + (np.asarray(Y, float) - by) ** 2
    pack = h_base + h_bump * np.exp(-d2 / bump_radius ** 2)
    d = np.asarray(lat, float) - edge_latitude(lon, **edge)
    w = np.clip(d / taper_deg, 0.0, 1.0)
    return np.where(d >= 0.0, h_edge + (pack - h_edge) * w, 0.0)


def _vortex_np(dx, dy, speed, radius, sense, ca, sa):
    """Wind (u, v) of a vortex at offset (dx, dy) from its centre (see ArcticWind)."""
    f = sense * speed / radius * np.exp(0.5 * (1.0 - (dx * dx + dy * dy) / radius ** 2))
    return f * (-ca * dy - sa * dx), f * (ca * dx - sa * dy)


@ti.func
def _vortex(dx, dy, speed: ti.template(), radius: ti.template(), sense: ti.template(),
            ca: ti.template(), sa: ti.template()):
    f = sense * speed / radius * ti.exp(0.5 * (1.0 - (dx * dx + dy * dy) / (radius * radius)))
    return ti.Vector([f * (-ca * dy - sa * dx), f * (ca * dx - sa * dy)])


@ti.data_oriented
class ArcticWind:
    """Idealised 10 m wind: a stationary Beaufort-high anticyclone plus a travelling cyclone.

    Each vortex has the tangential profile ``u_theta(r) = V (r/R) exp((1 - (r/R)^2) / 2)``
    (a Gaussian-pressure vortex: solid-body core, peak V at r = R, Gaussian decay beyond),
    clockwise (anticyclonic) for the high and counter-clockwise (cyclonic) for the low, r
    the projected-plane distance.  Both are then rotated counter-clockwise by
    ``inflow_deg`` = 20 deg, the cross-isobar turning of the surface wind towards low
    pressure (inward for the low, outward for the high) by friction in the atmospheric
    Ekman layer, typically 20-30 deg over sea ice; 0 gives the purely tangential
    (geostrophic-like) wind.  Rotation keeps the speed, so max |u| = V at r = R.

    Defaults: Beaufort high at 76 N, 150 W (the mean winter Beaufort Sea High of SLP
    climatologies, e.g. Serreze & Barrett 2011), 8 m/s at 800 km (a gyre spanning the
    Canada Basin; a strong episode rather than the weaker mean).  Cyclone: a North
    Atlantic storm entering through the
    Greenland/Norwegian Sea at 70 N, 0 E and moving along the Atlantic storm track across
    the Eurasian Basin to 85 N, 120 E, its centre moving at 8 m/s (~700 km/day, a typical
    synoptic translation speed) along the straight line in the projected plane, 15 m/s at
    400 km (a strong synoptic Arctic cyclone; round numbers, not fitted to a case).  Before ``cyclone_t0`` (s) the cyclone sits at
    its start point and after reaching the end point it stays there at full strength (the
    kernel receives only the centre, so there is no fading).

    All parameters are python floats read by the kernel as compile-time constants: set
    them in the constructor, not afterwards.  ``numpy_wind`` and ``fill`` give projected-
    plane components (m/s, the direction the air moves towards).
    """

    def __init__(self, beaufort_lat=76.0, beaufort_lon=-150.0, beaufort_speed=8.0,
                 beaufort_radius=800e3, cyclone_start_lat=70.0, cyclone_start_lon=0.0,
                 cyclone_end_lat=85.0, cyclone_end_lon=120.0, cyclone_track_speed=8.0,
                 cyclone_speed=15.0, cyclone_radius=400e3, cyclone_t0=0.0, inflow_deg=20.0):
        self.beaufort_speed, self.beaufort_radius = float(beaufort_speed), float(beaufort_radius)
        self.cyclone_speed, self.cyclone_radius = float(cyclone_speed), float(cyclone_radius)
        self.cyclone_track_speed, self.cyclone_t0 = float(cyclone_track_speed), float(cyclone_t0)
        self.inflow_deg = float(inflow_deg)
        self.ca, self.sa = math.cos(math.radians(inflow_deg)), math.sin(math.radians(inflow_deg))
        self.bx, self.by = (float(c) for c in project(beaufort_lon, beaufort_lat))
        self.x0, self.y0 = (float(c) for c in project(cyclone_start_lon, cyclone_start_lat))
        self.x1, self.y1 = (float(c) for c in project(cyclone_end_lon, cyclone_end_lat))
        self.track_length = math.hypot(self.x1 - self.x0, self.y1 - self.y0)

    def centre(self, t: float) -> tuple[float, float]:
        """Projected (Xc, Yc) of the cyclone at time t (s)."""
        s = 0.0
        if self.track_length > 0.0:
            s = (float(t) - self.cyclone_t0) * self.cyclone_track_speed / self.track_length
            s = min(max(s, 0.0), 1.0)
        return self.x0 + s * (self.x1 - self.x0), self.y0 + s * (self.y1 - self.y0)

    def numpy_wind(self, X, Y, t: float):
        """Wind (u, v) (m/s) at projected (X, Y) (m) at time t (s)."""
        cx, cy = self.centre(t)
        X, Y = np.asarray(X, float), np.asarray(Y, float)
        ub, vb = _vortex_np(X - self.bx, Y - self.by, self.beaufort_speed,
                            self.beaufort_radius, -1.0, self.ca, self.sa)
        uc, vc = _vortex_np(X - cx, Y - cy, self.cyclone_speed, self.cyclone_radius,
                            1.0, self.ca, self.sa)
        return ub + uc, vb + vc

    @ti.func
    def _wind(self, X, Y, cx, cy):
        return (_vortex(X - self.bx, Y - self.by, self.beaufort_speed, self.beaufort_radius,
                        -1.0, self.ca, self.sa)
                + _vortex(X - cx, Y - cy, self.cyclone_speed, self.cyclone_radius,
                          1.0, self.ca, self.sa))

    @ti.kernel
    def fill(self, g: ti.template(), x_min: float, y_min: float, cx: float, cy: float):
        """Write g.wind_u at the U faces (x_min + i dx, y_min + (j + 1/2) dy) and g.wind_v
        at the V faces, for the cyclone centre (cx, cy) = ``centre(t)``."""
        for i, j in ti.ndrange(g.nx + 1, g.ny):
            g.wind_u[i, j] = self._wind(x_min + i * g.dx, y_min + (j + 0.5) * g.dy, cx, cy)[0]
        for i, j in ti.ndrange(g.nx, g.ny + 1):
            g.wind_v[i, j] = self._wind(x_min + (i + 0.5) * g.dx, y_min + j * g.dy, cx, cy)[1]


class Geography:
    """The Arctic case's grid in geographic terms, from a checked configuration: cell-centre
    projected coordinates ``X, Y``, ``lon, lat``, ``land`` (1 on land), and the initial
    ice ``thickness`` (h_i, m) and ``concentration`` per cell (0 on land and outside the
    March-like edge), all (nx, ny).  Particles take their cell's values."""

    def __init__(self, cfg: dict):
        from .config import grid_shape
        a = cfg["arctic"]
        nx, ny = grid_shape(cfg)
        dx, dy = cfg["grid"]["dx"], cfg["grid"]["dy"]
        self.X, self.Y = cell_centres(a["x_min"], a["y_min"], nx, ny, dx, dy)
        self.lon, self.lat = lonlat(self.X, self.Y)
        self.land = land_mask(self.lon, self.lat).astype(np.int32)
        edge = {"edge_lat": a["edge_lat"], "atlantic_lat": a["atlantic_lat"]}
        water = self.land == 0
        self.thickness = np.where(water, ice_thickness(
            self.lon, self.lat, self.X, self.Y, h_base=a["h_base"], h_bump=a["h_bump"],
            h_edge=a["h_edge"], **edge), 0.0)
        self.concentration = np.where(water, ice_concentration(self.lon, self.lat, **edge), 0.0)


def wind_from_config(cfg: dict) -> ArcticWind:
    a = cfg["arctic"]
    return ArcticWind(beaufort_speed=a["beaufort_speed"], beaufort_radius=a["beaufort_radius"],
                      cyclone_speed=a["cyclone_speed"], cyclone_radius=a["cyclone_radius"],
                      cyclone_track_speed=a["cyclone_track_speed"], inflow_deg=a["inflow_angle"])


def particle_count(cfg: dict) -> int:
    """Particles the case seeds (``per_cell``^2 in each water cell with ice), without
    building the model: e.g. how many a resolution gives before allocating them."""
    geo = Geography(cfg)
    ice = (geo.land == 0) & (geo.concentration > 0) & (geo.thickness > 0)
    return int(ice.sum()) * cfg["particles"]["per_cell"] ** 2
