"""Eulerian transport of a cell-centre quantity by the C-grid velocity (issue 6's baseline).

The classic Hibler-type alternative to the particles: thickness and concentration
advected on the grid in flux form, one direction at a time (x, then y), so that what
leaves a cell enters its neighbour and the total is conserved to round-off.  The flux
through a face is ``U q_up`` (first-order upwind), plus in the second-order scheme the
Lax-Wendroff correction ``|U| (1 - |c|) phi(r) (q_down - q_up) / 2`` limited by van Leer's
``phi(r) = (r + |r|) / (1 + |r|)`` (``r`` the upstream ratio of differences), which keeps
the scheme TVD: no new extrema, no negative ice.  Walls and land faces (``umask``,
``vmask`` = 0) carry no flux.  Stable for ``|U| dt / dx <= 1``.
"""
import taichi as ti


@ti.func
def _van_leer(r):
    return (r + ti.abs(r)) / (1.0 + ti.abs(r))


@ti.func
def _face_flux(q_up, q_dn, q_upup, has_upup, vel, c, order: ti.template()):
    f = vel * q_up
    if ti.static(order == 2):
        dq = q_dn - q_up
        if has_upup and ti.abs(dq) > 1e-30:
            r = (q_up - q_upup) / dq
            f += 0.5 * ti.abs(vel) * (1.0 - ti.abs(c)) * _van_leer(r) * dq
    return f


@ti.kernel
def x_sweep(g: ti.template(), q: ti.template(), flux: ti.template(), dt: float,
            order: ti.template()):
    """q -= dt/dx (F[i+1] - F[i]) with the fluxes F on the x-faces (``flux``: nx+1, ny)."""
    for i, j in flux:
        f = 0.0
        if g.umask[i, j] != 0:
            u = g.u[i, j]
            c = u * dt / g.dx
            if u >= 0.0:
                ok = i >= 2 and g.umask[i - 1, j] != 0
                f = _face_flux(q[i - 1, j], q[i, j], q[ti.max(i - 2, 0), j], ok, u, c, order)
            else:
                ok = i + 1 < g.nx and g.umask[i + 1, j] != 0
                f = _face_flux(q[i, j], q[i - 1, j], q[ti.min(i + 1, g.nx - 1), j], ok, u, c,
                               order)
        flux[i, j] = f
    for i, j in q:
        q[i, j] -= dt / g.dx * (flux[i + 1, j] - flux[i, j])


@ti.kernel
def y_sweep(g: ti.template(), q: ti.template(), flux: ti.template(), dt: float,
            order: ti.template()):
    """q -= dt/dy (G[j+1] - G[j]) with the fluxes G on the y-faces (``flux``: nx, ny+1)."""
    for i, j in flux:
        f = 0.0
        if g.vmask[i, j] != 0:
            v = g.v[i, j]
            c = v * dt / g.dy
            if v >= 0.0:
                ok = j >= 2 and g.vmask[i, j - 1] != 0
                f = _face_flux(q[i, j - 1], q[i, j], q[i, ti.max(j - 2, 0)], ok, v, c, order)
            else:
                ok = j + 1 < g.ny and g.vmask[i, j + 1] != 0
                f = _face_flux(q[i, j], q[i, j - 1], q[i, ti.min(j + 1, g.ny - 1)], ok, v, c,
                               order)
        flux[i, j] = f
    for i, j in q:
        q[i, j] -= dt / g.dy * (flux[i, j + 1] - flux[i, j])
