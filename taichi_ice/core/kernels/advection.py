"""Eulerian transport of a cell-centre quantity by the C-grid velocity (issue 6's baseline).

The classic Hibler-type alternative to the particles: thickness and concentration
advected on the grid in flux form, one direction at a time (x, then y), so that what
leaves a cell enters its neighbour and the total is conserved to round-off.  The flux
through a face is ``U q_up`` (first-order upwind), plus in the second-order scheme the
Lax-Wendroff correction ``U (1 - |c|) phi(r) (q_down - q_up) / 2`` limited by van Leer's
``phi(r) = (r + |r|) / (1 + |r|)`` (``r`` the upstream ratio of differences), which keeps
the scheme TVD: no new extrema, no negative ice.  Walls and land faces (``umask``,
``vmask`` = 0) carry no flux.  Stable for ``|U| dt / dx <= 1``.  On a longitude-latitude
grid the x-lengths are the rows' true lengths (``mx``), so the fluxes stay conservative in
physical area.
"""
import taichi as ti

from . import momentum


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
            f += 0.5 * vel * (1.0 - ti.abs(c)) * _van_leer(r) * dq
    return f


@ti.func
def x_stage(g: ti.template(), q: ti.template(), flux: ti.template(), dt, order: ti.template()):
    """q -= dt/dx (F[i+1] - F[i]) with the fluxes F on the x-faces (``flux``: nx+1, ny);
    on a lonlat grid dx is the row's true length."""
    ti.loop_config(serialize=g.serial)
    for i, j in ti.ndrange(g.nx + 1, g.ny):
        f = 0.0
        if g.umask[i, j] != 0:
            u = g.u[i, j]
            dx = g.dx * g.mx_c[j] if ti.static(g.metric) else g.dx
            c = u * dt / dx
            if u >= 0.0:
                ok = i >= 2 and g.umask[i - 1, j] != 0
                f = _face_flux(q[i - 1, j], q[i, j], q[ti.max(i - 2, 0), j], ok, u, c, order)
            else:
                ok = i + 1 < g.nx and g.umask[i + 1, j] != 0
                f = _face_flux(q[i, j], q[i - 1, j], q[ti.min(i + 1, g.nx - 1), j], ok, u, c,
                               order)
        flux[i, j] = f
    ti.loop_config(serialize=g.serial)
    for i, j in ti.ndrange(g.nx, g.ny):
        dx = g.dx * g.mx_c[j] if ti.static(g.metric) else g.dx
        q[i, j] -= dt / dx * (flux[i + 1, j] - flux[i, j])


@ti.func
def y_stage(g: ti.template(), q: ti.template(), flux: ti.template(), dt, order: ti.template()):
    """q -= dt/(dy dx_j) (G[j+1] dx_(j+1) - G[j] dx_j) with the fluxes G on the y-faces
    (``flux``: nx, ny+1) and the faces' lengths dx_j (dx on a plane)."""
    ti.loop_config(serialize=g.serial)
    for i, j in ti.ndrange(g.nx, g.ny + 1):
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
            if ti.static(g.metric):
                f *= g.mx_v[j]
        flux[i, j] = f
    ti.loop_config(serialize=g.serial)
    for i, j in ti.ndrange(g.nx, g.ny):
        r = 1.0 / g.mx_c[j] if ti.static(g.metric) else 1.0
        q[i, j] -= dt / g.dy * r * (flux[i, j + 1] - flux[i, j])


@ti.kernel
def x_sweep(g: ti.template(), q: ti.template(), flux: ti.template(), dt: float,
            order: ti.template()):
    x_stage(g, q, flux, dt, order)


@ti.kernel
def y_sweep(g: ti.template(), q: ti.template(), flux: ti.template(), dt: float,
            order: ti.template()):
    y_stage(g, q, flux, dt, order)


@ti.func
def ice_stage(g: ti.template(), phys: ti.template()):
    """After the transport: the ridging cap N <= N_max (Eq. 20's counterpart on the grid:
    the area closes, the volume h stays, so h_i = h / N grows) and h_i."""
    ti.loop_config(serialize=g.serial)
    for i, j in ti.ndrange(g.nx, g.ny):
        n = ti.min(ti.max(g.concentration[i, j], 0.0), phys.n_max)
        h = ti.max(g.thickness[i, j], 0.0)
        g.concentration[i, j] = n
        g.thickness[i, j] = h
        g.mass[i, j] = phys.rho_ice * h
        g.ice_thickness[i, j] = h / n if n > 1e-12 else 0.0


@ti.kernel
def transport(g: ti.template(), phys: ti.template(), dt: float, order: ti.template(),
              x_first: ti.template()):
    """h and N over dt, directionally split: x then y (``x_first``) or y then x, so that
    alternating the order from one half-step to the next cancels the splitting's
    first-order error (Strang)."""
    if ti.static(x_first):
        x_stage(g, g.thickness, g.flux_x, dt, order)
        x_stage(g, g.concentration, g.flux_x, dt, order)
        y_stage(g, g.thickness, g.flux_y, dt, order)
        y_stage(g, g.concentration, g.flux_y, dt, order)
    else:
        y_stage(g, g.thickness, g.flux_y, dt, order)
        y_stage(g, g.concentration, g.flux_y, dt, order)
        x_stage(g, g.thickness, g.flux_x, dt, order)
        x_stage(g, g.concentration, g.flux_x, dt, order)
    ice_stage(g, phys)


@ti.kernel
def grid_begin(g: ti.template(), law: ti.template(), phys: ti.template()):
    """The Eulerian half-step's start (the counterpart of P2G): mass and the strength
    resultant from the grid's own h and N, with the strength law's per-unit-mass factor
    (what P2G moves from the particles) times M = rho_i h."""
    ti.loop_config(serialize=g.serial)
    for i, j in ti.ndrange(g.nx, g.ny):
        m = phys.rho_ice * g.thickness[i, j]
        n = g.concentration[i, j]
        h_i = g.thickness[i, j] / n if n > 1e-12 else 0.0
        g.mass[i, j] = m
        g.ice_thickness[i, j] = h_i
        g.strength_raw[i, j] = m * law.particle_factor(h_i, n) if n > 1e-12 else 0.0
    momentum.save_old_stage(g)
