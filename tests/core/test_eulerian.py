"""The Eulerian baseline through the whole model (physics.transport = "eulerian"), the
prescribed velocities and the analytic cases' ingredients (taichi_ice/forcing/idealized.py), and
the case keys of issue 6."""
import math

import numpy as np
import pytest

import taichi_ice
from conftest import FIXED_SOLVE_TABLE, ROOT
from taichi_ice.config import ConfigError, load_case
from taichi_ice.domain.lonlat import OMEGA
from taichi_ice.forcing.idealized import cell_fraction, pattern_value
from taichi_ice.core.model import Model

EULER = {"transport": "eulerian"}


def ridge_box(**physics):
    """Ice driven against the east wall of a narrow basin: convergence and ridging."""
    return load_case({
        "domain": {"length_x": 8000.0, "length_y": 2000.0},
        "grid": {"dx": 400.0}, "time": {"dt": 9.0, "duration": 1800.0},
        "ice": {"thickness": 0.2, "concentration": 0.9},
        "wind": {"speed": 15.0, "direction": 270.0},
        "physics": physics, "output": {"pictures": False, "interval": 900.0},
        # picard, checked, at most 2 iterations: the launch count below is picard's
        "solver": {"method": "picard", "iterations": 2, "tolerance": 0.01},
    })


@pytest.mark.parametrize("scheme", ["upwind", "van_leer"])
def test_eulerian_ridging_conserves_volume_and_caps_concentration(cpu_arch, scheme):
    """Ice piled against a wall: the volume stays to round-off (walls carry no flux), N
    never exceeds N_max, and the volume the cap takes from N goes into h_i = h / N.
    (On the cpu: 200 steps cost minutes on lavapipe; the next test runs the same kernels
    on every backend.)"""
    fp_tol = 1e-15
    cfg = ridge_box(**EULER, eulerian_scheme=scheme, max_concentration=0.95)
    m = Model(cfg)
    g = m.grid
    assert m.particles is None
    v0 = float(g.thickness.to_numpy().sum())
    for _ in range(200):
        m.step()
    h, n = g.thickness.to_numpy(), g.concentration.to_numpy()
    assert abs(h.sum() - v0) <= 1e3 * fp_tol * v0
    assert n.max() <= 0.95 + fp_tol and n.min() >= 0.0 and h.min() >= 0.0
    hi = g.ice_thickness.to_numpy()
    east = n[-1].mean()
    assert east == pytest.approx(0.95, abs=1e-6)           # capped at the east wall
    assert hi[-1].mean() > 0.2 * 1.05                     # where it ridged
    np.testing.assert_allclose(hi[n > 1e-9], (h / np.where(n > 1e-9, n, 1))[n > 1e-9],
                               rtol=1e-6)
    # grid_begin, transport and the first residual, the rigid-start test (a solve), two
    # residuals more where it started from the free drift, then 4 sweeps + 1 residual
    # an iteration (the free drift's included)
    st = m.solver_stats
    assert st["free_drift_starts"] >= 1                   # the first, from rest
    assert m.launches == (200 * 2 * 3 + st["solves"] + 2 * st["free_drift_starts"]
                          + 5 * st["iterations"])


def test_issue6_kernels_on_every_backend(arch, fp_tol):
    """The Eulerian step (both schemes), Hunke's wind and gyre, the prescribed rotation
    and the midpoint drift, a few steps each on a small box: volume and mass conserved,
    N within [0, N_max], everything finite.  (The cpu runs these kernels in the tests
    around this one and in test_validate.py.)"""
    if arch == "cpu":
        pytest.skip("covered on the cpu by the other tests of this file and test_validate")
    base = {"domain": {"length_x": 64000.0, "length_y": 64000.0}, "grid": {"dx": 8000.0},
            "time": {"dt": 1800.0, "duration": 7200.0},
            "ice": {"pattern": "ramp_x", "thickness": 1.0},
            "wind": {"kind": "hunke2001"}, "current": {"kind": "gyre", "speed": 0.1},
            "physics": {"strength": "hibler", "coriolis": 1.46e-4},
            "solver": FIXED_SOLVE_TABLE}       # the solvers on vulkan: test_solvers.py
    for over in (['physics.transport="eulerian"', 'physics.eulerian_scheme="van_leer"'],
                 ['physics.transport="eulerian"'],
                 ['physics.dynamics="prescribed"', 'particles.drift="midpoint"',
                  'ice.pattern="slotted_cylinder"', "ice.size=30000.0"]):
        m = Model(load_case(base, over))
        mass0 = m.particle_mass()
        for _ in range(4):
            m.step()
        n = m.grid.concentration.to_numpy()
        assert np.isfinite(n).all() and n.min() >= -fp_tol and n.max() <= 1 + fp_tol
        assert np.isfinite(m.grid.u.to_numpy()).all()
        assert abs(m.particle_mass() - mass0) <= 100 * fp_tol * mass0, over
        if m.particles is not None:
            p = m.particles.to_numpy(("x", "y"))
            assert np.isfinite(p["x"]).all() and np.isfinite(p["y"]).all()


def test_prescribed_rotation_is_solid_body_on_the_c_grid(cpu_arch):
    cfg = load_case(ROOT / "cases" / "slotted_cylinder.toml")
    m = Model(cfg)
    g = m.grid
    u, v = g.u.to_numpy(), g.v.to_numpy()
    omega = 2 * math.pi / cfg["prescribed"]["period"]
    L = cfg["domain"]["length_y"]
    yc = (np.arange(g.ny) + 0.5) * g.dy
    np.testing.assert_allclose(u[5], omega * (yc - L / 2), rtol=1e-12)      # clockwise
    xc = (np.arange(g.nx) + 0.5) * g.dx
    np.testing.assert_allclose(v[:, 5], -omega * (xc - L / 2), rtol=1e-12)
    assert np.all(u[0] == 0) and np.all(u[-1] == 0) and np.all(v[:, 0] == 0)   # walls
    u0 = u.copy()
    m.step()
    np.testing.assert_array_equal(g.u.to_numpy(), u0)      # no momentum solve


def test_slotted_cylinder_shape():
    cfg = load_case(ROOT / "cases" / "slotted_cylinder.toml")
    cx, cy, d = 400e3, 600e3, 240e3
    x = np.array([cx, cx, cx + 0.3 * d, cx, cx + d / 12 + 1.0, cx])
    y = np.array([cy + 0.4 * d, cy - 0.3 * d, cy, cy + 0.6 * d, cy - 0.45 * d, cy - 0.49 * d])
    np.testing.assert_array_equal(pattern_value(cfg, x, y), [1, 0, 1, 0, 1, 0])
    frac = cell_fraction(cfg, 80, 80, 1e4, 1e4)
    slot = d / 6 * 5 * d / 6
    area = math.pi * (d / 2) ** 2 - slot
    assert frac.sum() * 1e8 == pytest.approx(area, rel=0.01)


def test_hunke_forcing_matches_the_formulas(cpu_arch):
    cfg = load_case(ROOT / "cases" / "box_hunke2001.toml")
    m = Model(cfg)
    g = m.grid
    t = 0.5 * cfg["time"]["dt"]                         # the first step's middle
    L = g.length_x
    s = math.sin(2 * math.pi * t / (4 * 86400.0)) - 3.0
    wu = g.wind_u.to_numpy()
    i, j = 20, 50
    x, y = i * g.dx, (j + 0.5) * g.dy
    assert wu[i, j] == pytest.approx(5 + s * math.sin(2 * math.pi * x / L) * math.sin(math.pi * y / L))
    wv = g.wind_v.to_numpy()
    x, y = (i + 0.5) * g.dx, j * g.dy
    assert wv[i, j] == pytest.approx(5 + s * math.sin(math.pi * x / L) * math.sin(2 * math.pi * y / L))
    cu, cv = g.current_u.to_numpy(), g.current_v.to_numpy()
    assert cu[3, j] == pytest.approx(0.1 * (2 * (j + 0.5) * g.dy / L - 1))
    assert cv[i, 3] == pytest.approx(-0.1 * (2 * (i + 0.5) * g.dx / L - 1))
    # the initial concentration rises linearly in x on the particles
    p = m.particles.to_numpy(("x", "concentration"))
    np.testing.assert_allclose(p["concentration"], p["x"] / L, rtol=1e-12)


def test_eulerian_run_restarts_exactly_and_samples_series(cpu_arch, tmp_path):
    """A checkpointed Eulerian run resumed half way ends with the uninterrupted run's
    fields, bit for bit (h and N are grid fields, so the checkpoint holds them); the point
    series samples the grid."""
    case = {"domain": {"length_x": 40000.0, "length_y": 40000.0}, "grid": {"dx": 4000.0},
            "time": {"dt": 600.0, "duration": 36000.0},
            "ice": {"pattern": "square", "size": 12000.0, "thickness": 0.5,
                    "concentration": 0.7},
            "wind": {"speed": 10.0, "direction": 250.0},
            "physics": {**EULER, "eulerian_scheme": "van_leer", "latitude": 75.0},
            "output": {"pictures": False, "interval": 6000.0, "series": "P@20000,20000",
                       "checkpoint_interval": 18000.0}, "solver": FIXED_SOLVE_TABLE}
    whole = taichi_ice.run(case, out=tmp_path / "whole")
    half = dict(case, time={"dt": 600.0, "duration": 18000.0})
    taichi_ice.run(half, out=tmp_path / "half")
    again = taichi_ice.resume(tmp_path / "half", ["time.duration=36000.0"])
    for var in ("thickness", "concentration", "u", "v"):
        np.testing.assert_array_equal(again.fields[var].values, whole.fields[var].values)
    import xarray as xr
    with xr.open_dataset(tmp_path / "whole" / "series_P.nc") as s:
        assert np.all(np.isfinite(s["thickness"].values))
        assert float(s["thickness"][0]) == pytest.approx(0.35, rel=1e-6)
    cfg = load_case(case)
    assert cfg["physics"]["coriolis"] == pytest.approx(2 * OMEGA * math.sin(math.radians(75)))


@pytest.mark.parametrize("change, words", [
    ({"ice": {"pattern": "square", "file": "x.nc"}}, "ice.pattern"),
    ({"physics": {"latitude": 70.0, "coriolis": 1e-4}}, "physics.latitude"),
    ({"physics": {"transport": "grid"}}, "physics.transport"),
    ({"physics": {"transport": "eulerian"}, "output": {"particle_interval": 60.0}},
     "output.particle_interval"),
    ({"wind": {"kind": "hunke2001"}, "domain": {"kind": "arctic"}}, "wind.kind"),
    ({"current": {"kind": "gyre", "file": "c.nc"}}, "current.kind"),
    ({"prescribed": {"period": -1.0}}, "prescribed.period"),
    ({"particles": {"drift": "rk4"}}, "particles.drift"),
])
def test_bad_issue6_keys(change, words):
    with pytest.raises(ConfigError) as err:
        load_case(change, check_files=False)
    assert words in str(err.value) and "\n" not in str(err.value)
