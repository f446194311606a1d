"""Named phase timers of the model's step, after Veros (``veros/veros.py``: ``with
state.timers["momentum"]:`` around each phase of its step).

``Model.step`` and ``Model.half_step`` wrap each of their phases in ``with
self.timers["p2g"]:`` (the names are listed in ``Model.half_step``).  Off, the default, a
phase costs a dictionary look-up and two method calls -- well under a microsecond, against
~35 us for one kernel launch -- and does nothing else: no clock, no synchronisation, so the
run is the same, bit for bit and launch for launch.  On (``timers.enable()``), a phase waits
for the device at its start and at its end (``ti.sync()``: Taichi launches asynchronously on
GPUs), so that its wall time is its own, and its name accumulates the count, the total and
the most recent samples (:attr:`PhaseTimer.samples`, at most ``max_samples``: a long run
with timers on keeps its memory bounded).
"""

import statistics
import time
from collections import deque

import taichi as ti


class PhaseTimer:
    """One named phase: a context manager that times its body while its owner is enabled.

    ``count`` and ``seconds`` (wall time, s) cover every timed entry; ``samples`` holds the
    latest ``max_samples`` durations (s), for medians."""

    __slots__ = ("name", "count", "seconds", "samples", "_owner", "_start")

    def __init__(self, name: str, owner: "PhaseTimers", max_samples: int):
        self.name = name
        self.count = 0
        self.seconds = 0.0
        self.samples = deque(maxlen=max_samples)
        self._owner = owner
        self._start = None

    def __enter__(self):
        if self._owner.enabled:
            ti.sync()                          # earlier work is not this phase's
            self._start = time.perf_counter()
        return self

    def __exit__(self, exc_type, exc, tb):
        start, self._start = self._start, None
        if start is not None and exc_type is None:
            ti.sync()                          # this phase's own launches, finished
            elapsed = time.perf_counter() - start
            self.count += 1
            self.seconds += elapsed
            self.samples.append(elapsed)
        return False

    @property
    def median(self) -> float:
        """Median of the kept samples (s); 0 before the first."""
        return statistics.median(self.samples) if self.samples else 0.0


class PhaseTimers:
    """The phase timers of one model, by name, in the order they were first used.

    Parameters
    ----------
    enabled : time the phases from the start (default off: :meth:`enable` switches on).
    max_samples : durations kept per phase for the medians (count and total cover all).
    """

    def __init__(self, enabled: bool = False, max_samples: int = 10000):
        self.enabled = enabled
        self.max_samples = max_samples
        self._timers: dict[str, PhaseTimer] = {}

    def __getitem__(self, name: str) -> PhaseTimer:
        timer = self._timers.get(name)
        if timer is None:
            timer = self._timers[name] = PhaseTimer(name, self, self.max_samples)
        return timer

    def __contains__(self, name: str) -> bool:
        return name in self._timers

    def __iter__(self):
        return iter(self._timers)

    def enable(self) -> None:
        self.enabled = True

    def disable(self) -> None:
        self.enabled = False

    def reset(self) -> None:
        """Forget every count and sample (the switch stays as it is)."""
        self._timers.clear()

    def summary(self) -> dict:
        """{name: {"count", "seconds" (total), "median", "min" (s)}} of the phases timed
        at least once, in the order they were first used."""
        return {name: {"count": t.count, "seconds": t.seconds, "median": t.median,
                       "min": min(t.samples)}
                for name, t in self._timers.items() if t.count}
