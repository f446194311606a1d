"""Nonlinear solvers of the momentum balance (Eq. 10-13), one small component each.

Every half-step solves the backward-Euler momentum balance on the C-grid,
``F(U) = A(U) U - b(U) = 0``, with the viscosities, pressure and drags of the velocity
itself.  A solver is an object with ``solve(dt, first) -> SolveResult``; the model's
half-step calls it between P2G and G2P and knows nothing else of it.

**The residual** (:func:`residuals`, one kernel: the viscosities of the current velocity,
then :func:`taichi_ice.core.kernels.momentum.residual_stage`) is ``F`` on every water face with
ice mass, both components, in the discretisation the line sweeps solve: the row
``r = a U_w + b U + c U_e - d`` with every term at the velocity being tested.  Two norms,
root mean squares over those faces: the force ``||F|| = sqrt(sum (r/dt)^2 / n)`` (N/m2)
and the scaled residual ``||D^-1 F|| = sqrt(sum (r/b)^2 / n)`` (m/s; b the row's
diagonal: the velocity change that would zero that row alone).  **The stopping test uses
the scaled one**: a solve has converged when ``||D^-1 F(U_k)|| <= solver.tolerance *
||D^-1 F(U_0)||`` (U_0: the velocity the half-step starts from, under its new forcing and
ice) or ``<= solver.residual_floor`` (ice at rest and unforced starts at F = 0: the
relative test alone could never pass).  Where the viscosities sit at their cap the rows'
diagonals are 1e4-1e5 times the inertia, and the force norm is then set by velocity
errors of 1e-7 m/s in those stiff rows: measured on the Arctic at 25 km, 6000 aEVP
iterations left the force residual where it started (0.045 N/m2) although their
velocity was within 0.8 % of 3000 Picard iterations', while the scaled norm had fallen
45-fold; the relative tests of the two norms disagree by that much.

``picard``: the red-black line sweeps (Lemieux & Tremblay 2009's Picard/LSOR):
``A(U_k) U_{k+1} = b(U_k)``, one zebra sweep of x-lines and y-lines per iteration, each
line solved exactly; stopped by the residual, at most ``solver.iterations`` iterations.
Launches per iteration: 4 sweeps + 1 residual (which leaves the viscosities of U_k for the
next sweeps: the residual replaces the viscosity launch of an unchecked iteration), plus
one residual before the first and the rigid-start test (:class:`RigidStart`).  With
``solver.tolerance = 0`` the iterations are not checked: exactly ``solver.iterations`` of
them (viscosities + 4 sweeps each), the residual measured before and after.

``jfnk``: Newton's method with FGMRES, the line sweeps as its preconditioner
(:class:`Jfnk`, kernels/krylov.py).

``mevp`` and ``aevp``: the modified and adaptive EVP pseudo-time iterations
(:class:`Evp`, kernels/evp.py): no line recurrence, one kernel per iteration, its loops
parallel over cells or faces -- the GPU candidate; many cheap iterations.
"""

import math
from dataclasses import dataclass

import numpy as np
import taichi as ti

from .. import backend
from . import pool
from .kernels import evp, krylov, momentum, rheology
from .kernels.funcs import deformation


@ti.kernel
def _residual(g: ti.template(), law: ti.template(), phys: ti.template(), dt: float):
    rheology.viscosities_stage(g, law, phys)                 # Eq. 2-5 at the current U
    momentum.residual_stage(g, phys, dt, g.residual_out, g.u, g.v, False)


@ti.kernel
def _deforming_cells(g: ti.template(), phys: ti.template(), out: ti.template()):
    """out = [water cells with ice, those deforming faster than delta_min] (integer
    atomics: the same count on any backend)."""
    out[0] = 0
    out[1] = 0
    for i, j in ti.ndrange(g.nx, g.ny):
        if g.mask[i, j] == 1 and g.mass[i, j] > 0.0:
            ti.atomic_add(out[0], 1)
            e11, e22, e12 = rheology.cell_strain(g, i, j)
            if deformation(e11, e22, e12, phys.ellipse) > phys.delta_min:
                ti.atomic_add(out[1], 1)


@dataclass
class SolveResult:
    """One momentum solve: iterations taken, the scaled residual norm before and after
    (m/s), and whether it met the tolerance or the floor."""
    iterations: int
    initial: float
    final: float
    converged: bool
    free_drift: bool = False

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
            "residual_max": 0.0, "unconverged": 0, "free_drift_starts": 0,
            "window": window}


def record(stats: dict, res) -> None:
    """Add one :class:`SolveResult` to ``stats``."""
    for d in (stats, stats["window"]):
        d["solves"] += 1
        d["iterations_max"] = max(d["iterations_max"], res.iterations)
        d["relative_max"] = max(d["relative_max"], res.relative)
        d["residual_max"] = max(d["residual_max"], res.final)
        d["unconverged"] += 0 if res.converged else 1
    stats["iterations"] += res.iterations
    stats["free_drift_starts"] = stats.get("free_drift_starts", 0) + int(res.free_drift)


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
    """The stopping test's norm: ||D^-1 F|| (m/s, :func:`residuals`)."""
    return residuals(model, dt)[1]


def sweeps(model, dt: float, first: bool) -> None:
    """One Picard iteration: zebra line sweeps of x-lines and y-lines (``first``: x
    first), each line exact, with the viscosities the grid holds."""
    sweeps_ = ((momentum.solve_u_lines, momentum.solve_v_lines) if first
               else (momentum.solve_v_lines, momentum.solve_u_lines))
    for sweep in sweeps_:
        for parity in (0, 1):                                # red, then black lines
            model._launch(sweep, model.grid, model.phys, dt, parity)


class RigidStart:
    """Where a checked Picard or JFNK solve begins (``solver.rigid_start``).

    When no ice cell deforms faster than delta_min at the velocity the half-step starts
    from (ice at rest at the start of a run, or held still), every viscosity sits at its
    cap and both kinks at once.  From there Picard creeps: measured in the 8 km box from
    rest, 1000 iterations moved the ice to 0.009 m/s, still rising by 1e-5 m/s an
    iteration, while the solution moves at 0.052 m/s, and Newton found no descent at
    all; the scaled residual at rest (6.7e-7 m/s) was already as small as at the
    solution (5e-7), so no norm could tell the two apart.  ``"free_drift"`` (the
    default) then starts from the free drift instead -- the solve with the strength
    zeroed, Picard iterations until its residual falls by 1e-6 (a few: without stress
    every row stands alone) -- and converges from the plastic side: 384 Picard
    iterations or 92 JFNK steps to the same solution (0.5 % from one converged to
    1e-6).  The solve's tolerance is then relative to the larger of the residuals at
    the two starts (:meth:`begin`), and its iterations include the free drift's.
    ``"previous"``: always from the previous velocity.  mEVP and aEVP need neither
    (their elastic waves break the rigid start: all their solves converged in the box
    from rest)."""

    MAX_FREE_DRIFT = 50
    FREE_DRIFT_TOLERANCE = 1e-6

    def __init__(self, model):
        s = model.cfg["solver"]
        self.model, self.rule, self.floor = model, s["rigid_start"], s["residual_floor"]
        self.counts = pool.field(ti.i32, 2)

    def rigid(self) -> bool:
        """No ice cell deforms faster than delta_min (1 launch, every checked solve)."""
        m = self.model
        m._launch(_deforming_cells, m.grid, m.phys, self.counts)
        cells, deforming = (int(x) for x in self.counts.to_numpy())
        return cells > 0 and deforming == 0

    def begin(self, dt: float, first: bool) -> tuple[float, float, int, bool]:
        """(the residual the solve's tolerance is relative to, the residual at the start,
        free-drift iterations, whether it starts from the free drift); leaves the
        viscosities of the start.
        From the free drift the tolerance is relative to the larger residual of the two
        starts: where the free drift already solves the balance (no strength, or no
        stress in the ice) its residual is round-off, and no solve could fall a
        tolerance below that.
        Launches: 1 residual + the rigid test; from the free drift 2 residuals more (at
        zero strength and at the start) and 4 sweeps + 1 residual an iteration."""
        m, g = self.model, self.model.grid
        r0 = residual(m, dt)
        if self.rule != "free_drift" or not self.rigid() or not r0 > self.floor:
            return r0, r0, 0, False
        strength = g.strength_raw.to_numpy()
        g.strength_raw.fill(0.0)
        r = r_free = residual(m, dt)
        target = max(self.FREE_DRIFT_TOLERANCE * r_free, self.floor)
        k = 0
        while not r <= target and k < self.MAX_FREE_DRIFT:
            sweeps(m, dt, first)
            k += 1
            r = residual(m, dt)
        g.strength_raw.from_numpy(strength)
        r = residual(m, dt)
        return max(r0, r), r, k, True


class Picard:
    """Red-black line sweeps until the residual meets the tolerance (module docstring)."""

    name = "picard"

    def __init__(self, model):
        s = model.cfg["solver"]
        self.model = model
        self.tolerance = s["tolerance"]
        self.max_iterations = s["iterations"]
        self.floor = s["residual_floor"]
        self.start = RigidStart(model)

    def _sweeps(self, dt: float, first: bool) -> None:
        sweeps(self.model, dt, first)

    def solve(self, dt: float, first: bool) -> SolveResult:
        """Iterate from the current U, V (or the free drift: :class:`RigidStart`);
        ``first``: x-lines before y-lines."""
        m = self.model
        if self.tolerance == 0.0:                            # a fixed count, unchecked
            r0 = residual(m, dt)
            for k in range(self.max_iterations):
                if k:
                    m._launch(rheology.viscosities, m.grid, m.law, m.phys)
                self._sweeps(dt, first)
            r = residual(m, dt)
            return SolveResult(self.max_iterations, r0, r, r <= self.floor)
        r0, r, k, free = self.start.begin(dt, first)
        target = max(self.tolerance * r0, self.floor)
        limit = k + self.max_iterations
        while not r <= target and k < limit:                 # (a NaN iterates on)
            self._sweeps(dt, first)                          # viscosities of U_k: fresh
            k += 1
            r = residual(m, dt)
        return SolveResult(k, r0, r, r <= target, free)


class Evp:
    """mEVP (``solver.method = "mevp"``: alpha = beta = ``solver.evp_alpha``) or aEVP
    (``"aevp"``: per cell, Kimmritz et al. 2016), iterated until the residual meets the
    tolerance (checked every ``solver.residual_interval`` iterations) or
    ``solver.evp_iterations`` (kernels/evp.py).  Launches per iteration: 1 (the stresses
    and then the velocities), plus 1 per residual check.  The stresses carry over from one solve to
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
        with pool.batch():
            g.s11, g.s22 = pool.field(float, (g.nx, g.ny)), pool.field(float, (g.nx, g.ny))
            g.s12 = pool.field(float, (g.nx + 1, g.ny + 1))
            g.evp_alpha = pool.field(float, (g.nx, g.ny))

    def solve(self, dt: float, first: bool) -> SolveResult:
        m = self.model
        g = m.grid
        r0 = residual(m, dt)
        target = max(self.tolerance * r0, self.floor)
        r, k = r0, 0
        while not r <= target and k < self.max_iterations:   # (a NaN iterates on)
            m._launch(evp.iterate, g, m.law, m.phys, dt, self.alpha, self.adaptive,
                      self.alpha_min)
            k += 1
            if k % self.every == 0 or k == self.max_iterations:
                r = residual(m, dt)
        return SolveResult(k, r0, r, r <= target)


class Jfnk:
    """Jacobian-free Newton-Krylov (Knoll & Keyes 2004; Lemieux et al. 2010; Losch et
    al. 2014), iterated until the residual meets the tolerance or
    ``solver.jfnk_iterations`` Newton steps (kernels/krylov.py).

    * Picard iterations first, until the residual is ``solver.jfnk_newton_start`` (0.1)
      of its initial value or ``solver.jfnk_picard`` of them: Newton's basin of
      attraction is small far from the solution (Lemieux et al. start the same way).
      Measured in the box from rest: with 2 Picard iterations first, the Newton steps
      never found a descent and the ice stayed frozen (0.0006 m/s against 0.094 m/s);
      at rest every cell sits on both kinks of the viscosities at once (Delta =
      delta_min and zeta at its cap), where the finite-difference Jacobian says nothing
      of the plastic flow the solution has;
    * Newton step ``J(U_k) dU = -F(U_k)``, solved inexactly by FGMRES (restart
      ``solver.jfnk_krylov``; flexible because the preconditioner is not a fixed
      matrix) to ``||J dU + F|| <= eta_k ||F||``, with Eisenstat & Walker's (1996) second
      forcing term ``eta_k = 0.9 (||F_k|| / ||F_{k-1}||)^2`` and its safeguard, kept in
      [0.1, 0.99] -- but never tighter than the Newton tolerance needs;
    * ``J z ~ (F(U_k + e z) - F(U_k)) / e`` with ``e = sqrt(eps_mach) (1 + ||U_k||) /
      ||z||``: one evaluation of F, viscosities included, per Krylov iteration;
    * right preconditioner: ``solver.jfnk_sweeps`` zebra line sweeps of the Picard
      matrix, ``A(U_k) z = v`` from z = 0 -- the kernels of ``picard``;
    * backtracking line search: ``U_k + lam dU``, lam halved (at most 4 times) until
      ``||F||`` falls; a step that finds no decrease falls back to Picard iterations
      until it does (at most 10);
    * where ``solver.jfnk_iterations`` Newton steps leave the residual above the
      tolerance, Picard iterations from there (at most ``solver.jfnk_picard``): near
      the solution Newton can stall at the viscosities' kinks (measured in the 16 km
      box: 100 Newton steps from the free drift ended at 1.08e-3 of the residual, 95
      Picard iterations then met 1e-3).

    Launches per Krylov iteration: 1 + 4 ``jfnk_sweeps`` (preconditioner) + 1 (J z) + 1
    (its norm) + 2 (Gram-Schmidt twice) + 1; per Newton step 3 more and one F per
    line-search trial.  F here is the scaled residual ``r / b`` of every face with ice
    (the stopping test's vector); the preconditioner solves ``A z = b v`` accordingly.
    ``iterations`` of a solve count Picard and Newton steps together;
    :attr:`krylov_iterations` counts the Krylov ones."""

    name = "jfnk"
    LINE_SEARCH = 4
    FALLBACK = 10

    def __init__(self, model):
        s = model.cfg["solver"]
        self.model = model
        self.tolerance, self.floor = s["tolerance"], s["residual_floor"]
        self.max_iterations = s["jfnk_iterations"]
        self.krylov = s["jfnk_krylov"]
        self.sweeps = s["jfnk_sweeps"]
        self.picard_start = s["jfnk_picard"]
        self.newton_start = s["jfnk_newton_start"]
        self.picard = Picard(model)
        self.krylov_iterations = 0
        g = model.grid
        m = self.krylov
        uf, vf = (g.nx + 1, g.ny), (g.nx, g.ny + 1)
        with pool.batch():
            self.vu, self.vv = pool.field(float, (m + 1,) + uf), pool.field(float, (m + 1,) + vf)
            self.zu, self.zv = pool.field(float, (m,) + uf), pool.field(float, (m,) + vf)
            (self.uk, self.fu, self.wu, self.pu, self.ru, self.du) = (
                pool.field(float, uf) for _ in range(6))
            (self.vk, self.fv, self.wv, self.pv, self.rv, self.dv) = (
                pool.field(float, vf) for _ in range(6))
            self.partial = pool.field(float, (m + 2, g.nx + 1))
            self.h = pool.field(float, m + 2)
            self.coef = pool.field(float, m + 1)
        fp = np.float32 if backend.current().get("fp") == "f32" else np.float64
        self.sqrt_eps = math.sqrt(float(np.finfo(fp).eps))

    def _norm(self, au, av) -> float:
        """||a||_2 of the vector (au, av)."""
        self.model._launch(krylov.dot, self.model.grid, au, av, au, av, self.partial, self.h)
        return math.sqrt(max(float(self.h[0]), 0.0))

    def _evaluate(self, dt: float) -> tuple[float, float]:
        """F(U) into fu, fv: (the residual's norm as :func:`residual`, ||F||_2)."""
        m = self.model
        m._launch(krylov.evaluate, m.grid, m.law, m.phys, dt, self.fu, self.fv)
        _, nu, _, nv, wu, wv = (float(x) for x in m.grid.residual_out.to_numpy())
        r = math.sqrt((wu + wv) / (nu + nv)) if nu + nv > 0 else 0.0
        return r, self._norm(self.fu, self.fv)

    def _fgmres(self, dt: float, fnorm: float, eta: float) -> int:
        """dU with ||J dU + F|| <= eta ||F|| (or the Krylov dimension used up) into du,
        dv; returns the Krylov iterations."""
        m, g = self.model, self.model.grid
        launch = m._launch
        launch(krylov.set_basis, g, self.vu, self.vv, 0, self.fu, self.fv, -1.0 / fnorm)
        unorm = self._norm(self.uk, self.vk)
        H = np.zeros((self.krylov + 1, self.krylov))
        y, k = np.zeros(0), 0
        for k in range(1, self.krylov + 1):
            j = k - 1
            launch(krylov.start_preconditioner, g, self.vu, self.vv, j, self.ru, self.rv,
                   self.pu, self.pv)
            for _ in range(self.sweeps):
                for parity in (0, 1):
                    launch(krylov.precondition_u_lines, g, m.phys, dt, parity, self.pu,
                           self.pv, self.ru)
                for parity in (0, 1):
                    launch(krylov.precondition_v_lines, g, m.phys, dt, parity, self.pu,
                           self.pv, self.rv)
            znorm = self._norm(self.pu, self.pv)
            if not znorm > 0.0:
                break
            e = self.sqrt_eps * (1.0 + unorm) / znorm
            launch(krylov.jacobian_times, g, m.law, m.phys, dt, e, j, self.pu, self.pv,
                   self.zu, self.zv, self.uk, self.vk, self.fu, self.fv, self.wu, self.wv)
            for _ in range(2):                       # classical Gram-Schmidt, twice
                launch(krylov.orthogonalise, g, self.vu, self.vv, k, self.wu, self.wv,
                       self.partial, self.h)
                h = self.h.to_numpy()
                H[:k, j] += h[:k]
            hn = math.sqrt(max(float(h[k]), 0.0))
            H[k, j] = hn
            rhs = np.zeros(k + 1)
            rhs[0] = fnorm
            y = np.linalg.lstsq(H[:k + 1, :k], rhs, rcond=None)[0]
            lin = float(np.linalg.norm(rhs - H[:k + 1, :k] @ y))
            if lin <= eta * fnorm or not hn > 0.0 or k == self.krylov:
                break
            launch(krylov.set_basis, g, self.vu, self.vv, k, self.wu, self.wv, 1.0 / hn)
        self.coef.from_numpy(np.concatenate([y, np.zeros(self.krylov + 1 - len(y))]))
        launch(krylov.combine, g, self.zu, self.zv, len(y), self.coef, self.du, self.dv)
        return k

    def solve(self, dt: float, first: bool) -> SolveResult:
        m, g = self.model, self.model.grid
        r0, r, k, free = self.picard.start.begin(dt, first)
        target = max(self.tolerance * r0, self.floor)
        r, k = self._picard_until(dt, first, max(target, self.newton_start * r0), r, k)
        if r <= target:
            return SolveResult(k, r0, r, True, free)
        r, fnorm = self._evaluate(dt)
        eta, fprev = 0.5, None
        newton = 0
        while not r <= target and newton < self.max_iterations:
            if fprev is not None:                    # Eisenstat & Walker, choice 2
                e_new = 0.9 * (fnorm / fprev) ** 2
                safe = 0.9 * eta ** 2
                eta = max(e_new, safe) if safe > 0.1 else e_new
                eta = min(max(eta, 0.1), 0.99)
            eta = max(eta, 0.5 * target / max(r, 1e-300))     # no oversolving at the end
            m._launch(krylov.keep_velocity, g, self.uk, self.vk)
            self.krylov_iterations += self._fgmres(dt, fnorm, min(eta, 0.99))
            lam, accepted = 1.0, False
            for _ in range(self.LINE_SEARCH + 1):
                m._launch(krylov.axpy_velocity, g, self.uk, self.vk, lam, self.du, self.dv)
                r_new, f_new = self._evaluate(dt)
                if f_new < (1.0 - 1e-4 * lam) * fnorm:
                    accepted = True
                    break
                lam *= 0.5
            k += 1
            newton += 1
            if not accepted:                         # no descent: Picard iterations
                m._launch(krylov.axpy_velocity, g, self.uk, self.vk, 0.0, self.du, self.dv)
                m._launch(rheology.viscosities, g, m.law, m.phys)
                for _ in range(self.FALLBACK):
                    self.picard._sweeps(dt, first)
                    r_new, f_new = self._evaluate(dt)
                    if f_new < fnorm or r_new <= target:
                        break
            fprev, fnorm, r = fnorm, f_new, r_new
        r, k = self._picard_until(dt, first, target, r, k)   # Newton stopped short
        return SolveResult(k, r0, r, r <= target, free)

    def _picard_until(self, dt: float, first: bool, goal: float, r: float, k: int):
        """Picard iterations until the residual ``r`` is at most ``goal`` or
        ``solver.jfnk_picard`` of them: (the residual, ``k`` + the iterations)."""
        for _ in range(self.picard_start):
            if r <= goal:
                break
            self.picard._sweeps(dt, first)
            k += 1
            r = residual(self.model, dt)
        return r, k


METHODS = {"picard": Picard, "jfnk": Jfnk, "mevp": lambda m: Evp(m, False),
           "aevp": lambda m: Evp(m, True)}


def make_solver(model):
    return METHODS[model.cfg["solver"]["method"]](model)
