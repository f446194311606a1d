"""Vector kernels of the Jacobian-free Newton-Krylov solver (solvers.Jfnk).

A vector is a velocity-shaped pair: a U-face field ``[i, j]`` (nx + 1, ny) and a V-face
field (nx, ny + 1); a Krylov basis is a pair of fields with a leading vector index
``[q, i, j]``.  Dot products are summed one grid column per thread and the columns in
order on one thread (no float atomics): the same bits on any backend or thread count, so
a Newton solve takes the same path on a restart as it did the first time.
"""
import taichi as ti

from .momentum import residual_stage, u_lines, v_lines
from .rheology import viscosities_stage


@ti.func
def _column_dots(g: ti.template(), au: ti.template(), av: ti.template(), n,
                 bu: ti.template(), bv: ti.template(), partial: ti.template(),
                 out: ti.template()):
    """out[q] = a[q] . b for q < n (a a basis, b a vector)."""
    ti.loop_config(serialize=g.serial)
    for q, i in ti.ndrange(n, g.nx + 1):
        s = 0.0
        for j in range(g.ny):
            s += au[q, i, j] * bu[i, j]
        if i < g.nx:
            for j in range(g.ny + 1):
                s += av[q, i, j] * bv[i, j]
        partial[q, i] = s
    ti.loop_config(serialize=True)
    for q in range(n):
        s = 0.0
        for i in range(g.nx + 1):
            s += partial[q, i]
        out[q] = s


@ti.func
def _dot(g: ti.template(), au: ti.template(), av: ti.template(), bu: ti.template(),
         bv: ti.template(), partial: ti.template(), out: ti.template(), slot):
    """out[slot] = a . b (two vectors)."""
    ti.loop_config(serialize=g.serial)
    for i in range(g.nx + 1):
        s = 0.0
        for j in range(g.ny):
            s += au[i, j] * bu[i, j]
        if i < g.nx:
            for j in range(g.ny + 1):
                s += av[i, j] * bv[i, j]
        partial[0, i] = s
    ti.loop_config(serialize=True)
    for _ in range(1):
        s = 0.0
        for i in range(g.nx + 1):
            s += partial[0, i]
        out[slot] = s


@ti.kernel
def dot(g: ti.template(), au: ti.template(), av: ti.template(), bu: ti.template(),
        bv: ti.template(), partial: ti.template(), out: ti.template()):
    """out[0] = a . b."""
    _dot(g, au, av, bu, bv, partial, out, 0)


@ti.kernel
def orthogonalise(g: ti.template(), vu: ti.template(), vv: ti.template(), n: ti.i32,
                  wu: ti.template(), wv: ti.template(), partial: ti.template(),
                  h: ti.template()):
    """One classical Gram-Schmidt pass: h[q] = V[q] . w for q < n, then w -= sum h[q] V[q];
    h[n] = |w|^2 afterwards."""
    _column_dots(g, vu, vv, n, wu, wv, partial, h)
    ti.loop_config(serialize=g.serial)
    for i, j in ti.ndrange(g.nx + 1, g.ny):
        s = wu[i, j]
        for q in range(n):
            s -= h[q] * vu[q, i, j]
        wu[i, j] = s
    ti.loop_config(serialize=g.serial)
    for i, j in ti.ndrange(g.nx, g.ny + 1):
        s = wv[i, j]
        for q in range(n):
            s -= h[q] * vv[q, i, j]
        wv[i, j] = s
    _dot(g, wu, wv, wu, wv, partial, h, n)


@ti.kernel
def set_basis(g: ti.template(), vu: ti.template(), vv: ti.template(), k: ti.i32,
              wu: ti.template(), wv: ti.template(), scale: float):
    """V[k] = scale w."""
    ti.loop_config(serialize=g.serial)
    for i, j in ti.ndrange(g.nx + 1, g.ny):
        vu[k, i, j] = scale * wu[i, j]
    ti.loop_config(serialize=g.serial)
    for i, j in ti.ndrange(g.nx, g.ny + 1):
        vv[k, i, j] = scale * wv[i, j]


@ti.kernel
def combine(g: ti.template(), zu: ti.template(), zv: ti.template(), n: ti.i32,
            coef: ti.template(), du: ti.template(), dv: ti.template()):
    """d = sum_{q < n} coef[q] Z[q]."""
    ti.loop_config(serialize=g.serial)
    for i, j in ti.ndrange(g.nx + 1, g.ny):
        s = 0.0
        for q in range(n):
            s += coef[q] * zu[q, i, j]
        du[i, j] = s
    ti.loop_config(serialize=g.serial)
    for i, j in ti.ndrange(g.nx, g.ny + 1):
        s = 0.0
        for q in range(n):
            s += coef[q] * zv[q, i, j]
        dv[i, j] = s


@ti.kernel
def axpy_velocity(g: ti.template(), uk: ti.template(), vk: ti.template(), lam: float,
                  du: ti.template(), dv: ti.template()):
    """U = U_k + lam dU (the Newton update, or U_k itself with lam = 0)."""
    ti.loop_config(serialize=g.serial)
    for i, j in ti.ndrange(g.nx + 1, g.ny):
        g.u[i, j] = uk[i, j] + lam * du[i, j]
    ti.loop_config(serialize=g.serial)
    for i, j in ti.ndrange(g.nx, g.ny + 1):
        g.v[i, j] = vk[i, j] + lam * dv[i, j]


@ti.kernel
def keep_velocity(g: ti.template(), uk: ti.template(), vk: ti.template()):
    """U_k = U."""
    ti.loop_config(serialize=g.serial)
    for i, j in ti.ndrange(g.nx + 1, g.ny):
        uk[i, j] = g.u[i, j]
    ti.loop_config(serialize=g.serial)
    for i, j in ti.ndrange(g.nx, g.ny + 1):
        vk[i, j] = g.v[i, j]


@ti.kernel
def evaluate(g: ti.template(), law: ti.template(), phys: ti.template(), dt: float,
             fu: ti.template(), fv: ti.template()):
    """F(U) into fu, fv (and the residual's sums, as solvers.residual), with the
    viscosities of U left for the preconditioner."""
    viscosities_stage(g, law, phys)
    residual_stage(g, phys, dt, g.residual_out, fu, fv, True)


@ti.kernel
def start_preconditioner(g: ti.template(), vu: ti.template(), vv: ti.template(),
                         k: ti.i32, ru: ti.template(), rv: ti.template(),
                         zu: ti.template(), zv: ti.template()):
    """r = V[k], z = 0: the right side and first guess of ``A(U_k) z = r``."""
    ti.loop_config(serialize=g.serial)
    for i, j in ti.ndrange(g.nx + 1, g.ny):
        ru[i, j] = vu[k, i, j]
        zu[i, j] = 0.0
    ti.loop_config(serialize=g.serial)
    for i, j in ti.ndrange(g.nx, g.ny + 1):
        rv[i, j] = vv[k, i, j]
        zv[i, j] = 0.0


@ti.kernel
def precondition_u_lines(g: ti.template(), phys: ti.template(), dt: float,
                         parity: ti.i32, zu: ti.template(), zv: ti.template(),
                         ru: ti.template()):
    u_lines(g, phys, dt, parity, zu, zv, ru, True)


@ti.kernel
def precondition_v_lines(g: ti.template(), phys: ti.template(), dt: float,
                         parity: ti.i32, zu: ti.template(), zv: ti.template(),
                         rv: ti.template()):
    v_lines(g, phys, dt, parity, zu, zv, rv, True)


@ti.kernel
def jacobian_times(g: ti.template(), law: ti.template(), phys: ti.template(), dt: float,
                   eps: float, k: ti.i32, zu: ti.template(), zv: ti.template(),
                   bzu: ti.template(), bzv: ti.template(), uk: ti.template(),
                   vk: ti.template(), fu: ti.template(), fv: ti.template(),
                   wu: ti.template(), wv: ti.template()):
    """Z[k] = z and w = J(U_k) z ~ (F(U_k + eps z) - F(U_k)) / eps, leaving U = U_k with
    its viscosities."""
    ti.loop_config(serialize=g.serial)
    for i, j in ti.ndrange(g.nx + 1, g.ny):
        bzu[k, i, j] = zu[i, j]
        g.u[i, j] = uk[i, j] + eps * zu[i, j]
    ti.loop_config(serialize=g.serial)
    for i, j in ti.ndrange(g.nx, g.ny + 1):
        bzv[k, i, j] = zv[i, j]
        g.v[i, j] = vk[i, j] + eps * zv[i, j]
    viscosities_stage(g, law, phys)
    residual_stage(g, phys, dt, g.residual_out, wu, wv, True)
    ti.loop_config(serialize=g.serial)
    for i, j in ti.ndrange(g.nx + 1, g.ny):
        wu[i, j] = (wu[i, j] - fu[i, j]) / eps
        g.u[i, j] = uk[i, j]
    ti.loop_config(serialize=g.serial)
    for i, j in ti.ndrange(g.nx, g.ny + 1):
        wv[i, j] = (wv[i, j] - fv[i, j]) / eps
        g.v[i, j] = vk[i, j]
    viscosities_stage(g, law, phys)
