"""The SPH pictures of particle fields (taichi_ice.viz.sph): each particle spread with its own
Gaussian kernel and smoothing length, normalised; checked numerically on the image arrays."""
import math
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest
from scipy.special import erfinv

from taichi_ice import backend

ROOT = Path(__file__).resolve().parents[2]
RHO_I = 900.0
WATER = np.array([0.85, 0.85, 0.85]) * 255


def sheet(x0, x1, y0, y1, sx, sy, h=0.4, n=1.0, l=None):
    """Particles on a lattice of spacing (sx, sy) filling [x0, x1] x [y0, y1]: each
    stands for sx * sy; smoothing length ``l`` (default: that of Eq. 18 bounded below by
    l0 = the uncompressed spacing, i.e. max(sx, sy))."""
    xs = np.arange(x0 + sx / 2, x1, sx)
    ys = np.arange(y0 + sy / 2, y1, sy)
    x, y = (a.ravel() for a in np.meshgrid(xs, ys, indexing="ij"))
    dens = np.full(x.size, RHO_I * h * n)
    return dict(x=x, y=y, mass=dens * sx * sy, density=dens,
                ice_thickness=np.full(x.size, h), concentration=np.full(x.size, n),
                smoothing_length=np.full(x.size, l if l is not None else max(sx, sy)))


def sums(p, lx, ly, w, h, use_taichi=False):
    from taichi_ice.viz.sph import particle_sums
    return particle_sums(p, lx, ly, w, h, {"thickness": p["concentration"] * p["ice_thickness"]},
                         use_taichi=use_taichi)


def tol(arch):
    return 1e-9 if backend.default_fp(arch) == "f64" else 2e-4


def test_taichi_splat_matches_numpy(arch):
    """The Taichi kernel (on each backend) and the numpy sum give the same arrays, for
    random particles of random sizes, some near the walls (mirrored) and some left out."""
    from taichi_ice.viz.sph import SPHRaster, sph_sums_numpy
    rng = np.random.default_rng(3)
    n, lx, ly = 2000, 5000.0, 3000.0
    x, y = rng.uniform(0, lx, n), rng.uniform(0, ly, n)
    x[:5] = [-1.0, np.nan, lx + 1, 10.0, lx - 10.0]
    area, l = rng.uniform(1e3, 4e4, n), rng.uniform(30.0, 300.0, n)
    f = rng.uniform(0.0, 2.0, n)
    ref = sph_sums_numpy(x, y, area, l, {"f": f}, lx, ly, 70, 40)
    r = SPHRaster(lx, ly, 70, 40, ("f",), chunk=700)            # 3 chunks, the last partial
    r.add(x, y, area, l, f=f)
    got = r.result()
    scale = float(np.max(ref["coverage"]))
    np.testing.assert_allclose(got["coverage"], ref["coverage"], atol=tol(arch) * scale)
    ok = ref["coverage"] > 1e-3 * scale
    np.testing.assert_allclose(got["f"][ok], ref["f"][ok], rtol=tol(arch) * 10)
    # the area is conserved: sum over pixels of C * pixel area = the particles' areas
    valid = np.isfinite(x) & (x >= 0) & (x <= lx)
    assert abs(got["coverage"].sum() * (lx / 70) * (ly / 40) / area[valid].sum() - 1) < 5e-3


@pytest.mark.parametrize("size", [(100, 100), (257, 131)])
def test_uniform_sheet_renders_uniform(size):
    """A sheet filling the basin renders coverage 1 to 1 % everywhere, up to the walls (the
    kernels are mirrored there), and its thickness exactly uniform, at any pixel grid."""
    p = sheet(0.0, 4000.0, 0.0, 3000.0, 50.0, 50.0, h=0.37)
    a = sums(p, 4000.0, 3000.0, *size)
    np.testing.assert_allclose(a["coverage"], 1.0, atol=0.01)
    np.testing.assert_allclose(a["thickness"], 0.37, rtol=1e-12)


@pytest.mark.parametrize("l_factor", [1.0, 1 / math.sqrt(3)])
def test_sheet_compressed_3_to_1_has_no_open_water(tmp_path, cpu_arch, l_factor):
    """A uniform sheet compressed 3:1 along x (x spacing 1/3 of y's: the ridging case's
    particles), drawn by particle_pictures at 1000 px: every pixel inside the ice is ice
    coloured (no grey stripes of open water between the particle rows), its thickness
    uniform to 1 %.  l = l0 (the model's default bound) and l = l0 / sqrt(3) (Eq. 18
    unbounded)."""
    from taichi_ice.config import load_case
    from taichi_ice.viz.render import particle_pictures, sph_arrays
    cfg = load_case(ROOT / "cases" / "ridging.toml", check_files=False)
    lx = cfg["domain"]["length_x"]
    s = 400.0                                                    # y spacing, l0
    p = sheet(0.5 * lx, lx, 0.0, lx, s / 3, s, h=0.6, l=s * l_factor)
    particle_pictures(p, cfg, tmp_path)
    img = mpimg.imread(tmp_path / "particles_thickness.png")[..., :3] * 255
    assert img.shape[:2] == (1000, 1000)
    inside = img[:, 500 + 2 * 25:]                              # 2 l (50 px) off the edge
    dist = np.linalg.norm(inside - WATER, axis=2)
    ice_colour = img[500, 900]
    assert np.linalg.norm(ice_colour - WATER) > 100
    assert np.all(np.linalg.norm(inside - ice_colour, axis=2) < 0.02 * 255 * math.sqrt(3))
    assert dist.min() > 100
    a = sph_arrays(p, cfg, 500, 500)                           # (the Taichi splat)
    c = a["coverage"][:, 275:]
    assert c.min() > 0.9 and c.max() < 1.1
    np.testing.assert_allclose(a["thickness"][:, 275:], 0.6, rtol=0.01)
    outside = img[:, :500 - 3 * 25]                              # open water, west
    np.testing.assert_allclose(outside.reshape(-1, 3), np.broadcast_to(WATER, (
        outside.size // 3, 3)), atol=1.0)


def ridge_state(cfg, s):
    """The ridging case's steady state (Eq. 21) as particles: columns of the initial
    spacing ``s`` in y, placed along x so that each holds t0 * s of ice per metre of y
    (x spacing t0 s / t(x): up to ~5:1 compressed at the wall), M = rho t(x), and the
    smoothing length of Eq. (18) bounded as the model bounds it."""
    from taichi_ice.core.analytic import ridge_profile
    lx = cfg["domain"]["length_x"]
    t0 = cfg["ice"]["thickness"] * cfg["ice"]["concentration"]
    xf = np.linspace(0.0, lx, 200001)
    prof, edge = ridge_profile(cfg, xf)
    vol = np.concatenate([[0.0], np.cumsum(0.5 * (prof[1:] + prof[:-1]) * np.diff(xf))])
    ncol = int(vol[-1] / (t0 * s))
    xc = np.interp((np.arange(ncol) + 0.5) * t0 * s, vol, xf)
    tc = np.interp(xc, xf, prof)
    ys = np.arange(s / 2, cfg["domain"]["length_y"], s)
    X, Y = np.meshgrid(xc, ys, indexing="ij")
    T = np.broadcast_to(tc[:, None], X.shape)
    pa = cfg["particles"]
    l = np.clip(s * np.sqrt(t0 / T), pa["smoothing_min"] * s, pa["smoothing_max"] * s)
    dens = RHO_I * T
    return dict(x=X.ravel(), y=Y.ravel(), mass=np.full(X.size, RHO_I * t0 * s * s),
                density=dens.ravel(), ice_thickness=T.ravel(), concentration=np.ones(X.size),
                smoothing_length=l.ravel()), edge, xc


def test_ridging_state_has_no_open_water(tmp_path, cpu_arch):
    """The ridging case's steady ridge, drawn by particle_pictures: no pixel east of the
    ice edge reads open water, and the width-averaged picture thickness follows Eq. (21)
    to 2 % away from the edge."""
    from taichi_ice.config import load_case
    from taichi_ice.core.analytic import ridge_profile
    from taichi_ice.viz.render import particle_pictures, sph_arrays
    cfg = load_case(ROOT / "cases" / "ridging.toml", check_files=False)
    s = cfg["grid"]["dx"] / cfg["particles"]["per_cell"]
    p, edge, xc = ridge_state(cfg, s)
    assert np.min(np.diff(xc)) < s / 4                            # compressed > 4:1
    particle_pictures(p, cfg, tmp_path)
    img = mpimg.imread(tmp_path / "particles_thickness.png")[..., :3] * 255
    lx = cfg["domain"]["length_x"]
    px = lx / img.shape[1]
    first = int(math.ceil((xc[0] + 3 * s) / px))
    inside = img[:, first:]
    assert np.linalg.norm(inside - WATER, axis=2).min() > 60
    a = sph_arrays(p, cfg, 500, 500, use_taichi=True)
    cols = slice(int((xc[0] + 3 * s) / (lx / 500)), 500)
    assert a["coverage"][:, cols].min() > 0.95
    xpix = (np.arange(500) + 0.5) * lx / 500
    want, _ = ridge_profile(cfg, xpix[cols])
    np.testing.assert_allclose(a["thickness"][:, cols].mean(axis=0), want, rtol=0.02)


def edge_width(profile, r):
    """Distance between where a falling profile crosses 0.9 and 0.1."""
    def cross(v):
        k = np.flatnonzero((profile[:-1] >= v) & (profile[1:] < v))[0]
        return r[k] + (profile[k] - v) / (profile[k] - profile[k + 1]) * (r[k + 1] - r[k])
    return cross(0.1) - cross(0.9)


@pytest.mark.parametrize("spacing,l", [(25.0, 25.0), (25.0, 50.0), (12.5, 25.0)])
def test_circle_edge_width_is_set_by_smoothing_length(spacing, l):
    """A circular patch renders a circle: its coverage falls across the rim as the
    Gaussian's edge 0.5 erfc(d / l_eff), so its 90-10 % width is 2 erfinv(0.8) l_eff
    (1.81 l_eff), the same in metres at 200 and 600 px, and doubles with l."""
    lx = 2000.0
    p = sheet(0.0, lx, 0.0, lx, spacing, spacing, l=l)
    r_p = np.hypot(p["x"] - 1000.0, p["y"] - 1000.0)
    p = {k: v[r_p < 600.0] for k, v in p.items()}
    from taichi_ice.viz.sph import effective_length
    widths = []
    for n in (200, 600):
        a = sums(p, lx, lx, n, n)
        c = (np.arange(n) + 0.5) * lx / n
        X, Y = np.meshgrid(c, c[::-1])
        R = np.hypot(X - 1000.0, Y - 1000.0)
        cov = a["coverage"]
        bins = np.arange(400.0, 800.0, lx / n)
        k = np.digitize(R.ravel(), bins)
        prof = np.array([cov.ravel()[k == b].mean() for b in range(1, len(bins))])
        rb = 0.5 * (bins[1:] + bins[:-1])
        # round: along 24 rays the coverage crosses 1/2 at 600 m, to the lattice's
        # staircase (the particles inside 600 m)
        rr = np.arange(400.0, 800.0, 1.0)
        for th in np.linspace(0.0, 2 * math.pi, 24, endpoint=False):
            i = ((1000.0 + rr * math.cos(th)) / (lx / n)).astype(int)
            j = n - 1 - ((1000.0 + rr * math.sin(th)) / (lx / n)).astype(int)
            ray = cov[j, i]
            assert abs(rr[np.flatnonzero(ray < 0.5)[0]] - 600.0) < spacing + lx / n
        w = edge_width(prof, rb)
        le = float(effective_length(l, lx / n, lx / n))
        assert w == pytest.approx(2 * erfinv(0.8) * le, rel=0.08)
        widths.append(w)
    assert widths[0] == pytest.approx(widths[1], rel=0.08)       # not the pixel grid
