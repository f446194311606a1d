"""The modified PIC model of Wang, Ji & Yue: it owns the state and takes a step.

One step is two half-steps of dt/2 (Sec. 3.2).  Each half-step, in order:

1. P2G      particles -> cell centres: mass, concentration, strength  (Eq. 6-9)
2. momentum line sweeps on the C-grid: the first half-step starts with
            U along x-lines, the second with V along y-lines          (Eq. 10-13)
3. G2P      grid velocity -> particles                                 (Eq. 14-15)
4. drift    particles move by dt/2                                     (Eq. 16)
5. density  cell lists, SPH density and smoothing length              (Eq. 17-18)
6. ice      concentration and thickness with the ridging cap           (Eq. 19-20)

With ``physics.transport = "eulerian"`` (the classic baseline of issue 6) there are no
particles: h and N live on the cell centres, steps 1 and 3-6 become the strength from the
grid's own h and N, and h and N advected by the new U, V (kernels/advection.py) with the
cap N <= N_max.  With ``physics.dynamics = "prescribed"`` the momentum sweeps are skipped
and U, V keep the analytic velocity they were given.
"""

import math

import numpy as np
import taichi as ti

from .. import backend
from ..config import EARTH_RADIUS, ConfigError, grid_shape, origin, start_datetime
from ..domain.base import make_domain
from ..forcing import idealized, sources
from . import pool, solvers
from .grid import Grid
from .kernels import advection, momentum, rheology, seabed, sph, transfer
from .kernels.funcs import x_scale
from .particles import Particles, lattice
from .timers import PhaseTimers


@ti.data_oriented
class Physics(pool.Keyed):
    """Physical parameters of a case (SI units), read by the kernels at compile time."""

    def __init__(self, cfg: dict):
        ph, pa = cfg["physics"], cfg["particles"]
        self.gravity = ph["gravity"]                  # m/s2
        self.rho_ice = ph["rho_ice"]                  # kg/m3
        self.rho_water = ph["rho_water"]
        self.rho_air = ph["rho_air"]
        self.drag_air = ph["drag_air"]                # 1
        self.drag_water = ph["drag_water"]
        self.coriolis = ph["coriolis"]                # 1/s
        self.strength = ph["strength"]
        self.friction_angle = ph["friction_angle"]    # degree
        self.exponent = ph["exponent"]
        self.n_max = ph["max_concentration"]
        self.mohr_coulomb = ph["mohr_coulomb"]
        self.switch_divergence = ph["switch_divergence"]
        self.hibler_pstar = ph["hibler_pstar"]        # N/m2
        self.hibler_c = ph["hibler_c"]
        self.ellipse = ph["ellipse_ratio"]
        self.cap_constant = ph["viscosity_cap"] == "constant"
        self.zeta_max = ph["zeta_max"]                # Pa s
        self.zeta_max_factor = ph["zeta_max_factor"]  # s
        self.delta_min = ph["delta_min"]              # 1/s
        self.advection = bool(ph["advection"])
        self.tensile = ph["tensile_factor"]           # k_t (1); 0: Hibler's ellipse
        self.seabed = bool(ph["seabed_stress"])       # grounded ridges (kernels/seabed.py)
        self.seabed_k1 = ph["seabed_k1"]              # 1
        self.seabed_k2 = ph["seabed_k2"]              # N/m3
        self.seabed_alpha = ph["seabed_alpha"]        # 1
        self.seabed_u0 = ph["seabed_u0"]              # m/s
        self.seabed_max_depth = ph["seabed_max_depth"]  # m
        self.l_min = pa["smoothing_min"]
        self.l_max = pa["smoothing_max"]


# Half-step kernels.  A launch costs ~35 us from Python here, so P2G and the particle
# stages after the momentum solve are fused, one kernel each; the line sweeps are one
# kernel per direction with the colour as an argument, so that each is compiled once
# (LLVM takes seconds for every copy of the coefficient assembly).
@ti.kernel
def _begin_half_step(g: ti.template(), p: ti.template(), law: ti.template(),
                     phys: ti.template()):
    transfer.p2g_stage(g, p, law, phys)                     # Eq. 6-9
    momentum.save_old_stage(g)


@ti.kernel
def _end_half_step(g: ti.template(), p: ti.template(), phys: ti.template(), dt: float):
    transfer.g2p_stage(g, p)                                # Eq. 14-15
    transfer.drift_stage(g, p, dt)                          # Eq. 16
    sph.bin_stage(g, p)                                     # cell lists
    sph.density_stage(g, p, phys)                           # Eq. 17-18
    sph.thickness_stage(p, phys)                            # Eq. 19-20


@ti.func
def _cells_moved(g: ti.template(), p: ti.template(), k, dt):
    return ti.max(ti.abs(p.u[k]) * dt / (g.dx * x_scale(g, p.y[k])), ti.abs(p.v[k]) * dt / g.dy)


@ti.kernel
def _worst_particle(g: ti.template(), p: ti.template(), dt: float, out: ti.template()):
    """out = [largest move per step in milli-cells, a particle with it, the last
    non-finite particle or -1] -- integer atomics only (float atomic max is not portable)."""
    out[0] = 0
    out[1] = -1
    out[2] = -1
    for k in range(p.n):
        c = _cells_moved(g, p, k, dt)
        if not (ti.abs(p.x[k]) + ti.abs(p.y[k]) + c < 1e38):     # NaN or Inf
            ti.atomic_max(out[2], k)
        else:
            ti.atomic_max(out[0], ti.cast(ti.min(c, 1e6) * 1000.0, ti.i32))
    for k in range(p.n):
        if ti.cast(ti.min(_cells_moved(g, p, k, dt), 1e6) * 1000.0, ti.i32) == out[0]:
            out[1] = k


def particle_area(g, y, sx: float, sy: float) -> np.ndarray:
    """The area (m2) each particle of the seeding lattice stands for: its sx x sy cell of
    the lattice, on a lonlat grid (``g.metric``) that cell's true area on the sphere,
    R sx / cos(lat0) (sin lat_n - sin lat_s), whose rows telescope to the grid cell's
    R^2 dlon (sin lat_n - sin lat_s) (:func:`taichi_ice.domain.lonlat.cell_area`); so a
    cell of thickness h holds h times its area of ice, to round-off."""
    if not g.metric:
        return np.full(np.shape(y), sx * sy)
    south = g.lat_min_rad + (np.asarray(y) - 0.5 * sy) / g.radius
    north = g.lat_min_rad + (np.asarray(y) + 0.5 * sy) / g.radius
    return g.radius * sx / g.cos_lat0 * (np.sin(north) - np.sin(south))


class Model:
    """Particles, grid and the half-step sequence of one case.

    Parameters
    ----------
    cfg : a configuration checked by :func:`taichi_ice.config.load_case`.
    mask : optional land mask (1 water, 0 land), shape (nx, ny).
    """

    def __init__(self, cfg: dict, mask: np.ndarray | None = None):
        backend.require()
        # the fields come from a lease: those of an earlier model of the same shapes where
        # it is gone, so that its compiled kernels serve this one (core/pool.py)
        self._lease = lease = pool.new_lease()
        try:
            with pool.active(lease):
                self._build(cfg, mask)
        except BaseException:
            lease.release()
            raise
        lease.own(self, self.grid, self.particles)

    def close(self) -> None:
        """Hand the model's fields back now (a later model reuses them and the kernels
        compiled for them); the model cannot step after.  Without it they go back when
        the model, its grid and its particles are garbage-collected."""
        self._lease.release()

    def _build(self, cfg: dict, mask: np.ndarray | None) -> None:
        self.cfg = cfg
        nx, ny = grid_shape(cfg)
        dx, dy = cfg["grid"]["dx"], cfg["grid"]["dy"]
        npc = cfg["particles"]["per_cell"]
        self.start = start_datetime(cfg)
        self.ice_enabled = cfg["ice"]["enabled"]
        self.domain = dom = make_domain(cfg)        # basin, lonlat or the Arctic
        self.geography = dom.geography              # None for a basin
        mask, h_cell, n_cell = dom.initial_ice(mask, (nx, ny))
        pattern = dom.idealised and cfg["ice"]["pattern"] != "uniform"
        if pattern:                                 # the grid's share of the shape
            n_cell = n_cell * idealized.cell_fraction(cfg, nx, ny, dx, dy)
        g = self.grid = Grid(nx, ny, dx, dy, lines=cfg["solver"]["lines"])
        dom.set_metric(g, EARTH_RADIUS)
        # coordinates of the input files (wind, current, ice): degrees on a lonlat grid
        self.coords = dom.coords
        g.has_land = mask is not None and not np.all(np.asarray(mask) != 0)
        if mask is not None:
            g.set_mask(mask)
        self.land_mask = 1 - g.mask.to_numpy()                   # 1 on land, (nx, ny)
        g.x_origin, g.y_origin = origin(cfg)                       # projected SW corner
        g.kernel_width = 0.5 * (dx + dy)                          # l of Eq. 14-15
        g.rx = max(1, math.ceil(2.0 * g.kernel_width / dx))       # stencil half-widths
        g.ry = max(1, math.ceil(2.0 * g.kernel_width / dy))
        self.phys = Physics(cfg)
        self.law = rheology.make_strength(self.phys)
        if self.phys.seabed:                    # the cells' depth, the faces' T_b
            g.enable_seabed(dom.water_depth((nx, ny)))
        self.dt = cfg["time"]["dt"]
        self.solver = None                      # set below when the momentum is solved
        self.solver_stats = solvers.new_stats()
        self.last_unconverged = None            # the newest solve that did not converge
        self.reorder_interval = cfg["solver"]["reorder_interval"]
        self.time = 0.0
        self.steps = 0
        self.launches = 0                       # kernel launches (step, stage_calls)
        self.timers = PhaseTimers()             # step()'s named phases, off (half_step)
        if cfg["ice"]["file"] and self.ice_enabled:
            h_cell, n_cell = self._ice_from_file(cfg["ice"]["file"])
        self.tide = None
        if cfg["tide"]["enabled"]:
            from ..ocean import tide
            self.tide = tide.build(cfg, dom.tide_geography,
                                   None if dom.tide_geography is not None
                                   else dom.water_depth((nx, ny)))
        self.wind = self.current = sources.NoForcing()   # wind and current act on the
        if self.ice_enabled:                              # ice only
            self._forcing_sources(cfg)
        self.tide_forcing = sources.Tide(self.tide) if self.tide else sources.NoForcing()
        self.particles = None
        self.deterministic = True              # the tide model and the grid: no atomics
        ph = cfg["physics"]
        self.eulerian = ph["transport"] == "eulerian"
        self.prescribed = ph["dynamics"] == "prescribed"
        if self.prescribed:                  # the velocity is given, once and for all
            u, v = idealized.prescribed_velocity(cfg, g)
            g.u.from_numpy(u)
            g.v.from_numpy(v)
        elif self.ice_enabled:
            self.solver = solvers.make_solver(self)
        if not self.ice_enabled:             # the tide model alone: spun up to t = 0
            self.tide.advance_to(0.0)
            return

        ice = (1 - self.land_mask) * (n_cell > 0) * (h_cell > 0)
        if not ice.any():
            raise ConfigError("the case has no ice to simulate: every cell is land or "
                              "ice-free (domain, ice)")
        if self.eulerian:                    # h and N live on the grid
            water = 1 - self.land_mask
            g.concentration.from_numpy(n_cell * water * (h_cell > 0))
            g.thickness.from_numpy(n_cell * h_cell * water)
            with pool.batch():
                g.flux_x = pool.field(float, (nx + 1, ny))         # face fluxes (scratch)
                g.flux_y = pool.field(float, (nx, ny + 1))
            self.order = 2 if ph["eulerian_scheme"] == "van_leer" else 1
            self.update_forcing()
            advection.grid_begin(g, self.law, self.phys)       # the grid at t = 0
            rheology.viscosities(g, self.law, self.phys)
            return

        # particles: n x n per water cell with ice, carrying their cell's h_i and N (or,
        # for an analytic shape, its value at the particle)
        if pattern:
            x, y = lattice(nx, ny, dx, dy, npc, 1 - self.land_mask)
            frac = idealized.pattern_value(cfg, x, y)
            keep = frac > 0
            x, y = x[keep], y[keep]
            h0 = np.full(len(x), cfg["ice"]["thickness"])
            n0 = cfg["ice"]["concentration"] * frac[keep]
            del frac, keep
        else:
            x, y = lattice(nx, ny, dx, dy, npc, ice)
            ci = np.minimum((x // dx).astype(np.int64), nx - 1)
            cj = np.minimum((y // dy).astype(np.int64), ny - 1)
            h0, n0 = h_cell[ci, cj], n_cell[ci, cj]
            del ci, cj
        split = 2                                                 # SPH bins per cell
        # sorted bins cost nothing measurable on the CPU (tools/bench.py
        # --compare-deterministic), so the CPU always has them; GPUs keep their atomics
        # unless solver.deterministic asks
        det = cfg["solver"]["deterministic"] or not g.gpu
        self.particles = p = Particles(len(x), (split * nx, split * ny), (dx / split, dy / split),
                                       deterministic=det)
        p.midpoint = cfg["particles"]["drift"] == "midpoint"
        g.p2g_mode = transfer.p2g_mode(cfg["solver"]["p2g"], g.gpu, p.n, det)
        # atomic and block P2G add with float atomics, in whatever order the threads run
        self.deterministic = det and g.p2g_mode not in ("atomic", "block")
        rho = self.phys.rho_ice
        sx, sy = dx / npc, dy / npc
        dens = rho * h0 * n0
        area = particle_area(g, y, sx, sy)
        l0 = cfg["particles"]["smoothing_factor"] * math.sqrt(sx * sy)
        p.put(x=x, y=y, u=0.0, v=0.0, mass=dens * area, ice_thickness=h0,
              concentration=n0, density=dens, density0=dens, smoothing_length=l0,
              smoothing_length0=l0)
        del x, y, h0, n0, dens, area
        self.update_forcing()
        sph.bin_particles(g, p)
        _begin_half_step(g, p, self.law, self.phys)   # the grid at t = 0 (same kernel as
        rheology.viscosities(g, self.law, self.phys)  # every half-step: compiled once)

    def _forcing_sources(self, cfg: dict) -> None:
        """The wind and current sources of the case, started (set where they are steady)."""
        self.wind = sources.make_wind(cfg, self.start, self.face_positions, self.domain,
                                      self._launch, face_water=self.face_water)
        self.current = sources.make_current(cfg, self.grid, self.start, self.face_positions,
                                            self.domain, face_water=self.face_water)
        self.wind.start(self.grid)
        self.current.start(self.grid)

    def _file_points(self, x, y):
        """Plane points of the kernels (1-D axes, meshed [i, j]) in the input files'
        coordinates (``self.coords``): projected metres, or degrees on a lonlat grid."""
        X, Y = np.meshgrid(x, y, indexing="ij")
        if self.coords == "lonlat":
            return self.geography.to_lonlat(X, Y)
        return X + self.grid.x_origin, Y + self.grid.y_origin

    def face_positions(self):
        """((x, y) of the x-faces, (x, y) of the y-faces) in the input files' coordinates."""
        g = self.grid
        xf, yc = np.arange(g.nx + 1) * g.dx, (np.arange(g.ny) + 0.5) * g.dy
        xc, yf = (np.arange(g.nx) + 0.5) * g.dx, np.arange(g.ny + 1) * g.dy
        return self._file_points(xf, yc), self._file_points(xc, yf)

    def face_water(self):
        """(x-faces (nx + 1, ny), y-faces (nx, ny + 1)): True where a face touches a water
        cell -- the faces whose forcing the ice can feel."""
        water = self.land_mask == 0
        nx, ny = water.shape
        wu = np.zeros((nx + 1, ny), bool)
        wv = np.zeros((nx, ny + 1), bool)
        wu[:-1] |= water
        wu[1:] |= water
        wv[:, :-1] |= water
        wv[:, 1:] |= water
        return wu, wv

    def cell_positions(self):
        """Cell centres (nx, ny) in the input files' coordinates."""
        g = self.grid
        return self._file_points((np.arange(g.nx) + 0.5) * g.dx, (np.arange(g.ny) + 0.5) * g.dy)

    def _ice_from_file(self, path: str):
        """(h_i, N) of the cells from ``ice.file``, its thickness read by its meaning
        (``ice.thickness_meaning``; :mod:`taichi_ice.forcing.ice`)."""
        from ..forcing.ice import read_ice_netcdf
        X, Y = self.cell_positions()
        water = self.land_mask == 0
        h = np.zeros(X.shape)
        n = np.zeros(X.shape)
        h[water], n[water] = read_ice_netcdf(
            path, "ice.file", self.coords, X[water], Y[water],
            meaning=self.cfg["ice"]["thickness_meaning"], start=self.start)
        return h, n

    def update_forcing(self) -> None:
        """Time-dependent forcing at the middle of the coming step
        (:mod:`taichi_ice.forcing.sources`)."""
        t = self.time + 0.5 * self.dt
        self.wind.fill(self.grid, t)
        self.current.fill(self.grid, t)
        self.tide_forcing.fill(self.grid, t)

    def step(self) -> None:
        """Advance the model by one time step dt: the forcing at mid-step, two
        half-steps, and every ``solver.reorder_interval`` steps the particle arrays put
        in bin order.  Its phases are timed by ``self.timers`` (see :meth:`half_step`)."""
        timers = self.timers
        if self._lease.released:
            raise RuntimeError("the model was closed: its fields belong to another model now")
        if not self.ice_enabled:
            self.steps += 1
            self.time = self.steps * self.dt
            with timers["forcing"]:
                self.tide.advance_to(self.time)
            return
        with timers["forcing"]:
            self.update_forcing()
        self.half_step(first=True)
        self.half_step(first=False)
        self.steps += 1
        self.time = self.steps * self.dt
        if (self.particles is not None and self.reorder_interval
                and self.steps % self.reorder_interval == 0):
            with timers["reorder"]:
                self.reorder()

    def reorder(self) -> None:
        """Put the particle arrays into bin order (valid right after a half-step)."""
        self._launch(sph.reorder, self.particles)

    def _launch(self, kernel, *args) -> None:
        kernel(*args)
        self.launches += 1

    def half_step(self, first: bool) -> None:
        """One half-step of dt/2; ``first`` starts the momentum sweeps with U (x-lines),
        otherwise with V (y-lines).

        The named phases of a step, each timed by ``self.timers[name]``
        (:mod:`taichi_ice.core.timers`; off by default, ``self.timers.enable()``):

        ``"forcing"``    (in :meth:`step`, once a step) wind, current and tide at the
                         middle of the step (:meth:`update_forcing`); without ice, the
                         tide model's step
        ``"p2g"``        particles -> grid: mass, concentration, strength (Eq. 6-9), and
                         U^n kept; one kernel.  Eulerian: M and P from the grid's h, N.
                         With the seabed stress, its factors T_b (one kernel more)
        ``"momentum"``   the solver's solve of Eq. 10-13 (none with prescribed dynamics)
        ``"transport"``  grid -> particles and on: G2P, drift, cell lists, SPH density,
                         thickness and concentration (Eq. 14-20); one kernel.  Eulerian:
                         h and N advected, the cap N <= N_max
        ``"reorder"``    (in :meth:`step`, every ``solver.reorder_interval`` steps) the
                         particle arrays in bin order

        :meth:`stage_calls` splits "p2g" and "transport" into their unfused kernels."""
        g, p, phys = self.grid, self.particles, self.phys
        dt = 0.5 * self.dt
        launch, timers = self._launch, self.timers
        with timers["p2g"]:
            self._p2g()
        if self.solver is not None:                         # the momentum balance
            with timers["momentum"]:
                res = self.solver.solve(dt, first)
            solvers.record(self.solver_stats, res)
            if not res.converged:
                self.last_unconverged = res
        with timers["transport"]:
            if self.eulerian:                               # h, N advected, ridging cap
                launch(advection.transport, g, phys, dt, self.order, first)
            else:
                launch(_end_half_step, g, p, phys, dt)      # G2P, drift, density, ice

    def _p2g(self) -> None:
        """The half-step's "p2g" stage: M and P on the grid from the particles (P2G) or
        from the grid's h, N (Eulerian); with the seabed stress, its factors T_b."""
        g, law, phys = self.grid, self.law, self.phys
        if self.eulerian:
            self._launch(advection.grid_begin, g, law, phys)
        else:
            self._launch(_begin_half_step, g, self.particles, law, phys)
        if phys.seabed:
            self._launch(seabed.factors, g, phys)           # T_b of the new ice

    def stage_calls(self, first: bool = True, solve: bool = True,
                    move_particles: bool = True) -> dict:
        """The half-step split into its stages, one callable each, in the half-step's
        order, for timing them one by one (tools/phases.py, tools/bench.py); a step runs
        the fused kernels of :meth:`half_step`.  Called in order, they do a half-step's
        work (the same kernels' maths); their launches count in ``launches``.

        Particles: ``"p2g"`` (the step's own kernel), ``"momentum"`` (the solver's solve;
        its statistics are not recorded), then the "transport" kernel's work as five
        kernels: ``"g2p"``, ``"drift"``, ``"binning"`` (cell lists), ``"density"`` (SPH
        density and smoothing length), ``"thickness"`` (h_i and N).  Eulerian:
        ``"p2g"``, ``"momentum"``, ``"transport"``, one kernel each as in a step.

        ``first`` : the half-step's sweep order (x-lines first).
        ``solve=False`` : instead of the solve, a fixed share of its work, the same at
            every call: ``"viscosities"`` (Eq. 2-5, one launch) and ``"sweeps"`` (one
            Picard iteration: the red and black x- and y-lines, four launches).
        ``move_particles=False`` : the drift by a zero time step (the same work; the
            particles stay put), so that the stages can be repeated on one state.
        """
        if not self.ice_enabled:
            return {}
        g, p, law, phys = self.grid, self.particles, self.law, self.phys
        dt = 0.5 * self.dt
        launch = self._launch
        calls = {"p2g": self._p2g}
        if self.solver is not None and solve:
            calls["momentum"] = lambda: self.solver.solve(dt, first)
        elif self.solver is not None:
            calls["viscosities"] = lambda: launch(rheology.viscosities, g, law, phys)
            calls["sweeps"] = lambda: solvers.sweeps(self, dt, first)
        if self.eulerian:
            calls["transport"] = lambda: launch(advection.transport, g, phys, dt, self.order,
                                                first)
            return calls
        drift_dt = dt if move_particles else 0.0
        calls["g2p"] = lambda: launch(transfer.g2p, g, p)
        calls["drift"] = lambda: launch(transfer.drift, g, p, drift_dt)
        calls["binning"] = lambda: launch(sph.bin_particles, g, p)
        calls["density"] = lambda: launch(sph.density, g, p, phys)
        calls["thickness"] = lambda: launch(sph.thickness, p, phys)
        return calls

    # -- diagnostics -------------------------------------------------------------------
    def check_particles(self, cfl_max: float) -> str | None:
        """None when every particle is finite and moved at most ``cfl_max`` cells in the
        last step; otherwise a one-line description of the first offender."""
        p = self.particles
        if p is None:
            return self._check_grid(cfl_max) if self.ice_enabled else None
        if not hasattr(self, "_worst"):
            with pool.active(self._lease):
                self._worst = pool.field(ti.i32, 3)
        _worst_particle(self.grid, p, self.dt, self._worst)
        milli, k, bad = (int(v) for v in self._worst.to_numpy())
        cfl = milli / 1000.0
        if bad < 0 and cfl <= cfl_max:
            return None
        k = bad if bad >= 0 else k
        if bad >= 0:
            names = [n for n in ("u", "v", "x", "y")
                     if not math.isfinite(float(getattr(p, n)[k]))]
            return (f"non-finite particle {' and '.join(names)} of particle "
                    f"{int(p.ident[k])}{self._grid_nan()}; the forcing or the time step may "
                    "be at fault")
        where = self._place(float(p.x[k]), float(p.y[k]))
        return (f"particle {int(p.ident[k])} moved {cfl:.3g} cells in one step near {where} "
                f"(velocity {float(p.u[k]):.3g}, {float(p.v[k]):.3g} m/s); allowed: "
                f"solver.cfl_max = {cfl_max:g} -- reduce time.dt")

    def _check_grid(self, cfl_max: float) -> str | None:
        """The Eulerian counterpart of the particle check: finite ice and velocities, and
        Courant numbers |U| dt / dx of at most ``cfl_max`` where there is ice."""
        g = self.grid
        h = g.thickness.to_numpy()
        if not np.all(np.isfinite(h)):
            i, j = np.argwhere(~np.isfinite(h))[0]
            return (f"non-finite ice thickness near {self._place((i + 0.5) * g.dx, (j + 0.5) * g.dy)}"
                    f"{self._grid_nan()}; the forcing or the time step may be at fault")
        nan = self._grid_nan()
        if nan:
            return f"non-finite grid velocity{nan}; the forcing or the time step may be at fault"
        u, v = g.u.to_numpy(), g.v.to_numpy()
        dxr = g.dx * g.mx_c.to_numpy()[None, :]
        cu = np.abs(u) * self.dt / dxr
        cv = np.abs(v) * self.dt / g.dy
        ice = h > 0
        cu = np.where(np.pad(ice, ((1, 0), (0, 0))) | np.pad(ice, ((0, 1), (0, 0))), cu, 0)
        cv = np.where(np.pad(ice, ((0, 0), (1, 0))) | np.pad(ice, ((0, 0), (0, 1))), cv, 0)
        worst = max(cu.max(), cv.max())
        if worst <= cfl_max:
            return None
        name, arr, dx0, dy0 = ("U", cu, 0.0, 0.5) if cu.max() >= cv.max() else ("V", cv, 0.5, 0.0)
        i, j = np.unravel_index(np.argmax(arr), arr.shape)
        return (f"the ice moved {worst:.3g} cells in one step on the grid ({name} near "
                f"{self._place((i + dx0) * g.dx, (j + dy0) * g.dy)}); allowed: "
                f"solver.cfl_max = {cfl_max:g} -- reduce time.dt")

    def _place(self, x: float, y: float) -> str:
        """A point of the kernels' plane as the user's coordinates."""
        if self.coords == "lonlat":
            lon, lat = self.geography.to_lonlat(x, y)
            return f"{float(lon):.4f} E, {float(lat):.4f} N"
        return f"x = {x + self.grid.x_origin:.6g} m, y = {y + self.grid.y_origin:.6g} m"

    def _grid_nan(self) -> str:
        """Where the grid velocity is non-finite (a particle that sampled it has no
        meaningful position any more: the walls clamp it)."""
        g = self.grid
        for name, arr, dx0, dy0 in (("U", g.u.to_numpy(), 0.0, 0.5), ("V", g.v.to_numpy(), 0.5, 0.0)):
            bad = np.argwhere(~np.isfinite(arr))
            if len(bad):
                i, j = bad[0]
                return (f"; the grid velocity {name} is non-finite on {len(bad)} faces, the "
                        f"first near {self._place((i + dx0) * g.dx, (j + dy0) * g.dy)}")
        return ""

    def particle_mass(self) -> float:
        """The ice mass the model carries (kg): on the particles, or on the grid with
        Eulerian transport."""
        if self.particles is None:
            return self.grid_mass() if self.ice_enabled and self.eulerian else 0.0
        return float(np.sum(self.particles.mass.to_numpy()))

    def grid_mass(self) -> float:
        g = self.grid
        area = g.dx * g.dy * g.mx_c.to_numpy()[None, :]          # true cell areas by row
        return float(np.sum(g.mass.to_numpy() * area))
