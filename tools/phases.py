"""Per-phase timing of a case's half-step (a maintainer's tool, not a test).

    python tools/phases.py cases/ridging.toml [--steps 200] [--warm 2000] [--arch cpu]

Runs ``--warm`` steps (at least one, which compiles the kernels, and a reorder; more
to reach a representative state, e.g. a formed ridge), then prints two tables of wall-clock
milliseconds:

* the step as it runs: ``--steps`` steps with the model's phase timers on
  (``Model.timers``; the phases are named in ``Model.half_step``): for each phase its
  calls, median and minimum per call, and its share of a half-step (its total over the
  half-steps), then the half-step itself (the median step's wall time over two);
* the stages unfused (``Model.stage_calls``): each stage of the half-step as its own
  kernel, the momentum solve as its viscosities and one Picard iteration of line sweeps,
  each called ``--steps`` times on one state (the drift by zero time), median and minimum.
"""
import argparse
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import taichi as ti  # noqa: E402

from taichi_ice import backend  # noqa: E402
from taichi_ice.config import load_case  # noqa: E402
from taichi_ice.core.model import Model  # noqa: E402
from taichi_ice.core.timers import PhaseTimers  # noqa: E402

LABELS = {"sweeps": "line sweeps (one iteration)", "drift": "drift (dt = 0)"}


def as_run(m: Model, steps: int) -> tuple[dict, list]:
    """``steps`` steps with the model's phase timers on: their summary and each step's
    wall time (s)."""
    m.timers.reset()
    m.timers.enable()
    walls = []
    for _ in range(steps):
        ti.sync()
        t0 = time.perf_counter()
        m.step()
        ti.sync()
        walls.append(time.perf_counter() - t0)
    m.timers.disable()
    return m.timers.summary(), walls


def stages(m: Model, repeat: int) -> dict:
    """Each unfused stage called once (to compile it), then ``repeat`` times timed."""
    timers = PhaseTimers(enabled=True)
    for name, call in m.stage_calls(first=True, solve=False, move_particles=False).items():
        call()
        for _ in range(repeat):
            with timers[name]:
                call()
    return timers.summary()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("case")
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--warm", type=int, default=0)
    ap.add_argument("--arch", default="cpu")
    ap.add_argument("--threads", type=int)
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    args = ap.parse_args()
    cfg = load_case(args.case, args.overrides)
    backend.init(args.arch, threads=args.threads)
    m = Model(cfg)
    for _ in range(max(args.warm, 1)):
        m.step()
    if m.particles is not None and m.reorder_interval:
        m.reorder()                          # compiled before it is timed
    g, p = m.grid, m.particles
    what = f"{p.n} particles" if p is not None else "Eulerian transport"
    print(f"{args.case}: {what}, grid {g.nx} x {g.ny}, after {m.steps} steps, "
          f"arch {args.arch}")
    halves = 2 * args.steps
    summary, walls = as_run(m, args.steps)
    print(f"the step as run (Model.timers, {args.steps} steps):")
    print(f"  {'phase':30s} {'calls':>6s} {'median ms':>10s} {'min ms':>9s} "
          f"{'ms per half-step':>17s}")
    for name, t in summary.items():
        print(f"  {name:30s} {t['count']:6d} {1e3 * t['median']:10.3f} {1e3 * t['min']:9.3f} "
              f"{1e3 * t['seconds'] / halves:17.3f}")
    total = sum(t["seconds"] for t in summary.values()) / halves
    print(f"  {'the phases together':30s} {'':6s} {'':10s} {'':9s} {1e3 * total:17.3f}")
    print(f"  {'half-step (step wall / 2)':30s} {'':6s} "
          f"{1e3 * statistics.median(walls) / 2:10.3f} {1e3 * min(walls) / 2:9.3f} "
          f"{1e3 * sum(walls) / halves:17.3f}")
    print(f"the stages unfused (Model.stage_calls, each {args.steps} times on one state):")
    for name, t in stages(m, args.steps).items():
        print(f"  {LABELS.get(name, name):30s} {1e3 * t['median']:8.3f} ms  "
              f"(min {1e3 * t['min']:.3f})")


if __name__ == "__main__":
    main()
