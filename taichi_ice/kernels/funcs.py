"""Small ``@ti.func`` maths shared by the kernels (Wang, Ji & Yue, modified PIC).

Gaussian kernel (Eq. 7), mirror folding of stencil indices at the basin walls, and the
viscous-plastic viscosities (Eq. 3, 4).
"""
import math

import taichi as ti


@ti.func
def gaussian(r2, l):
    """Eq. (7): W = exp(-r^2 / l^2) / (pi l^2); integrates to one over the plane."""
    return ti.exp(-r2 / (l * l)) / (math.pi * l * l)


@ti.func
def fold_cell(i, n):
    """Mirror a cell index across the walls at 0 and n: ghost cell -1 is cell 0, n is n-1.

    Valid for -n <= i < 2n (stencils narrower than the grid)."""
    j = i
    if i < 0:
        j = -1 - i
    elif i >= n:
        j = 2 * n - 1 - i
    return j


@ti.func
def fold_face(f, n):
    """Mirror a face index across the wall faces 0 and n (faces 0..n).

    Returns (face, sign): the normal velocity is odd about a wall, so a ghost face takes
    minus the value of its mirror face and the wall face itself is zero."""
    j = f
    s = 1.0
    if f < 0:
        j = -f
        s = -1.0
    elif f > n:
        j = 2 * n - f
        s = -1.0
    return j, s


@ti.func
def deformation(e11, e22, e12, ellipse):
    """Delta of Eq. (3): sqrt(eps_I^2 + eps_II^2 / e^2)."""
    e_i = e11 + e22
    e_ii2 = (e11 - e22) ** 2 + 4.0 * e12 * e12
    return ti.sqrt(e_i * e_i + e_ii2 / (ellipse * ellipse))
