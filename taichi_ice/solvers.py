"""Nonlinear solvers of the momentum balance (Eq. 10-13), one small component each.

Every half-step solves the backward-Euler momentum balance on the C-grid,
``F(U) = A(U) U - b(U) = 0``, with the viscosities, pressure and drags of the velocity
itself.  A solver is an object with ``solve(dt, first) -> SolveResult``; the model's
half-step calls it between P2G and G2P and knows nothing else of it.

**The residual** (:func:`residual`, one kernel: the viscosities of the current velocity,
then :func:`taichi_ice.kernels.momentum.residual_stage`) is ``F`` on every water face with
ice mass, both components, in the discretisation the line sweeps solve, as a force per
unit area (N/m2).  Its norm is the root mean square over those faces,
``||F|| = sqrt(sum F^2 / n)``.  A solve has converged when
``||F(U_k)|| <= solver.tolerance * ||F(U_0)||`` (U_0: the velocity the half-step starts
from, under its new forcing and ice) or ``||F(U_k)|| <= solver.residual_floor`` (ice at
rest and unforced starts at F = 0: the relative test alone could never pass).

``picard``: the red-black line sweeps (Lemieux & Tremblay 2009's Picard/LSOR):
``A(U_k) U_{k+1} = b(U_k)``, one zebra sweep of x-lines and y-lines per iteration, each
line solved exactly; stopped by the residual, at most ``solver.iterations`` iterations.
Launches per iteration: 4 sweeps + 1 residual (which leaves the viscosities of U_k for the
next sweeps: the residual replaces the viscosity launch of an unchecked iteration), plus
one residual before the first.  With ``solver.tolerance = 0`` the iterations are not
checked: exactly ``solver.iterations`` of them (viscosities + 4 sweeps each), the
residual measured before and after.

``mevp`` and ``aevp``: the modified and adaptive EVP pseudo-time iterations
(:class:`Evp`, kernels/evp.py): no line recurrence, two kernels per iteration, each
parallel over cells or faces -- the GPU candidate; many cheap iterations.
"""

import math
from dataclasses import dataclass

import taichi as ti

from .kernels import evp, momentum, rheology


@ti.kernel
def _residual(g: ti.template(), law: ti.template(), phys: ti.template(), dt: float):
    rheology.viscosities_stage(g, law, phys)                 # Eq. 2-5 at the current U
    momentum.residual_stage(g, phys, dt, g.residual_out)


@dataclass
class SolveResult:
    """One momentum solve: iterations taken, the residual norm before and after (N/m2),
    and whether it met the tolerance or the floor."""
    iterations: int
    initial: float
    final: float
    converged: bool

    @property
    def relative(self) -> float:
        """Final over initial residual (0 when the solve started at F = 0)."""
        return self.final / self.initial if self.initial > 0.0 else 0.0


def new_stats() -> dict:
    """Counters of the momentum solves (kept in checkpoints): totals over the run and a
    window since the last output record (:func:`take_window`)."""
    window = {"solves": 0, "iterations_max": 0, "relative_max": 0.0, "residual_max": 0.0,
              "unconverged": 0}
    return {"solves": 0, "iterations": 0, "iterations_max": 0, "relative_max": 0.0,
            "residual_max": 0.0, "unconverged": 0, "window": window}


def record(stats: dict, res) -> None:
    """Add one :class:`SolveResult` to ``stats``."""
    for d in (stats, stats["window"]):
        d["solves"] += 1
        d["iterations_max"] = max(d["iterations_max"], res.iterations)
        d["relative_max"] = max(d["relative_max"], res.relative)
        d["residual_max"] = max(d["residual_max"], res.final)
        d["unconverged"] += 0 if res.converged else 1
    stats["iterations"] += res.iterations


def take_window(stats: dict) -> dict:
    """The window's counters, which start again from zero."""
    window = stats["window"]
    stats["window"] = {k: type(v)(0) for k, v in window.items()}
    return window


def residuals(model, dt: float) -> tuple[float, float]:
    """(||F|| in N/m2, ||D^-1 F|| in m/s), root mean squares over the water faces with ice
    at the model's current velocity (D: the rows' diagonals); also leaves the
    viscosities, pressure and divergence of that velocity."""
    g = model.grid
    model._launch(_residual, g, model.law, model.phys, dt)
    su, nu, sv, nv, wu, wv = (float(x) for x in g.residual_out.to_numpy())
    n = nu + nv
    if n <= 0.0:
        return 0.0, 0.0
    return math.sqrt((su + sv) / n), math.sqrt((wu + wv) / n)


def residual(model, dt: float) -> float:
    """||F|| (N/m2, :func:`residuals`)."""
    return residuals(model, dt)[0]


class Picard:
    """Red-black line sweeps until the residual meets the tolerance (module docstring)."""

    name = "picard"

    def __init__(self, model):
        s = model.cfg["solver"]
        self.model = model
        self.tolerance = s["tolerance"]
        self.max_iterations = s["iterations"]
        self.floor = s["residual_floor"]

    def _sweeps(self, dt: float, first: bool) -> None:
        m = self.model
        sweeps = ((momentum.solve_u_lines, momentum.solve_v_lines) if first
                  else (momentum.solve_v_lines, momentum.solve_u_lines))
        for sweep in sweeps:
            for parity in (0, 1):                            # red, then black lines
                m._launch(sweep, m.grid, m.phys, dt, parity)

    def solve(self, dt: float, first: bool) -> SolveResult:
        """Iterate from the current U, V; ``first``: x-lines before y-lines."""
        m = self.model
        r0 = residual(m, dt)
        if self.tolerance == 0.0:                            # a fixed count, unchecked
            for k in range(self.max_iterations):
                if k:
                    m._launch(rheology.viscosities, m.grid, m.law, m.phys)
                self._sweeps(dt, first)
            r = residual(m, dt)
            return SolveResult(self.max_iterations, r0, r, r <= self.floor)
        target = max(self.tolerance * r0, self.floor)
        r, k = r0, 0
        while not r <= target and k < self.max_iterations:   # (a NaN iterates on)
            self._sweeps(dt, first)                          # viscosities of U_k: fresh
            k += 1
            r = residual(m, dt)
        return SolveResult(k, r0, r, r <= target)


class Evp:
    """mEVP (``solver.method = "mevp"``: alpha = beta = ``solver.evp_alpha``) or aEVP
    (``"aevp"``: per cell, Kimmritz et al. 2016), iterated until the residual meets the
    tolerance (checked every ``solver.residual_interval`` iterations) or
    ``solver.evp_iterations`` (kernels/evp.py).  Launches per iteration: 2 (stress,
    velocity), plus 1 per residual check.  The stresses carry over from one solve to
    the next (and into checkpoints)."""

    def __init__(self, model, adaptive: bool):
        s = model.cfg["solver"]
        self.model, self.adaptive = model, adaptive
        self.name = "aevp" if adaptive else "mevp"
        self.tolerance, self.floor = s["tolerance"], s["residual_floor"]
        self.max_iterations = s["evp_iterations"]
        self.alpha, self.alpha_min = s["evp_alpha"], s["evp_alpha_min"]
        self.every = s["residual_interval"]
        g = model.grid
        g.s11, g.s22 = ti.field(float, (g.nx, g.ny)), ti.field(float, (g.nx, g.ny))
        g.s12 = ti.field(float, (g.nx + 1, g.ny + 1))
        g.evp_alpha = ti.field(float, (g.nx, g.ny))

    def solve(self, dt: float, first: bool) -> SolveResult:
        m = self.model
        g = m.grid
        r0 = residual(m, dt)
        target = max(self.tolerance * r0, self.floor)
        r, k = r0, 0
        while not r <= target and k < self.max_iterations:   # (a NaN iterates on)
            m._launch(evp.stress, g, m.law, m.phys, dt, self.alpha, self.adaptive,
                      self.alpha_min)
            m._launch(evp.velocity, g, m.phys, dt, self.alpha, self.adaptive)
            k += 1
            if k % self.every == 0 or k == self.max_iterations:
                r = residual(m, dt)
        return SolveResult(k, r0, r, r <= target)


METHODS = {"picard": Picard, "mevp": lambda m: Evp(m, False),
           "aevp": lambda m: Evp(m, True)}


def make_solver(model):
    return METHODS[model.cfg["solver"]["method"]](model)
