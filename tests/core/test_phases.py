"""The model's named phase timers (core/timers.py) and its unfused stages
(Model.stage_calls): every phase is counted and timed when the timers are on, timing
changes nothing, and the stages called in order do the fused half-step's work."""
import time

import numpy as np
import pytest
import taichi as ti

from conftest import FIXED_SOLVE_TABLE
from taichi_ice.config import load_case
from taichi_ice.core.model import Model
from taichi_ice.core.timers import PhaseTimers

HALF_STEP_PHASES = ("p2g", "momentum", "transport")


def small_case(**physics):
    """Compact ice in a 16 km basin under a wind from 240 degrees, the particles put in
    bin order every second step."""
    return load_case({
        "domain": {"length_x": 16000.0, "length_y": 16000.0},
        "grid": {"dx": 1000.0, "dy": 1000.0},
        "time": {"dt": 60.0, "duration": 3600.0},
        "ice": {"thickness": 0.5, "concentration": 1.0},
        "wind": {"speed": 12.0, "direction": 240.0},
        "physics": physics,
        "solver": dict(FIXED_SOLVE_TABLE, reorder_interval=2),
    })


STEPS = 4                                   # timed steps (after 2 that compile)


@pytest.fixture(scope="module")
def runs(cpu_module):
    """One case run twice, 2 + STEPS steps: timers off, and on for the last STEPS (the
    first two compile every kernel, the reorder's too); the wall time of those steps."""
    off, on = Model(small_case()), Model(small_case())
    for m in (off, on):
        for _ in range(2):
            m.step()
    on.timers.enable()
    ti.sync()
    t0 = time.perf_counter()
    for _ in range(STEPS):
        on.step()
    ti.sync()
    wall = time.perf_counter() - t0
    on.timers.disable()
    for _ in range(STEPS):
        off.step()
    return {"off": off, "on": on, "wall": wall}


def test_timers_count_and_time_every_phase(runs):
    """Timers on: each half-step phase counted once a half-step, the forcing once a step,
    the reorder every second step; every phase took time, and the phases together no
    more than the steps' wall time."""
    m = runs["on"]
    s = m.timers.summary()
    assert list(s) == ["forcing", *HALF_STEP_PHASES, "reorder"]
    assert s["forcing"]["count"] == STEPS
    for name in HALF_STEP_PHASES:
        assert s[name]["count"] == 2 * STEPS, (name, s[name])
    assert s["reorder"]["count"] == STEPS // 2
    for name, t in s.items():
        assert t["seconds"] > 0.0 and t["min"] > 0.0 and t["median"] > 0.0, (name, t)
        assert len(m.timers[name].samples) == t["count"]
        assert t["min"] <= t["median"] <= t["seconds"]
    assert sum(t["seconds"] for t in s.values()) <= runs["wall"]


def test_timing_changes_nothing(runs):
    """The same run with timers off and on: bit-identical particles and grid velocity,
    and the same kernel launches (the timers only synchronise and read the clock)."""
    off, on = runs["off"], runs["on"]
    assert off.timers.summary() == {}
    assert off.launches == on.launches
    p_off, p_on = off.particles.to_numpy(), on.particles.to_numpy()
    for name in p_off:
        np.testing.assert_array_equal(p_off[name], p_on[name], err_msg=name)
    for name in ("u", "v"):
        np.testing.assert_array_equal(getattr(off.grid, name).to_numpy(),
                                      getattr(on.grid, name).to_numpy(), err_msg=name)


def test_stage_calls_do_the_fused_half_step(runs):
    """Model.stage_calls in order from the same state as a fused half-step: the same
    particles bit for bit, with four launches more (the transport kernel's work in five);
    the fine variants have their names, and a drift by zero time leaves the particles
    where they are.  (It goes on from the runs' state: the last test of them.)"""
    fused, split = runs["off"], runs["on"]
    launches = fused.launches
    fused.half_step(True)
    calls = split.stage_calls(True)
    assert list(calls) == ["p2g", "momentum", "g2p", "drift", "binning", "density",
                           "thickness"]
    for call in calls.values():
        call()
    assert split.launches - launches == fused.launches - launches + 4
    p_fused, p_split = fused.particles.to_numpy(), split.particles.to_numpy()
    for name in p_fused:
        np.testing.assert_array_equal(p_fused[name], p_split[name], err_msg=name)

    still = split.stage_calls(False, solve=False, move_particles=False)
    assert list(still) == ["p2g", "viscosities", "sweeps", "g2p", "drift", "binning",
                           "density", "thickness"]
    x, y = split.particles.x.to_numpy(), split.particles.y.to_numpy()
    launches = split.launches
    for name in ("viscosities", "sweeps", "g2p", "drift"):
        still[name]()
    assert split.launches - launches == 1 + 4 + 1 + 1
    np.testing.assert_array_equal(split.particles.x.to_numpy(), x)
    np.testing.assert_array_equal(split.particles.y.to_numpy(), y)
    counted = split.timers.summary()
    split.step()                             # timers off again: nothing more counted
    assert split.timers.summary() == counted
    split.timers.reset()
    assert split.timers.summary() == {}


def test_eulerian_phases(cpu_arch):
    """The Eulerian baseline has the same phases, its transport the advection kernel."""
    m = Model(small_case(transport="eulerian"))
    m.timers.enable()
    m.step()
    assert {k: t["count"] for k, t in m.timers.summary().items()} == \
        {"forcing": 1, "p2g": 2, "momentum": 2, "transport": 2}
    assert list(m.stage_calls()) == ["p2g", "momentum", "transport"]
    assert list(m.stage_calls(solve=False)) == ["p2g", "viscosities", "sweeps", "transport"]


def test_disabled_timers_cost_nothing_measurable():
    """Off, a phase is a look-up and two calls: well under a kernel launch (~35 us from
    Python); the bound leaves a shared host a 10x margin."""
    timers = PhaseTimers()
    n = 20000
    t0 = time.perf_counter()
    for _ in range(n):
        with timers["p2g"]:
            pass
    per_phase = (time.perf_counter() - t0) / n
    assert per_phase < 3.5e-6, per_phase
    assert timers.summary() == {} and timers["p2g"].count == 0
