"""Output at the times asked for (issue 37): an interval that is not a whole number of
time steps is refused in one line naming the keys (records fell at the first step past
each time: 0, 603, 1206, 1800 s for 600 s with steps of 9 s); the grid's axes are named
the same way in every message and file."""
import types

import pytest

from conftest import ROOT
from test_cli import cli

from taichi_ice.config import SCHEDULE_KEYS, ConfigError, check_schedules, load_case

CASE = ROOT / "cases" / "ridging.toml"


@pytest.mark.parametrize("key", SCHEDULE_KEYS)
def test_an_interval_off_the_steps_is_one_line_naming_the_keys(key):
    with pytest.raises(ConfigError) as exc:
        load_case(CASE, ["time.duration=14400", f"output.{key}=600"])
    msg = str(exc.value)
    assert "\n" not in msg and f"output.{key}" in msg and "time.dt = 9" in msg
    assert "603 s for the first" in msg and "594 or 603" in msg     # 66 and 67 steps of 9 s
    for ok in (594.0, 603.0, 9.0):
        assert load_case(CASE, ["time.duration=14400", f"output.{key}={ok}"])["output"][key] == ok


def test_the_issue_s_command_is_refused_before_anything_is_written(tmp_path):
    r = cli("run", str(CASE), "--set", "time.duration=14400", "--set", "output.interval=600",
            cwd=tmp_path)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "output.interval" in r.stderr and "time.dt" in r.stderr
    assert "Traceback" not in r.stderr and not any(tmp_path.iterdir())


def test_intervals_below_a_step_and_round_off_multiples():
    with pytest.raises(ConfigError, match="e.g. 9"):      # shorter than a step
        load_case(CASE, ["output.series_interval=4"])
    # T/25 against steps of T/50, from decimal text: a multiple to round-off
    cfg = load_case(ROOT / "cases" / "tide_channel.toml")
    assert cfg["output"]["interval"] / cfg["time"]["dt"] == pytest.approx(2.0, abs=1e-12)
    load_case(CASE, ["time.dt=0.1", "time.duration=10", "output.interval=0.3"])


def test_every_shipped_case_keeps_to_its_steps():
    for case in sorted((ROOT / "cases").glob("*.toml")):
        if "[ensemble]" in case.read_text() and "[case]" not in case.read_text():
            continue
        # the schedules alone: the hindcast's input files are generated, not shipped
        check_schedules(str(case), load_case(case, check_files=False))


def test_a_stored_configuration_of_an_earlier_version_is_read_as_it_ran():
    cfg = load_case(CASE, ["time.duration=14400", "output.interval=600"], exact_times=False)
    assert cfg["output"]["interval"] == 600.0


def test_the_axes_are_named_in_messages_and_the_run_log(tmp_path):
    """nx (along x) first with its name in every message; run.log states cells that are not
    square (grid.dx=800 on the ridging case, whose grid.dy stays 400)."""
    with pytest.raises(ConfigError, match=r"nx x ny = 2 x 50 cells"):
        load_case(CASE, ["domain.length_x=800"])
    from taichi_ice.driver.simulation import Simulation
    cfg = load_case(CASE, ["grid.dx=800"])
    sim = Simulation.__new__(Simulation)          # the log's head only: no model to build
    grid = types.SimpleNamespace(nx=25, ny=50, dx=800.0, dy=400.0)
    sim.model = types.SimpleNamespace(grid=grid, particles=None, dt=9.0)
    sim.cfg, sim.out, sim.n_steps = cfg, tmp_path, 8000
    sim._start_log()
    head = (tmp_path / "run.log").read_text().splitlines()[3]
    assert head.startswith("grid nx x ny = 25 x 50 cells of dx x dy = 800 x 400 m (not square")
