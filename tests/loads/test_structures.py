"""[[structure]] tables: the loader's checks (one line each), the load from sampled ice
(thresholds, direction, failure mode), and -- in the slow layer, as its three models
compile their kernels anew (about 2 minutes here) -- loads_<name>.nc of a short basin run
with a cone and a vertical pile: CF-1.8, the same ice as a point series at the same
place, the force of the formulas, and a resumed run writing the same file as the
uninterrupted one (no record twice).  The default layer checks the writer on the shipped
Bohai case's run, which its tests make anyway (tests/ocean/test_bohai.py: the file, its
CF checks and its restart)."""
import math
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from conftest import FIXED_SOLVE_TABLE
from taichi_ice.config import ConfigError, load_case
from taichi_ice.loads import FAILURE_MODES, Structure, cone_croasdale, crushing_iso

CONE = {"name": "cone", "kind": "cone", "x": 2000.0, "y": 2000.0, "diameter": 8.0,
        "natural_frequency": 1.0}
PILE = {"name": "pile", "kind": "vertical", "x": 1000.0, "y": 3000.0, "diameter": 2.0,
        "natural_frequency": 0.8}
BASE = {"domain": {"length_x": 4000.0, "length_y": 4000.0}, "grid": {"dx": 400.0},
        "time": {"dt": 30.0, "duration": 600.0},
        "output": {"interval": 300.0, "checkpoint_interval": 300.0, "loads_interval": 60.0,
                   "series": "P@2000,2000", "series_interval": 60.0, "pictures": False},
        "ice": {"thickness": 0.3, "concentration": 0.9},
        "wind": {"speed": 15.0, "direction": 270.0}, "solver": FIXED_SOLVE_TABLE}


def case(*structures, **sections):
    return {**BASE, **sections, "structure": [dict(s) for s in structures]}


@pytest.mark.parametrize("tables, words", [
    ([{**CONE, "name": "a/b"}], ["structure[0].name", "letters"]),
    ([CONE, CONE], ["repeated"]),
    ([{k: v for k, v in CONE.items() if k != "kind"}], ["structure[0].kind", "missing"]),
    ([{**CONE, "kind": "tripod"}], ["structure[0].kind", "'vertical', 'cone'"]),
    ([{**CONE, "x": 5000.0}], ["structure[0].x", "outside the domain", "0 to 4000"]),
    ([{**CONE, "lon": 121.0}], ["x and y", "not lon"]),
    ([{k: v for k, v in CONE.items() if k != "y"}], ["x and y"]),
    ([{**CONE, "rubble_angle": 60.0}], ["rubble_angle", "below the cone angle"]),
    ([{**CONE, "friction": 0.9, "angle": 30.0}], ["friction", "tan(angle)"]),
    ([{**CONE, "method": "ralston", "top_diameter": 9.0}], ["top_diameter", "below"]),
    ([{**CONE, "diameter": -1.0}], ["structure[0].diameter", "out of range"]),
    ([{**CONE, "colour": "red"}], ["unknown key 'structure[0].colour'"]),
])
def test_bad_structure_tables_are_one_line_errors(tables, words):
    with pytest.raises(ConfigError) as err:
        load_case({**BASE, "structure": tables})
    msg = str(err.value)
    assert "\n" not in msg and all(w in msg for w in words), msg


def test_set_changes_a_structures_key():
    """``--set structure.NAME.KEY=VALUE`` (and the dict form) sets that key of that
    structure only; a name may hold dots (the key is the last part)."""
    named = {**PILE, "name": "JZ.9-1"}
    cfg = load_case(case(CONE, named), ["structure.cone.flexural_strength=0.9e6",
                                        "structure.JZ.9-1.diameter=3.5"])
    cone, pile = cfg["structure"]
    assert cone["flexural_strength"] == 0.9e6 and pile["diameter"] == 3.5
    plain = load_case(case(CONE, named))["structure"]
    assert {k: v for k, v in cone.items() if k != "flexural_strength"} == \
        {k: v for k, v in plain[0].items() if k != "flexural_strength"}
    assert plain[0]["flexural_strength"] == 0.6e6 and plain[1]["diameter"] == 2.0
    again = load_case(case(CONE, named), {"structure.cone.flexural_strength": 0.9e6})
    assert again["structure"][0] == cone


@pytest.mark.parametrize("item, words", [
    ("structure.cones.diameter=5", ["no [[structure]] named 'cones'", "cone, pile"]),
    ("structure.cone.colour=1", ["structure.NAME.KEY", "flexural_strength"]),
    ("structure.diameter=5", ["structure.NAME.KEY"]),
    ("structure.cone.diameter=-1", ["--set", "'structure.cone.diameter' = -1.0",
                                    "out of range", "> 0"]),
    ("structure.pile.kind=tripod", ["'structure.pile.kind'", "'vertical', 'cone'"]),
    ("structure.cone.angle=big", ["not a TOML value"]),
])
def test_bad_structure_overrides_are_one_line(item, words):
    with pytest.raises(ConfigError) as err:
        load_case(case(CONE, PILE), [item])
    msg = str(err.value)
    assert "\n" not in msg and all(w in msg for w in words), msg


def test_a_structure_table_reads_back_through_toml():
    """The resolved case (stored in every file, read by --resume and render) keeps the
    structures: load_case of its TOML gives the same tables."""
    import tomllib
    from taichi_ice.config import to_toml
    cfg = load_case(case(CONE, PILE))
    assert [s["name"] for s in cfg["structure"]] == ["cone", "pile"]
    assert cfg["structure"][0]["angle"] == 60.0 and cfg["structure"][0]["rideup"] is None
    again = load_case(tomllib.loads(to_toml(cfg)))
    assert again["structure"] == cfg["structure"]
    assert load_case(BASE)["structure"] == []


def test_load_is_zero_in_open_water_and_at_rest_and_follows_the_ice():
    cfg = load_case(case(CONE, PILE))
    cone = Structure.from_case(cfg["structure"][0], cfg)
    # N: 0.1 < 0.15 open water; speed 0.004 < 0.005 at rest; then moving south, east
    r = cone.evaluate(ice_thickness=np.full(4, 0.3), concentration=[0.1, 0.9, 0.9, 0.9],
                      u=[0.2, 0.004, 0.0, 0.3], v=[0.0, 0.0, -0.2, 0.0])
    assert r["failure_mode"].tolist() == [FAILURE_MODES["open_water"],
                                          FAILURE_MODES["ice_at_rest"],
                                          FAILURE_MODES["bending"], FAILURE_MODES["bending"]]
    assert r["force"][0] == r["force"][1] == 0.0
    ref = cone_croasdale(h=0.3, diameter=8.0, angle=60.0, friction=0.15,
                         flexural_strength=0.6e6, rideup=0.9, porosity=0.3, rubble_angle=40.0,
                         rubble_friction_angle=45.0, ice_friction=0.1, youngs_modulus=5e9,
                         poisson=0.3, rho_water=1010.0, rho_ice=910.0)["total"]
    assert r["force"][2] == pytest.approx(ref) and r["force"][3] == pytest.approx(ref)
    assert r["force_direction"][2] == pytest.approx(180.0)     # southward, clockwise from +y
    assert r["force_direction"][3] == pytest.approx(90.0)
    assert r["force_y"][2] == pytest.approx(-ref) and abs(r["force_x"][2]) < 1e-9 * ref
    # breaking period c_b h / v = 5 * 0.3 / 0.2 = 7.5 s; frequency ratio (1/7.5) / 1 Hz
    assert r["load_period"][2] == pytest.approx(7.5)
    assert r["frequency_ratio"][2] == pytest.approx(1 / 7.5)
    assert np.isnan(r["load_period"][0]) and np.isnan(r["force_direction"][1])
    pile = Structure.from_case(cfg["structure"][1], cfg)
    r = pile.evaluate(ice_thickness=[0.3, 0.3], concentration=[1.0, 1.0], u=[0.1, 0.5],
                      v=[0.0, 0.0])
    assert r["failure_mode"].tolist() == [FAILURE_MODES["crushing"]] * 2
    assert r["force"][0] == pytest.approx(crushing_iso(h=0.3, w=2.0, c_r=1.8e6)["total"])
    # w_e = min(2, 0.6) = 0.6: r = 8 * 1.8 * v / (0.6 pi) = 0.764 (v = 0.1, falling branch)
    # and 3.82 MPa/s (v = 0.5, brittle): lock-in possible at 0.1 m/s only, at f_n = 0.8 Hz
    assert r["stress_rate"][0] == pytest.approx(8 * 1.8 * 0.1 / (0.6 * math.pi))
    assert r["lockin"].tolist() == [1, 0]
    assert r["load_frequency"][0] == 0.8 and np.isnan(r["load_frequency"][1])


slow = pytest.mark.slow


@pytest.fixture(scope="module")
def runs(tmp_path_factory, cpu_module):
    """The basin case with a cone and a pile, 600 s."""
    from taichi_ice.driver.simulation import Simulation
    d = tmp_path_factory.mktemp("loads")
    cfg = load_case(case(CONE, PILE))
    Simulation(cfg, d / "full").run()
    return d, cfg


@slow
def test_loads_files_are_cf_clean(runs, cf):
    from cfcheck import assert_run_is_cf_clean
    d, _ = runs
    assert_run_is_cf_clean(d / "full", ["fields.nc", "particles.nc", "series_P.nc",
                                        "loads_cone.nc", "loads_pile.nc"], cf, calendar=False)


@slow
def test_loads_sample_the_ice_as_the_point_series_and_follow_the_formulas(runs):
    d, cfg = runs
    with xr.open_dataset(d / "full" / "loads_cone.nc") as ld, \
            xr.open_dataset(d / "full" / "series_P.nc") as se:
        assert ld["time"].values.tolist() == [60.0 * k for k in range(11)]
        for k in ("thickness", "ice_thickness", "concentration", "u_ice", "v_ice"):
            np.testing.assert_array_equal(ld[k].values, se[k].values)
        h, speed = ld["ice_thickness"].values, ld["ice_speed"].values
        moving = speed >= 0.005
        assert moving[1:].all() and not moving[0]            # at rest at t = 0, then blown
        ref = cone_croasdale(h=h[moving], diameter=8.0, angle=60.0, friction=0.15,
                             flexural_strength=0.6e6, rideup=3 * h[moving], porosity=0.3,
                             rubble_angle=40.0, rubble_friction_angle=45.0,
                             ice_friction=0.1, youngs_modulus=5e9, poisson=0.3,
                             rho_water=1010.0, rho_ice=910.0)
        np.testing.assert_allclose(ld["force"].values[moving], ref["total"], rtol=1e-12)
        assert ld["force"].values[0] == 0.0
        assert ld["failure_mode"].values.tolist() == [1] + [3] * 10
        assert ld["failure_mode"].attrs["flag_meanings"] == \
            "open_water ice_at_rest crushing bending"
        # the wind blows toward +x: the force points east (90 degrees from +y)
        np.testing.assert_allclose(ld["force_direction"].values[moving], 90.0, atol=1.0)
        np.testing.assert_allclose(ld["load_period"].values[moving],
                                   5 * h[moving] / speed[moving], rtol=1e-12)


@slow
def test_a_resumed_run_writes_the_same_loads(runs, tmp_path):
    """300 s, then --resume to 600 s: the same loads files as the run of 600 s at once,
    no sample repeated (the samples before the checkpoint come from the restart file)."""
    from taichi_ice.driver.simulation import Simulation
    d, _ = runs
    Simulation(load_case(case(CONE, PILE, time={"dt": 30.0, "duration": 300.0})),
               tmp_path / "r").run()
    with xr.open_dataset(tmp_path / "r" / "loads_cone.nc") as ds:
        assert ds.sizes["time"] == 6
    Simulation.resume(tmp_path / "r", ["time.duration=600"]).run()
    for name in ("loads_cone.nc", "loads_pile.nc"):
        with xr.open_dataset(d / "full" / name) as a, xr.open_dataset(tmp_path / "r" / name) \
                as b:
            assert a["time"].values.tolist() == b["time"].values.tolist()
            for v in a.data_vars:
                np.testing.assert_array_equal(a[v].values, b[v].values, err_msg=v)


@slow
def test_render_draws_the_load_series(runs, tmp_path):
    from taichi_ice.viz.series import loads_figure
    d, _ = runs
    with xr.open_dataset(d / "full" / "loads_pile.nc") as ds:
        p = loads_figure(ds.load(), tmp_path / "loads_pile.png", "pile")
    assert p.stat().st_size > 10_000


@slow
def test_run_result_and_open_run_give_the_loads(runs):
    from taichi_ice.output.result import open_run
    d, _ = runs
    with open_run(d / "full") as res:
        assert sorted(res.loads) == ["cone", "pile"]
        tree = res.to_datatree()
        assert tree["/loads/cone"]["force"].equals(res.loads["cone"]["force"])
