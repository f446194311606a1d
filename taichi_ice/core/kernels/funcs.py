"""Small ``@ti.func`` maths shared by the kernels (Wang, Ji & Yue, modified PIC).

Gaussian kernel (Eq. 7), mirror folding of stencil indices at the basin walls, and the
viscous-plastic viscosities (Eq. 3, 4).
"""
import math

import taichi as ti


_LOG2E = 1.4426950408889634
_LN2 = 0.6931471805599453


def _double_precision() -> bool:
    return ti.lang.impl.get_runtime().default_fp == ti.f64


@ti.func
def exp_neg(q):
    """exp(-q) for q >= 0 (0 past q = 700), as 2^-n e^f with n = round(q log2 e) put into
    the exponent bits and e^f, |f| <= ln2 / 2, a Taylor polynomial evaluated by Estrin's
    scheme (short dependency chains).

    The SPH sum (Eq. 17) spent most of its time in libm's exp; this is ~3x faster on the
    CPU.  Relative error < 3e-10 in f64 (degree 8), < 2e-7 in f32 (degree 6)."""
    t = ti.min(q, 700.0) * _LOG2E
    n = ti.round(t)
    f = (n - t) * _LN2
    f2 = f * f
    f4 = f2 * f2
    lo = (1.0 + f) + f2 * (0.5 + f * (1.0 / 6.0))
    result = 0.0
    if ti.static(_double_precision()):
        hi = ((1.0 / 24.0 + f * (1.0 / 120.0)) + f2 * (1.0 / 720.0 + f * (1.0 / 5040.0))
              + f4 * (1.0 / 40320.0))
        bits = (1023 - ti.cast(n, ti.i64)) << 52
        result = (lo + f4 * hi) * ti.bit_cast(bits, ti.f64)
    else:
        hi = (1.0 / 24.0 + f * (1.0 / 120.0)) + f2 * (1.0 / 720.0)
        bits = (127 - ti.min(ti.cast(n, ti.i32), 126)) << 23
        result = (lo + f4 * hi) * ti.bit_cast(bits, ti.f32)
    return result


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


@ti.func
def x_scale(g: ti.template(), y):
    """Physical length of a unit of x at height y: cos(lat) / cos(lat0) on a
    longitude-latitude grid (``g.metric``), 1 on a plane."""
    s = 1.0
    if ti.static(g.metric):
        s = ti.cos(g.lat_min_rad + y / g.radius) / g.cos_lat0
    return s
