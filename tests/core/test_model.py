"""The whole half-step sequence on every backend: free drift, conservation, walls."""
import numpy as np
import pytest

from conftest import FIXED_SOLVE_TABLE
from taichi_ice.core.analytic import free_drift
from taichi_ice.config import load_case
from taichi_ice.core.model import Model


def drift_case(concentration=0.6, **physics):
    return load_case({
        "domain": {"length_x": 40000.0, "length_y": 40000.0},
        "grid": {"dx": 1000.0, "dy": 1000.0},
        "time": {"dt": 60.0, "duration": 3600.0},
        "ice": {"thickness": 0.5, "concentration": concentration},
        "wind": {"speed": 12.0, "direction": 240.0},
        "current": {"speed": 0.1, "direction": 20.0},
        "physics": physics,
        "solver": FIXED_SOLVE_TABLE,
    })


def test_free_drift_matches_drag_balance(arch):
    """Loose ice (N = 0.6: strength ~ 0.6^15, negligible) feels no internal force: after
    spin-up (M / c_w ~ minutes) it drifts at the velocity that balances wind drag, water
    drag and Coriolis.  (Compact ice would not: its N^15 pressure spreads it from the
    upwind edge in a fast rarefaction wave.)  Other backends than cpu run the case with
    Coriolis only (it exercises every term; the CI budget is lavapipe's)."""
    for coriolis in (0.0, 1.46e-4) if arch == "cpu" else (1.46e-4,):
        cfg = drift_case(coriolis=coriolis)
        m = Model(cfg)
        for _ in range(60):
            m.step()
        ue, ve = free_drift(cfg)
        p = m.particles.to_numpy()
        x0 = np.asarray(p["x"])
        y0 = np.asarray(p["y"])
        # the centre of the basin: the edge effects travel ~|v| t ~ 1 km in the hour
        centre = (np.abs(x0 - 20000.0) < 8000.0) & (np.abs(y0 - 20000.0) < 8000.0)
        assert centre.sum() > 500
        np.testing.assert_allclose(p["u"][centre], ue, rtol=2e-4, atol=2e-5)
        np.testing.assert_allclose(p["v"][centre], ve, rtol=2e-4, atol=2e-5)
        u, v = m.grid.cell_velocity()
        np.testing.assert_allclose(u[15:25, 15:25], ue, rtol=2e-4, atol=2e-5)
        np.testing.assert_allclose(v[15:25, 15:25], ve, rtol=2e-4, atol=2e-5)


def test_free_drift_speed_of_the_ridging_case():
    """The spec's number: about 0.31 m/s for the 15 m/s wind of Test 1 (0.303 exactly)."""
    cfg = load_case({"wind": {"speed": 15.0, "direction": 270.0}})
    u, v = free_drift(cfg)
    assert abs(u - 0.3029) < 5e-4 and abs(v) < 1e-12


def test_mass_conserved_and_particles_stay_off_the_walls(cpu_arch):
    """Ice driven into a corner for two hours: particle masses never change, the grid
    holds the particles' mass, and no particle reaches a wall or piles onto another.
    On cpu only (it was also an hour on software Vulkan, 50 s of CI): the same kernels on
    vulkan in f64 give the cpu's fields to 1e-9 of their maxima with walls, ridging and
    the pressure (tests/driver/test_cli.py::test_vulkan_and_f32_match_cpu_f64)."""
    cfg = drift_case(concentration=1.0, coriolis=0.0)
    m = Model(cfg)
    mass0 = m.particles.mass.to_numpy().copy()
    for _ in range(120):
        m.step()
    p = m.particles.to_numpy()
    np.testing.assert_array_equal(p["mass"], mass0)
    total = mass0.sum()
    assert abs(m.grid_mass() - total) <= 1e-6 * total
    assert p["x"].min() > 0.0 and p["x"].max() < 40000.0
    assert p["y"].min() > 0.0 and p["y"].max() < 40000.0
    # piled ice is thicker but bounded: the pressure stops it long before a pile-up
    assert np.isfinite(p["ice_thickness"]).all()
    assert p["ice_thickness"].max() < 5.0
    assert p["concentration"].max() <= 1.0 + 1e-6
    # no two particles collapse onto one point (the wall treatment keeps them apart)
    xy = np.round(np.c_[p["x"], p["y"]], 3)
    assert len(np.unique(xy, axis=0)) == len(xy)


def test_ice_at_rest_stays_at_rest(cpu_arch):
    """No wind, no current: uniform ice keeps its thickness and concentration (no sign
    flip of Eq. 5 on noise, no ratchet of h_i).  On the cpu only: a long, launch-bound
    run that costs 75 s on lavapipe; the other model tests run on vulkan."""
    cfg = load_case({"domain": {"length_x": 8000.0, "length_y": 8000.0},
                     "time": {"dt": 9.0, "duration": 900.0}, "wind": {"speed": 0.0},
                     "physics": {"mohr_coulomb": "switch"}})
    m = Model(cfg)
    speeds = []
    for _ in range(4):
        for _ in range(25):
            m.step()
        p = m.particles.to_numpy()
        speeds.append(np.hypot(p["u"], p["v"]).max())
    # SPH noise (~1e-4 in N, x15 in the strength) moves the ice by micrometres per
    # second at most, and it does not grow (no sign flip, no ratchet)
    assert max(speeds) < 1e-4, speeds
    assert speeds[-1] <= 2 * max(speeds[:2]) + 1e-7, speeds
    np.testing.assert_allclose(p["ice_thickness"], 0.2, rtol=2e-3)
    np.testing.assert_allclose(p["concentration"], 1.0, rtol=2e-3)
