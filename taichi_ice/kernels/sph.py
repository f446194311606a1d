"""Cell lists, SPH density and the particles' thickness and concentration (Eq. 17-20).

Particles are binned into the grid's cells by a counting sort (histogram, prefix sum,
scatter).  The density of particle k (Eq. 17) sums the Gaussian of its own smoothing
length over the neighbours within ``cutoff * l_k``; near a wall the neighbours' mirror
images across it are added, so the sum does not miss the ice beyond the wall (the ridge
peaks there).  Eq. (18) then updates l, bounded to [min, max] * l0 so that it can neither
collapse (self-term feedback) nor grow without limit, and Eq. (19-20) split the density
into concentration and thickness with the ridging cap N <= N_max.
"""
import math

import taichi as ti

CUTOFF = 3.0   # the SPH sum is truncated at 3 l: exp(-9) = 1.2e-4 of the peak


@ti.func
def cell_index(g: ti.template(), x, y):
    i = ti.min(ti.max(int(x / g.dx), 0), g.nx - 1)
    j = ti.min(ti.max(int(y / g.dy), 0), g.ny - 1)
    return j * g.nx + i


@ti.func
def bin_stage(g: ti.template(), p: ti.template()):
    """Counting sort of the particles by cell: ``order[cell_start[c]:cell_start[c+1]]``
    are the particles in cell c (c = j * nx + i)."""
    for c in p.cell_count:
        p.cell_count[c] = 0
    for k in range(p.n):
        c = cell_index(g, p.x[k], p.y[k])
        p.cell[k] = c
        p.slot[k] = ti.atomic_add(p.cell_count[c], 1)
    ti.loop_config(serialize=True)
    for c in range(g.nx * g.ny):
        if c == 0:
            p.cell_start[0] = 0
        p.cell_start[c + 1] = p.cell_start[c] + p.cell_count[c]
    for k in range(p.n):
        q = p.cell_start[p.cell[k]] + p.slot[k]
        p.order[q] = k
        p.sorted_x[q] = p.x[k]           # copies in cell order: the SPH sum streams them
        p.sorted_y[q] = p.y[k]
        p.sorted_mass[q] = p.mass[k]


@ti.func
def image(xj, x, length, rc, which: ti.template()):
    """Coordinate of neighbour ``xj`` (which = 0), or of its mirror image across the wall
    at 0 (1) or at ``length`` (2); ``ok`` says whether that image is wanted for a particle
    at ``x`` with cutoff ``rc``."""
    xi = xj
    ok = True
    if ti.static(which == 1):
        xi = -xj
        ok = x < rc
    elif ti.static(which == 2):
        xi = 2.0 * length - xj
        ok = x > length - rc
    return xi, ok


@ti.func
def density_stage(g: ti.template(), p: ti.template(), phys: ti.template()):
    """Eq. (17) density with wall mirrors, then Eq. (18) smoothing length and
    Eq. (19-20) concentration and thickness (ridging cap)."""
    for k in range(p.n):
        x, y, l = p.x[k], p.y[k], p.smoothing_length[k]
        rc = CUTOFF * l
        rc2 = rc * rc
        i0 = ti.max(int(ti.floor((x - rc) / g.dx)), 0)
        i1 = ti.min(int(ti.floor((x + rc) / g.dx)), g.nx - 1)
        j0 = ti.max(int(ti.floor((y - rc) / g.dy)), 0)
        j1 = ti.min(int(ti.floor((y + rc) / g.dy)), g.ny - 1)
        inv_l2 = 1.0 / (l * l)
        near_wall = x < rc or y < rc or x > g.length_x - rc or y > g.length_y - rc
        s = 0.0
        for j in range(j0, j1 + 1):
            # cells i0..i1 of row j are consecutive in the cell list: one run of particles
            for q in range(p.cell_start[j * g.nx + i0], p.cell_start[j * g.nx + i1 + 1]):
                xn, yn, mn = p.sorted_x[q], p.sorted_y[q], p.sorted_mass[q]
                r2 = (x - xn) ** 2 + (y - yn) ** 2
                if r2 < rc2:
                    s += mn * ti.exp(-r2 * inv_l2)
                if near_wall:                          # mirror images across the walls
                    for mx, my in ti.static(ti.ndrange(3, 3)):
                        if ti.static(mx + my > 0):
                            xi, okx = image(xn, x, g.length_x, rc, mx)
                            yi, oky = image(yn, y, g.length_y, rc, my)
                            if okx and oky:
                                r2m = (x - xi) ** 2 + (y - yi) ** 2
                                if r2m < rc2:
                                    s += mn * ti.exp(-r2m * inv_l2)
        dens = s * inv_l2 / math.pi                                   # Eq. (17)
        p.density[k] = dens
        # Eq. (18), bounded
        l0 = p.smoothing_length0[k]
        lnew = p.smoothing_length[k]
        if dens > 0.0:
            lnew = l0 * ti.sqrt(p.density0[k] / dens)
        p.smoothing_length[k] = ti.min(ti.max(lnew, phys.l_min * l0), phys.l_max * l0)
        # Eq. (19-20): N = M / (rho_i h_i); beyond N_max the ice ridges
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
def density_thickness(g: ti.template(), p: ti.template(), phys: ti.template()):
    density_stage(g, p, phys)
