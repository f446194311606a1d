"""The SPH density of issue 20 against the kernel it replaced (kept verbatim in
tools/density_study.py): the same density and smoothing length, bit for bit on the cpu in
f64 as two kernels on their own (the same terms in the same order; fused into the
transport kernel, LLVM may split the sums differently: ~1e-15), for particles in the
interior and next to the walls (their mirrors); and the study's variants the same to
1e-12."""
import sys
from pathlib import Path

import numpy as np
import taichi as ti

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))


def test_density_equals_the_kernel_it_replaced(arch, fp_tol):
    import bench
    import density_study as ds
    from taichi_ice.core.kernels import sph
    from taichi_ice.core.model import Model
    m = Model(bench.basin(4000, 2, "auto"))
    for _ in range(2):
        m.step()                            # moved particles, smoothing lengths changed
    g, p, phys = m.grid, m.particles, m.phys
    sph.bin_particles(g, p)
    l_in = p.smoothing_length.to_numpy()
    assert np.ptp(l_in) > 0
    ref_d, ref_l = ti.field(float, p.n), ti.field(float, p.n)
    ds.reference(g, p, phys, ref_d, ref_l)
    sph.density(g, p, phys)
    d, rd = p.density.to_numpy(), ref_d.to_numpy()
    tol = max(fp_tol, 1e-12)
    if arch == "cpu":
        np.testing.assert_array_equal(d, rd)
        np.testing.assert_array_equal(p.smoothing_length.to_numpy(), ref_l.to_numpy())
    np.testing.assert_allclose(d, rd, rtol=tol)
    np.testing.assert_allclose(p.smoothing_length.to_numpy(), ref_l.to_numpy(), rtol=tol)
    x = p.x.to_numpy()
    wall = x < 3 * l_in                     # particles whose mirrors count
    assert wall.sum() > 50
    # the walls' mirrors matter: without them the density there would be ~half
    assert np.median(rd[wall]) > 0.8 * np.median(rd[~wall])
    p.smoothing_length.from_numpy(l_in)
    names = ["square+compact", "square+interior", "select"]
    if arch == "cpu":                       # the unclamped exp is written for f64
        names += ["square+compact+small+interior", "square+all+small"]
    for name in names:
        out_d, out_l = ti.field(float, p.n), ti.field(float, p.n)
        ds.variant(g, p, phys, out_d, out_l, *ds.VARIANTS[name])
        np.testing.assert_allclose(out_d.to_numpy(), rd, rtol=tol, err_msg=name)
        np.testing.assert_allclose(out_l.to_numpy(), ref_l.to_numpy(), rtol=tol, err_msg=name)
