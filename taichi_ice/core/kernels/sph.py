"""Cell lists, SPH density and the particles' thickness and concentration (Eq. 17-20).

Particles are binned by a counting sort (histogram, prefix sum, scatter) into bins of
half a grid cell, and copies of their positions and masses are stored in bin order.  The density of particle k (Eq. 17) sums the Gaussian of its own smoothing
length over the neighbours within ``cutoff * l_k``; near a wall the neighbours' mirror
images across it are added, so the sum does not miss the ice beyond the wall (the ridge
peaks there).  Eq. (18) then updates l, bounded to [min, max] * l0 so that it can neither
collapse (self-term feedback) nor grow without limit, and Eq. (19-20) split the density
into concentration and thickness with the ridging cap N <= N_max.
"""
import math

import taichi as ti

from .funcs import exp_neg, x_scale

CUTOFF = 3.0   # the SPH sum is truncated at 3 l: exp(-9) = 1.2e-4 of the peak


@ti.func
def bin_index(p: ti.template(), x, y):
    i = ti.min(ti.max(int(x / p.bin_dx), 0), p.nbx - 1)
    j = ti.min(ti.max(int(y / p.bin_dy), 0), p.nby - 1)
    return i * p.nby + j          # column-major, like the grid's [i, j] fields


@ti.func
def bin_stage(g: ti.template(), p: ti.template()):
    """Counting sort of the particles by bin: ``order[cell_start[c]:cell_start[c+1]]``
    are the particles in bin c (c = i * nby + j: bin columns are contiguous, as the
    grid's [i, j] fields are).

    Histogram (atomic counts), exclusive prefix sum in two levels (each chunk of
    ~sqrt(nbins) bins scanned by one thread, then the chunk totals by one thread, then
    the offsets added in parallel: no serial pass over all bins, which a GPU would run on
    a single thread), scatter; the order inside a bin follows the atomics unless
    ``p.deterministic``, which sorts each bin by particle index; then the bin-ordered
    copies of positions and masses."""
    nbins = p.nbx * p.nby
    ti.loop_config(serialize=g.serial)
    for c in range(nbins):
        p.cell_count[c] = 0
    ti.loop_config(serialize=p.serial)
    for k in range(p.n):
        c = bin_index(p, p.x[k], p.y[k])
        p.cell[k] = c
        p.slot[k] = ti.atomic_add(p.cell_count[c], 1)
    ti.loop_config(serialize=g.serial)
    for b in range(p.nchunks):                 # scan inside each chunk
        run = 0
        for c in range(b * p.chunk, ti.min((b + 1) * p.chunk, nbins)):
            p.cell_start[c] = run
            run += p.cell_count[c]
        p.chunk_total[b + 1] = run
    ti.loop_config(serialize=True)
    for b in range(1):                          # scan of the chunk totals
        p.chunk_total[0] = 0
        for a in range(p.nchunks):
            p.chunk_total[a + 1] += p.chunk_total[a]
    ti.loop_config(serialize=g.serial)
    for c in range(nbins):
        p.cell_start[c] += p.chunk_total[c // p.chunk]
    p.cell_start[nbins] = p.n
    ti.loop_config(serialize=p.serial)
    for k in range(p.n):
        p.order[p.cell_start[p.cell[k]] + p.slot[k]] = k
    if ti.static(p.deterministic):
        # the slots came from atomics, in whatever order the threads ran: sort each bin
        # by particle index (insertion sort, a bin holds a few particles), so that the SPH
        # and P2G sums run in an order that does not depend on the threads
        ti.loop_config(serialize=g.serial)
        for c in range(nbins):
            a, b = p.cell_start[c], p.cell_start[c + 1]
            for q in range(a + 1, b):
                k = p.order[q]
                r = q
                while r > a and p.order[r - 1] > k:
                    p.order[r] = p.order[r - 1]
                    r -= 1
                p.order[r] = k
    ti.loop_config(serialize=p.serial)
    for q in range(p.n):
        k = p.order[q]
        p.sorted_x[q] = p.x[k]           # copies in cell order: the SPH sum streams them
        p.sorted_y[q] = p.y[k]
        p.sorted_mass[q] = p.mass[k]


@ti.func
def _permute(p: ti.template(), f: ti.template()):
    ti.loop_config(serialize=p.serial)
    for q in range(p.n):
        p.scratch[q] = f[p.order[q]]
    ti.loop_config(serialize=p.serial)
    for q in range(p.n):
        f[q] = p.scratch[q]


@ti.func
def reorder_stage(p: ti.template()):
    """Put the particle arrays into bin order (right after :func:`bin_stage`), so that
    P2G and G2P walk the grid in order and the SPH sum's neighbours are close in memory.
    Positions and masses come from their bin-ordered copies, the other float fields go
    through the scratch buffer one at a time, ``ident`` through ``slot``; ``order`` is then
    the identity."""
    for f in ti.static((p.u, p.v, p.ice_thickness, p.concentration, p.smoothing_length,
                        p.smoothing_length0, p.density, p.density0)):
        _permute(p, f)
    ti.loop_config(serialize=p.serial)
    for q in range(p.n):
        p.slot[q] = p.ident[p.order[q]]     # slot is free until the next binning
    ti.loop_config(serialize=p.serial)
    for q in range(p.n):
        p.ident[q] = p.slot[q]
        p.x[q] = p.sorted_x[q]
        p.y[q] = p.sorted_y[q]
        p.mass[q] = p.sorted_mass[q]
        p.order[q] = q                      # (cell and slot are rebuilt by the binning)


@ti.func
def disc_sum(p: ti.template(), xq, yq, rc, inv_l2):
    """sum_j m_j exp(-|r_q - r_j|^2 / l^2) over the particles within rc of (xq, yq).

    The candidates are the bins of the square box around the disc, a run of particles
    per bin column (issue 20, ``tools/density_study.py``): trimming each column to the
    disc saves 4 candidates in 49 at two particles per cell, and its square root and
    divisions per column cost more than they save.  The same terms in the same order as
    the trimmed walk, but over runs that start elsewhere, which LLVM's fast-math may
    split into partial sums differently: the same to ~1e-15 (4e-15 seen)."""
    rc2 = rc * rc
    s = 0.0
    i0 = ti.max(int(ti.floor((xq - rc) / p.bin_dx)), 0)
    i1 = ti.min(int(ti.floor((xq + rc) / p.bin_dx)), p.nbx - 1)
    j0 = ti.max(int(ti.floor((yq - rc) / p.bin_dy)), 0)
    j1 = ti.min(int(ti.floor((yq + rc) / p.bin_dy)), p.nby - 1)
    for i in range(i0, i1 + 1):
        # bins j0..j1 of column i are consecutive in the list: one run of particles
        for q in range(p.cell_start[i * p.nby + j0], p.cell_start[i * p.nby + j1 + 1]):
            r2 = (xq - p.sorted_x[q]) ** 2 + (yq - p.sorted_y[q]) ** 2
            if r2 < rc2:
                s += p.sorted_mass[q] * exp_neg(r2 * inv_l2)
    return s


@ti.func
def reflection(x, length, rc, which):
    """The query point itself (which = 0) or its mirror across the wall at 0 (1) or at
    ``length`` (2), and whether that mirror is within rc of the basin.  Summing around
    the mirrored query point is the same as summing the mirror images of the particles."""
    xq = x
    ok = True
    if which == 1:
        xq = -x
        ok = x < rc
    elif which == 2:
        xq = 2.0 * length - x
        ok = x > length - rc
    return xq, ok


@ti.func
def density_stage(g: ti.template(), p: ti.template(), phys: ti.template()):
    """Eq. (17) density with wall mirrors, then the Eq. (18) smoothing length, bounded."""
    ti.loop_config(serialize=p.serial)
    for k in range(p.n):
        x, y, l = p.x[k], p.y[k], p.smoothing_length[k]
        rc = CUTOFF * l
        inv_l2 = 1.0 / (l * l)
        s = 0.0
        mirrors = 9                    # the particle and its mirrors (a run-time loop:
        if rc <= x <= g.length_x - rc and rc <= y <= g.length_y - rc:   # one copy of
            mirrors = 1                # the sum); no mirror is within rc of the basin
        for r in range(mirrors):
            xq, okx = reflection(x, g.length_x, rc, r % 3)
            yq, oky = reflection(y, g.length_y, rc, r // 3)
            if okx and oky:
                s += disc_sum(p, xq, yq, rc, inv_l2)
        dens = s * inv_l2 / math.pi / x_scale(g, y)                   # Eq. (17)
        p.density[k] = dens
        l0 = p.smoothing_length0[k]                                   # Eq. (18), bounded
        lnew = l
        if dens > 0.0:
            lnew = l0 * ti.sqrt(p.density0[k] / dens)
        p.smoothing_length[k] = ti.min(ti.max(lnew, phys.l_min * l0), phys.l_max * l0)


@ti.func
def thickness_stage(p: ti.template(), phys: ti.template()):
    """Eq. (19-20): N = M / (rho_i h_i); beyond N_max the ice ridges (h_i grows)."""
    ti.loop_config(serialize=p.serial)
    for k in range(p.n):
        dens = p.density[k]
        h = p.ice_thickness[k]
        conc = 0.0
        if h > 0.0:
            conc = dens / (phys.rho_ice * h)
        if conc > phys.n_max:
            conc = phys.n_max
            h = dens / (phys.rho_ice * phys.n_max)
        p.concentration[k] = conc
        p.ice_thickness[k] = h


@ti.kernel
def bin_particles(g: ti.template(), p: ti.template()):
    bin_stage(g, p)


@ti.kernel
def reorder(p: ti.template()):
    reorder_stage(p)


@ti.kernel
def density(g: ti.template(), p: ti.template(), phys: ti.template()):
    density_stage(g, p, phys)


@ti.kernel
def thickness(p: ti.template(), phys: ti.template()):
    thickness_stage(p, phys)


@ti.kernel
def density_thickness(g: ti.template(), p: ti.template(), phys: ti.template()):
    density_stage(g, p, phys)
    thickness_stage(p, phys)
