"""Eulerian baseline transport (kernels/advection.py) against analytic references, on
every backend: a step carried by a uniform current.

First-order upwind solves, to leading order, the advection equation plus a numerical
diffusion D = U dx (1 - c) / 2 (c = U dt / dx, the modified equation), so the step
spreads as 0.5 erfc((x - x0 - U t) / sqrt(4 D t)); the van Leer scheme keeps the edge
within a few cells with no new extrema.  Both conserve the total to round-off.
"""
import math

import numpy as np
import pytest
import taichi as ti
from scipy.special import erfc

from taichi_ice.core.grid import Grid
from taichi_ice.core.kernels import advection

NX, NY, DX = 120, 4, 1000.0
U, DT, STEPS = 0.5, 600.0, 100            # c = 0.3; the step moves 30 km
X0 = 30000.0


def _advect(order, axis):
    shape = (NX, NY) if axis == "x" else (NY, NX)
    g = Grid(shape[0], shape[1], DX, DX)
    q = ti.field(float, shape)
    flux = ti.field(float, (shape[0] + 1, shape[1]) if axis == "x" else (shape[0], shape[1] + 1))
    centres = (np.arange(NX) + 0.5) * DX
    profile = (centres < X0).astype(float)
    q0 = np.broadcast_to(profile[:, None], (NX, NY)) if axis == "x" else \
        np.broadcast_to(profile[None, :], (NY, NX))
    q.from_numpy(np.ascontiguousarray(q0))
    vel = (g.u if axis == "x" else g.v)
    vel.fill(U)
    sweep = advection.x_sweep if axis == "x" else advection.y_sweep
    for _ in range(STEPS):
        sweep(g, q, flux, DT, order)
    out = q.to_numpy()
    line = out[:, 1] if axis == "x" else out[1, :]
    # the closed west wall lets no ice in: a trailing edge follows from x = 0; look at
    # the leading one only
    right = centres > X0 + 0.5 * U * STEPS * DT
    return centres[right], line[right], float(np.sum(q0)), float(np.sum(out))


def _width(x, line):
    """Distance between the 90 % and the 10 % level (linear interpolation)."""
    def crossing(level):
        k = int(np.argmax(line < level))
        return x[k - 1] + (line[k - 1] - level) / (line[k - 1] - line[k]) * (x[k] - x[k - 1])
    return crossing(0.1) - crossing(0.9)


@pytest.mark.parametrize("axis", ["x", "y"])
def test_upwind_spreads_the_step_as_its_numerical_diffusion(arch, fp_tol, axis):
    x, line, total0, total = _advect(1, axis)
    assert line.min() >= -fp_tol and line.max() <= 1.0 + fp_tol
    t = STEPS * DT
    c = U * DT / DX
    diff = U * DX * (1.0 - c) / 2.0
    ref = 0.5 * erfc((x - X0 - U * t) / math.sqrt(4.0 * diff * t))
    assert np.max(np.abs(line - ref)) < 0.02                       # measured 0.006
    assert abs(total - total0) <= 100 * fp_tol * total0
    expected = 2 * 0.9062 * math.sqrt(4.0 * diff * t)              # erfc's 10-90 % width
    assert _width(x, line) == pytest.approx(expected, rel=0.05)


@pytest.mark.parametrize("axis", ["x", "y"])
def test_flux_limited_keeps_the_edge_sharp_and_bounded(arch, fp_tol, axis):
    x, line, total0, total = _advect(2, axis)
    _, upwind, _, _ = _advect(1, axis)
    assert abs(total - total0) <= 100 * fp_tol * total0
    assert line.min() >= -fp_tol and line.max() <= 1.0 + fp_tol    # TVD: no new extrema
    width = _width(x, line)     # van Leer smears a step too, more slowly: measured 4.5
    assert width < 5.5 * DX     # cells after 100 steps at c = 0.3, upwind 11.8 cells
    assert width < _width(x, upwind) / 2.2
    # the edge is where it should be: the 50 % level within half a cell of x0 + U t
    k = int(np.argmax(line < 0.5))
    x50 = x[k - 1] + (line[k - 1] - 0.5) / (line[k - 1] - line[k]) * DX
    assert abs(x50 - (X0 + U * STEPS * DT)) < 0.5 * DX


def test_walls_carry_no_flux(arch, fp_tol):
    """Ice driven against the east wall piles up there and none leaves the basin."""
    g = Grid(20, 4, DX, DX)
    q = ti.field(float, (20, 4))
    flux = ti.field(float, (21, 4))
    q.fill(0.5)
    g.u.fill(1.0)
    for _ in range(30):
        for order in (1, 2):
            advection.x_sweep(g, q, flux, DT, order)
    out = q.to_numpy()
    assert abs(out.sum() - 0.5 * 80) <= 100 * fp_tol * 40
    assert out[0].max() < 1e-6 and out[-1].min() > 0.5


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("axis", ["x", "y"])
def test_negative_velocity_is_the_mirror_image(arch, fp_tol, order, axis):
    """The upwind side, the limiter's ratio and the sign of the Lax-Wendroff correction
    follow the velocity: the step carried by -U is the mirror image of the step carried
    by +U (a correction with |U| instead of U passed the tests above and smeared a
    rotating cylinder as badly as upwind)."""
    n = 60
    shape = (n, NY) if axis == "x" else (NY, n)
    sweep = advection.x_sweep if axis == "x" else advection.y_sweep
    profile = np.clip((np.arange(n) - 20.0) / 4.0, 0.0, 1.0) * (np.arange(n) < 40)
    outs = []
    for sign in (1.0, -1.0):
        g = Grid(shape[0], shape[1], DX, DX)
        q = ti.field(float, shape)
        flux = ti.field(float, (shape[0] + 1, shape[1]) if axis == "x" else
                        (shape[0], shape[1] + 1))
        line = profile if sign > 0 else profile[::-1]
        q0 = np.broadcast_to(line[:, None], shape) if axis == "x" else \
            np.broadcast_to(line[None, :], shape)
        q.from_numpy(np.ascontiguousarray(q0))
        (g.u if axis == "x" else g.v).fill(sign * U)
        for _ in range(20):
            sweep(g, q, flux, DT, order)
        out = q.to_numpy()
        out = out[:, 1] if axis == "x" else out[1, :]
        outs.append(out if sign > 0 else out[::-1])
    assert np.max(np.abs(outs[0] - outs[1])) <= 100 * fp_tol
    assert np.max(np.abs(outs[0] - profile)) > 0.05        # it did move
