"""Geography of the idealised Arctic case: projection, land, March-like ice, wind."""
import math

import numpy as np
import pytest

from taichi_ice import arctic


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
    from taichi_ice.grid import Grid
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
