"""The particle splat renderer (taichi_ice.viz.splat) on every backend, and `taichi-ice render`."""
from pathlib import Path

import matplotlib
import matplotlib.image as mpimg
import numpy as np
import pytest

from taichi_ice import backend

WATER = np.rint(np.array([0.85, 0.85, 0.85]) * 255)
LAND = np.rint(np.array([0.55, 0.45, 0.33]) * 255)
RHO_I = 900.0
ROOT = Path(__file__).resolve().parents[2]


def colour(value, vmin=0.0, vmax=1.0):
    """The uint8 viridis colour matplotlib gives ``value``."""
    cmap = matplotlib.colormaps["viridis"]
    return np.rint(np.array(cmap((value - vmin) / (vmax - vmin))[:3]) * 255)


def lattice(x0, x1, y0, y1, spacing, h=0.3, n=0.8):
    """Particles on a lattice filling [x0, x1] x [y0, y1], each standing for spacing**2."""
    xs = np.arange(x0 + spacing / 2, x1, spacing)
    ys = np.arange(y0 + spacing / 2, y1, spacing)
    x, y = (a.ravel() for a in np.meshgrid(xs, ys, indexing="ij"))
    dens = np.full(x.size, RHO_I * h * n)          # areal mass density M = rho h N
    return dict(x=x, y=y, mass=dens * spacing ** 2, density=dens,
                ice_thickness=np.full(x.size, h), concentration=np.full(x.size, n))


def add(sp, p):
    sp.add(p["x"], p["y"], p["mass"], p["density"], p["ice_thickness"], p["concentration"])


def rel_tol(arch):
    return 1e-11 if backend.default_fp(arch) == "f64" else 1e-5


def test_image_size_keeps_aspect():
    from taichi_ice.viz.splat import image_size
    assert image_size(20000.0, 10000.0) == (1000, 500)
    assert image_size(3000.0, 6000.0, long_side=400) == (200, 400)


def test_area_is_conserved(arch):
    """Sum over pixels of the accumulated area == sum of m/M: nearest pixels, footprints
    (big particles, some across the domain edges, some capped at 8 px) and chunking."""
    from taichi_ice.viz.splat import Splatter
    rng = np.random.default_rng(1)
    n = 5000
    lx, ly = 6000.0, 4000.0
    side = np.concatenate([rng.uniform(5.0, 40.0, n // 2), rng.uniform(50.0, 900.0, n // 2)])
    dens = rng.uniform(50.0, 900.0, n)
    p = dict(x=rng.uniform(0, lx, n), y=rng.uniform(0, ly, n), mass=dens * side ** 2,
             density=dens, ice_thickness=rng.uniform(0.1, 2.0, n),
             concentration=rng.uniform(0.2, 1.0, n))
    p["x"][:10], p["y"][10:20] = 0.0, ly                        # exactly on the edges
    sp = Splatter(lx, ly, width=96, height=64, chunk=1536)     # 4 chunks, last partial
    add(sp, p)
    area = sp.area()
    assert area.shape == (96, 64)
    want = np.sum(p["mass"] / p["density"])
    assert abs(area.sum() / want - 1.0) < rel_tol(arch)
    sp.clear()
    add(sp, {k: v[:7] for k, v in p.items()})                  # smaller call: buffer reused
    assert abs(sp.area().sum() / np.sum(p["mass"][:7] / p["density"][:7]) - 1) < rel_tol(arch)


def test_outside_and_bad_particles_left_out(arch):
    from taichi_ice.viz.splat import Splatter
    sp = Splatter(1000.0, 1000.0, width=10, height=10)
    sp.add(np.array([500.0, -1.0, 1001.0, np.nan, 500.0, 500.0]),
           np.array([500.0, 500.0, 500.0, 500.0, 500.0, 500.0]),
           np.array([10.0, 10.0, 10.0, 10.0, 0.0, 10.0]),
           np.array([1.0, 1.0, 1.0, 1.0, 1.0, 0.0]), np.ones(6), np.ones(6))
    assert sp.area().sum() == pytest.approx(10.0)


def test_uniform_patch_colour_and_open_water(arch):
    """A uniform patch (4 particles per pixel, nearest): its colour inside, open-water grey
    outside, an edge pixel half covered blends half and half."""
    from taichi_ice.viz.splat import Splatter
    sp = Splatter(4000.0, 4000.0, width=100, height=100)      # 40 m pixels
    add(sp, lattice(1020.0, 3000.0, 1000.0, 3000.0, 20.0, h=0.3, n=0.8))
    rgb, vmin, vmax = sp.rgb("thickness", 0.0, 1.0)
    assert rgb.shape == (100, 100, 3) and rgb.dtype == np.uint8
    rows, cols = slice(100 - 74, 100 - 25), slice(26, 75)      # y 1000..3000, x 1040..3000
    inside = rgb[rows, cols].reshape(-1, 3).astype(float)
    np.testing.assert_allclose(inside, np.broadcast_to(colour(0.24), inside.shape), atol=1)
    for out in (rgb[:20], rgb[80:], rgb[:, :20], rgb[:, 80:]):
        out = out.reshape(-1, 3)
        np.testing.assert_array_equal(out, np.broadcast_to(WATER, out.shape))
    edge = rgb[50, 25].astype(float)                            # x 1000..1040, half ice
    np.testing.assert_allclose(edge, 0.5 * colour(0.24) + 0.5 * WATER, atol=1.5)
    conc, _, hi = sp.rgb("concentration")
    assert hi == 1.0
    np.testing.assert_allclose(conc[50, 50].astype(float), colour(0.8), atol=1)
    _, _, auto = sp.rgb("thickness")                           # default range [0, max]
    assert auto == pytest.approx(0.24, rel=1e-5)


def test_row_zero_is_north(arch):
    from taichi_ice.viz.splat import Splatter
    sp = Splatter(6000.0, 3000.0, width=120, height=60)
    add(sp, lattice(0.0, 6000.0, 1500.0, 3000.0, 25.0))       # north half only
    rgb, _, _ = sp.rgb("concentration")
    ice = np.any(rgb.astype(float) != WATER, axis=2)
    assert ice[:30].all() and not ice[30:].any()


def test_land_gets_land_colour(arch):
    from taichi_ice.viz.splat import Splatter
    land = np.zeros((10, 10))                                  # (nx, ny), 400 m cells
    land[:2, :] = 1                                            # west strip
    land[9, 0] = 1                                             # south-east corner cell
    sp = Splatter(4000.0, 4000.0, width=100, height=100, land_mask=land)
    add(sp, lattice(0.0, 4000.0, 0.0, 4000.0, 20.0))
    rgb = sp.rgb("thickness", 0.0, 1.0)[0].astype(float)
    np.testing.assert_array_equal(rgb[:, :20].reshape(-1, 3), np.broadcast_to(LAND, (2000, 3)))
    np.testing.assert_array_equal(rgb[95, 95], LAND)           # bottom right = south-east
    np.testing.assert_allclose(rgb[5, 95], colour(0.24), atol=1)   # north-east: ice
    np.testing.assert_allclose(rgb[50, 50], colour(0.24), atol=1)


@pytest.mark.parametrize("spacing", [50.0, 47.3])
def test_sparse_particles_leave_no_holes(arch, spacing):
    """Few particles, big image (10 m pixels, particles 4.7-5 px apart): footprints fill
    the patch, every inside pixel fully covered, with the patch's colour."""
    from taichi_ice.viz.splat import Splatter
    sp = Splatter(4000.0, 4000.0, width=400, height=400)
    p = lattice(1003.7, 3000.0, 1000.0, 2996.1, spacing, h=0.55, n=1.0)
    add(sp, p)
    area = sp.area()
    inner = area[110:290, 110:290]
    np.testing.assert_allclose(inner, 100.0, rtol=max(rel_tol(arch), 1e-12) * 10)
    assert abs(area.sum() / np.sum(p["mass"] / p["density"]) - 1) < rel_tol(arch)
    rgb = sp.rgb("thickness", 0.0, 1.0)[0][110:290, 110:290].reshape(-1, 3).astype(float)
    np.testing.assert_allclose(rgb, np.broadcast_to(colour(0.55), rgb.shape), atol=1)


def test_render_command_writes_particle_pictures(tmp_path, cpu_arch, capsys, monkeypatch):
    pytest.importorskip("netCDF4")      # (tools/gpu_check.sh runs this file without it)
    from taichi_ice.driver.cli import main
    monkeypatch.chdir(ROOT)
    out = tmp_path / "run"
    code = main(["run", "cases/ridging.toml", "--out", str(out), "--set", "domain.length_x=4000",
                 "--set", "domain.length_y=4000", "--set", "time.duration=90",
                 "--set", "output.interval=90"])
    assert code == 0
    for f in out.glob("particles_*.png"):
        f.unlink()
    capsys.readouterr()
    assert main(["render", str(out)]) == 0
    printed = capsys.readouterr().out.split()
    png = out / "particles_thickness.png"
    assert str(png) in printed and str(out / "particles_concentration.png") in printed
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = mpimg.imread(png)
    assert img.shape[:2] == (1000, 1000)
    assert (out / "particles_thickness_figure.png").is_file()
    # an unreadable particles.nc: one line, exit 2
    (out / "particles.nc").write_bytes(b"not a netcdf file")
    assert main(["render", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "particles.nc" in err[0] and "Traceback" not in err[0]
