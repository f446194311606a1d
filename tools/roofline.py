"""The half-step against the machine (issue 20): this machine's limits, measured in the
same run, and each phase's bytes and flops against them (used by ``tools/bench.py
--roofline`` and ``--table``).

**Limits.**  Bandwidth: a streaming copy ``b[i] = a[i]`` of ``mb`` MiB arrays (well past
the last-level cache), as a Taichi kernel and as ``numpy.copyto``; it moves 2 bytes per
byte copied (a read and a write; write-allocate traffic, where the hardware has it, is not
counted, so the copy's rate is what a kernel that reads and writes sees).  Compute: a
Taichi kernel of 8 independent chains of ``x = x * a + b`` per lane (2 flops each), which
LLVM vectorises across lanes and contracts into FMAs: the machine's SIMD FMA peak as
Taichi code reaches it.  The phases' loops are not vectorised (gathers, branches, a
stencil per particle), so their scalar code can reach only 1 / (SIMD lanes) of it: on the
CPU the scalar peak is given as that share of the f64 kernel's rate (a scalar unit does
as many f32 as f64 operations a cycle), with the f64 lanes of the widest vector unit in
``/proc/cpuinfo`` (AVX-512: 8, AVX/AVX2: 4, else SSE2: 2).  (A kernel cannot
measure the scalar peak directly here: LLVM packs even one lane's independent chains
into vectors.)  Each limit is the best of ``repeat`` runs.

**Work.**  ``work`` counts, from the kernels' source, the bytes a phase must move to and
from memory -- every particle or grid array it reads or writes, once (neighbours'
values, a particle's stencil cells and a line's scratch are taken to be in cache, so the
count is a lower bound) -- and its floating-point operations (an add, multiply, divide,
square root, min or max is one; integer index arithmetic is not counted).  The counts,
per particle (n), per cell (c) and per SPH candidate, with f the float size:

=============  ==========================================  ===============================
phase          bytes                                       flops
=============  ==========================================  ===============================
p2g            n (6 f [+ 4: tiles' order]) + c 18 f        n (74 + 7 S), S = (2 rx + 1)
               (3 zeroed, 3 summed, 2 + 3 final, 4 U^n)    (2 ry + 1) stencil points
viscosities    c (9 f + 8): u, v, P, mask read; zeta, eta,  c 60
               P, div, eta_corner written; eta, mask again
sweeps         c 2 (15 f + 4): per face 14 fields and the   c 2 x 112 (the row, 104, and
               mask read, U written, in each direction      Thomas' 8)
g2p            n 4 f + c 2 f                               n (144 + 8 S)
drift          n 6 f                                       n 10
sort           n (8 f + 28) + bins 20                      0
density        n 10 f                                      30 per pair within the cutoff,
                                                           5 per candidate beyond it
thickness      n 4 f                                       n 5
=============  ==========================================  ===============================

The density's candidates and pairs are counted by walking the bins as the kernel does
(:func:`pair_counts`).
"""
import time

import numpy as np
import taichi as ti

from taichi_ice.core.kernels import sph

FMA_CHAINS = 8


@ti.kernel
def _copy(a: ti.template(), b: ti.template()):
    for i in a:
        b[i] = a[i]


@ti.kernel
def _fma(out: ti.template(), iterations: ti.i32):
    for t in out:
        x0 = ti.cast(t, out.dtype) * 1e-9
        x1, x2, x3, x4, x5, x6, x7 = x0 + 1, x0 + 2, x0 + 3, x0 + 4, x0 + 5, x0 + 6, x0 + 7
        a, b = 0.999999, 1e-7
        for _ in range(iterations):
            x0 = x0 * a + b
            x1 = x1 * a + b
            x2 = x2 * a + b
            x3 = x3 * a + b
            x4 = x4 * a + b
            x5 = x5 * a + b
            x6 = x6 * a + b
            x7 = x7 * a + b
        out[t] = x0 + x1 + x2 + x3 + x4 + x5 + x6 + x7


def _best(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        ti.sync()
        t0 = time.perf_counter()
        fn()
        ti.sync()
        best = min(best, time.perf_counter() - t0)
    return best


def _cpuinfo(field: str) -> str | None:
    """The first ``field`` of /proc/cpuinfo (None where there is none)."""
    try:
        with open("/proc/cpuinfo") as f:
            return next(line.split(":", 1)[1].strip() for line in f
                        if line.split(":", 1)[0].strip() == field)
    except (OSError, StopIteration):
        return None


def simd_lanes(size: int) -> int:
    """Lanes of ``size``-byte floats in this CPU's widest vector unit (1 if unknown)."""
    flags = _cpuinfo("flags")
    if flags is None:
        return 1
    flags = flags.split()
    bits = 512 if "avx512f" in flags else 256 if "avx" in flags else 128
    return bits // (8 * size)


def machine_name(gpu: bool, arch: str) -> str:
    """The GPU's name (nvidia-smi) or the CPU's model name, for the table's heading."""
    import platform
    import subprocess
    if gpu:
        try:
            return subprocess.run(["nvidia-smi", "--query-gpu=name", "--format=csv,noheader"],
                                  capture_output=True, text=True, timeout=30
                                  ).stdout.strip().splitlines()[0]
        except (OSError, IndexError, subprocess.SubprocessError):
            return arch
    return _cpuinfo("model name") or platform.processor() or platform.machine()


def machine_limits(fp: str, gpu: bool, mb: float = 256.0, repeat: int = 5) -> dict:
    """Bandwidth (bytes/s: Taichi copy, numpy copy) and compute (flops/s: Taichi FMA,
    vectorised; on the CPU also its scalar share) of this machine in the process'
    precision ``fp``."""
    dtype = ti.f64 if fp == "f64" else ti.f32
    size = 8 if fp == "f64" else 4
    n = int(mb * 2 ** 20 / size)
    a, b = ti.field(dtype, n), ti.field(dtype, n)
    a.fill(1.0)
    _copy(a, b)                                         # compile, touch the pages
    t_ti = _best(lambda: _copy(a, b), repeat)
    na = np.ones(n, dtype=np.float64 if fp == "f64" else np.float32)
    nb = np.empty_like(na)
    np.copyto(nb, na)
    t_np = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        np.copyto(nb, na)
        t_np = min(t_np, time.perf_counter() - t0)
    del a, b, na, nb
    lanes = 1 << 20 if gpu else 1 << 14                 # enough to fill an H100
    iterations = 4000
    out = ti.field(dtype, lanes)
    _fma(out, 10)
    t_fma = _best(lambda: _fma(out, iterations), repeat)
    flops = 2.0 * FMA_CHAINS * iterations * lanes
    scalar = None
    if not gpu:                     # a scalar unit does as many f32 as f64 flops a cycle
        wide = ti.field(ti.f64, lanes)
        _fma(wide, 10)
        t_wide = _best(lambda: _fma(wide, iterations), repeat)
        scalar = 2.0 * FMA_CHAINS * iterations * lanes / t_wide / simd_lanes(8)
    return {"stream_mib": mb,
            "flops_scalar": scalar,
            "bandwidth_taichi": 2.0 * n * size / t_ti,
            "bandwidth_numpy": 2.0 * n * size / t_np,
            "bandwidth": max(2.0 * n * size / t_ti, 2.0 * n * size / t_np),
            "flops": flops / t_fma}


@ti.func
def column_run(p: ti.template(), xq, yq, rc, i, square: ti.template()):
    """The particles [a, b) of bin column i that the density's walk visits around
    (xq, yq): the bins of the square box, or (``square=False``) those the column's chord
    of the disc of radius rc crosses (the walk before issue 20); a >= b: none."""
    j0 = ti.max(int(ti.floor((yq - rc) / p.bin_dy)), 0)
    j1 = ti.min(int(ti.floor((yq + rc) / p.bin_dy)), p.nby - 1)
    if ti.static(not square):
        gap = ti.max(0.0, ti.max(i * p.bin_dx - xq, xq - (i + 1) * p.bin_dx))
        half = ti.sqrt(ti.max(rc * rc - gap * gap, 0.0))
        j0 = ti.max(int(ti.floor((yq - half) / p.bin_dy)), 0)
        j1 = ti.min(int(ti.floor((yq + half) / p.bin_dy)), p.nby - 1)
    a, b = 0, 0
    if j1 >= j0:
        a = p.cell_start[i * p.nby + j0]
        b = p.cell_start[i * p.nby + j1 + 1]
    return a, b


@ti.kernel
def _pair_counts(g: ti.template(), p: ti.template(), cand: ti.template(),
                 within: ti.template(), square: ti.template()):
    """Per particle: candidates visited and pairs within the cutoff of the density's bin
    walk (:func:`taichi_ice.core.kernels.sph.disc_sum`: the bin columns of the square
    box around the particle and around its wall mirrors; ``square=False``: each column
    trimmed to the disc, as the kernel before issue 20 walked)."""
    for k in range(p.n):
        x, y, l = p.x[k], p.y[k], p.smoothing_length[k]
        rc = sph.CUTOFF * l
        rc2 = rc * rc
        nc, nw = 0, 0
        for r in range(9):
            xq, okx = sph.reflection(x, g.length_x, rc, r % 3)
            yq, oky = sph.reflection(y, g.length_y, rc, r // 3)
            if okx and oky:
                i0 = ti.max(int(ti.floor((xq - rc) / p.bin_dx)), 0)
                i1 = ti.min(int(ti.floor((xq + rc) / p.bin_dx)), p.nbx - 1)
                for i in range(i0, i1 + 1):
                    a, b = column_run(p, xq, yq, rc, i, square)
                    nc += ti.max(b - a, 0)
                    for q in range(a, b):
                        r2 = (xq - p.sorted_x[q]) ** 2 + (yq - p.sorted_y[q]) ** 2
                        if r2 < rc2:
                            nw += 1
        cand[k] = nc
        within[k] = nw


def pair_counts(m, square: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Per particle (candidates, pairs within the cutoff) of the density on the model's
    particles as they are binned now (``square``: the walk of :func:`_pair_counts`)."""
    n = m.particles.n
    cand, within = ti.field(ti.i32, n), ti.field(ti.i32, n)
    _pair_counts(m.grid, m.particles, cand, within, square)
    return cand.to_numpy(), within.to_numpy()


def work(m, fp: str) -> dict:
    """{phase: (bytes, flops)} of one half-step's phases on model ``m`` (module
    docstring), for the stages of ``Model.stage_calls(solve=False)`` and the sort."""
    f = 8 if fp == "f64" else 4
    g, p = m.grid, m.particles
    n, c = p.n, g.nx * g.ny
    bins = p.nbx * p.nby
    stencil = (2 * g.rx + 1) * (2 * g.ry + 1)
    tiles = 4 if g.p2g_mode == "tiles" else 0
    cand, near = pair_counts(m)
    candidates, within = int(cand.sum(dtype=np.int64)), int(near.sum(dtype=np.int64))
    return {
        "p2g": (n * (6 * f + tiles) + c * 18 * f, n * (74 + 7 * stencil)),
        "viscosities": (c * (9 * f + 8), c * 60),
        "sweeps": (c * 2 * (15 * f + 4), c * 2 * 112),
        "g2p": (n * 4 * f + c * 2 * f, n * (144 + 8 * stencil)),
        "drift": (n * 6 * f, n * 10),
        "sort": (n * (8 * f + 28) + bins * 20, 0),
        "density": (n * 10 * f, 30 * within + 5 * (candidates - within)),
        "thickness": (n * 4 * f, n * 5),
    }, {"candidates_per_particle": candidates / n, "pairs_per_particle": within / n}


def rows(times: dict, counts: dict, limits: dict) -> list[dict]:
    """Per phase: seconds, bytes, flops, achieved rates and fractions of the limits, and
    which limit is nearer (the phase's bound, were it at its roof)."""
    out = []
    for name, (nbytes, flops) in counts.items():
        t = times[name]
        bw, fl = nbytes / t, flops / t
        fb, ff = bw / limits["bandwidth"], fl / limits["flops"]
        fs = fl / limits["flops_scalar"] if limits.get("flops_scalar") else None
        out.append({"phase": name, "seconds": t, "bytes": nbytes, "flops": flops,
                    "scalar_fraction": fs,
                    "intensity": flops / nbytes if nbytes else 0.0,
                    "bandwidth": bw, "flop_rate": fl,
                    "bandwidth_fraction": fb, "flops_fraction": ff,
                    "nearer": "memory" if fb >= ff else "compute"})
    return out


def markdown(res: dict) -> str:
    lim = res["limits"]
    lines = [f"Roofline, {res['particles']:.3g} particles ({res['grid'][1]} x "
             f"{res['grid'][0]} cells), {res['arch']}/{res['fp']}, {res['threads']} threads, "
             f"{res['machine']}.  Limits measured in the same run: copy "
             f"{lim['bandwidth_taichi'] / 1e9:.1f} GB/s (Taichi), "
             f"{lim['bandwidth_numpy'] / 1e9:.1f} GB/s (numpy); FMA "
             f"{lim['flops'] / 1e9:.1f} GFLOP/s (Taichi, vectorised)"
             + (f", scalar {lim['flops_scalar'] / 1e9:.1f} GFLOP/s (its 1 / SIMD lanes)"
                if lim.get("flops_scalar") else "") + ".  SPH: "
             f"{res['sph']['candidates_per_particle']:.1f} candidates and "
             f"{res['sph']['pairs_per_particle']:.1f} pairs per particle.",
             "",
             "| phase | ms | MB moved | MFLOP | flop/byte | GB/s | % of bandwidth | "
             "GFLOP/s | % of FMA peak | % of scalar peak |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in res["roofline"]:
        lines.append(f"| {r['phase']} | {1e3 * r['seconds']:.2f} | {r['bytes'] / 1e6:.1f} | "
                     f"{r['flops'] / 1e6:.1f} | {r['intensity']:.2f} | "
                     f"{r['bandwidth'] / 1e9:.2f} | {100 * r['bandwidth_fraction']:.0f} | "
                     f"{r['flop_rate'] / 1e9:.2f} | {100 * r['flops_fraction']:.0f} | "
                     + (f"{100 * r['scalar_fraction']:.0f} |" if r.get("scalar_fraction")
                        is not None else "-- |"))
    return "\n".join(lines)
