"""Each kernel on its own, against numpy / scipy, on every backend (the ``arch`` fixture)."""
import math

import numpy as np
import pytest
import taichi as ti

from taichi_ice.config import load_case
from taichi_ice.core.grid import Grid
from taichi_ice.core.kernels import funcs, rheology, sph, transfer, tridiag
from taichi_ice.core.model import Model


def small_case(**over):
    cfg = {"domain": {"length_x": 8000.0, "length_y": 6000.0},
           "grid": {"dx": 400.0, "dy": 400.0}, "time": {"dt": 9.0, "duration": 3600.0},
           "wind": {"speed": 0.0}}
    for key, value in over.items():
        section, name = key.split("__")
        cfg.setdefault(section, {})[name] = value
    return load_case(cfg)


# -- Gaussian weights (Eq. 7, separable, normalised) -----------------------------------
@ti.kernel
def _weights_kernel(pos: ti.template(), out_c: ti.template(), base_c: ti.template(),
                    out_f: ti.template(), base_f: ti.template(), d: ti.template(),
                    l: ti.template(), R: ti.template()):
    for k in pos:
        b, w = transfer.cell_weights(pos[k], d, l, R)
        base_c[k] = b
        for a in ti.static(range(2 * R + 1)):
            out_c[k, a] = w[a]
        b2, w2 = transfer.face_weights(pos[k], d, l, R)
        base_f[k] = b2
        for a in ti.static(range(2 * R + 1)):
            out_f[k, a] = w2[a]


def test_gaussian_weights_match_numpy(arch, fp_tol):
    d, l, R = 400.0, 400.0, 2
    xs = np.linspace(0.0, 3999.0, 97)
    pos = ti.field(float, len(xs))
    pos.from_numpy(xs)
    out_c, out_f = ti.field(float, (len(xs), 2 * R + 1)), ti.field(float, (len(xs), 2 * R + 1))
    base_c, base_f = ti.field(ti.i32, len(xs)), ti.field(ti.i32, len(xs))
    _weights_kernel(pos, out_c, base_c, out_f, base_f, d, l, R)
    offs = np.arange(-R, R + 1)
    bc = np.floor(xs / d).astype(int)
    wc = np.exp(-(((bc[:, None] + offs + 0.5) * d - xs[:, None]) / l) ** 2)
    bf = np.floor(xs / d + 0.5).astype(int)
    wf = np.exp(-(((bf[:, None] + offs) * d - xs[:, None]) / l) ** 2)
    np.testing.assert_array_equal(base_c.to_numpy(), bc)
    np.testing.assert_array_equal(base_f.to_numpy(), bf)
    tol = max(fp_tol * 10, 2e-9)   # one polynomial exp per axis (funcs.exp_neg, 3e-10)
    np.testing.assert_allclose(out_c.to_numpy(), wc / wc.sum(1, keepdims=True), rtol=tol, atol=tol)
    np.testing.assert_allclose(out_f.to_numpy(), wf / wf.sum(1, keepdims=True), rtol=tol, atol=tol)


@ti.kernel
def _gauss_kernel(r2: ti.template(), out: ti.template(), l: float):
    for k in r2:
        out[k] = funcs.gaussian(r2[k], l)


@ti.kernel
def _exp_kernel(q: ti.template(), out: ti.template()):
    for k in q:
        out[k] = funcs.exp_neg(q[k])


def test_fast_exp_matches_numpy(arch, fp_tol):
    q = np.concatenate([np.linspace(0.0, 12.0, 5001), [30.0, 80.0, 700.0, 1e4]])
    qf, out = ti.field(float, len(q)), ti.field(float, len(q))
    qf.from_numpy(q)
    _exp_kernel(qf, out)
    got, ref = out.to_numpy(), np.exp(-q)
    # f64: the degree-8 polynomial's 3e-10; f32: the polynomial's 1.2e-7 plus the f32
    # rounding of q itself, which costs ~q * 1.2e-7 relative in any exp(-q)
    rel = 3e-10 if fp_tol < 1e-9 else 2.5e-7 * (1.0 + q)
    small = ref > 1e-30
    err = np.abs(got / np.where(small, ref, 1.0) - 1.0)
    assert np.all(err[small] <= np.broadcast_to(rel, q.shape)[small])
    assert np.all(got[~small] < 1e-30) and np.all(got >= 0.0)


def test_gaussian_kernel_integrates_to_one(arch, fp_tol):
    """Eq. (7) with its 1/(pi l^2): the numerical integral over the plane is one."""
    l = 150.0
    r = np.linspace(0.0, 8 * l, 4001)
    r2, out = ti.field(float, len(r)), ti.field(float, len(r))
    r2.from_numpy(r ** 2)
    _gauss_kernel(r2, out, l)
    w = out.to_numpy()
    np.testing.assert_allclose(w, np.exp(-r ** 2 / l ** 2) / (math.pi * l ** 2), rtol=1e-5)
    integral = np.trapezoid(2 * math.pi * r * w, r)
    assert abs(integral - 1.0) < 1e-6


# -- P2G (Eq. 6-9) ------------------------------------------------------------------------
def test_p2g_uniform_lattice_is_uniform_and_conserves_mass(arch, fp_tol):
    cfg = small_case(ice__thickness=0.35, ice__concentration=0.8, particles__per_cell=3)
    m = Model(cfg)
    transfer.p2g(m.grid, m.particles, m.law, m.phys)
    mass = m.grid.mass.to_numpy()
    expect = 910.0 * 0.35 * 0.8
    # uniform up to and including the wall cells (mirrors, not renormalisation)
    np.testing.assert_allclose(mass, expect, rtol=50 * fp_tol)
    np.testing.assert_allclose(m.grid.concentration.to_numpy(), 0.8, rtol=50 * fp_tol)
    np.testing.assert_allclose(m.grid.thickness.to_numpy(), 0.35 * 0.8, rtol=50 * fp_tol)
    np.testing.assert_allclose(m.grid.ice_thickness.to_numpy(), 0.35, rtol=50 * fp_tol)
    assert abs(m.grid_mass() - m.particle_mass()) <= 10 * fp_tol * m.particle_mass()


def test_p2g_conserves_mass_of_scattered_particles(arch, fp_tol):
    """Random positions, including particles hugging the walls: grid mass = particle mass."""
    cfg = small_case()
    m = Model(cfg)
    rng = np.random.default_rng(1)
    n = m.particles.n
    x = rng.uniform(0, 8000.0, n)
    y = rng.uniform(0, 6000.0, n)
    x[:20] = rng.uniform(0, 5.0, 20)
    y[20:40] = 6000.0 - rng.uniform(0, 5.0, 20)
    m.particles.x.from_numpy(x)
    m.particles.y.from_numpy(y)
    m.particles.mass.from_numpy(rng.uniform(0.5, 2.0, n) * 1e4)
    transfer.p2g(m.grid, m.particles, m.law, m.phys)
    assert abs(m.grid_mass() - m.particle_mass()) <= 20 * fp_tol * m.particle_mass()
    assert m.grid.mass.to_numpy().min() >= 0.0


def test_p2g_matches_numpy_reference(arch, fp_tol):
    """One particle near a corner: the folded Gaussian weights, done in numpy."""
    cfg = small_case()
    m = Model(cfg)
    n = m.particles.n
    xs = np.full(n, 4000.0)
    ys = np.full(n, 3000.0)
    masses = np.zeros(n)
    xs[0], ys[0], masses[0] = 130.0, 5890.0, 1.0e5
    m.particles.x.from_numpy(xs)
    m.particles.y.from_numpy(ys)
    m.particles.mass.from_numpy(masses)
    transfer.p2g(m.grid, m.particles, m.law, m.phys)
    nx, ny, d = 20, 15, 400.0

    def folded(pos, ncell):
        base = int(np.floor(pos / d))
        offs = np.arange(base - 2, base + 3)
        w = np.exp(-(((offs + 0.5) * d - pos) / d) ** 2)
        w /= w.sum()
        out = np.zeros(ncell)
        for i, wi in zip(offs, w):
            i = -1 - i if i < 0 else (2 * ncell - 1 - i if i >= ncell else i)
            out[i] += wi
        return out

    ref = np.outer(folded(130.0, nx), folded(5890.0, ny)) * 1.0e5 / (d * d)
    np.testing.assert_allclose(m.grid.mass.to_numpy(), ref, rtol=20 * fp_tol, atol=1e-9)


# -- G2P (Eq. 14-15) --------------------------------------------------------------------------
def test_g2p_reproduces_linear_field_and_vanishes_at_walls(arch, fp_tol):
    cfg = small_case()
    m = Model(cfg)
    g = m.grid
    xf = np.arange(g.nx + 1) * g.dx
    # U = sin(pi x / L): odd about both x-walls, so the mirrored interpolation is exact-ish
    uu = np.sin(np.pi * xf / g.length_x)[:, None] * np.ones(g.ny)[None, :]
    g.u.from_numpy(uu)
    g.v.from_numpy(np.zeros((g.nx, g.ny + 1)))
    n = m.particles.n
    rng = np.random.default_rng(3)
    x = rng.uniform(0, g.length_x, n)
    x[:4] = [0.0 + 1e-6, 1.0, g.length_x - 1.0, g.length_x - 1e-6]
    y = rng.uniform(0, g.length_y, n)
    m.particles.x.from_numpy(x)
    m.particles.y.from_numpy(y)
    transfer.g2p_drift(g, m.particles, 0.0)
    u = m.particles.u.to_numpy()
    # Gaussian smoothing of a sine of wavelength 2L with width l: amplitude exp(-(k l/2)^2)
    k = np.pi / g.length_x
    np.testing.assert_allclose(u, np.exp(-(k * g.kernel_width / 2) ** 2) * np.sin(k * x),
                               atol=2e-3)
    assert np.all(np.abs(u[[0, 3]]) < 1e-6)
    np.testing.assert_allclose(m.particles.v.to_numpy(), 0.0, atol=1e-15)


def test_drift_moves_particles_and_keeps_them_inside(arch):
    cfg = small_case()
    m = Model(cfg)
    g = m.grid
    g.u.fill(0.0)
    g.v.fill(0.0)
    x0 = m.particles.x.to_numpy()
    uu = np.full((g.nx + 1, g.ny), 0.5)
    uu[0], uu[-1] = 0.0, 0.0
    g.u.from_numpy(uu)
    transfer.g2p_drift(g, m.particles, 100.0)
    x1 = m.particles.x.to_numpy()
    interior = (x0 > 2000) & (x0 < 6000)
    np.testing.assert_allclose(x1[interior] - x0[interior], 50.0, rtol=1e-5)
    assert x1.max() < g.length_x and x1.min() > 0.0


# -- SPH density, smoothing length, thickness (Eq. 17-20) -------------------------------------
@pytest.mark.parametrize("per_cell", [2, 3])
def test_sph_density_of_uniform_lattice_is_uniform_up_to_walls(arch, per_cell):
    cfg = small_case(particles__per_cell=per_cell, ice__thickness=0.4)
    m = Model(cfg)
    sph.bin_particles(m.grid, m.particles)
    sph.density_thickness(m.grid, m.particles, m.phys)
    dens = m.particles.density.to_numpy()
    expect = 910.0 * 0.4
    # truncation at 3 l (exp(-9)) and lattice aliasing (2 exp(-pi^2) per axis) ~ 5e-4
    np.testing.assert_allclose(dens, expect, rtol=1e-3)
    x = m.particles.x.to_numpy()
    near_wall = x < 200.0
    assert near_wall.any()
    np.testing.assert_allclose(dens[near_wall], expect, rtol=1e-3)


def test_sph_density_matches_brute_force(arch, fp_tol):
    """Random particles: the cell-list sum with mirrors equals an O(N^2) numpy sum."""
    cfg = small_case()
    m = Model(cfg)
    p = m.particles
    rng = np.random.default_rng(7)
    n = p.n
    x = rng.uniform(0, 8000.0, n)
    y = rng.uniform(0, 6000.0, n)
    mass = rng.uniform(1.0, 3.0, n) * 1e4
    l = rng.uniform(150.0, 300.0, n)
    for f, v in ((p.x, x), (p.y, y), (p.mass, mass), (p.smoothing_length, l),
                 (p.smoothing_length0, l)):
        f.from_numpy(v)
    sph.bin_particles(m.grid, p)
    sph.density_thickness(m.grid, p, m.phys)
    got = p.density.to_numpy()
    ref = np.zeros(n)
    L = (8000.0, 6000.0)
    for k in range(n):
        rc = 3 * l[k]
        xs = [x] + ([-x] if x[k] < rc else []) + ([2 * L[0] - x] if x[k] > L[0] - rc else [])
        ys = [y] + ([-y] if y[k] < rc else []) + ([2 * L[1] - y] if y[k] > L[1] - rc else [])
        for xi in xs:
            for yi in ys:
                r2 = (x[k] - xi) ** 2 + (y[k] - yi) ** 2
                ref[k] += np.sum(np.where(r2 < rc * rc, mass * np.exp(-r2 / l[k] ** 2), 0.0))
        ref[k] /= math.pi * l[k] ** 2
    # the kernels' exp is a polynomial good to 3e-10 (f64) / 2e-7 (f32), see funcs.exp_neg
    np.testing.assert_allclose(got, ref, rtol=1e-9 if fp_tol < 1e-9 else 1e-5)


def test_cell_lists_hold_every_particle_once(arch):
    cfg = small_case()
    m = Model(cfg)
    p = m.particles
    rng = np.random.default_rng(5)
    p.x.from_numpy(rng.uniform(0, 8000.0, p.n))
    p.y.from_numpy(rng.uniform(0, 6000.0, p.n))
    sph.bin_particles(m.grid, p)
    order, start = p.order.to_numpy(), p.cell_start.to_numpy()
    assert sorted(order) == list(range(p.n))
    x, y = p.x.to_numpy(), p.y.to_numpy()
    cell = (np.floor(x / p.bin_dx) * p.nby + np.floor(y / p.bin_dy)).astype(int)  # column-major
    assert start[0] == 0 and start[-1] == p.n and np.all(np.diff(start) >= 0)
    np.testing.assert_array_equal(np.diff(start), np.bincount(cell, minlength=p.nbx * p.nby))
    for c in range(0, p.nbx * p.nby, 7):
        assert sorted(order[start[c]:start[c + 1]]) == sorted(np.flatnonzero(cell == c))


def test_deterministic_cell_lists_are_a_stable_sort(arch):
    """solver.deterministic: each bin lists its particles in index order, whatever order
    the atomics of the parallel histogram ran in -- so the cell lists equal numpy's stable
    sort by bin.  (7500 particles: above the CPU's serial threshold, so the histogram runs
    in parallel there too.)"""
    m = Model(small_case(particles__per_cell=5, solver__deterministic=True))
    p = m.particles
    assert p.n > 4096
    rng = np.random.default_rng(8)
    p.x.from_numpy(rng.uniform(0, 8000.0, p.n))
    p.y.from_numpy(rng.uniform(0, 6000.0, p.n))
    sph.bin_particles(m.grid, p)
    x, y = p.x.to_numpy(), p.y.to_numpy()
    cell = (np.floor(x / p.bin_dx) * p.nby + np.floor(y / p.bin_dy)).astype(int)
    order = np.argsort(cell, kind="stable")
    np.testing.assert_array_equal(p.order.to_numpy(), order)
    np.testing.assert_array_equal(p.sorted_x.to_numpy(), x[order])
    np.testing.assert_array_equal(p.sorted_mass.to_numpy(), p.mass.to_numpy()[order])


def test_p2g_strategies_agree(arch, fp_tol):
    """The serial, coloured-tile and atomic scatters put the same numbers on the grid
    (up to the order of the sums), for particles scattered anywhere, walls included.
    (Tiles are the CPU's strategy, checked there; GPU backends check atomics.)"""
    rng = np.random.default_rng(11)
    grids, draw = {}, None
    for name in ("serial", "atomic") + (("tiles",) if arch == "cpu" else ()):
        m = Model(small_case(solver__p2g=name))
        p = m.particles
        if draw is None:
            draw = dict(x=rng.uniform(0, 8000.0, p.n), y=rng.uniform(0, 6000.0, p.n),
                        ice_thickness=rng.uniform(0.1, 1.0, p.n))
        p.put(**draw)
        transfer.p2g(m.grid, p, m.law, m.phys)
        grids[name] = (m.grid.mass.to_numpy(), m.grid.strength_raw.to_numpy())
    for name in grids:
        for a, b in zip(grids["serial"], grids[name]):
            np.testing.assert_allclose(b, a, rtol=50 * fp_tol, atol=50 * fp_tol * np.abs(a).max())


def test_reorder_keeps_every_particle(arch):
    """Reordering the arrays into bin order permutes them, and only that: read back in
    seeding order (ident) every field is unchanged, and the bins still hold everyone."""
    m = Model(small_case())
    p = m.particles
    rng = np.random.default_rng(3)
    p.put(x=rng.uniform(0, 8000.0, p.n), y=rng.uniform(0, 6000.0, p.n),
          ice_thickness=rng.uniform(0.1, 1.0, p.n))
    sph.bin_particles(m.grid, p)
    before = p.to_numpy()
    m.reorder()
    after = p.to_numpy()
    for k in before:
        np.testing.assert_array_equal(after[k], before[k])
    assert not np.array_equal(p.ident.to_numpy(), np.arange(p.n))   # it did move them
    x = p.x.to_numpy()
    cells = (np.floor(x / p.bin_dx) * p.nby + np.floor(p.y.to_numpy() / p.bin_dy)).astype(int)
    assert np.all(np.diff(cells) >= 0)                              # now in bin order


def test_thickness_concentration_and_ridging_cap(arch, fp_tol):
    """Eq. (19-20): below N_max the density sets N at fixed h_i; above, N = N_max and the
    excess goes into h_i; Eq. (18) sets l from the density within its bounds."""
    cfg = small_case(ice__thickness=0.5)
    m = Model(cfg)
    # scale the masses: a factor below 1 dilutes (N < 1), above 1 ridges (h_i > 0.5)
    for f in (0.6, 1.7):
        m = Model(cfg)
        p = m.particles
        p.mass.from_numpy(p.mass.to_numpy() * f)
        sph.bin_particles(m.grid, p)
        sph.density_thickness(m.grid, p, m.phys)
        dens = p.density.to_numpy()
        conc, h = p.concentration.to_numpy(), p.ice_thickness.to_numpy()
        np.testing.assert_allclose(dens, 910.0 * 0.5 * f, rtol=1e-3)
        if f < 1:
            np.testing.assert_allclose(conc, dens / (910.0 * 0.5), rtol=10 * fp_tol)
            np.testing.assert_allclose(h, 0.5)
        else:
            np.testing.assert_allclose(conc, 1.0)
            np.testing.assert_allclose(h, dens / 910.0, rtol=10 * fp_tol)
        l0 = p.smoothing_length0.to_numpy()
        expect_l = np.clip(l0 * np.sqrt(910.0 * 0.5 / dens), m.phys.l_min * l0, m.phys.l_max * l0)
        np.testing.assert_allclose(p.smoothing_length.to_numpy(), expect_l, rtol=10 * fp_tol)
        # volume of each particle is exact: N h_i m / M = m / rho_i
        np.testing.assert_allclose(conc * h * p.mass.to_numpy() / dens,
                                   p.mass.to_numpy() / 910.0, rtol=20 * fp_tol)


# -- batched line solver ------------------------------------------------------------------------
def test_line_solver_matches_scipy(arch, fp_tol):
    solve_banded = pytest.importorskip("scipy.linalg").solve_banded
    rng = np.random.default_rng(11)
    lines, n = 7, 33
    a = rng.uniform(-1, 0, (lines, n))
    c = rng.uniform(-1, 0, (lines, n))
    b = np.abs(a) + np.abs(c) + rng.uniform(0.1, 2.0, (lines, n))
    d = rng.normal(size=(lines, n))
    a[:, 0] = 0.0
    c[:, -1] = 0.0
    fields = [ti.field(float, (lines, n)) for _ in range(6)]
    for f, v in zip(fields, (a, b, c, d)):
        f.from_numpy(v)
    tridiag.solve_batched(*fields)
    got = fields[5].to_numpy()
    for k in range(lines):
        ab = np.zeros((3, n))
        ab[0, 1:] = c[k, :-1]
        ab[1] = b[k]
        ab[2, :-1] = a[k, 1:]
        ref = solve_banded((1, 1), ab, d[k])
        np.testing.assert_allclose(got[k], ref, rtol=1e3 * fp_tol, atol=1e3 * fp_tol)

    # the blocked solver of the x-line sweeps: [k, line] storage, lines 1, 3, 5 of a
    # block of 4 (the fourth beyond the valid count, left alone), same answers
    tfields = [ti.field(float, (n, lines)) for _ in range(6)]
    for f, v in zip(tfields, (a, b, c, d)):
        f.from_numpy(np.ascontiguousarray(v.T))
    tfields[5].fill(-7.0)
    _blocked(*tfields, 1, 2, 3, n)
    got_t = tfields[5].to_numpy().T
    for k in range(lines):
        if k in (1, 3, 5):
            np.testing.assert_allclose(got_t[k], got[k], rtol=1e-12, atol=1e-12)
        else:
            assert np.all(got_t[k] == -7.0)


@ti.kernel
def _blocked(a: ti.template(), b: ti.template(), c: ti.template(), d: ti.template(),
             cp: ti.template(), dp: ti.template(), line0: ti.i32, stride: ti.i32,
             valid: ti.i32, n: ti.i32):
    for _ in range(1):
        tridiag.thomas_block(a, b, c, d, cp, dp, line0, stride, 4, valid, n)


# -- rheology (Eq. 2-5) ------------------------------------------------------------------------
def test_viscosities_plastic_and_viscous_regimes(arch, fp_tol):
    """A uniform convergence rate: zeta = min(P / (2 Delta), zeta_max h), eta = zeta/e^2,
    with P the passive Mohr-Coulomb strength of Eq. (5) (times two, see the spec)."""
    for rate, cap in ((1e-5, "plastic"), (1e-9, "viscous")):
        cfg = small_case(ice__thickness=0.5)
        m = Model(cfg)
        g = m.grid
        transfer.p2g(g, m.particles, m.law, m.phys)
        xf = np.arange(g.nx + 1) * g.dx
        uu = (-rate * (xf - g.length_x / 2))[:, None] * np.ones(g.ny)[None, :]
        uu[0], uu[-1] = 0.0, 0.0
        g.u.from_numpy(uu)
        g.v.fill(0.0)
        rheology.viscosities(g, m.law, m.phys)
        kp = math.tan(math.pi / 4 + math.radians(46.0) / 2) ** 2
        p_res = kp * (1 - 910.0 / 1010.0) * 910.0 * 9.81 * 0.5 * 0.5
        zeta = g.zeta.to_numpy()[5:15, 3:12]
        np.testing.assert_allclose(g.pressure.to_numpy()[5:15, 3:12], p_res, rtol=1e-3)
        delta = rate * math.sqrt(1 + 1 / 4.0)
        expect = min(p_res / (2 * delta), 1e6 * 0.5)
        np.testing.assert_allclose(zeta, expect, rtol=1e-3)
        np.testing.assert_allclose(g.eta.to_numpy()[5:15, 3:12], expect / 4.0, rtol=1e-3)
        if cap == "viscous":
            assert expect == 1e6 * 0.5


def test_grid_masks_close_the_basin(arch):
    g = Grid(6, 5, 100.0, 100.0)
    um, vm = g.umask.to_numpy(), g.vmask.to_numpy()
    assert um[0].sum() == 0 and um[-1].sum() == 0 and um[1:-1].all()
    assert vm[:, 0].sum() == 0 and vm[:, -1].sum() == 0 and vm[:, 1:-1].all()
    mask = np.ones((6, 5), int)
    mask[2, 2] = 0
    g.set_mask(mask)
    um, vm = g.umask.to_numpy(), g.vmask.to_numpy()
    assert um[2, 2] == 0 and um[3, 2] == 0 and vm[2, 2] == 0 and vm[2, 3] == 0


def test_deformation_rates_of_a_linear_velocity(arch, fp_tol):
    """U = a x + b y, V = c x + d y: divergence a + d and shear sqrt((a - d)^2 + (b + c)^2)
    in every cell whose four corners are off the walls (free slip zeroes e12 on a wall);
    zero in a land cell; the output fields carry them with the total deformation."""
    from taichi_ice.output.fields import grid_snapshot
    a, b, c, d = 2e-6, -1e-6, 3e-6, -5e-7
    m = Model(small_case(ice__thickness=0.5))
    g = m.grid
    xf, yc = np.arange(g.nx + 1) * g.dx, (np.arange(g.ny) + 0.5) * g.dy
    xc, yf = (np.arange(g.nx) + 0.5) * g.dx, np.arange(g.ny + 1) * g.dy
    g.u.from_numpy(a * xf[:, None] + b * yc[None, :])
    g.v.from_numpy(c * xc[:, None] + d * yf[None, :])
    snap = grid_snapshot(m)                                    # (ny, nx)
    inner = (slice(1, -1), slice(1, -1))
    scale = math.hypot(a - d, b + c)
    np.testing.assert_allclose(snap["divergence"][inner], a + d, rtol=0,
                               atol=1e3 * fp_tol * scale)
    np.testing.assert_allclose(snap["shear"][inner], scale, rtol=1e3 * fp_tol)
    np.testing.assert_allclose(snap["total_deformation"],
                               np.hypot(snap["divergence"], snap["shear"]), rtol=1e-12)
    # a wall cell: e12 is the mean of two free corners and two zero ones
    np.testing.assert_allclose(snap["shear"][3, 0], math.hypot(a - d, 0.5 * (b + c)),
                               rtol=1e3 * fp_tol)
    mask = np.ones((g.nx, g.ny), np.int32)
    mask[4, 5] = 0
    g.set_mask(mask)
    snap = grid_snapshot(m)
    assert snap["divergence"][5, 4] == 0.0 and snap["shear"][5, 4] == 0.0


def test_source_positions_are_memoised_and_unchanged(cpu_arch):
    """backend keeps Taichi's per-node source excerpts per position: the same string as
    Taichi's own formatting, and a compile error still points at the line with carets."""
    import ast
    from types import SimpleNamespace

    from taichi.lang.ast.ast_transformer_utils import ASTTransformerContext
    get = ASTTransformerContext.get_pos_info
    assert getattr(get, "_memoised", False)

    class Ctx:                                  # what get_pos_info reads of a context
        file, lineno_offset, indent = "k.py", 10, 4
        src = ["    x = a + b", "    for i in range(3):", "        y = i"]
        func = SimpleNamespace(func=SimpleNamespace(__name__="k"))

    tree = ast.parse("x = a + b\nfor i in range(3):\n    y = i\n")
    for node in (tree.body[0], tree.body[0].value, tree.body[1]):
        mine = get(Ctx(), node)
        assert mine == get.__wrapped__(Ctx(), node) and mine is get(Ctx(), node)
        assert mine.startswith(f'File "k.py", line {node.lineno + 10}, in k:')
    assert "^^^^^" in get(Ctx(), tree.body[0].value)

    @ti.kernel
    def broken() -> ti.f64:
        return undefined_name + 1.0        # noqa: F821

    with pytest.raises(Exception) as err:
        broken()
    assert "undefined_name" in str(err.value) and "^" in str(err.value)
    # the source lookups and the method check: the same answers as Taichi's own
    from taichi.lang import kernel_impl
    for name in ("getsourcefile", "getsourcelines"):
        f = getattr(kernel_impl, name)
        assert f._memoised and f(broken.__wrapped__) == f.__wrapped__(broken.__wrapped__)
    assert kernel_impl._inside_class._memoised

    @ti.data_oriented
    class Holder:
        @ti.kernel
        def three(self) -> ti.i32:
            return 3
    assert Holder().three() == 3
