"""The run's schedules (taichi_ice/driver/schedules.py): an interval in model time moves
past the time it fired at by whole intervals and lives in the state a restart file
stores; the guard's step interval checks every one of the first steps."""
from taichi_ice.driver.schedules import Callback, Interval, StepInterval


def test_interval_fires_at_its_times_and_skips_whole_intervals():
    state = {"next_out": 600.0}
    on = Interval("next_out", 600.0)
    fired = [t for t in range(0, 3001, 100) if on.due(state, float(t), 1e-6)]
    assert fired == [600, 1200, 1800, 2400, 3000] and state["next_out"] == 3600.0
    # a time step longer than the interval: one record, the next time past it
    state = {"next_out": 600.0}
    assert on.due(state, 1900.0, 1e-6) and state["next_out"] == 2400.0
    assert on.due(state, 2400.0 - 1e-7, 1e-6)          # within eps of its time
    assert not Interval("next_out", 0.0).due({"next_out": 0.0}, 1e9, 1e-6)   # 0: never
    # a resumed run goes on from the stored next time
    resumed = dict(state)
    assert [t for t in (2500, 2900, 3000) if on.due(resumed, float(t), 1e-6)] == [3000]


def test_step_interval_checks_the_first_steps_then_every_n():
    guard = StepInterval(10, first=0)
    due = [k for k in range(1, 41) if guard.due(k, last=k == 37)]
    assert due == list(range(1, 11)) + [20, 30, 37, 40]
    assert [k for k in range(101, 115) if StepInterval(5, first=100).due(k, False)] == \
        [101, 102, 103, 104, 105, 110]
    assert not StepInterval(0, first=0).due(1, last=True)


def test_callback_acts_when_due():
    seen = []
    cb = Callback("fields", lambda: len(seen) < 2, lambda: seen.append(1))
    assert [cb(), cb(), cb()] == [True, True, False] and seen == [1, 1]
    assert repr(cb) == "Callback('fields')"
