"""When a run's writers and checks act: each is a :class:`Callback` on a schedule, and
:class:`taichi_ice.driver.simulation.Simulation` runs them around every step.

A schedule in model time (:class:`Interval`) keeps its next time in the run's ``state``
dict under its own key (``next_out``, ``next_series``, ``next_track``,
``next_checkpoint``), which a restart file stores and a resume restores, so a resumed run
writes at the times the run would have; a schedule in steps (:class:`StepInterval`) needs
no state.  (As Oceananigans' output writers each have a ``schedule``, and its NaN checker
is a callback on an ``IterationInterval``.)
"""
from __future__ import annotations


class Interval:
    """Due when the model time reaches ``state[key]`` (within ``eps``), ``every`` > 0 s;
    when due, ``state[key]`` moves past the model time by whole intervals."""

    def __init__(self, key: str, every: float):
        self.key, self.every = key, every

    def due(self, state: dict, time: float, eps: float) -> bool:
        if self.every <= 0 or time < state[self.key] - eps:
            return False
        while state[self.key] <= time + eps:
            state[self.key] += self.every
        return True


class StepInterval:
    """Due every ``every`` steps and at every one of the first ``every`` steps after
    ``first`` (a time step too long shows at once), and at the last; never for 0."""

    def __init__(self, every: int, first: int):
        self.every, self.first = every, first

    def due(self, steps: int, last: bool) -> bool:
        n = self.every
        return bool(n) and (steps % n == 0 or last or steps - self.first <= n)


class Callback:
    """``action()`` when ``when()`` says so; ``name`` for messages and tools."""

    def __init__(self, name: str, when, action):
        self.name, self.when, self.action = name, when, action

    def __call__(self) -> bool:
        if self.when():
            self.action()
            return True
        return False

    def __repr__(self) -> str:
        return f"Callback({self.name!r})"
