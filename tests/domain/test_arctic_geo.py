"""Geography of the idealised Arctic case: projection, land by area, cell areas and corners,
March-like ice, wind."""
import math

import numpy as np
import pytest

from taichi_ice.domain import arctic

# the shipped grid at 25 km (the CI resolution): cells [x_min + i dx, x_min + (i + 1) dx]
X_MIN, DX = -3.2e6, 25e3


def test_projection_known_points_and_round_trip():
    assert np.allclose(arctic.project(0.0, 90.0), (0.0, 0.0), atol=1e-6)
    # Independent check: ellipsoidal polar stereographic, true scale at 70 N (Snyder 1987,
    # eqs. 15-9, 14-15, 21-34) on WGS 84; 45 W is the -Y axis, 45 E the +X axis.
    a, f = 6378137.0, 1 / 298.257223563
    e = math.sqrt(f * (2 - f))

    def t(phi):
        s = math.sin(phi)
        return math.tan(math.pi / 4 - phi / 2) / ((1 - e * s) / (1 + e * s)) ** (e / 2)

    pc = math.radians(70.0)
    mc = math.cos(pc) / math.sqrt(1 - (e * math.sin(pc)) ** 2)
    rho = a * mc * t(math.radians(80.0)) / t(pc)
    for lon, expect in [(-45.0, (0.0, -rho)), (45.0, (rho, 0.0)), (135.0, (0.0, rho)),
                        (-135.0, (-rho, 0.0))]:
        assert np.allclose(arctic.project(lon, 80.0), expect, atol=1e-3)
    lon = np.array([-170.0, -45.0, 0.0, 16.0, 100.0, 179.0])
    lat = np.array([55.0, 72.0, 79.0, 78.5, 65.0, 89.0])
    lo, la = arctic.lonlat(*arctic.project(lon, lat))
    assert np.allclose(lo, lon, atol=1e-9) and np.allclose(la, lat, atol=1e-9)


def test_numpy_inverse_matches_pyproj():
    """fast_lonlat (the land sampling's inverse) against pyproj's, over the whole plane of
    the case and beyond, the pole and the antimeridian (X = -Y, X < 0) included."""
    rng = np.random.default_rng(3)
    X = np.concatenate([rng.uniform(-6e6, 6e6, 20000), [0.0, 1.0, -1e6, 2e6, 0.0]])
    Y = np.concatenate([rng.uniform(-6e6, 6e6, 20000), [0.0, 0.0, 1e6, -3e6, 5e-3]])
    lon, lat = arctic.lonlat(X, Y)
    flon, flat = arctic.fast_lonlat(X, Y)
    assert np.all((flon >= -180.0) & (flon < 180.0))
    assert np.abs(flat - lat).max() < 1e-9
    far = np.hypot(X, Y) > 1.0                        # (the pole's longitude is arbitrary)
    assert np.abs(((flon - lon + 180.0) % 360.0 - 180.0)[far]).max() < 1e-9
    assert arctic.latitude_of_radius(0.0) == 90.0


def test_areal_scale_matches_pyproj():
    from pyproj import Proj
    lat = np.array([90.0, 89.9, 85.0, 80.0, 70.0, 60.0, 50.0, 30.0])
    lon = np.linspace(-170.0, 170.0, len(lat))
    expect = Proj(arctic.CRS_MODEL).get_factors(lon, lat).areal_scale
    np.testing.assert_allclose(arctic.areal_scale(lat), expect, rtol=1e-9)
    assert arctic.areal_scale(70.0) == pytest.approx(1.0, abs=1e-12)


def test_globe_land_is_global_land_mask():
    """The sampler's own indexing of the GLOBE array gives globe.is_land's answer, edges
    of its ranges included (a later global-land-mask that changed its layout fails here)."""
    from global_land_mask import globe
    rng = np.random.default_rng(4)
    lon = np.concatenate([rng.uniform(-180, 180, 200000), [-180.0, 180.0, 0.0, 179.999]])
    lat = np.concatenate([rng.uniform(40, 90, 200000), [90.0, 60.0, -90.0, 89.99999]])
    np.testing.assert_array_equal(arctic.globe_land(lon, lat), globe.is_land(lat, lon))


def test_samples_per_side():
    """About 1 km apart, at least 5 x 5: 25, 10 and 5 a side at 25, 10 and 2.5 km."""
    assert [arctic.samples_per_side(d, d) for d in (25e3, 10e3, 2.5e3, 1e3)] == [25, 10, 5, 5]
    assert arctic.samples_per_side(12e3, 20e3) == 20
    assert arctic.samples_per_side(10000.000001, 10e3) == 10


def _sampled(x_min, y_min, nx, ny, dx, dy, sub):
    """Reference land fraction: every cell's sub x sub points, inverse-projected by pyproj
    and looked up by globe.is_land (neither of the sampler's own shortcuts)."""
    from global_land_mask import globe
    off = (np.arange(sub) + 0.5) / sub
    X = x_min + (np.arange(nx)[:, None] + off[None, :]).ravel() * dx
    Y = y_min + (np.arange(ny)[:, None] + off[None, :]).ravel() * dy
    lon, lat = arctic.lonlat(*np.meshgrid(X, Y, indexing="ij"))
    land = globe.is_land(np.clip(lat, -90.0, 90.0), (lon + 180.0) % 360.0 - 180.0)
    return land.reshape(nx, sub, ny, sub).mean(axis=(1, 3))


def _block(lon, lat, n, dx):
    """(x_min, y_min, n, n, dx, dx): n x n cells of the shipped grid's alignment around
    (lon, lat)."""
    X, Y = arctic.project(lon, lat)
    i, j = round((X - X_MIN) / dx) - n // 2, round((Y - X_MIN) / dx) - n // 2
    return X_MIN + i * dx, X_MIN + j * dx, n, n, dx, dx


@pytest.mark.parametrize("where, lon, lat, n, dx", [
    ("Svalbard and the Barents Sea", 17.0, 78.5, 24, 25e3),
    ("the pole (its cell spans every longitude)", 0.0, 90.0, 8, 25e3),
    ("Wrangel Island, across the antimeridian", 180.0, 71.2, 16, 10e3),
    ("Bering Strait", -169.0, 66.0, 12, 25e3),
    ("the Lofoten and the Norwegian fjords", 15.0, 68.5, 24, 10e3),
    ("the Canadian Archipelago at 2.5 km", -95.0, 74.0, 24, 2.5e3),
])
def test_land_fraction_is_that_of_sampling_every_cell(where, lon, lat, n, dx):
    """The cells the sampler skips (all GLOBE pixels of a box around them land, or all
    water) are exactly those whose every sample agrees: equal to sampling every cell."""
    cells = _block(lon, lat, n, dx)
    frac = arctic.land_fraction(*cells)
    assert frac.shape == (n, n) and frac.dtype == np.float64
    np.testing.assert_array_equal(frac, _sampled(*cells, arctic.samples_per_side(dx, dx)))
    if "pole" not in where:
        assert ((frac > 0) & (frac < 1)).sum() >= n // 2, "no coast in the block"


def _cell(lon, lat, dx=DX):
    X, Y = arctic.project(lon, lat)
    i, j = int((X - X_MIN) // dx), int((Y - X_MIN) // dx)
    return i, j, (X_MIN + i * dx, X_MIN + j * dx, 1, 1, dx, dx)


def _centre_point_land(cells):
    """The mask before issue 18: land where the cell's centre is."""
    x_min, y_min, _, _, dx, dy = cells
    return int(arctic.land_mask(*arctic.lonlat(x_min + 0.5 * dx, y_min + 0.5 * dy)))


@pytest.mark.parametrize("lon, lat", [(17.0, 78.5), (-8.4, 71.05), (-135.3, 68.7),
                                      (26.6, 78.72), (-168.95, 65.76), (60.0, 73.0)])
def test_land_fraction_against_a_dense_reference(lon, lat):
    """Against 100 x 100 points a cell (pyproj, globe.is_land): the 25 x 25 samples of a
    25 km cell are within 0.02 of it (0.009 at most over 40 coastal cells measured)."""
    _, _, cells = _cell(lon, lat)
    assert abs(arctic.land_fraction(*cells)[0, 0] - _sampled(*cells, 100)[0, 0]) < 0.02


def test_central_spitsbergen_is_land_by_area():
    """Issue 18: the 25 km cell of 78.5 N 17 E is 88 % land, but its centre is in a fjord,
    so the centre-point mask made it sea."""
    _, _, cells = _cell(17.0, 78.5)
    assert _centre_point_land(cells) == 0
    frac = arctic.land_fraction(*cells)[0, 0]
    assert 0.85 < frac < 0.92 and frac > arctic.LAND_THRESHOLD
    # the same cell of the whole 25 km grid (a cell's fraction depends on it alone)
    geo = arctic.Geography(_config(DX))
    i, j, _ = _cell(17.0, 78.5)
    assert geo.land_fraction[i, j] == frac and geo.land[i, j] == 1
    assert geo.concentration[i, j] == 0.0 and geo.thickness[i, j] == 0.0


def _config(dx):
    from pathlib import Path

    from taichi_ice.config import load_case
    return load_case(Path(__file__).resolve().parents[2] / "cases" / "arctic.toml",
                     [f"grid.dx={dx}"])


# Small islands on which a 25 km cell's centre falls: each is smaller than half the cell
# (published areas), so the cell is sea by area whatever the mask's details, and the
# centre-point mask made it land.
SMALL_ISLANDS = [("Zhokhov Island", 152.8, 76.15, 77.0),
                 ("Svenskoya, Kong Karls Land", 26.6, 78.72, 137.0),
                 ("the Diomede Islands", -168.95, 65.76, 29.0 + 7.3)]


@pytest.mark.parametrize("name, lon, lat, km2", SMALL_ISLANDS)
def test_a_cell_centred_on_a_small_island_is_sea(name, lon, lat, km2):
    _, _, cells = _cell(lon, lat)
    area = arctic.cell_area(*cells)[0, 0]
    assert km2 * 1e6 < 0.5 * area                       # the island is under half the cell
    assert _centre_point_land(cells) == 1, name         # the old rule: land
    frac = arctic.land_fraction(*cells)[0, 0]
    assert 0.0 < frac < 0.25 and frac <= km2 * 1e6 / area * 1.25, (name, frac)


@pytest.mark.parametrize("name, lon, lat, km2, r", [
    ("Bjornoya (Bear Island)", 19.0, 74.43, 178.0, 2), ("Hopen", 25.0, 76.5, 47.0, 2),
    ("Jan Mayen", -8.5, 71.0, 377.0, 2), ("Bennett Island", 149.5, 76.7, 150.0, 2),
    ("Zhokhov Island", 152.8, 76.15, 77.0, 1)])
def test_land_area_of_isolated_islands(name, lon, lat, km2, r):
    """Land fraction times cell area, summed over the (2 r + 1)^2 25 km cells around an
    island whose outer ring has no land, against its published area: within 25 % (the
    1 km mask's rendering of islands 5 to 50 km long; measured -17 % to +8 %)."""
    i, j, _ = _cell(lon, lat)
    cells = (X_MIN + (i - r) * DX, X_MIN + (j - r) * DX, 2 * r + 1, 2 * r + 1, DX, DX)
    land = arctic.land_fraction(*cells) * arctic.cell_area(*cells)
    ring = land.copy()
    ring[1:-1, 1:-1] = 0.0
    assert ring.sum() == 0.0, name                       # isolated: the block holds it all
    assert land.sum() / 1e6 == pytest.approx(km2, rel=0.25), name


def _geodesic_area(x_min, y_min, lx, ly, step=250.0):
    """Area (m2) on WGS 84 of the plane's rectangle, by pyproj.Geod: its edges (straight
    in the plane) through points ``step`` apart, joined by geodesics (the error of that
    falls with step^2: 1.4e-10 of the area at 250 m, 2e-9 at 1 km)."""
    from pyproj import Geod
    sx, sy = np.arange(0.0, lx, step), np.arange(0.0, ly, step)
    X = np.concatenate([x_min + sx, np.full(len(sy), x_min + lx), x_min + lx - sx,
                        np.full(len(sy), x_min)])
    Y = np.concatenate([np.full(len(sx), y_min), y_min + sy, np.full(len(sx), y_min + ly),
                        y_min + ly - sy])
    area, _ = Geod(ellps="WGS84").polygon_area_perimeter(*arctic.lonlat(X, Y))
    return abs(area)


@pytest.mark.parametrize("x_min, y_min, nx, ny, dx", [
    (600e3, -1075e3, 20, 20, 25e3),        # Svalbard
    (-250e3, -250e3, 20, 20, 25e3),        # the pole
    (-1.55e6, 1.35e6, 30, 24, 10e3),       # across the antimeridian
    (2.0e6, -3.2e6, 40, 40, 2.5e3),        # 57 N, the grid's far corner
])
def test_cell_area_sums_to_the_ellipsoidal_area(x_min, y_min, nx, ny, dx):
    area = arctic.cell_area(x_min, y_min, nx, ny, dx, dx)
    assert area.shape == (nx, ny)
    expect = _geodesic_area(x_min, y_min, nx * dx, ny * dx)
    assert area.sum() == pytest.approx(expect, rel=1e-9)
    # each cell: the plane's dx dy over the areal scale at its centre, to O(dx^2)
    lon, lat = arctic.lonlat(*arctic.cell_centres(x_min, y_min, nx, ny, dx, dx))
    np.testing.assert_allclose(area, dx * dx / arctic.areal_scale(lat), rtol=2e-6)


def test_cell_vertices():
    """Corners of each cell: pyproj's lon/lat of (x0, y0), (x1, y0), (x1, y1), (x0, y1),
    counter-clockwise in longitude-latitude (positive shoelace area), longitudes within
    180 degrees of the cell's centre (continuous across the antimeridian)."""
    x_min, y_min, n, dx = -1.55e6, 1.35e6, 6, 50e3          # about 180 E, 75 N
    lon, lat = arctic.cell_vertices(x_min, y_min, n, n, dx, dx)
    assert lon.shape == lat.shape == (n, n, 4)
    xe, ye = x_min + np.arange(n + 1) * dx, y_min + np.arange(n + 1) * dx
    for k, (a, b) in enumerate([(0, 0), (1, 0), (1, 1), (0, 1)]):
        plon, plat = arctic.lonlat(*np.meshgrid(xe[a:n + a], ye[b:n + b], indexing="ij"))
        assert np.abs(((lon[..., k] - plon + 180.0) % 360.0 - 180.0)).max() < 1e-9
        assert np.abs(lat[..., k] - plat).max() < 1e-9
    clon, _ = arctic.lonlat(*arctic.cell_centres(x_min, y_min, n, n, dx, dx))
    assert np.abs(lon - clon[..., None]).max() < 180.0
    assert (lon.max(axis=-1) > 180.0).any() or (lon.min(axis=-1) < -180.0).any()
    shoelace = 0.5 * sum(lon[..., k] * lat[..., (k + 1) % 4] - lon[..., (k + 1) % 4] * lat[..., k]
                         for k in range(4))
    assert (shoelace > 0).all()


def test_cell_centres():
    X, Y = arctic.cell_centres(-1000.0, 500.0, 3, 2, 10.0, 20.0)
    assert X.shape == Y.shape == (3, 2)
    assert X[2, 0] == -1000.0 + 25.0 and Y[0, 1] == 500.0 + 30.0


@pytest.mark.parametrize("lat, lon, land", [
    (72.0, -40.0, 1),     # Greenland ice sheet
    (90.0, 0.0, 0),       # North Pole
    (78.95, 17.4, 1),     # Spitsbergen, Newtontoppen
    (79.0, 0.0, 0),       # Fram Strait
    (65.0, 100.0, 1),     # central Siberia
    (75.0, -145.0, 0),    # Beaufort Sea
    (68.0, 5.0, 0),       # Norwegian Sea
    (64.0, 264.0, 1),     # 96 W, Nunavut: lon beyond 180 is wrapped
    (89.0, 180.0, 0),     # lon = 180 accepted
])
def test_land_mask(lat, lon, land):
    m = arctic.land_mask(np.array([lon]), np.array([lat]))
    assert m.dtype == np.int8 and m[0] == land


def test_land_mask_on_a_grid():
    X, Y = arctic.cell_centres(-3e6, -3e6, 40, 40, 150e3, 150e3)
    m = arctic.land_mask(*arctic.lonlat(X, Y))
    assert m.shape == (40, 40) and 0.2 < m.mean() < 0.8


@pytest.mark.parametrize("lat, lon, ice", [
    (79.0, 0.0, True), (90.0, 0.0, True), (75.0, -145.0, True), (75.0, -65.0, True),
    (76.0, 120.0, True), (75.0, 65.0, True), (72.0, 170.0, True), (60.0, -60.0, True),
    (68.0, 5.0, False), (72.0, 35.0, False), (73.0, 20.0, False), (60.0, -30.0, False),
])
def test_ice_cover(lat, lon, ice):
    assert bool(arctic.ice_cover(lon, lat)) is ice


def test_thickness_and_concentration():
    lon = np.array([-70.0, 0.0, 120.0, 35.0, 20.0])
    lat = np.array([85.0, 90.0, 76.0, 72.0, arctic.edge_latitude(20.0) + 1e-9])
    X, Y = arctic.project(lon, lat)
    h = arctic.ice_thickness(lon, lat, X, Y)
    assert 4.0 < h[0] < 5.0 and 2.5 < h[1] < 3.5 and 1.0 < h[2] < 1.5
    assert h[3] == 0.0 and abs(h[4] - 0.5) < 1e-6
    n = arctic.ice_concentration(lon, lat)
    assert np.allclose(n[:3], 1.0) and n[3] == 0.0 and abs(n[4] - 0.9) < 1e-6


def _tangential(w, xc, yc, r, t=0.0, n=72):
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    X, Y = xc + r * np.cos(th), yc + r * np.sin(th)
    u, v = w.numpy_wind(X, Y, t)
    return u * -np.sin(th) + v * np.cos(th), np.hypot(u, v)   # counter-clockwise component


def test_beaufort_high_is_clockwise_with_peak_at_radius():
    w = arctic.ArcticWind()    # at t = 0 the cyclone sits at 70 N 0 E, > 3000 km away
    tang, _ = _tangential(w, w.bx, w.by, 400e3)
    assert np.all(tang < 0)
    # curl by finite differences at the centre: negative (anticyclonic)
    d = 10e3
    _, vE = w.numpy_wind(w.bx + d, w.by, 0.0)
    _, vW = w.numpy_wind(w.bx - d, w.by, 0.0)
    uN, _ = w.numpy_wind(w.bx, w.by + d, 0.0)
    uS, _ = w.numpy_wind(w.bx, w.by - d, 0.0)
    assert (vE - vW) / (2 * d) - (uN - uS) / (2 * d) < 0
    radii = np.linspace(100e3, 2000e3, 96)
    speed = [_tangential(w, w.bx, w.by, r)[1].mean() for r in radii]
    assert abs(radii[int(np.argmax(speed))] - 800e3) < 41e3
    assert abs(max(speed) - 8.0) < 0.05


def test_cyclone_track_and_sense():
    w = arctic.ArcticWind(beaufort_speed=0.0, inflow_deg=0.0)
    assert np.allclose(w.centre(-5.0), arctic.project(0.0, 70.0))
    assert np.allclose(w.centre(1e7), arctic.project(120.0, 85.0))
    c0, c1 = np.array(w.centre(1000.0)), np.array(w.centre(2000.0))
    assert abs(np.hypot(*(c1 - c0)) - 8.0 * 1000.0) < 1e-6
    tang, speed = _tangential(w, *w.centre(1e5), 400e3, t=1e5)
    assert np.all(tang > 0) and np.allclose(tang, 15.0) and np.allclose(speed, 15.0)


def test_inflow_turns_toward_low_pressure():
    w = arctic.ArcticWind(beaufort_speed=0.0, inflow_deg=20.0)
    cx, cy = w.centre(0.0)
    u, v = w.numpy_wind(cx + 400e3, cy, 0.0)      # east of the low: inward = -x
    assert u < 0 and abs(math.degrees(math.atan2(-u, v)) - 20.0) < 1e-9
    w = arctic.ArcticWind(cyclone_speed=0.0, inflow_deg=20.0)
    u, v = w.numpy_wind(w.bx + 400e3, w.by, 0.0)  # east of the high: outward = +x
    assert u > 0 and v < 0


def test_taichi_fill_matches_numpy(arch, fp_tol):
    from taichi_ice.core.grid import Grid
    nx, ny, dx, dy, x_min, y_min = 24, 20, 150e3, 160e3, -2.5e6, -2.0e6
    g, w, t = Grid(nx, ny, dx, dy), arctic.ArcticWind(), 1.5e5
    w.fill(g, x_min, y_min, *w.centre(t))
    xu, yu = np.meshgrid(x_min + np.arange(nx + 1) * dx, y_min + (np.arange(ny) + 0.5) * dy,
                         indexing="ij")
    xv, yv = np.meshgrid(x_min + (np.arange(nx) + 0.5) * dx, y_min + np.arange(ny + 1) * dy,
                         indexing="ij")
    u, v = w.numpy_wind(xu, yu, t)[0], w.numpy_wind(xv, yv, t)[1]
    scale = max(np.abs(u).max(), np.abs(v).max())
    assert scale > 5.0
    tol = max(1e-6, 5 * fp_tol) * scale        # f32 on GPU backends
    assert np.abs(g.wind_u.to_numpy() - u).max() <= tol
    assert np.abs(g.wind_v.to_numpy() - v).max() <= tol
