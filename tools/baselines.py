"""BASELINES for the benchmark ``tools/bench.py`` -- not part of the model.

The particle <-> grid transfers and the SPH density of taichi_ice, written the way a
Python user would write them without Taichi: NumPy vectorised over the particles, and
plain Numba ``@njit`` loops (serial where particles scatter onto shared cells, parallel
with ``prange`` where each particle only writes its own result).  They compute the same
numbers as the Taichi kernels (up to rounding; the Taichi kernels use a polynomial
``exp``), with the same maths but none of their tricks:

* ``p2g_*``     -> (mass, concentration, strength) on the cell centres, Eq. (6-9), as
                   ``transfer.p2g_stage`` has them before its post-processing loop;
* ``g2p_*``     -> (up, vp) at the particles, Eq. (14-15), as ``sample_u`` / ``sample_v``;
* ``density_*`` -> the SPH density of Eq. (17) with the wall mirrors, as
                   ``sph.density_stage`` computes it before updating l.

Grid arrays are indexed [i, j] with i along x: cells (nx, ny), U faces (nx + 1, ny),
V faces (nx, ny + 1).  The basin is closed and all water (no land mask).  Numba is
optional: it is imported on the first call of a ``*_numba`` function.

    python tools/baselines.py     # self-check against the Taichi kernels, and timings
"""
import functools
import math

import numpy as np

CUTOFF = 3.0     # the SPH sum is truncated at 3 l (taichi_ice.core.kernels.sph.CUTOFF)


def kernel_geometry(dx, dy):
    """Gaussian width l = (dx + dy) / 2 and stencil half-widths, as in Model."""
    l = 0.5 * (dx + dy)
    return l, max(1, math.ceil(2.0 * l / dx)), max(1, math.ceil(2.0 * l / dy))


# --- NumPy -----------------------------------------------------------------------------

def _stencil(pos, d, l, R, n, face):
    """Folded indices (npart, 2R+1) and normalised 1-D Gaussian weights of the stencil
    around each position: cell centres (i + 1/2) d, or faces i d if ``face``.  Cells beyond
    a wall fold back to their mirror cell (even); faces to their mirror face with a minus
    sign (odd), which is put into the weights."""
    a = np.arange(-R, R + 1)
    if face:
        idx = np.floor(pos / d + 0.5).astype(np.int64)[:, None] + a
        centre = idx * d
    else:
        idx = np.floor(pos / d).astype(np.int64)[:, None] + a
        centre = (idx + 0.5) * d
    w = np.exp(-((centre - pos[:, None]) / l) ** 2)
    w /= w.sum(axis=1, keepdims=True)
    if face:
        w = np.where((idx < 0) | (idx > n), -w, w)
        idx = np.where(idx < 0, -idx, np.where(idx > n, 2 * n - idx, idx))
    else:
        idx = np.where(idx < 0, -1 - idx, np.where(idx >= n, 2 * n - 1 - idx, idx))
    return idx, w


def p2g_numpy(x, y, mass, density, concentration, strength, nx, ny, dx, dy):
    """Mass (kg/m2), concentration (unclipped) and strength resultant on the cells."""
    l, rx, ry = kernel_geometry(dx, dy)
    ix, wx = _stencil(x, dx, l, rx, nx, False)
    iy, wy = _stencil(y, dy, l, ry, ny, False)
    cell = (ix[:, :, None] * ny + iy[:, None, :]).ravel()     # flat index of each weight
    w = wx[:, :, None] * wy[:, None, :]                       # (npart, 2rx+1, 2ry+1)
    inv_area = 1.0 / (dx * dy)

    def scatter(q):
        s = np.bincount(cell, weights=(w * q[:, None, None]).ravel(), minlength=nx * ny)
        return s.reshape(nx, ny) * inv_area

    return (scatter(mass), scatter(mass / density * concentration), scatter(strength))


def g2p_numpy(u, v, x, y, nx, ny, dx, dy):
    """U and V at the particles (odd mirror of the normal component at the walls)."""
    l, rx, ry = kernel_geometry(dx, dy)
    fx, wfx = _stencil(x, dx, l, rx, nx, True)
    cy, wcy = _stencil(y, dy, l, ry, ny, False)
    cx, wcx = _stencil(x, dx, l, rx, nx, False)
    fy, wfy = _stencil(y, dy, l, ry, ny, True)
    up = (wfx[:, :, None] * wcy[:, None, :] * u[fx[:, :, None], cy[:, None, :]]).sum((1, 2))
    vp = (wcx[:, :, None] * wfy[:, None, :] * v[cx[:, :, None], fy[:, None, :]]).sum((1, 2))
    return up, vp


def _cell_list(x, y, length_x, length_y, bin_dx, bin_dy):
    """Bins of bin_dx x bin_dy (particles on the far wall go into the last bin): the
    particles of bin c = j * nbx + i are ``order[start[c]:start[c + 1]]``."""
    nbx, nby = math.ceil(length_x / bin_dx), math.ceil(length_y / bin_dy)
    bi = np.clip((x / bin_dx).astype(np.int64), 0, nbx - 1)
    bj = np.clip((y / bin_dy).astype(np.int64), 0, nby - 1)
    cell = bj * nbx + bi
    order = np.argsort(cell, kind="stable")
    start = np.concatenate(([0], np.cumsum(np.bincount(cell, minlength=nbx * nby))))
    return nbx, nby, cell, order, start


def _mirrors(x, length, rc):
    """The coordinate, its mirrors across the walls at 0 and ``length``, and whether each
    is needed (within rc of the wall), as ``sph.reflection``."""
    return [(x, np.ones(x.shape, bool)), (-x, x < rc), (2.0 * length - x, x > length - rc)]


def density_numpy(x, y, mass, smoothing_length, length_x, length_y, bin_dx, bin_dy,
                  chunk=8192):
    """Eq. (17): M_k = sum_j m_j exp(-r_kj^2 / l_k^2) / (pi l_k^2) over r_kj < 3 l_k,
    plus the mirror images of the particles across the walls."""
    n = len(x)
    l = smoothing_length
    rc = CUTOFF * l
    # cell list: particles sorted by bin, copied into padded (bin, slot) arrays; one
    # extra empty bin at the end stands for the bins outside the basin
    nbx, nby, cell, order, start = _cell_list(x, y, length_x, length_y, bin_dx, bin_dy)
    slot = np.arange(n) - start[cell[order]]
    px = np.full((nbx * nby + 1, np.diff(start).max()), np.inf)
    py = px.copy()
    pm = np.zeros_like(px)
    px[cell[order], slot], py[cell[order], slot], pm[cell[order], slot] = (
        x[order], y[order], mass[order])
    # query points: each particle and the mirrors of it that are within rc of a wall
    qx, qy, owner = [], [], []
    for xq, okx in _mirrors(x, length_x, rc):
        for yq, oky in _mirrors(y, length_y, rc):
            k = np.nonzero(okx & oky)[0]
            qx.append(xq[k]), qy.append(yq[k]), owner.append(k)
    qx, qy, owner = np.concatenate(qx), np.concatenate(qy), np.concatenate(owner)
    # neighbour-bin offsets that can hold a particle within the largest cutoff
    rmax = rc.max()
    reach_x, reach_y = math.ceil(rmax / bin_dx), math.ceil(rmax / bin_dy)
    offsets = [(di, dj) for di in range(-reach_x, reach_x + 1)
               for dj in range(-reach_y, reach_y + 1)
               if (max(abs(di) - 1, 0) * bin_dx) ** 2 + (max(abs(dj) - 1, 0) * bin_dy) ** 2
               < rmax ** 2]
    s = np.zeros(len(qx))
    for c0 in range(0, len(qx), chunk):          # chunks of query points bound memory
        sl = slice(c0, c0 + chunk)
        cx, cy = qx[sl, None], qy[sl, None]
        rc2 = rc[owner[sl], None] ** 2
        inv_l2 = 1.0 / l[owner[sl], None] ** 2
        bi = np.floor(qx[sl] / bin_dx).astype(np.int64)
        bj = np.floor(qy[sl] / bin_dy).astype(np.int64)
        for di, dj in offsets:
            i, j = bi + di, bj + dj
            inside = (i >= 0) & (i < nbx) & (j >= 0) & (j < nby)
            b = np.where(inside, j * nbx + i, nbx * nby)
            r2 = (cx - px[b]) ** 2 + (cy - py[b]) ** 2
            s[sl] += np.where(r2 < rc2, pm[b] * np.exp(-r2 * inv_l2), 0.0).sum(axis=1)
    return np.bincount(owner, weights=s, minlength=n) / (math.pi * l * l)


# --- Numba -----------------------------------------------------------------------------

@functools.lru_cache(maxsize=None)
def _numba():
    """Compile-on-demand Numba versions (numba is imported only here)."""
    try:
        from numba import njit, prange
    except ImportError as err:
        raise ImportError("the *_numba baselines need numba (pip install numba); "
                          "the *_numpy ones do not") from err

    @njit
    def stencil(pos, d, l, R, n, face, idx, w):
        """As ``_stencil`` for one position, into idx[0:2R+1], w[0:2R+1]."""
        base = int(math.floor(pos / d + 0.5)) if face else int(math.floor(pos / d))
        total = 0.0
        for a in range(2 * R + 1):
            i = base + a - R
            centre = i * d if face else (i + 0.5) * d
            w[a] = math.exp(-((centre - pos) / l) ** 2)
            total += w[a]
            idx[a] = i
        for a in range(2 * R + 1):
            w[a] /= total
            i = idx[a]
            if face:                            # odd mirror about the wall faces 0, n
                if i < 0:
                    idx[a], w[a] = -i, -w[a]
                elif i > n:
                    idx[a], w[a] = 2 * n - i, -w[a]
            else:                               # even mirror about the walls
                if i < 0:
                    idx[a] = -1 - i
                elif i >= n:
                    idx[a] = 2 * n - 1 - i

    @njit
    def p2g(x, y, mass, density, concentration, strength, nx, ny, dx, dy, l, rx, ry):
        out_m, out_c, out_s = np.zeros((nx, ny)), np.zeros((nx, ny)), np.zeros((nx, ny))
        ix, iy = np.empty(2 * rx + 1, np.int64), np.empty(2 * ry + 1, np.int64)
        wx, wy = np.empty(2 * rx + 1), np.empty(2 * ry + 1)
        inv_area = 1.0 / (dx * dy)
        for k in range(len(x)):                 # serial: particles share cells
            stencil(x[k], dx, l, rx, nx, False, ix, wx)
            stencil(y[k], dy, l, ry, ny, False, iy, wy)
            m = mass[k] * inv_area
            c = mass[k] / density[k] * concentration[k] * inv_area
            s = strength[k] * inv_area
            for a in range(2 * rx + 1):
                for b in range(2 * ry + 1):
                    w = wx[a] * wy[b]
                    out_m[ix[a], iy[b]] += w * m
                    out_c[ix[a], iy[b]] += w * c
                    out_s[ix[a], iy[b]] += w * s
        return out_m, out_c, out_s

    @njit
    def sample(f, x, y, nx, ny, dx, dy, l, rx, ry, face_x, face_y):
        ix, iy = np.empty(2 * rx + 1, np.int64), np.empty(2 * ry + 1, np.int64)
        wx, wy = np.empty(2 * rx + 1), np.empty(2 * ry + 1)
        stencil(x, dx, l, rx, nx, face_x, ix, wx)
        stencil(y, dy, l, ry, ny, face_y, iy, wy)
        s = 0.0
        for a in range(2 * rx + 1):
            for b in range(2 * ry + 1):
                s += wx[a] * wy[b] * f[ix[a], iy[b]]
        return s

    @njit(parallel=True)
    def g2p(u, v, x, y, nx, ny, dx, dy, l, rx, ry):
        up, vp = np.empty(len(x)), np.empty(len(x))
        for k in prange(len(x)):                # each particle writes only its own value
            up[k] = sample(u, x[k], y[k], nx, ny, dx, dy, l, rx, ry, True, False)
            vp[k] = sample(v, x[k], y[k], nx, ny, dx, dy, l, rx, ry, False, True)
        return up, vp

    @njit
    def mirror(x, length, rc, which):
        """As ``_mirrors``, one of the three at a time."""
        if which == 1:
            return -x, x < rc
        if which == 2:
            return 2.0 * length - x, x > length - rc
        return x, True

    @njit(parallel=True)
    def density(x, y, mass, sl, length_x, length_y, bin_dx, bin_dy, nbx, nby, order, start):
        sx, sy, sm = x[order], y[order], mass[order]      # copies in bin order
        dens = np.empty(len(x))
        for k in prange(len(x)):                # each particle writes only its own value
            l = sl[k]
            rc = CUTOFF * l
            rc2, inv_l2 = rc * rc, 1.0 / (l * l)
            s = 0.0
            for r in range(9):                  # the particle and its wall mirrors
                xq, okx = mirror(x[k], length_x, rc, r % 3)
                yq, oky = mirror(y[k], length_y, rc, r // 3)
                if not (okx and oky):
                    continue
                i0 = max(int(math.floor((xq - rc) / bin_dx)), 0)
                i1 = min(int(math.floor((xq + rc) / bin_dx)), nbx - 1)
                j0 = max(int(math.floor((yq - rc) / bin_dy)), 0)
                j1 = min(int(math.floor((yq + rc) / bin_dy)), nby - 1)
                for j in range(j0, j1 + 1):
                    for i in range(i0, i1 + 1):
                        for q in range(start[j * nbx + i], start[j * nbx + i + 1]):
                            r2 = (xq - sx[q]) ** 2 + (yq - sy[q]) ** 2
                            if r2 < rc2:
                                s += sm[q] * math.exp(-r2 * inv_l2)
            dens[k] = s * inv_l2 / math.pi
        return dens

    return p2g, g2p, density


def p2g_numba(x, y, mass, density, concentration, strength, nx, ny, dx, dy):
    """As :func:`p2g_numpy`, with a serial Numba loop."""
    return _numba()[0](x, y, mass, density, concentration, strength, int(nx), int(ny),
                       float(dx), float(dy), *kernel_geometry(dx, dy))


def g2p_numba(u, v, x, y, nx, ny, dx, dy):
    """As :func:`g2p_numpy`, with a parallel Numba loop."""
    return _numba()[1](u, v, x, y, int(nx), int(ny), float(dx), float(dy),
                       *kernel_geometry(dx, dy))


def density_numba(x, y, mass, smoothing_length, length_x, length_y, bin_dx, bin_dy):
    """As :func:`density_numpy`: the same cell list, then a parallel loop over the
    particles, each summing the bins that overlap the square of side 2 rc around it."""
    nbx, nby, _, order, start = _cell_list(x, y, length_x, length_y, bin_dx, bin_dy)
    return _numba()[2](x, y, mass, smoothing_length, float(length_x), float(length_y),
                       float(bin_dx), float(bin_dy), nbx, nby, order, start)


# --- self-check against the Taichi kernels, and timings ------------------------------

def _selfcheck():
    import os
    import sys
    import time
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
    from taichi_ice import backend
    from taichi_ice.config import load_case
    from taichi_ice.core.kernels import sph, transfer
    from taichi_ice.core.model import Model
    from taichi_ice.core.particles import lattice

    backend.init("cpu", "f64")
    model = Model(load_case("cases/ridging.toml",
                            ["domain.length_x=8000", "domain.length_y=8000"]))
    for _ in range(3):
        model.step()
    g, p, law = model.grid, model.particles, model.law
    assert law.name == "shen"
    rng = np.random.default_rng(1)
    # disorder the particles further: jitter, varied masses, l in [l0, 2 l0], and
    # random velocities on every face (walls included: both sides read them alike)
    n, lx, ly = p.n, g.length_x, g.length_y
    get = lambda f: f.to_numpy()                                           # noqa: E731
    p.put(x=np.clip(get(p.x) + rng.uniform(-150, 150, n), 1.0, lx - 1.0),
          y=np.clip(get(p.y) + rng.uniform(-150, 150, n), 1.0, ly - 1.0),
          mass=get(p.mass) * rng.uniform(0.5, 1.5, n),
          smoothing_length=get(p.smoothing_length0) * rng.uniform(1.0, 2.0, n))
    g.u.from_numpy(rng.normal(0.0, 0.1, (g.nx + 1, g.ny)))
    g.v.from_numpy(rng.normal(0.0, 0.1, (g.nx, g.ny + 1)))
    x, y, m, dens, conc, h, l, u, v = map(get, (p.x, p.y, p.mass, p.density, p.concentration,
                                                p.ice_thickness, p.smoothing_length, g.u, g.v))
    strength = m * law.buoyancy_g * h * (conc / law.n_max) ** law.exponent  # Shen factor

    transfer.p2g(g, p, law, model.phys)
    transfer.g2p_drift(g, p, 0.0)                  # dt = 0: only the sampled velocities
    want_p2g = (get(g.mass), get(g.concentration), get(g.strength_raw))
    want_g2p = (get(p.u), get(p.v))
    sph.bin_particles(g, p)
    sph.density_thickness(g, p, model.phys)
    want_dens = get(p.density)

    def rel(a, b):                                 # max |a - b| / max |b|
        return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))

    args = {"p2g": (x, y, m, dens, conc, strength, g.nx, g.ny, g.dx, g.dy),
            "g2p": (u, v, x, y, g.nx, g.ny, g.dx, g.dy),
            "density": (x, y, m, l, lx, ly, p.bin_dx, p.bin_dy)}
    # Taichi's exp_neg is a polynomial with relative error < 3e-10 (and P2G builds its
    # weights as powers of one exponential), so agreement is ~1e-9, not 1e-15.
    tol, worst = 1e-8, 0.0
    print(f"self-check: {n} particles, grid {g.nx} x {g.ny}, max |diff| / max |taichi|")
    for impl in ("numpy", "numba"):
        fn = {k: globals()[f"{k}_{impl}"] for k in args}
        mg, cg, sg = fn["p2g"](*args["p2g"])
        diffs = {"p2g mass": rel(mg, want_p2g[0]),
                 "p2g conc": rel(np.minimum(cg, 1.0), want_p2g[1]),
                 "p2g strength": rel(sg, want_p2g[2])}
        up, vp = fn["g2p"](*args["g2p"])
        diffs.update({"g2p u": rel(up, want_g2p[0]), "g2p v": rel(vp, want_g2p[1]),
                      "density": rel(fn["density"](*args["density"]), want_dens)})
        print(f"  {impl:6s}" + "".join(f"  {k} {d:.1e}" for k, d in diffs.items()))
        worst = max(worst, *diffs.values())
    print(f"  worst {worst:.1e} ({'PASS' if worst < tol else 'FAIL'}, bound {tol:.0e})")

    # timings on synthetic disordered particles (2 x 2 per 400 m cell, jittered)
    for cells in (50, 158):
        dx = 400.0
        x, y = lattice(cells, cells, dx, dx, 2)
        n, length = len(x), cells * dx
        x = np.clip(x + rng.uniform(-60, 60, n), 1.0, length - 1.0)
        y = np.clip(y + rng.uniform(-60, 60, n), 1.0, length - 1.0)
        m = np.full(n, 900.0 * 0.2 * 200.0 ** 2) * rng.uniform(0.9, 1.1, n)
        dens, conc, l = np.full(n, 180.0), np.ones(n), np.full(n, 200.0)
        u, v = rng.normal(0, 0.1, (cells + 1, cells)), rng.normal(0, 0.1, (cells, cells + 1))
        args = {"p2g": (x, y, m, dens, conc, m, cells, cells, dx, dx),
                "g2p": (u, v, x, y, cells, cells, dx, dx),
                "density": (x, y, m, l, length, length, dx / 2, dx / 2)}
        print(f"timings: {n} particles, grid {cells} x {cells}, best of 3 (ms)")
        for name, a in args.items():
            line = f"  {name:8s}"
            for impl in ("numpy", "numba"):
                fn = globals()[f"{name}_{impl}"]
                fn(*a)                             # warm-up (Numba compiles here)
                best = min(_timed(fn, a, time) for _ in range(3))
                line += f"  {impl} {1e3 * best:9.2f}"
            print(line)
    return worst < tol


def _timed(fn, args, time):
    t0 = time.perf_counter()
    fn(*args)
    return time.perf_counter() - t0


if __name__ == "__main__":
    raise SystemExit(0 if _selfcheck() else 1)
