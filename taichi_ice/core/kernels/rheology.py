"""Viscous-plastic rheology (Hibler 1979; Eq. 2-5) on the C-grid.

Stresses are carried as resultants (stress x mean thickness h, N/m), which is what the
internal force of Eq. (12) differentiates.  The pressure term of Eq. (2) is ``-P/2``; the
static compressive stress of ice at rest must equal Eq. (5) for the steady ridge to be
Eq. (21), so P here is twice Eq. (5) (Eq. 5 without its ``/2``; spec Sec. 2.3).

With ``physics.tensile_factor`` k_t the ellipse is Konig Beatty & Holland's (2010), shifted
to take isotropic tension up to k_t P: zeta and eta are (1 + k_t) times Hibler's (the
proportional cap with them) and the pressure term is ``-(1 - k_t) P/2``
(:func:`pressure_term`); k_t = 0 is Hibler's ellipse, compiled without the factors.

Strength laws are small objects with one ``@ti.func``: the strength resultant per unit
particle mass, evaluated on the particles where N is exact and moved to the grid by P2G.
"""
import math

import taichi as ti

from .. import pool
from .funcs import deformation


@ti.data_oriented
class ShenStrength(pool.Keyed):
    """Shen, Su & Liu (2000) Mohr-Coulomb pressure, Eq. (5).

    ``P h = K (1 - rho_i/rho_w) rho_i g h_i (N/N_max)^j * h`` with K = tan^2(pi/4 +- phi/2);
    per unit particle mass (``m = rho_i h area``) that is ``(1 - rho_i/rho_w) g h_i
    (N/N_max)^j`` times K, and K is applied on the grid (passive, or switched by the
    divergence there)."""

    name = "shen"

    def __init__(self, phys):
        phi = math.radians(phys.friction_angle)
        self.k_passive = math.tan(math.pi / 4 + phi / 2) ** 2
        self.k_active = math.tan(math.pi / 4 - phi / 2) ** 2
        self.buoyancy_g = (1.0 - phys.rho_ice / phys.rho_water) * phys.gravity
        self.n_max = phys.n_max
        self.exponent = phys.exponent
        self.switch = phys.mohr_coulomb == "switch"
        self.switch_divergence = phys.switch_divergence

    @ti.func
    def particle_factor(self, h_i, conc):
        return self.buoyancy_g * h_i * (conc / self.n_max) ** self.exponent

    @ti.func
    def coefficient(self, divergence):
        k = self.k_passive
        if ti.static(self.switch):
            if divergence > self.switch_divergence:
                k = self.k_active
        return k


@ti.data_oriented
class HiblerStrength(pool.Keyed):
    """Hibler (1979): ``P = P* h exp(-C (1 - N))``; per unit particle mass
    ``(P*/rho_i) exp(-C (1 - N))``."""

    name = "hibler"

    def __init__(self, phys):
        self.pstar_per_density = phys.hibler_pstar / phys.rho_ice
        self.c = phys.hibler_c

    @ti.func
    def particle_factor(self, h_i, conc):
        return self.pstar_per_density * ti.exp(-self.c * (1.0 - conc))

    @ti.func
    def coefficient(self, divergence):
        return 1.0


def make_strength(phys):
    return {"shen": ShenStrength, "hibler": HiblerStrength}[phys.strength](phys)


@ti.func
def pressure_term(phys: ti.template(), press):
    """The P of the stress's ``-P/2`` (Eq. 2) for the strength ``press``: P itself, or with
    ``physics.tensile_factor`` k_t > 0 the centre of Konig Beatty & Holland's (2010) shifted
    ellipse, ``(1 - k_t) P`` (its width is ``(1 + k_t) P``, in zeta; CICE's ``rep_prs``
    and ``zetax2`` with Ktens): the yield curve then reaches the isotropic tension
    ``k_t P`` (as a resultant, N/m; the pressure field holds P of Eq. 2, twice Eq. 5)."""
    out = press
    if ti.static(phys.tensile > 0.0):
        out = (1.0 - phys.tensile) * press
    return out


@ti.func
def corner_shear(g: ti.template(), i, j):
    """eps_12 at corner (i, j); zero on walls and coasts (free slip)."""
    e = 0.0
    if 0 < i < g.nx and 0 < j < g.ny:
        if g.mask[i - 1, j - 1] * g.mask[i, j - 1] * g.mask[i - 1, j] * g.mask[i, j] == 1:
            dx = g.dx * g.mx_v[j] if ti.static(g.metric) else g.dx
            e = 0.5 * ((g.u[i, j] - g.u[i, j - 1]) / g.dy + (g.v[i, j] - g.v[i - 1, j]) / dx)
    return e


@ti.func
def cell_strain(g: ti.template(), i, j):
    """Strain rates (e11, e22, e12) at the centre of water cell (i, j): face differences,
    e12 the mean of the four corners'."""
    dx = g.dx * g.mx_c[j] if ti.static(g.metric) else g.dx
    e11 = (g.u[i + 1, j] - g.u[i, j]) / dx
    e22 = (g.v[i, j + 1] - g.v[i, j]) / g.dy
    e12 = 0.25 * (corner_shear(g, i, j) + corner_shear(g, i + 1, j)
                  + corner_shear(g, i, j + 1) + corner_shear(g, i + 1, j + 1))
    return e11, e22, e12


@ti.func
def viscosities_stage(g: ti.template(), law: ti.template(), phys: ti.template()):
    """Eq. (3-4) at the cell centres from the current velocities; eta at the corners."""
    ti.loop_config(serialize=g.serial)
    for i, j in ti.ndrange(g.nx, g.ny):
        zeta, eta, press, div = 0.0, 0.0, 0.0, 0.0
        if g.mask[i, j] == 1:
            e11, e22, e12 = cell_strain(g, i, j)
            div = e11 + e22
            press = law.coefficient(div) * g.strength_raw[i, j]
            width = press                   # the ellipse's extent along the pressure axis
            if ti.static(phys.tensile > 0.0):
                width = (1.0 + phys.tensile) * press       # Konig Beatty & Holland 2010
            delta = ti.max(deformation(e11, e22, e12, phys.ellipse), phys.delta_min)
            cap = 0.0
            if ti.static(phys.cap_constant):
                cap = phys.zeta_max * g.thickness[i, j]
            else:
                cap = phys.zeta_max_factor * width
            zeta = ti.min(width / (2.0 * delta), cap)
            eta = zeta / (phys.ellipse * phys.ellipse)
        g.zeta[i, j] = zeta
        g.eta[i, j] = eta
        g.pressure[i, j] = press
        g.divergence[i, j] = div
    ti.loop_config(serialize=g.serial)
    for i, j in ti.ndrange(g.nx + 1, g.ny + 1):
        e = 0.0
        if 0 < i < g.nx and 0 < j < g.ny:
            e = 0.25 * (g.eta[i - 1, j - 1] + g.eta[i, j - 1] + g.eta[i - 1, j] + g.eta[i, j])
            if g.mask[i - 1, j - 1] * g.mask[i, j - 1] * g.mask[i - 1, j] * g.mask[i, j] == 0:
                e = 0.0
        g.eta_corner[i, j] = e


@ti.kernel
def viscosities(g: ti.template(), law: ti.template(), phys: ti.template()):
    viscosities_stage(g, law, phys)


@ti.kernel
def deformation_rates(g: ti.template(), div: ti.template(), shear: ti.template()):
    """The ice's deformation rates at the cell centres from the current U, V (1/s), in the
    same differences as the viscosities: divergence ``e11 + e22`` and the maximum shear
    strain rate ``sqrt((e11 - e22)^2 + 4 e12^2)`` (the second invariant, as SIMIP's
    sishevel); zero on land."""
    ti.loop_config(serialize=g.serial)
    for i, j in ti.ndrange(g.nx, g.ny):
        d, s = 0.0, 0.0
        if g.mask[i, j] == 1:
            e11, e22, e12 = cell_strain(g, i, j)
            d = e11 + e22
            s = ti.sqrt((e11 - e22) ** 2 + 4.0 * e12 * e12)
        div[i, j] = d
        shear[i, j] = s
