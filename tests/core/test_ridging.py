"""Test 1 of the paper: the steady ridge against Eq. (21) (CPU)."""
import numpy as np
import pytest

from taichi_ice.core.analytic import ridge_length, ridge_profile
from taichi_ice.config import load_case
from taichi_ice.viz.render import ridge_metrics
from taichi_ice.driver.simulation import Simulation
from conftest import ROOT

CASES = ROOT / "cases"


def test_eq21_numbers_of_the_spec():
    """Ridge ~5.86 km long, edge at x ~ 14.1 km, ~0.99 m at the wall (spec Sec. 4)."""
    cfg = load_case(CASES / "ridging.toml")
    prof, edge = ridge_profile(cfg, np.array([20000.0, 19800.0]))
    assert abs(edge - 14143.0) < 5.0
    assert abs(prof[0] - 0.990) < 2e-3 and abs(prof[1] - 0.975) < 2e-3
    # the ridge holds the basin's ice volume
    c = (prof[0] ** 2 - 0.2 ** 2) / (20000.0 - edge)
    lr = ridge_length(c, 0.2, 20000.0)
    xs = np.linspace(0.0, lr, 20001)
    vol = np.trapezoid(np.sqrt(0.04 + c * xs), xs)
    assert abs(vol - 0.2 * 20000.0) < 1e-3 * 4000.0


def _check_ridge(ds, cfg, l2_max=0.05):
    met = ridge_metrics(ds, cfg)
    dx = cfg["grid"]["dx"]
    assert met["relative_l2"] < l2_max, met
    assert abs(met["edge_model"] - met["edge_analytic"]) <= 2 * dx, met
    walls = ridge_profile(cfg, np.array([0.0, cfg["domain"]["length_x"]]))[0]
    wall = float(walls.max())                         # the wall the ice is driven against
    assert abs(met["wall_model"] - wall) <= 0.10 * wall, met
    return met


@pytest.mark.slow
def test_ridging_case_matches_eq21(cpu_arch, tmp_path):
    """The case file as shipped, 20 h, at four times its time step (36 s; the drift moves
    0.03 of a cell per step either way, and CI's budget is not the run's 8000 steps):
    the width-averaged thickness on Eq. (21).  Measured: relative L2 0.861 % and the edge
    at 14.4 km at dt = 36 s, as at 9 s and 18 s.  tools/validate.py runs it exactly as
    shipped (validation/report.md)."""
    cfg = load_case(CASES / "ridging.toml", ["output.pictures=false", "time.dt=36"])
    sim = Simulation(cfg, tmp_path / "run")
    ds = sim.run().fields
    met = _check_ridge(ds, cfg)
    assert met["relative_l2"] < 0.02           # measured ~0.9 %; 5 % is the bound
    s = sim.summary
    assert s["mass_final"] == s["mass_initial"]
    assert abs(s["grid_mass_final"] - s["mass_initial"]) < 1e-6 * s["mass_initial"]
    # steady: the last two hours agree
    prof = ds["thickness"].mean("y")
    assert float(np.abs(prof.isel(time=-1) - prof.isel(time=-3)).max()) < 0.01
