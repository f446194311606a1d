"""Per-phase timing of a case's half-step (a maintainer's tool, not a test).

    python tools/phases.py cases/ridging.toml [--steps 200] [--warm 2000] [--arch cpu]

Runs ``--warm`` steps (to reach a representative state, e.g. a formed ridge), then times
each stage of the half-step as its own kernel, ``--steps`` times, and prints the median
wall-clock milliseconds per half-step for each phase and for the fused step.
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
from taichi_ice.core.kernels import momentum, rheology, sph, transfer  # noqa: E402
from taichi_ice.core.model import Model  # noqa: E402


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
    for _ in range(args.warm):
        m.step()
    g, p, law, phys, dt = m.grid, m.particles, m.law, m.phys, 0.5 * m.dt

    def lines():
        for parity in (0, 1):
            momentum.solve_u_lines(g, phys, dt, parity)
        for parity in (0, 1):
            momentum.solve_v_lines(g, phys, dt, parity)

    phases = {
        "p2g": lambda: transfer.p2g(g, p, law, phys),
        "viscosities": lambda: rheology.viscosities(g, law, phys),
        "line sweeps (one iteration)": lines,
        "g2p + drift (dt = 0)": lambda: transfer.g2p_drift(g, p, 0.0),
        "binning": lambda: sph.bin_particles(g, p),
        "density + thickness": lambda: sph.density_thickness(g, p, phys),
        "fused half-step (as run)": lambda: m.half_step(True),
    }
    print(f"{args.case}: {p.n} particles, grid {g.nx} x {g.ny}, after {m.steps} steps, "
          f"arch {args.arch}")
    for name, fn in phases.items():
        fn()
        ti.sync()
        times = []
        for _ in range(args.steps):
            t = time.perf_counter()
            fn()
            ti.sync()
            times.append(time.perf_counter() - t)
        print(f"  {name:30s} {1e3 * statistics.median(times):8.3f} ms  "
              f"(min {1e3 * min(times):.3f})")


if __name__ == "__main__":
    main()
