"""Landfast ice (issue 21, part 3): the seabed stress of grounded ridges (Lemieux et al.
2015, CICE's LKD), the tensile strength of Konig Beatty & Holland (2010), basin
bathymetry.  References worked here in numpy, independently of the kernels."""
import math

import numpy as np
import pytest
import xarray as xr

from taichi_ice import backend
from taichi_ice.config import ConfigError, load_case
from taichi_ice.core.analytic import free_drift
from taichi_ice.domain.base import make_domain

# the shoal basin: 16 x 4 cells of 1 km, 1.5 m of water west of the grounding line at
# x = 6 km, 40 m (beyond seabed_max_depth) east of it; compact 0.25 m ice west of 12 km
LX, LY, DX, XG, X_ICE = 16000.0, 4000.0, 1000.0, 6000.0, 12000.0
H_SHOAL, H_DEEP, THICK = 1.5, 40.0, 0.25
K1, K2, ALPHA, U0, MAX_DEPTH = 7.5, 15.0, 20.0, 5e-5, 30.0     # CICE's defaults


def stress_factor(h, n, hw):
    """Lemieux et al. (2015), Eq. 11-12, as CICE's LKD codes it."""
    h, n, hw = np.broadcast_arrays(*(np.asarray(a, float) for a in (h, n, hw)))
    tb = K2 * np.maximum(0.0, h - n * hw / K1) * np.exp(-ALPHA * (1.0 - n))
    return np.where(hw < MAX_DEPTH, tb, 0.0)


def _axes():
    return (np.arange(LX / DX) + 0.5) * DX, (np.arange(LY / DX) + 0.5) * DX


def write_shoal(tmp_path, depth=None):
    """The bathymetry and initial ice of the shoal basin, on (y, x) in metres."""
    x, y = _axes()
    if depth is None:
        depth = np.where(x < XG, H_SHOAL, H_DEEP)[None, :] * np.ones((len(y), 1))
    coords = {"x": ("x", x, {"units": "m"}), "y": ("y", y, {"units": "m"})}
    xr.Dataset({"depth": (("y", "x"), depth, {"units": "m"})}, coords=coords).to_netcdf(
        tmp_path / "shoal.nc")
    on = (x < X_ICE)[None, :] * np.ones((len(y), 1))
    xr.Dataset({"thickness": (("y", "x"), THICK * on,
                              {"units": "m", "standard_name": "sea_ice_thickness",
                               "cell_methods": "area: mean where sea_ice"}),
                "concentration": (("y", "x"), on, {"units": "1"})},
               coords=coords).to_netcdf(tmp_path / "ice.nc")
    return tmp_path / "shoal.nc", tmp_path / "ice.nc"


def shoal_case(tmp_path, wind, method="picard", **physics):
    bathy, ice = write_shoal(tmp_path)
    solver = {"method": method, "tolerance": 1e-6}
    if backend.current().get("fp") == "f32":
        # vulkan: 1e-6 of the start's residual is a few ulps of the floe's 0.2 m/s, which
        # f32 misses now and then; 1e-7 m/s is 0.6 % of the creep speed tested
        solver["residual_floor"] = 1e-7
    if method in ("mevp", "aevp"):
        solver.update(tolerance=1e-4, evp_iterations=3000)
    return load_case({
        "domain": {"length_x": LX, "length_y": LY}, "grid": {"dx": DX},
        "time": {"dt": 120.0, "duration": 1200.0},
        "ice": {"file": str(ice)}, "ocean": {"bathymetry": str(bathy)},
        "wind": {"speed": wind, "direction": 270.0},
        "physics": {"seabed_stress": True, "coriolis": 0.0, **physics},
        "solver": solver})


# -- the stress factor, face by face ---------------------------------------------------
def _fold(k, m):
    return -1 - k if k < 0 else (2 * m - 1 - k if k >= m else k)


def face_factors(h, n, depth, r):
    """T_b of the x- and y-faces (numpy, loop by loop): the largest h and N of the face's
    G2P footprint (2r + 2 cells along its normal, 2r + 1 across, folded at the walls) and
    the smaller depth of its two cells."""
    nx, ny = h.shape
    hi, ni = h, n
    tu, tv = np.zeros((nx + 1, ny)), np.zeros((nx, ny + 1))
    for i in range(1, nx):
        for j in range(ny):
            cells = [(_fold(i - r - 1 + a, nx), _fold(j - r + b, ny))
                     for a in range(2 * r + 2) for b in range(2 * r + 1)]
            tu[i, j] = stress_factor(
                max(hi[q] for q in cells), max(ni[q] for q in cells),
                min(depth[i - 1, j], depth[i, j]))
    for i in range(nx):
        for j in range(1, ny):
            cells = [(_fold(i - r + a, nx), _fold(j - r - 1 + b, ny))
                     for a in range(2 * r + 1) for b in range(2 * r + 2)]
            tv[i, j] = stress_factor(
                max(hi[q] for q in cells), max(ni[q] for q in cells),
                min(depth[i, j - 1], depth[i, j]))
    return tu, tv


@pytest.mark.parametrize("r", [0, 1, 2])
def test_seabed_stress_factor_against_its_formula(arch, r):
    """T_b of every face: the formula with the larger h and N of the cells whose
    particles sample the face (its G2P footprint; CICE's grid_neighbor_max takes the two
    cells beside it) and the smaller depth of its two cells (grid_neighbor_min), zero
    where h < h_c, where the water is seabed_max_depth deep or more, and on the walls.
    With a footprint of the two cells (r = 0) the rule is CICE's."""
    from taichi_ice.core.grid import Grid
    from taichi_ice.core.kernels import seabed
    from taichi_ice.core.model import Physics
    phys = Physics(load_case({"physics": {"seabed_stress": True}}))
    assert (phys.seabed_k1, phys.seabed_k2, phys.seabed_alpha, phys.seabed_u0,
            phys.seabed_max_depth) == (K1, K2, ALPHA, U0, MAX_DEPTH)
    rng = np.random.default_rng(21)
    nx, ny = 11, 9
    g = Grid(nx, ny, 1000.0, 1000.0)
    g.rx = g.ry = r
    h = rng.uniform(0.0, 3.0, (nx, ny)) ** 2 / 3.0   # many thin cells, a few thick
    n = rng.uniform(0.7, 1.0, (nx, ny))
    depth = rng.uniform(2.0, 40.0, (nx, ny))
    depth[8:, :] = 30.0                                  # at the threshold: none
    g.thickness.from_numpy(h)
    g.concentration.from_numpy(n)
    g.enable_seabed(depth)
    seabed.factors(g, phys)
    tu, tv = g.seabed_u.to_numpy(), g.seabed_v.to_numpy()
    ref_u, ref_v = face_factors(h, n, depth, r)
    # f32 (vulkan): h - N h_w / k1 cancels near h_c, an ulp of 3 m times k2 = 5e-6 N/m2
    atol = 1e-12 if tu.dtype == np.float64 else 5e-6
    np.testing.assert_allclose(tu, ref_u, rtol=1e-5, atol=atol)
    np.testing.assert_allclose(tv, ref_v, rtol=1e-5, atol=atol)
    assert (tu > 0).sum() > 5 and (tu == 0)[1:-1].sum() > 5     # both kinds of face
    assert tu[[0, nx]].max() == 0.0 and tv[:, [0, ny]].max() == 0.0     # walls
    assert tu[9, :].max() == 0.0 and tv[8:, :].max() == 0.0      # between 30 m cells
    # CICE's two cells: the footprint of r = 0, and less than a wider one's somewhere
    two = stress_factor(np.maximum(h[1:], h[:-1]), np.maximum(n[1:], n[:-1]),
                        np.minimum(depth[1:], depth[:-1]))
    if r == 0:
        np.testing.assert_allclose(tu[1:-1], two, rtol=1e-5, atol=atol)
    else:
        assert (tu[1:-1] > two * (1 + 1e-3) + 1e-9).sum() > 3
    # one point worked by hand: h = 2, N = 0.9, h_w = 5: 15 (2 - 0.6) e^-2 = 2.842 N/m2
    assert abs(stress_factor(2.0, 0.9, 5.0) - 21.0 * math.exp(-2.0)) < 1e-12


# -- the tensile strength, point by point ----------------------------------------------
@pytest.mark.parametrize("kt", [0.0, 0.3])
def test_tensile_yield_curve_of_konig_beatty_and_holland(arch, kt):
    """The stress of plastic flow lies on the ellipse of Konig Beatty & Holland (2010):
    centre -(1 - k_t) P/2 on the pressure axis, half-axes (1 + k_t) P/2 and (1 + k_t)
    P/(2e).  So pure divergence carries the isotropic tension k_t P, pure convergence the
    compression P (whatever k_t), and pure shear sits at the centre with sigma_12 =
    (1 + k_t) P / (2e).  The stresses are the mEVP kernel's sigma(U) (alpha = 1)."""
    from taichi_ice.core.grid import Grid
    from taichi_ice.core.kernels import evp, rheology
    from taichi_ice.core.model import Physics
    import taichi as ti
    cfg = load_case({"physics": {"strength": "hibler", "tensile_factor": kt,
                                 "viscosity_cap": "proportional"}})
    phys = Physics(cfg)
    law = rheology.make_strength(phys)
    nx = ny = 6
    e, P, rate = cfg["physics"]["ellipse_ratio"], 2.0e4, 1e-5
    g = Grid(nx, ny, 1000.0, 1000.0)
    g.s11, g.s22 = ti.field(float, (nx, ny)), ti.field(float, (nx, ny))
    g.s12 = ti.field(float, (nx + 1, ny + 1))
    g.evp_alpha = ti.field(float, (nx, ny))
    g.strength_raw.from_numpy(np.full((nx, ny), P))      # Hibler: the pressure is P
    g.mass.from_numpy(np.full((nx, ny), 455.0))
    xf, yc = np.arange(nx + 1)[:, None] * 1000.0, (np.arange(ny)[None, :] + 0.5) * 1000.0
    xc, yf = (np.arange(nx)[:, None] + 0.5) * 1000.0, np.arange(ny + 1)[None, :] * 1000.0

    @ti.kernel
    def _evp_stress(g: ti.template(), law: ti.template(), phys: ti.template()):
        evp.stress_stage(g, law, phys, 1.0, 1.0, False, 1.0)     # alpha = 1: S = sigma(U)

    def stresses(u, v):
        g.u.from_numpy(np.broadcast_to(u, (nx + 1, ny)).copy())
        g.v.from_numpy(np.broadcast_to(v, (nx, ny + 1)).copy())
        _evp_stress(g, law, phys)
        return g.s11.to_numpy()[2:4, 2:4], g.s22.to_numpy()[2:4, 2:4], g.s12.to_numpy()[3, 3]

    for sign, expect in ((1.0, kt * P), (-1.0, -P)):     # divergence, convergence
        s11, s22, s12 = stresses(sign * rate * xf + 0 * yc, sign * rate * yf + 0 * xc)
        np.testing.assert_allclose(s11, expect, rtol=1e-5, atol=1e-6 * P)
        np.testing.assert_allclose(s22, expect, rtol=1e-5, atol=1e-6 * P)
        assert abs(s12) < 1e-6 * P
    s11, s22, s12 = stresses(2.0 * rate * yc + 0 * xf, 0 * yf + 0 * xc)   # e12 = rate
    np.testing.assert_allclose(s11, -(1.0 - kt) * P / 2.0, rtol=1e-5)
    np.testing.assert_allclose(s22, -(1.0 - kt) * P / 2.0, rtol=1e-5)
    assert abs(s12 - (1.0 + kt) * P / (2.0 * e)) < 1e-5 * P


# -- the shoal basin -------------------------------------------------------------------
def _run(cfg, steps):
    from taichi_ice.core.model import Model
    m = Model(cfg)
    for _ in range(steps):
        m.step()
    return m


def _shoal_speeds(m):
    """(U on the shoal's inner x-faces, x = 1 and 2 km: m/s; T_b there: N/m2; the largest
    |U| on the shoal's faces up to 5 km, 1 km from the grounding line; the mean particle u
    east of the flaw lead, x > 8 km: m/s; the unconverged solves).  (The flaw lead opens
    over the grounding line's G2P footprint, where the last shoal particles see the
    floe's faces; the creep is measured away from it.)"""
    u, tb = m.grid.u.to_numpy(), m.grid.seabed_u.to_numpy()
    p = m.particles.to_numpy()
    deep = p["x"] > XG + 2000.0
    last = round(XG / DX) - 1
    return (u[1:3], tb[1:3], float(np.abs(u[1:last + 1]).max()),
            float(np.mean(p["u"][deep])), int(m.solver_stats["unconverged"]))


def _holds(tmp_path, steps=10):
    """The shoal basin under 10 m/s for ``steps`` steps of 2 min: fast over the shoal, free drift
    beyond; returns the case."""
    cfg = shoal_case(tmp_path, 10.0)
    m = _run(cfg, steps)
    u, tb, fastest, u_deep, unconverged = _shoal_speeds(m)
    assert unconverged == 0
    ph = cfg["physics"]
    tau = ph["rho_air"] * ph["drag_air"] * 10.0 ** 2
    np.testing.assert_allclose(tb, stress_factor(THICK, 1.0, H_SHOAL), rtol=2e-3)
    creep = U0 * tau / (tb - tau)
    assert fastest <= 1e-4                                           # fast
    np.testing.assert_allclose(u, creep, rtol=0.05)
    ue, _ = free_drift(cfg)
    assert abs(u_deep - ue) < 0.05 * ue, (u_deep, ue)                # drifts freely
    return cfg


def test_shoal_holds_under_an_offshore_wind_and_breaks_under_a_stronger_one(cpu_arch,
                                                                             tmp_path):
    """Under a 10 m/s offshore wind (tau_a = 0.19 N/m2) the ice over the 1.5 m shoal
    (h = 0.25 m > h_c = 0.2 m: T_b = 0.75 N/m2) stays fast, creeping at the speed where the
    seabed stress balances the wind, u = u0 tau_a / (T_b - tau_a) = 1.7e-5 m/s, while the
    ice over the deep water drifts as free drift (its internal forces sum to zero over the
    floe: the floe's mean velocity is the drag balance's).  At 30 m/s (tau_a = 1.74
    N/m2 > T_b) the shoal ice breaks free and slides where the drags balance T_b."""
    cfg = _holds(tmp_path)
    ph = cfg["physics"]
    m = _run(shoal_case(tmp_path, 30.0), 5)
    u, tb, _, _, unconverged = _shoal_speeds(m)
    assert unconverged == 0
    tau = ph["rho_air"] * ph["drag_air"] * 30.0 ** 2
    assert tau > tb.max()
    # the drag balance with a Coulomb friction T_b: tau_a(u) = T_b + rho_w C_w u^2
    ka, kw = ph["rho_air"] * ph["drag_air"], ph["rho_water"] * ph["drag_water"]
    slide = [min(r.real for r in np.roots([ka - kw, -2 * ka * 30.0, ka * 900.0 - t])
                 if 0.0 < r.real < 30.0) for t in tb.ravel()]
    assert u.min() > 0.5 * min(slide) and u.max() < free_drift(load_case(
        {"wind": {"speed": 30.0}}))[0]


@pytest.mark.slow
def test_fast_ice_stays_fast_for_half_a_day(cpu_arch, tmp_path):
    """Under 14 m/s (tau_a = 0.38 N/m2, half of T_b) for 12 h: the flaw lead opens at the
    grounding line and the fast ice behind it stays.  With the two cells' h and N of
    CICE's rule in place of the G2P footprint's (kernels/seabed.py) all of the shoal came
    loose within 2 h.  Every row: the faces up to 1 km from the grounding line at most
    1e-4 m/s, the creep speed of the holding test's formula within 10 % at x = 1-2 km."""
    cfg = shoal_case(tmp_path, 14.0)
    m = _run(cfg, 360)
    u = m.grid.u.to_numpy()
    last = round(XG / DX) - 1
    assert np.abs(u[1:last + 1]).max() <= 1e-4
    ph = cfg["physics"]
    tau = ph["rho_air"] * ph["drag_air"] * 14.0 ** 2
    tb = m.grid.seabed_u.to_numpy()[1:3]
    np.testing.assert_allclose(u[1:3], U0 * tau / (tb - tau), rtol=0.1)
    assert int(m.solver_stats["unconverged"]) == 0


@pytest.mark.slow
def test_shoal_holds_on_vulkan(arch, tmp_path):
    """The holding case on every backend (the default layer runs the kernels of the
    stress factor and the yield curve on vulkan; the momentum kernels with the seabed
    term take lavapipe minutes to compile)."""
    _holds(tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("method", ["jfnk", "mevp", "aevp"])
def test_every_solver_holds_the_shoal(cpu_arch, tmp_path, method):
    """The seabed stress is in every method's balance (the rows of picard and of JFNK's
    residual and preconditioner, the mEVP/aEVP velocity update): each holds the shoal at
    the creep speed of the holding test (picard: the test above; 10 to 20 s each)."""
    cfg = shoal_case(tmp_path, 10.0, method)
    m = _run(cfg, 10)
    u, tb, fastest, _, unconverged = _shoal_speeds(m)
    assert unconverged == 0
    ph = cfg["physics"]
    tau = ph["rho_air"] * ph["drag_air"] * 100.0
    assert fastest <= 1e-4
    np.testing.assert_allclose(u, U0 * tau / (tb - tau), rtol=0.1)


# -- the inputs ------------------------------------------------------------------------
def test_basin_bathymetry_is_bilinear_at_the_cell_centres(tmp_path):
    """A sloping shelf, depth = 2 + x / 500 m (linear: bilinear interpolation is exact),
    given on a coarser grid in km, lands on the cell centres exactly."""
    xs = np.linspace(0.0, LX, 9)          # every 2 km, across the whole basin
    ys = np.array([0.0, LY])
    depth = (2.0 + xs / 500.0)[None, :] * np.ones((2, 1))
    coords = {"x": ("x", xs / 1000.0, {"units": "km"}), "y": ("y", ys / 1000.0, {"units": "km"})}
    xr.Dataset({"depth": (("y", "x"), depth, {"units": "m"})}, coords=coords).to_netcdf(
        tmp_path / "shelf.nc")
    cfg = load_case({"domain": {"length_x": LX, "length_y": LY}, "grid": {"dx": DX},
                     "ocean": {"bathymetry": str(tmp_path / "shelf.nc")}})
    got = make_domain(cfg).water_depth((16, 4))
    x, _ = _axes()
    np.testing.assert_allclose(got, (2.0 + x / 500.0)[:, None] * np.ones((1, 4)), rtol=1e-12)
    uniform = load_case({"domain": {"length_x": LX, "length_y": LY}, "grid": {"dx": DX},
                         "ocean": {"depth": 12.0}})
    assert (make_domain(uniform).water_depth((16, 4)) == 12.0).all()


def _bad(tmp_path, ds, name="bad.nc"):
    ds.to_netcdf(tmp_path / name)
    cfg = load_case({"domain": {"length_x": LX, "length_y": LY}, "grid": {"dx": DX},
                     "ocean": {"bathymetry": str(tmp_path / name)}})
    with pytest.raises(ConfigError) as err:
        make_domain(cfg).water_depth((16, 4))
    msg = str(err.value)
    assert "\n" not in msg and "ocean.bathymetry" in msg
    return msg


def test_bad_basin_bathymetry_is_one_line(tmp_path):
    x, y = _axes()
    c = {"x": ("x", x, {"units": "m"}), "y": ("y", y, {"units": "m"})}
    good = np.full((4, 16), 10.0)
    neg = good.copy()
    neg[1, 3] = -2.0
    assert "finite depths > 0" in _bad(tmp_path, xr.Dataset(
        {"depth": (("y", "x"), neg, {"units": "m"})}, coords=c))
    nan = good.copy()
    nan[0, 0] = np.nan
    assert "finite depths > 0" in _bad(tmp_path, xr.Dataset(
        {"depth": (("y", "x"), nan, {"units": "m"})}, coords=c), "nan.nc")
    assert "no depth variable" in _bad(tmp_path, xr.Dataset(
        {"elevation": (("y", "x"), good, {"units": "m"})}, coords=c), "var.nc")
    assert "allowed: (y, x)" in _bad(tmp_path, xr.Dataset(
        {"depth": (("lat", "lon"), good, {"units": "m"})}), "dims.nc")
    assert "has no units attribute" in _bad(tmp_path, xr.Dataset(
        {"depth": (("y", "x"), good, {"units": "m"})},
        coords={"x": x, "y": ("y", y, {"units": "m"})}), "units.nc")
    small = {"x": ("x", x[:8], {"units": "m"}), "y": ("y", y, {"units": "m"})}
    assert "does not cover" in _bad(tmp_path, xr.Dataset(
        {"depth": (("y", "x"), good[:, :8], {"units": "m"})}, coords=small), "small.nc")
    with pytest.raises(ConfigError, match="file not found"):
        load_case({"ocean": {"bathymetry": str(tmp_path / "missing.nc")}})


def test_seabed_stress_needs_a_depth():
    with pytest.raises(ConfigError, match="physics.seabed_stress.*arctic"):
        load_case({"domain": {"kind": "arctic"}, "physics": {"seabed_stress": True}})
    for key, value in (("seabed_k1", 0.0), ("seabed_u0", -1.0), ("tensile_factor", 1.0)):
        with pytest.raises(ConfigError, match=f"physics.{key}"):
            load_case({"physics": {key: value}})
