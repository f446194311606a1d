"""Time the SPH picture of many particles (a maintainer's tool; issue 35).

    python tools/render_bench.py [--particles 1e6] [--pixels 2000] [--arch cpu] [--json]

A lattice of ``--particles`` particles, in random order, covers a 100 km square basin (a uniform
0.5 m sheet, each particle's smoothing length the lattice spacing, as Eq. 18 starts it;
no jitter: with fixed areas a disordered set is not a uniform sheet, the model's M would
differ from particle to particle);
:class:`taichi_ice.viz.sph.SPHRaster` splats them at ``--pixels`` squared on ``--arch``.
A first, small call compiles the kernel; then the upload and splat (``add``), the
read-back and normalisation (``result``) and the colouring into an RGB array (``compose``)
are timed.  The coverage's deviation from 1 is printed as a check (a uniform sheet).
"""
import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def sheet(n: int, length: float, seed: int = 0) -> dict:
    side = max(1, int(round(math.sqrt(n))))
    s = length / side
    rng = np.random.default_rng(seed)
    c = (np.arange(side) + 0.5) * s
    order = rng.permutation(side * side)         # the particles in no spatial order
    x, y = (a.ravel()[order] for a in np.meshgrid(c, c, indexing="ij"))
    return {"x": x, "y": y, "area": np.full(x.size, s * s), "l": np.full(x.size, s),
            "thickness": np.full(x.size, 0.5)}


def bench(particles: float, pixels: int, arch: str | None = None) -> dict:
    """Seconds of each stage; ``arch``: initialise that backend first (None: the caller
    did)."""
    from taichi_ice import backend
    from taichi_ice.viz.render import compose
    from taichi_ice.viz.sph import SPHRaster
    from taichi_ice.viz.style import field_norm
    if arch is not None:
        backend.init(arch)
    length = 1e5
    p = sheet(int(particles), length)
    warm = SPHRaster(length, length, 8, 8, ("thickness",))
    warm.add(p["x"][:10], p["y"][:10], p["area"][:10], p["l"][:10],
             thickness=p["thickness"][:10])
    warm.result()
    r = SPHRaster(length, length, pixels, pixels, ("thickness",))
    t0 = time.perf_counter()
    r.add(p["x"], p["y"], p["area"], p["l"], thickness=p["thickness"])
    import taichi as ti
    ti.sync()
    t1 = time.perf_counter()
    out = r.result()
    t2 = time.perf_counter()
    cmap, norm = field_norm("thickness", [0.0, 0.5])
    rgb = compose(out["thickness"], out["coverage"], cmap, norm)
    t3 = time.perf_counter()
    return {"particles": int(p["x"].size), "pixels": [pixels, pixels],
            "arch": backend.current().get("arch"), "fp": backend.current().get("fp"),
            "splat_s": t1 - t0, "result_s": t2 - t1, "compose_s": t3 - t2,
            "total_s": t3 - t0, "rgb_shape": list(rgb.shape),
            "coverage_max_deviation": float(np.max(np.abs(out["coverage"] - 1.0)))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--particles", type=float, default=1e6)
    ap.add_argument("--pixels", type=int, default=2000)
    ap.add_argument("--arch", default="cpu")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    r = bench(args.particles, args.pixels, args.arch)
    if args.json:
        print(json.dumps(r))
    else:
        print(f"{r['particles']:.3g} particles at {args.pixels} x {args.pixels} px on "
              f"{r['arch']} ({r['fp']}): splat {r['splat_s']:.2f} s, read-back "
              f"{r['result_s']:.2f} s, colour {r['compose_s']:.2f} s, total "
              f"{r['total_s']:.2f} s; coverage within {r['coverage_max_deviation']:.1e} of 1")


if __name__ == "__main__":
    main()
