"""Test 1 of the paper: the steady ridge against Eq. (21) (CPU)."""
import numpy as np
import pytest

from taichi_ice.analytic import ridge_length, ridge_profile
from taichi_ice.config import load_case
from taichi_ice.render import ridge_metrics
from taichi_ice.simulation import Simulation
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


def test_ridging_case_matches_eq21(cpu_arch, tmp_path):
    """The case file as shipped, 20 h: the width-averaged thickness on Eq. (21)."""
    cfg = load_case(CASES / "ridging.toml", ["output.pictures=false"])
    sim = Simulation(cfg, tmp_path / "run")
    ds = sim.run()
    met = _check_ridge(ds, cfg)
    assert met["relative_l2"] < 0.02           # measured ~0.9 %; 5 % is the bound
    s = sim.summary
    assert s["mass_final"] == s["mass_initial"]
    assert abs(s["grid_mass_final"] - s["mass_initial"]) < 1e-6 * s["mass_initial"]
    # steady: the last two hours agree
    prof = ds["thickness"].mean("y")
    assert float(np.abs(prof.isel(time=-1) - prof.isel(time=-3)).max()) < 0.01


NARROW = {"domain": {"length_x": 12000.0, "length_y": 2000.0},
          "time": {"dt": 9.0, "duration": 57600.0}, "output": {"interval": 7200.0,
                                                                "pictures": False}}


@pytest.mark.parametrize("overrides", [
    ["wind.speed=20"],
    ["ice.thickness=0.3", "current.speed=0.2", "current.direction=90"],
    ["wind.speed=12", "wind.direction=90", "ice.thickness=0.15", "current.speed=0.1",
     "current.direction=270"],
])
def test_ridge_for_other_forcing(cpu_arch, overrides):
    """The same physics with other wind, current and thickness, in a basin 2 km wide (the
    ridge is one-dimensional, the width only averages), against Eq. (21) computed for the
    new values -- nothing is tuned to the shipped case.  16 h: steady for all three."""
    base = load_case(CASES / "ridging.toml")
    case = {s: dict(t) for s, t in base.items()}
    for s, t in NARROW.items():
        case[s].update(t)
    cfg = load_case(case, overrides)
    ds = Simulation(cfg, None).run()
    _check_ridge(ds, cfg)


def test_ridging_225_piles_into_north_east_corner(cpu_arch):
    cfg = load_case(CASES / "ridging_225.toml", ["time.duration=18000", "output.interval=3600"])
    ds = Simulation(cfg, None).run()
    h = ds["thickness"].isel(time=-1).values          # (y, x)
    ny, nx = h.shape
    ne = h[-3:, -3:].mean()
    assert h[-1, -1] == pytest.approx(h.max(), rel=0.05)
    assert ne > 3 * 0.2
    assert ne > 2 * h[:3, -3:].mean() and ne > 2 * h[-3:, :3].mean()
    # symmetric about the diagonal the wind blows along
    assert np.abs(h - h.T).max() < 0.1 * h.max()
    # the south-west corner has opened (the ice drifts ~3.8 km along each axis in 5 h)
    assert h[: ny // 10, : nx // 10].max() < 0.02
