"""Geography of an idealised Arctic case: grid, land, March-like ice and an idealised wind.

The model plane is EPSG:3413 (NSIDC Sea Ice Polar Stereographic North: WGS 84 ellipsoid,
polar stereographic with true scale at 70 N, central meridian 45 W, which is the negative
Y axis; 135 E is the positive Y axis, 45 E the positive X axis; the pole is (0, 0)).
Seen from above the North Pole the (X, Y) plane is right-handed, so counter-clockwise in
the plane is cyclonic.  A model coordinate x in [0, nx dx] is the projected easting
X = x_min + x, likewise Y = y_min + y, in metres; distances and winds are taken in the
projected plane (its scale factor is 1 at 70 N, ~0.97 at the pole, ~1.03 at 60 N).
Arrays are indexed [i, j] with i along x, as on :class:`taichi_ice.core.grid.Grid`.

Land is by area: a cell is land when more than half of it is land in the 1 km GLOBE mask
of ``global-land-mask`` (:func:`land_fraction`: points ~1 km apart, at least 5 x 5 a
cell, sampled only in the cells near a coast).  Cell areas (:func:`cell_area`) are true
areas on the ellipsoid; the cells' corners (:func:`cell_vertices`) are the CF bounds.
"""

import math
from functools import cached_property, lru_cache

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


# EPSG:3413 written out for numpy, for the land sampling below (points ~1 km apart over
# the shipped square are 4e7, 1.6e8 at 2.5 km): pyproj's inverse costs 410 ns a point
# here, this one 100 ns (tests/domain/test_arctic_geo.py checks it against pyproj's).  Snyder (1987), Map Projections -- A Working Manual, polar
# stereographic on the ellipsoid with a standard parallel: rho = a m_c t / t_c (21-34),
# t = tan(pi/4 - phi/2) / ((1 - e sin phi) / (1 + e sin phi))^(e/2) (15-9),
# m = cos phi / sqrt(1 - e^2 sin^2 phi) (14-15); inversely the conformal latitude
# chi = pi/2 - 2 atan t and phi from it by the series in sin 2 chi (3-5).
SEMI_MAJOR_AXIS, FLATTENING = 6378137.0, 1.0 / 298.257223563      # WGS 84
LAT_TRUE_SCALE, LON_CENTRAL = 70.0, -45.0                            # degrees
_E = math.sqrt(FLATTENING * (2.0 - FLATTENING))


def _t(phi):
    s = np.sin(phi)
    return np.tan(0.25 * np.pi - 0.5 * phi) / ((1.0 - _E * s) / (1.0 + _E * s)) ** (0.5 * _E)


_PHI_C = math.radians(LAT_TRUE_SCALE)
_M_C = math.cos(_PHI_C) / math.sqrt(1.0 - (_E * math.sin(_PHI_C)) ** 2)
_RHO_PER_T = SEMI_MAJOR_AXIS * _M_C / float(_t(_PHI_C))               # rho = _RHO_PER_T t
_E2 = _E * _E
_CHI_TO_PHI = (_E2 / 2 + 5 * _E2 ** 2 / 24 + _E2 ** 3 / 12 + 13 * _E2 ** 4 / 360,
               7 * _E2 ** 2 / 48 + 29 * _E2 ** 3 / 240 + 811 * _E2 ** 4 / 11520,
               7 * _E2 ** 3 / 120 + 81 * _E2 ** 4 / 1120,
               4279 * _E2 ** 4 / 161280)


def latitude_of_radius(rho):
    """Geodetic latitude (degrees) of the points at distance ``rho`` (m) from the pole in
    the EPSG:3413 plane (it depends on nothing else); decreasing in rho.  With
    t = tan u: chi = pi/2 - 2u, so sin 2 chi = sin 4u and cos 2 chi = -cos 4u come from t
    without trigonometry, and the series is summed by Clenshaw's recurrence."""
    t = np.asarray(rho, float) / _RHO_PER_T
    q = 1.0 / (1.0 + t * t)
    s2u, c2u = 2.0 * t * q, (1.0 - t * t) * q                # sin 2u, cos 2u
    sin2chi, cos2chi = 2.0 * s2u * c2u, s2u * s2u - c2u * c2u
    b2, b4, b6, b8 = _CHI_TO_PHI
    c = 2.0 * cos2chi
    y3 = b6 + c * b8
    y2 = b4 + c * y3 - b8
    y1 = b2 + c * y2 - y3
    return np.degrees(0.5 * np.pi - 2.0 * np.arctan(t) + sin2chi * y1)


def fast_lonlat(X, Y):
    """:func:`lonlat` in numpy: (lon, lat) in degrees, lon in [-180, 180), within 1e-9
    degree of pyproj's.  45 W is the -Y axis, longitude grows counter-clockwise."""
    X, Y = np.asarray(X, float), np.asarray(Y, float)
    lon = LON_CENTRAL + np.degrees(np.arctan2(X, -Y))
    return (lon + 180.0) % 360.0 - 180.0, latitude_of_radius(np.hypot(X, Y))


def areal_scale(lat):
    """The projection's areal scale factor k^2 at geodetic latitude ``lat`` (degrees): a
    small area A on the ellipsoid covers k^2 A of the plane (conformal: k in every
    direction).  k = rho / (a m) = m_c t / (t_c m), written with
    t / cos phi = 1 / ((1 + sin phi) ((1 - e sin phi) / (1 + e sin phi))^(e/2)), finite at
    the pole; ``pyproj.Proj.get_factors(...).areal_scale`` gives the same
    (tests/domain/test_arctic_geo.py).  1 at 70 N, 0.941 at the pole, 1.080 at 60 N."""
    s = np.sin(np.radians(np.asarray(lat, float)))
    t_over_m = np.sqrt(1.0 - _E2 * s * s) / (
        (1.0 + s) * ((1.0 - _E * s) / (1.0 + _E * s)) ** (0.5 * _E))
    k = _RHO_PER_T / SEMI_MAJOR_AXIS * t_over_m                    # m_c / t_c = rho / (a t)
    return k * k


def cell_centres(x_min, y_min, nx, ny, dx, dy):
    """Projected (X, Y) of the cell centres ((i + 1/2) dx, (j + 1/2) dy), shape (nx, ny)."""
    X = x_min + (np.arange(nx) + 0.5) * dx
    Y = y_min + (np.arange(ny) + 0.5) * dy
    return np.meshgrid(X, Y, indexing="ij")


def cell_area(x_min, y_min, nx, ny, dx, dy) -> np.ndarray:
    """True area (m2) of each cell on the WGS 84 ellipsoid, (nx, ny): the integral of
    1 / k^2 (:func:`areal_scale`) over the cell's dx dy of the plane, by 2 x 2-point
    Gauss-Legendre quadrature, 1 / k^2 -- a function of the distance from the pole alone
    -- interpolated linearly in a table 50 m apart (7e-12 off).  The quadrature's error,
    against 6 x 6 points, is below 1e-12 of the area at 25 km (the midpoint rule, dx dy /
    k^2 at the centre, is 1.3e-6 off there); tests/domain/test_arctic_geo.py sums it against
    pyproj.Geod's area of the region."""
    corner = max(abs(x_min), abs(x_min + nx * dx)), max(abs(y_min), abs(y_min + ny * dy))
    rho = np.linspace(0.0, math.hypot(*corner) + 100.0, int(math.hypot(*corner) / 50.0) + 3)
    inv_k2 = 1.0 / areal_scale(latitude_of_radius(rho))
    g = 0.5 / math.sqrt(3.0)
    area = np.zeros((nx, ny))
    for a in (0.5 - g, 0.5 + g):
        for b in (0.5 - g, 0.5 + g):
            X = (x_min + (np.arange(nx) + a) * dx)[:, None]
            Y = (y_min + (np.arange(ny) + b) * dy)[None, :]
            # (along a row the distances change smoothly: np.interp's search is cheap)
            area += np.interp(np.hypot(X, Y), rho, inv_k2)
    return area * (0.25 * dx * dy)


def cell_vertices(x_min, y_min, nx, ny, dx, dy):
    """(lon, lat) in degrees of each cell's four corners, each (nx, ny, 4), counter-clockwise
    seen from above -- (x0, y0), (x1, y0), (x1, y1), (x0, y1) -- as CF's vertex bounds
    want (the projection keeps orientation: east is counter-clockwise about the pole).  A
    corner's longitude is put within 180 degrees of the cell's centre's, so a cell across
    the antimeridian does not straddle 360 degrees (only the cell holding the pole spans
    every longitude).  Through :func:`fast_lonlat`, within 1e-9 degree of pyproj's (the
    6.6e6 corners at 2.5 km: 0.6 s, by pyproj 2.7 s)."""
    xe = x_min + np.arange(nx + 1) * dx
    ye = y_min + np.arange(ny + 1) * dy
    lon_e, lat_e = fast_lonlat(xe[:, None], ye[None, :])
    lon_c, _ = fast_lonlat(*cell_centres(x_min, y_min, nx, ny, dx, dy))
    corners = ((slice(None, -1), slice(None, -1)), (slice(1, None), slice(None, -1)),
               (slice(1, None), slice(1, None)), (slice(None, -1), slice(1, None)))
    lon = np.stack([lon_e[c] for c in corners], axis=-1)
    lat = np.stack([lat_e[c] for c in corners], axis=-1)
    lon = lon_c[..., None] + (lon - lon_c[..., None] + 180.0) % 360.0 - 180.0
    return lon, lat


# --- land by area: the fraction of each cell the 1 km GLOBE mask calls land -------------
LAND_THRESHOLD = 0.5       # a cell is land when more than this fraction of it is
SAMPLE_SPACING = 1000.0    # m: the samples' spacing, about the GLOBE mask's 1/120 degree
MIN_SAMPLES = 5            # per cell side, at least (the lonlat grids' 5 x 5)
BLOCK = 8                  # GLOBE pixels a side of the blocks of the uniformity test
CHUNK = 1 << 20            # samples at a time (bounds the memory: ~0.1 GB of temporaries)
SLAB = 1 << 18             # cells at a time of the uniformity test


def samples_per_side(dx: float, dy: float) -> int:
    """Samples along each side of a cell of dx x dy (m): one per ``SAMPLE_SPACING`` of the
    longer side, at least ``MIN_SAMPLES`` -- 25 at 25 km, 10 at 10 km, 5 at 2.5 km."""
    return max(MIN_SAMPLES, math.ceil(max(dx, dy) / SAMPLE_SPACING - 1e-9))


@lru_cache(maxsize=1)
def _globe():
    """global_land_mask's GLOBE array (True on water, (21600, 43200) from 90 N, 180 W)
    and the numbers ``globe.is_land`` turns degrees into indices with."""
    from global_land_mask import globe
    lat, lon = globe._lat, globe._lon
    return (globe._mask, float(lat[0]), float(lat[1] - lat[0]), float(lat.min()),
            float(lat.max()), float(lon[0]), float(lon[1] - lon[0]), float(lon.min()),
            float(lon.max()))


def globe_land(lon, lat) -> np.ndarray:
    """``globe.is_land(lat, lon)`` (bool), the same arithmetic on the same array, without
    its copies and range checks: lon in [-180, 180], lat in [-90, 90]."""
    water, lat0, dlat, lat_lo, lat_hi, lon0, dlon, lon_lo, lon_hi = _globe()
    i = ((np.clip(lat, lat_lo, lat_hi) - lat0) / dlat).astype(int)
    j = ((np.clip(lon, lon_lo, lon_hi) - lon0) / dlon).astype(int)
    return ~water[i, j]


@lru_cache(maxsize=2)
def _block_tables(block_rows: int):
    """Summed-area tables (int32, (block_rows + 1, 5401)) of the BLOCK x BLOCK blocks of
    GLOBE pixels, from the north edge, that hold some land and some water."""
    water = _globe()[0][:BLOCK * block_rows]
    packed = np.packbits(water, axis=1).reshape(block_rows, BLOCK, -1)  # 8 columns a byte
    out = []
    for some in ((packed != 255).any(axis=1), (packed != 0).any(axis=1)):  # land, water
        s = np.zeros((block_rows + 1, some.shape[1] + 1), np.int32)
        s[1:, 1:] = some.cumsum(axis=0, dtype=np.int32).cumsum(axis=1, dtype=np.int32)
        out.append(s)
    return tuple(out)


def _uniform(xe0, xe1, ye0, ye1) -> np.ndarray:
    """Per cell [xe0, xe1] x [ye0, ye1] (broadcast): 0 when every GLOBE pixel its points can
    fall in is water, 1 when every one is land, -1 when they are mixed.  The cell's points
    lie between the latitudes of its nearest and farthest points from the pole (latitude
    depends on that distance alone) and, unless it holds the pole, between the longitudes
    of its extreme corners (a rectangle without the origin is seen from it within the angles
    of its vertices); one pixel of margin on each side covers the round-off."""
    _, lat0, dlat, _, _, _, dlon, _, _ = _globe()
    ncol, nrow = round(360.0 / dlon), round(180.0 / -dlat)

    def near_far(a, b):
        near = np.where((a <= 0.0) & (b >= 0.0), 0.0, np.minimum(np.abs(a), np.abs(b)))
        return near, np.maximum(np.abs(a), np.abs(b))
    nx_, fx = near_far(xe0, xe1)
    ny_, fy = near_far(ye0, ye1)
    rho_near, rho_far = np.hypot(nx_, ny_), np.hypot(fx, fy)
    row0 = np.floor((latitude_of_radius(rho_near) - lat0) / dlat).astype(int) - 1
    row1 = np.floor((latitude_of_radius(rho_far) - lat0) / dlat).astype(int) + 1
    row0, row1 = np.maximum(row0, 0), np.minimum(row1, nrow - 1)
    theta = np.arctan2(0.5 * (xe0 + xe1), -0.5 * (ye0 + ye1))
    lo, hi = np.full(theta.shape, np.inf), np.full(theta.shape, -np.inf)
    for x in (xe0, xe1):
        for y in (ye0, ye1):
            d = (np.arctan2(x, -y) - theta + np.pi) % (2.0 * np.pi) - np.pi
            lo, hi = np.minimum(lo, d), np.maximum(hi, d)
    lon_lo = LON_CENTRAL + np.degrees(theta + lo) + 180.0
    lon_hi = LON_CENTRAL + np.degrees(theta + hi) + 180.0
    col0 = np.floor(lon_lo / dlon).astype(int) - 1
    col1 = np.floor(lon_hi / dlon).astype(int) + 1
    full = (rho_near == 0.0) | (col1 - col0 + 1 >= ncol)
    col1 = np.where(full, ncol - 1, col1 - col0 + col0 % ncol)
    col0 = np.where(full, 0, col0 % ncol)                 # col0 in [0, ncol), col1 >= col0
    rows = -(-(int(row1.max()) + 1) // BLOCK)
    rows = min(-(-rows // 75) * 75, nrow // BLOCK)      # in steps of 5 degrees (the cache)
    r0, r1 = row0 // BLOCK, row1 // BLOCK + 1

    def count(s, c0, c1, on):                  # blocks [r0, r1) x [c0, c1) where on
        c0, c1 = np.where(on, c0, 0), np.where(on, c1, 0)
        return s[r1, c1] - s[r0, c1] - s[r1, c0] + s[r0, c0]
    wraps = col1 >= ncol
    out = []
    for s in _block_tables(rows):
        n = count(s, col0 // BLOCK, np.minimum(col1, ncol - 1) // BLOCK + 1, True)
        n = n + count(s, 0, (col1 - ncol) // BLOCK + 1, wraps)
        out.append(n)
    land, water = out
    return np.where(land == 0, 0, np.where(water == 0, 1, -1)).astype(np.int8)


def land_fraction(x_min, y_min, nx, ny, dx, dy, sub: int | None = None) -> np.ndarray:
    """Fraction (0..1, (nx, ny)) of each cell of the EPSG:3413 grid that the 1 km GLOBE
    mask (``global_land_mask``) calls land: the share of ``sub`` x ``sub`` points at the
    centres of equal sub-cells (default :func:`samples_per_side`: ~1 km apart, at least
    5 x 5) that fall on land.  Cells whose points can only fall on water (or only on land)
    -- all the GLOBE pixels of a box around the cell are -- get 0 (1) without sampling
    (:func:`_uniform`); so the result is that of sampling every cell (4.1e7 points at 25
    and 10 km, 1.6e8 at 2.5 km), at the cost of the coasts' cells (15, 9 and 6 % of
    them).  Measured on the shipped 6400 km square, 2-core machine: 0.6 s at 25 km, 0.5 s
    at 10 km, 3.4 s at 2.5 km, after loading the GLOBE mask (3.8 s, as before) and its
    block tables (0.2 s, once a process).  Points go through :func:`fast_lonlat`."""
    sub = sub or samples_per_side(dx, dy)
    frac = np.empty((nx, ny))
    off = (np.arange(sub) + 0.5) / sub
    xe = x_min + np.arange(nx + 1) * dx
    ye = y_min + np.arange(ny + 1) * dy
    step, per = max(1, SLAB // max(ny, 1)), max(1, CHUNK // sub ** 2)   # rows, cells
    for i0 in range(0, nx, step):
        i1 = min(nx, i0 + step)
        u = _uniform(xe[i0:i1, None], xe[i0 + 1:i1 + 1, None], ye[None, :-1], ye[None, 1:])
        frac[i0:i1] = np.maximum(u, 0)
        ii, jj = np.nonzero(u < 0)
        for k in range(0, len(ii), per):
            i, j = ii[k:k + per], jj[k:k + per]
            X = x_min + (i0 + i[:, None, None] + off[None, :, None]) * dx
            Y = y_min + (j[:, None, None] + off[None, None, :]) * dy
            lon, lat = fast_lonlat(np.broadcast_to(X, (len(i), sub, sub)),
                                   np.broadcast_to(Y, (len(i), sub, sub)))
            frac[i0 + i, j] = globe_land(lon, lat).mean(axis=(1, 2))
    return frac


def land_mask(lon, lat) -> np.ndarray:
    """1 on land, 0 on ocean (int8), sampled at the given points.  Source:
    ``global_land_mask.is_land``, the 1 km (1/120 degree) GLOBE land/ocean mask; lakes
    mostly count as land.  That package wants lon in [-180, 180] (it raises outside), so
    lon is wrapped; lat is clipped to +-90 against round-off of the inverse projection.
    (The grid's cells are land by area: :func:`land_fraction`.)  Note
    :meth:`Grid.set_mask` takes the opposite convention (1 water): pass
    ``1 - land_mask(...)``."""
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
    projected coordinates ``X, Y``, ``lon, lat``, ``land_fraction`` (:func:`land_fraction`)
    and ``land`` (1 where that is above :data:`LAND_THRESHOLD`), and the initial ice
    ``thickness`` (h_i, m) and ``concentration`` per cell (0 on land and outside the
    March-like edge), all (nx, ny); ``cell_area`` (m2, :func:`cell_area`) and
    :meth:`bounds` when asked for (the output).  Particles take their cell's values."""

    def __init__(self, cfg: dict):
        from ..config import grid_shape
        a = cfg["arctic"]
        nx, ny = grid_shape(cfg)
        dx, dy = cfg["grid"]["dx"], cfg["grid"]["dy"]
        self.cells = (a["x_min"], a["y_min"], nx, ny, dx, dy)
        self.X, self.Y = cell_centres(*self.cells)
        self.lon, self.lat = lonlat(self.X, self.Y)
        self.land_fraction = land_fraction(*self.cells)
        self.land = (self.land_fraction > LAND_THRESHOLD).astype(np.int32)
        edge = {"edge_lat": a["edge_lat"], "atlantic_lat": a["atlantic_lat"]}
        water = self.land == 0
        self.thickness = np.where(water, ice_thickness(
            self.lon, self.lat, self.X, self.Y, h_base=a["h_base"], h_bump=a["h_bump"],
            h_edge=a["h_edge"], **edge), 0.0)
        self.concentration = np.where(water, ice_concentration(self.lon, self.lat, **edge), 0.0)

    @cached_property
    def cell_area(self) -> np.ndarray:
        return cell_area(*self.cells)

    def bounds(self) -> dict:
        """CF cell bounds: ``x_bnds`` (nx, 2), ``y_bnds`` (ny, 2) in metres and the
        corners' ``lon_bnds``, ``lat_bnds`` (nx, ny, 4) (:func:`cell_vertices`)."""
        x_min, y_min, nx, ny, dx, dy = self.cells
        xe, ye = x_min + np.arange(nx + 1) * dx, y_min + np.arange(ny + 1) * dy
        lon, lat = cell_vertices(*self.cells)
        return {"x_bnds": np.stack([xe[:-1], xe[1:]], axis=-1),
                "y_bnds": np.stack([ye[:-1], ye[1:]], axis=-1),
                "lon_bnds": lon, "lat_bnds": lat}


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
