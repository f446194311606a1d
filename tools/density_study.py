"""The SPH density (Eq. 17-18) written several ways, timed side by side on the same
particles, each checked against the reference (a maintainer's tool, issue 20).

    python tools/density_study.py [--particles 1e6] [--per-cell 2] [--arch cpu] [--fp f64]

The particles are those of ``tools/bench.py``'s basin after ``--warm`` steps, in bin
order.  Every variant computes the density and the new smoothing length of every particle
into two scratch arrays (the state is not touched, so each runs on the same input); the
reference is the density kernel as it was before issue 20 (kept here verbatim, so that
any later change is measured against it).  The row ``taichi_ice`` is the package's own kernel
(``sph.density``) as it is now.  It prints, per variant: the median time of
``--repeat`` runs, the ratio to the reference, the largest relative difference in the
density and in the smoothing length, and how many pairs it evaluated.

Variants (flags of one kernel, so each is the reference but for what it names):
``square``    every bin of the (2 rc)^2 box instead of trimming each column to the disc;
``select``    the cutoff as a select (multiply by 0/1) instead of a branch: no branch to
              mispredict, but an exponential for every candidate;
``compact``   two passes: the candidates within the cutoff gathered into a local buffer
              without a branch, then the exponentials of the buffer in one loop;
``all``       every candidate's q = r^2 / l^2 into the buffer, then the exponentials of
              those within by a select;
``small``     exp without its clamp at q = 700 (the sum's q is below 9): ~5 % faster, but
              no longer the same bits (7.5e-16): without the clamp in between, fast-math
              reassociates (r^2 / l^2) log2(e) into r^2 (log2(e) / l^2);
``interior``  the particles with no wall within rc skip the loop over the mirrors.

Tried and dropped before this tool kept them (same machine, 1e6 particles, f64): exp's
rounding by int(t + 1/2) instead of ``round`` (no faster: LLVM inlines ``round``); the
1.5 * 2^52 rounding trick (wrong: Taichi's fast-math folds it away); four candidates'
exponentials as one 4-vector (no faster: LLVM does not turn Taichi's vectors into SIMD).
"""

import argparse
import json
import math
import os
import statistics
import sys
import time

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "false")
os.environ.setdefault("TI_LOG_LEVEL", "warn")

import numpy as np  # noqa: E402
import taichi as ti  # noqa: E402

from taichi_ice import backend  # noqa: E402
from taichi_ice.core.kernels import sph  # noqa: E402
from taichi_ice.core.kernels.funcs import exp_neg, x_scale  # noqa: E402
from taichi_ice.core.model import Model  # noqa: E402

import roofline  # noqa: E402  (tools/, on the path above)

CUTOFF = sph.CUTOFF


# --------------------------------------------------------------- the reference (before)
@ti.func
def _ref_disc_sum(p: ti.template(), xq, yq, rc, inv_l2):
    rc2 = rc * rc
    s = 0.0
    i0 = ti.max(int(ti.floor((xq - rc) / p.bin_dx)), 0)
    i1 = ti.min(int(ti.floor((xq + rc) / p.bin_dx)), p.nbx - 1)
    for i in range(i0, i1 + 1):
        gap = ti.max(0.0, ti.max(i * p.bin_dx - xq, xq - (i + 1) * p.bin_dx))
        half = ti.sqrt(ti.max(rc2 - gap * gap, 0.0))
        j0 = ti.max(int(ti.floor((yq - half) / p.bin_dy)), 0)
        j1 = ti.min(int(ti.floor((yq + half) / p.bin_dy)), p.nby - 1)
        if j1 >= j0:
            for q in range(p.cell_start[i * p.nby + j0], p.cell_start[i * p.nby + j1 + 1]):
                r2 = (xq - p.sorted_x[q]) ** 2 + (yq - p.sorted_y[q]) ** 2
                if r2 < rc2:
                    s += p.sorted_mass[q] * exp_neg(r2 * inv_l2)
    return s


@ti.func
def _finish(g: ti.template(), p: ti.template(), phys: ti.template(), k, s, inv_l2,
            out_d: ti.template(), out_l: ti.template()):
    """Eq. (17)'s density from the sum, then Eq. (18)'s bounded smoothing length."""
    l, y = p.smoothing_length[k], p.y[k]
    dens = s * inv_l2 / math.pi / x_scale(g, y)
    out_d[k] = dens
    l0 = p.smoothing_length0[k]
    lnew = l
    if dens > 0.0:
        lnew = l0 * ti.sqrt(p.density0[k] / dens)
    out_l[k] = ti.min(ti.max(lnew, phys.l_min * l0), phys.l_max * l0)


@ti.kernel
def reference(g: ti.template(), p: ti.template(), phys: ti.template(),
              out_d: ti.template(), out_l: ti.template()):
    ti.loop_config(serialize=p.serial)
    for k in range(p.n):
        x, y, l = p.x[k], p.y[k], p.smoothing_length[k]
        rc = CUTOFF * l
        inv_l2 = 1.0 / (l * l)
        s = 0.0
        for r in range(9):
            xq, okx = sph.reflection(x, g.length_x, rc, r % 3)
            yq, oky = sph.reflection(y, g.length_y, rc, r // 3)
            if okx and oky:
                s += _ref_disc_sum(p, xq, yq, rc, inv_l2)
        _finish(g, p, phys, k, s, inv_l2, out_d, out_l)


# ------------------------------------------------------------------------- the variants
CAP = 64       # the local pairs' buffer of "compact" and "all" (flushed before it overflows)


@ti.func
def _exp_neg_unclamped(q):
    """funcs.exp_neg (f64) without its clamp at q = 700."""
    t = q * 1.4426950408889634
    n = ti.round(t)
    f = (n - t) * 0.6931471805599453
    f2 = f * f
    f4 = f2 * f2
    lo = (1.0 + f) + f2 * (0.5 + f * (1.0 / 6.0))
    hi = ((1.0 / 24.0 + f * (1.0 / 120.0)) + f2 * (1.0 / 720.0 + f * (1.0 / 5040.0))
          + f4 * (1.0 / 40320.0))
    bits = (1023 - ti.cast(n, ti.i64)) << 52
    return (lo + f4 * hi) * ti.bit_cast(bits, ti.f64)


@ti.func
def _exp(q, small: ti.template()):
    e = 0.0
    if ti.static(small):
        e = _exp_neg_unclamped(q)
    else:
        e = exp_neg(q)
    return e


@ti.func
def _flush(bq, bm, cnt, select: ti.template(), small: ti.template()):
    """The buffer's terms: all of them ("compact": only pairs within the cutoff were
    kept), or those with q < CUTOFF^2 ("all")."""
    s = 0.0
    for c in range(cnt):
        if ti.static(select):
            s += ti.select(bq[c] < CUTOFF * CUTOFF,
                           bm[c] * _exp(ti.min(bq[c], CUTOFF * CUTOFF), small), 0.0)
        else:
            s += bm[c] * _exp(bq[c], small)
    return s


@ti.func
def _disc_sum(p: ti.template(), xq, yq, rc, inv_l2, square: ti.template(),
              pair: ti.template(), small: ti.template()):
    rc2 = rc * rc
    s = 0.0
    bq = ti.Vector.zero(float, CAP if ti.static(pair in ("compact", "all")) else 1)
    bm = ti.Vector.zero(float, CAP if ti.static(pair in ("compact", "all")) else 1)
    cnt = 0
    i0 = ti.max(int(ti.floor((xq - rc) / p.bin_dx)), 0)
    i1 = ti.min(int(ti.floor((xq + rc) / p.bin_dx)), p.nbx - 1)
    for i in range(i0, i1 + 1):
        a, b = roofline.column_run(p, xq, yq, rc, i, square)
        if b > a:
            if ti.static(pair in ("compact", "all")):
                while a < b:                       # runs longer than CAP: in pieces
                    e = ti.min(b, a + CAP)
                    if cnt + (e - a) > CAP:
                        s += _flush(bq, bm, cnt, pair == "all", small)
                        cnt = 0
                    for q in range(a, e):
                        r2 = (xq - p.sorted_x[q]) ** 2 + (yq - p.sorted_y[q]) ** 2
                        if ti.static(pair == "compact"):
                            bq[cnt] = r2 * inv_l2
                            bm[cnt] = p.sorted_mass[q]
                            cnt += ti.select(r2 < rc2, 1, 0)
                        else:
                            bq[cnt + q - a] = r2 * inv_l2
                            bm[cnt + q - a] = p.sorted_mass[q]
                    if ti.static(pair == "all"):
                        cnt += e - a
                    a = e
            else:
                for q in range(a, b):
                    r2 = (xq - p.sorted_x[q]) ** 2 + (yq - p.sorted_y[q]) ** 2
                    if ti.static(pair == "select"):
                        s += ti.select(r2 < rc2, p.sorted_mass[q] * _exp(r2 * inv_l2, small),
                                       0.0)
                    else:
                        if r2 < rc2:
                            s += p.sorted_mass[q] * _exp(r2 * inv_l2, small)
    if ti.static(pair in ("compact", "all")):
        s += _flush(bq, bm, cnt, pair == "all", small)
    return s


@ti.kernel
def variant(g: ti.template(), p: ti.template(), phys: ti.template(), out_d: ti.template(),
            out_l: ti.template(), square: ti.template(), pair: ti.template(),
            small: ti.template(), interior: ti.template()):
    ti.loop_config(serialize=p.serial)
    for k in range(p.n):
        x, y, l = p.x[k], p.y[k], p.smoothing_length[k]
        rc = CUTOFF * l
        inv_l2 = 1.0 / (l * l)
        s = 0.0
        # the particle alone (no mirror within rc), or it and its mirrors
        n_mirrors = 9
        if ti.static(interior):
            if rc <= x <= g.length_x - rc and rc <= y <= g.length_y - rc:
                n_mirrors = 1
        for r in range(n_mirrors):
            xq, okx = sph.reflection(x, g.length_x, rc, r % 3)
            yq, oky = sph.reflection(y, g.length_y, rc, r // 3)
            if okx and oky:
                s += _disc_sum(p, xq, yq, rc, inv_l2, square, pair, small)
        _finish(g, p, phys, k, s, inv_l2, out_d, out_l)


VARIANTS = {     # name -> (square box, pair loop, exp without its clamp, interior path)
    "select": (False, "select", False, False),
    "square": (True, "branch", False, False),
    "square+small": (True, "branch", True, False),
    "square+small+interior": (True, "branch", True, True),
    "square+interior": (True, "branch", False, True),
    "compact": (False, "compact", False, False),
    "square+compact": (True, "compact", False, False),
    "square+compact+small": (True, "compact", True, False),
    "square+compact+small+interior": (True, "compact", True, True),
    "square+all+small": (True, "all", True, False),
}


def main() -> None:
    import bench
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=float, default=1e6)
    ap.add_argument("--per-cell", type=int, default=2)
    ap.add_argument("--arch", default="cpu", choices=backend.ARCHS)
    ap.add_argument("--fp", choices=backend.FP)
    ap.add_argument("--threads", type=int)
    ap.add_argument("--warm", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--variants", help="comma-separated names (default: all)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    state = backend.init(args.arch, args.fp, threads=args.threads)
    m = Model(bench.basin(args.particles, args.per_cell, "auto"))
    for _ in range(args.warm):
        m.step()
    m.reorder()
    g, p, phys = m.grid, m.particles, m.phys
    sph.bin_particles(g, p)
    names = ["reference", "taichi_ice"] + (args.variants.split(",") if args.variants
                                           else list(VARIANTS))
    outs = {k: (ti.field(float, p.n), ti.field(float, p.n)) for k in names}
    l_saved = p.smoothing_length.to_numpy()

    def model_density():
        """The package's density kernel as it is, on the same input (l restored; its
        output copied out untimed)."""
        p.smoothing_length.from_numpy(l_saved)
        ti.sync()
        t0 = time.perf_counter()
        sph.density(g, p, phys)
        ti.sync()
        dt = time.perf_counter() - t0
        outs["taichi_ice"][0].copy_from(p.density)
        outs["taichi_ice"][1].copy_from(p.smoothing_length)
        p.smoothing_length.from_numpy(l_saved)
        return dt

    def call(name):
        if name == "taichi_ice":
            return model_density
        if name == "reference":
            return lambda: reference(g, p, phys, *outs[name])
        return lambda: variant(g, p, phys, *outs[name], *VARIANTS[name])

    calls = {k: call(k) for k in names}
    for fn in calls.values():
        fn()                                   # compile
    times = {k: [] for k in names}
    for _ in range(args.repeat):               # interleaved: the same machine state
        for k, fn in calls.items():
            ti.sync()
            t0 = time.perf_counter()
            own = fn()
            ti.sync()
            times[k].append(own if own is not None else time.perf_counter() - t0)
    ref_d, ref_l = (f.to_numpy() for f in outs["reference"])
    counts = {}
    for sq in (False, True):
        cand, within = roofline.pair_counts(m, sq)
        counts[sq] = (cand.sum(dtype=np.int64), within.sum(dtype=np.int64))
    rows = {}
    for k in names:
        d, l = (f.to_numpy() for f in outs[k])
        sq = VARIANTS.get(k, (k == "taichi_ice",))[0]
        rows[k] = {"seconds": statistics.median(times[k]),
                   "density_rel_diff": float(np.max(np.abs(d - ref_d) / np.abs(ref_d))),
                   "length_rel_diff": float(np.max(np.abs(l - ref_l) / np.abs(ref_l))),
                   "candidates_per_particle": float(counts[sq][0]) / p.n,
                   "pairs_per_particle": float(counts[sq][1]) / p.n}
        rows[k]["speedup"] = rows["reference"]["seconds"] / rows[k]["seconds"]
    res = {"particles": p.n, "arch": state["arch"], "fp": state["fp"],
           "threads": args.threads or os.cpu_count(), "variants": rows}
    if args.json:
        print(json.dumps(res))
        return
    print(f"{p.n} particles, {state['arch']}/{state['fp']}, {res['threads']} threads")
    print("| variant | ms | speed-up | density rel. diff | l rel. diff | candidates | pairs |")
    print("|---|---|---|---|---|---|---|")
    for k, r in rows.items():
        print(f"| {k} | {1e3 * r['seconds']:.1f} | {r['speedup']:.2f} | "
              f"{r['density_rel_diff']:.1e} | {r['length_rel_diff']:.1e} | "
              f"{r['candidates_per_particle']:.1f} | {r['pairs_per_particle']:.1f} |")


if __name__ == "__main__":
    main()
