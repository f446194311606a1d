"""Depth-averaged shallow-water equations on the C-grid, one ADI step in two stages.

Elevation eta at cell centres, depth-averaged velocities u on x-faces and v on y-faces:

    d(eta)/dt + [d(H u dy)/dx + d(H v dx)/dy] / (dx dy) = 0
    du/dt - f v + g d(eta)/dx + r |U| u / D = -(U.grad) u      (advection optional)
    dv/dt + f u + g d(eta)/dy + r |U| v / D = -(U.grad) v

with H the still-water depth at the face, D = max(H + eta, D_min) the friction depth and r
the quadratic bottom-drag coefficient.  The grid may be a longitude-latitude grid: dx
depends on the row (``dxc`` at cell rows, ``dxv`` at y-face rows, metres), dy is constant
and the continuity equation is written in finite-volume form with those face lengths, so
volume is conserved on the sphere; f depends on the row too.

Peaceman-Rachford ADI: stage 1 (dt/2) is implicit in x for eta and u -- u is eliminated,
leaving one tridiagonal system in eta per row -- with v stepped explicitly from the old
eta; stage 2 does the same in y with the roles swapped.  The linear gravity-wave part is
unconditionally stable; Coriolis is forward-backward (u from the old v, then v from the
new u, and the other way round in stage 2), friction implicit in the velocity it damps.
Open-boundary cells carry a prescribed elevation (``eta_b``); land cells stay at 0 and
their faces are walls (``hu`` or ``hv`` = 0).  The lines are solved with the ice model's
batched Thomas solver (:mod:`.tridiag`).
"""
import taichi as ti

from ..core.kernels.tridiag import thomas


@ti.func
def _v_at_u(s: ti.template(), i, j):
    """V averaged to x-face (i, j): the four surrounding y-faces (interior faces only)."""
    return 0.25 * (s.v[i - 1, j] + s.v[i, j] + s.v[i - 1, j + 1] + s.v[i, j + 1])


@ti.func
def _u_at_v(s: ti.template(), i, j):
    return 0.25 * (s.u[i, j - 1] + s.u[i + 1, j - 1] + s.u[i, j] + s.u[i + 1, j])


@ti.func
def _u_advection(s: ti.template(), i, j, uo, vo):
    """Upwind (U.grad) u at x-face (i, j)."""
    dx = s.dxc[j]
    dudx = (s.u[i + 1, j] - uo) / dx
    if uo > 0.0:
        dudx = (uo - s.u[i - 1, j]) / dx
    dudy = 0.0
    if vo > 0.0 and j > 0:
        dudy = (uo - s.u[i, j - 1]) / s.dy
    elif vo < 0.0 and j + 1 < s.ny:
        dudy = (s.u[i, j + 1] - uo) / s.dy
    return uo * dudx + vo * dudy


@ti.func
def _v_advection(s: ti.template(), i, j, uo, vo):
    dx = s.dxv[j]
    dvdy = (s.v[i, j + 1] - vo) / s.dy
    if vo > 0.0:
        dvdy = (vo - s.v[i, j - 1]) / s.dy
    dvdx = 0.0
    if uo > 0.0 and i > 0:
        dvdx = (vo - s.v[i - 1, j]) / dx
    elif uo < 0.0 and i + 1 < s.nx:
        dvdx = (s.v[i + 1, j] - vo) / dx
    return uo * dvdx + vo * dvdy


@ti.func
def _friction_u(s: ti.template(), i, j, uo, vo, dt2):
    """Denominator 1 + dt/2 r |U| / D of the implicit bottom drag at x-face (i, j)."""
    depth = ti.max(s.hu[i, j] + 0.5 * (s.eta[i - 1, j] + s.eta[i, j]), s.min_depth)
    return 1.0 + dt2 * s.friction * ti.sqrt(uo * uo + vo * vo) / depth


@ti.func
def _friction_v(s: ti.template(), i, j, uo, vo, dt2):
    depth = ti.max(s.hv[i, j] + 0.5 * (s.eta[i, j - 1] + s.eta[i, j]), s.min_depth)
    return 1.0 + dt2 * s.friction * ti.sqrt(uo * uo + vo * vo) / depth


@ti.kernel
def fill_boundary(s: ti.template(), t: float, ramp: float):
    """Prescribed elevation at the open-boundary cells: sum_c A cos(w_c t + phi_c), times
    the spin-up ramp factor."""
    for k in range(s.n_open):
        e = 0.0
        for c in range(s.n_constituents):
            e += s.b_amp[k, c] * ti.cos(s.speed[c] * t + s.b_phase[k, c])
        s.eta[s.open_i[k], s.open_j[k]] = ramp * e
        s.eta_b[k] = ramp * e


@ti.func
def _cell_row(s: ti.template(), i, j):
    """Stage 1 coefficients of cell (i, j) in its row's eta system."""
    a, b, c, d = 0.0, 1.0, 0.0, 0.0
    if s.kind[i, j] == 1:                          # water (0 land, 2 open boundary)
        kap = 0.5 * s.dt / s.dxc[j]
        hw, he = s.hu[i, j], s.hu[i + 1, j]
        bw, be = s.beta[i, j], s.beta[i + 1, j]
        a = -kap * hw * bw
        c = -kap * he * be
        b = 1.0 + kap * (hw * bw + he * be)
        ydiv = (s.hv[i, j + 1] * s.dxv[j + 1] * s.v[i, j + 1]
                - s.hv[i, j] * s.dxv[j] * s.v[i, j]) / (s.dxc[j] * s.dy)
        d = (s.eta[i, j] - 0.5 * s.dt * ydiv
             - kap * (he * s.alpha[i + 1, j] - hw * s.alpha[i, j]))
    elif s.kind[i, j] == 2:
        d = s.eta[i, j]                            # filled by fill_boundary
    return a, b, c, d


@ti.func
def _cell_col(s: ti.template(), i, j):
    """Stage 2 coefficients of cell (i, j) in its column's eta system."""
    a, b, c, d = 0.0, 1.0, 0.0, 0.0
    if s.kind[i, j] == 1:
        kap = 0.5 * s.dt / (s.dxc[j] * s.dy)
        ws, wn = s.hv[i, j] * s.dxv[j], s.hv[i, j + 1] * s.dxv[j + 1]
        bs, bn = s.beta_v[i, j], s.beta_v[i, j + 1]
        a = -kap * ws * bs
        c = -kap * wn * bn
        b = 1.0 + kap * (ws * bs + wn * bn)
        xdiv = (s.hu[i + 1, j] * s.u[i + 1, j] - s.hu[i, j] * s.u[i, j]) / s.dxc[j]
        d = (s.eta[i, j] - 0.5 * s.dt * xdiv
             - kap * (wn * s.alpha_v[i, j + 1] - ws * s.alpha_v[i, j]))
    elif s.kind[i, j] == 2:
        d = s.eta[i, j]
    return a, b, c, d


@ti.kernel
def x_stage(s: ti.template()):
    """Stage 1: eta and u implicit along the rows; then v explicit."""
    dt2 = 0.5 * s.dt
    for i, j in s.eta:
        s.eta_old[i, j] = s.eta[i, j]
    for i, j in s.u:                               # u = alpha - beta (eta_i - eta_i-1)
        al, be = 0.0, 0.0
        if s.hu[i, j] > 0.0:
            uo, vo = s.u[i, j], _v_at_u(s, i, j)
            rhs = uo + dt2 * s.fc[j] * vo
            if ti.static(s.advection):
                rhs -= dt2 * _u_advection(s, i, j, uo, vo)
            den = _friction_u(s, i, j, uo, vo, dt2)
            al = rhs / den
            be = dt2 * s.gravity / (s.dxc[j] * den)
        s.alpha[i, j] = al
        s.beta[i, j] = be
    for j in range(s.ny):                          # one row per thread
        for i in range(s.nx):
            a, b, c, d = _cell_row(s, i, j)
            s.xa[j, i] = a
            s.xb[j, i] = b
            s.xc[j, i] = c
            s.xd[j, i] = d
        thomas(s.xa, s.xb, s.xc, s.xd, s.xcp, s.xdp, j, s.nx)
        for i in range(s.nx):
            s.eta[i, j] = s.xdp[j, i]
        for i in range(1, s.nx):
            s.u[i, j] = s.alpha[i, j] - s.beta[i, j] * (s.eta[i, j] - s.eta[i - 1, j])
    for i, j in s.v:                               # v explicit: new u, old eta
        if s.hv[i, j] > 0.0:
            vo, uo = s.v[i, j], _u_at_v(s, i, j)
            rhs = vo - dt2 * (s.fv[j] * uo
                              + s.gravity * (s.eta_old[i, j] - s.eta_old[i, j - 1]) / s.dy)
            if ti.static(s.advection):
                rhs -= dt2 * _v_advection(s, i, j, uo, vo)
            s.v_new[i, j] = rhs / _friction_v(s, i, j, uo, vo, dt2)
        else:
            s.v_new[i, j] = 0.0
    for i, j in s.v:
        s.v[i, j] = s.v_new[i, j]


@ti.kernel
def y_stage(s: ti.template()):
    """Stage 2: eta and v implicit along the columns; then u explicit."""
    dt2 = 0.5 * s.dt
    for i, j in s.eta:
        s.eta_old[i, j] = s.eta[i, j]
    for i, j in s.v:
        al, be = 0.0, 0.0
        if s.hv[i, j] > 0.0:
            vo, uo = s.v[i, j], _u_at_v(s, i, j)
            rhs = vo - dt2 * s.fv[j] * uo
            if ti.static(s.advection):
                rhs -= dt2 * _v_advection(s, i, j, uo, vo)
            den = _friction_v(s, i, j, uo, vo, dt2)
            al = rhs / den
            be = dt2 * s.gravity / (s.dy * den)
        s.alpha_v[i, j] = al
        s.beta_v[i, j] = be
    for i in range(s.nx):                          # one column per thread
        for j in range(s.ny):
            a, b, c, d = _cell_col(s, i, j)
            s.ya[i, j] = a
            s.yb[i, j] = b
            s.yc[i, j] = c
            s.yd[i, j] = d
        thomas(s.ya, s.yb, s.yc, s.yd, s.ycp, s.ydp, i, s.ny)
        for j in range(s.ny):
            s.eta[i, j] = s.ydp[i, j]
        for j in range(1, s.ny):
            s.v[i, j] = s.alpha_v[i, j] - s.beta_v[i, j] * (s.eta[i, j] - s.eta[i, j - 1])
    for i, j in s.u:                               # u explicit: new v, old eta
        if s.hu[i, j] > 0.0:
            uo, vo = s.u[i, j], _v_at_u(s, i, j)
            rhs = uo + dt2 * (s.fc[j] * vo
                              - s.gravity * (s.eta_old[i, j] - s.eta_old[i - 1, j]) / s.dxc[j])
            if ti.static(s.advection):
                rhs -= dt2 * _u_advection(s, i, j, uo, vo)
            s.u_new[i, j] = rhs / _friction_u(s, i, j, uo, vo, dt2)
        else:
            s.u_new[i, j] = 0.0
    for i, j in s.u:
        s.u[i, j] = s.u_new[i, j]


@ti.kernel
def couple(s: ti.template(), g: ti.template()):
    """Hand the tide to the ice grid (same C-grid): current on the faces, sea level at
    the centres (the -M g grad(zeta) tilt of Eq. 1)."""
    for i, j in g.current_u:
        g.current_u[i, j] = s.u[i, j]
    for i, j in g.current_v:
        g.current_v[i, j] = s.v[i, j]
    for i, j in g.ssh:
        g.ssh[i, j] = s.eta[i, j]
