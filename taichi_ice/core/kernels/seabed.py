"""Seabed stress of grounded pressure ridges: landfast ice (Lemieux et al. 2015, JGR Oceans
120, 3157-3173, Eq. 11-13; the "LKD", linear keel draft, option of CICE's dynamics).

The deepest keel of a cell is taken proportional to its mean thickness h, so a cell's
ridges reach the seabed of water depth h_w once h exceeds the critical thickness
``h_c = N h_w / k1``; the seabed then holds the ice with the stress factor

    T_b = k2 max(0, h - h_c) exp(-alpha_b (1 - N))                  (N/m2)

(zero where h_w >= ``physics.seabed_max_depth``: keels do not reach that deep), which
enters the momentum equation as the force per unit area ``-T_b U / (|U| + u0)``: a
Coulomb-like friction of magnitude T_b on moving ice, and a creep at u0 = 5e-5 m/s under
a drive below T_b.  T_b is computed once per half-step from the ice after P2G
(:func:`factors`), and the coefficient ``T_b / (|U_k| + u0)`` is taken with the speed of
the solver's iterate U_k, implicitly (into the rows' diagonal, momentum.py, and the mEVP
denominator, evp.py).

h and N are those of the ice the face's velocity moves.  G2P gives a particle the
velocities of the faces up to R + 1/2 cells away (transfer.py), so at a grounding line the
particles of the last shoal cells still take a share of the free floe's speed: they
stretch, their N falls a few per cent, and ``exp(-alpha_b (1 - N))`` turns that into a
fraction of T_b.  With the two cells' values of CICE's rule the fast ice then came loose
cell by cell: all of an 8 km shoal within 4 h under a wind stress of a quarter of T_b
(docs/landfast.md).  So a face takes the largest h and N of the cells whose particles
sample it, its G2P footprint: 2R + 2 cells along the face's normal, 2R + 1 across (6 x 5
for the kernel width of one cell).  The particles of a grounded cell then see only faces
held by it.  It keeps CICE's smaller depth of its two cells, so that no face over deep
water grounds.  Over shallow open water the faces within the footprint of grounded ice
are held too (they carry no ice: drifting ice that reaches them stops up to R + 1 cells
short of the fast ice).
"""
import taichi as ti

from .funcs import fold_cell


@ti.func
def stress_factor(phys: ti.template(), h, conc, depth):
    """T_b (N/m2) of ice of mean thickness ``h`` (m) and concentration ``conc`` over water
    ``depth`` (m) deep (Lemieux et al. 2015, Eq. 11-12)."""
    tb = 0.0
    if depth < phys.seabed_max_depth:
        critical = conc * depth / phys.seabed_k1
        tb = (phys.seabed_k2 * ti.max(0.0, h - critical)
              * ti.exp(-phys.seabed_alpha * (1.0 - conc)))
    return tb


@ti.func
def coefficient(phys: ti.template(), tb, speed):
    """The implicit coefficient ``T_b / (|U| + u0)`` (kg m-2 s-1) of the seabed stress
    ``-T_b U / (|U| + u0)`` at a face moving at ``speed`` (m/s)."""
    return tb / (speed + phys.seabed_u0)


@ti.func
def _footprint(g: ti.template(), i0, j0, ni: ti.template(), nj: ti.template()):
    """The largest h and N of the ni x nj cells from (i0, j0), folded at the walls."""
    h, n = 0.0, 0.0
    for a, b in ti.static(ti.ndrange(ni, nj)):
        i, j = fold_cell(i0 + a, g.nx), fold_cell(j0 + b, g.ny)
        h, n = ti.max(h, g.thickness[i, j]), ti.max(n, g.concentration[i, j])
    return h, n


@ti.kernel
def factors(g: ti.template(), phys: ti.template()):
    """T_b of every water face into ``g.seabed_u``, ``g.seabed_v`` (0 on walls): the
    largest h and N of its G2P footprint and the smaller depth of its two cells."""
    rx, ry = ti.static(g.rx, g.ry)
    ti.loop_config(serialize=g.serial)
    for i, j in ti.ndrange(g.nx + 1, g.ny):
        tb = 0.0
        if g.umask[i, j] == 1:
            h, n = _footprint(g, i - rx - 1, j - ry, 2 * rx + 2, 2 * ry + 1)
            tb = stress_factor(phys, h, n, ti.min(g.depth[i - 1, j], g.depth[i, j]))
        g.seabed_u[i, j] = tb
    ti.loop_config(serialize=g.serial)
    for i, j in ti.ndrange(g.nx, g.ny + 1):
        tb = 0.0
        if g.vmask[i, j] == 1:
            h, n = _footprint(g, i - rx, j - ry - 1, 2 * rx + 1, 2 * ry + 2)
            tb = stress_factor(phys, h, n, ti.min(g.depth[i, j - 1], g.depth[i, j]))
        g.seabed_v[i, j] = tb
