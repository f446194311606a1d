"""tools/roofline.py and ``bench.py --roofline`` (issue 20): the SPH pair counts behind the
density's flop count against a brute-force count in NumPy, and the roofline run end to
end (its rates are bytes and flops over the measured times; the limits are positive)."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))


def test_pair_counts_match_a_brute_force_count(cpu_arch):
    import bench
    import roofline
    from taichi_ice.core.kernels import sph
    from taichi_ice.core.model import Model
    m = Model(bench.basin(4000, 2, "auto"))
    for _ in range(2):
        m.step()                            # the particles have moved and l has changed
    g, p = m.grid, m.particles
    cand, within = roofline.pair_counts(m)
    x, y, l = p.x.to_numpy(), p.y.to_numpy(), p.smoothing_length.to_numpy()
    rng = np.random.default_rng(0)
    sample = np.concatenate([rng.choice(p.n, 300, replace=False),
                             np.argsort(x)[:50], np.argsort(y)[-50:]])   # walls' mirrors
    for k in sample:
        rc = sph.CUTOFF * l[k]
        n = 0
        for qx in (x[k], -x[k], 2 * g.length_x - x[k]):
            for qy in (y[k], -y[k], 2 * g.length_y - y[k]):
                if (qx != x[k] and abs(qx - x[k]) >= 2 * rc) or \
                        (qy != y[k] and abs(qy - y[k]) >= 2 * rc):
                    continue                # the mirror is farther than rc from the wall
                n += int(np.sum((qx - x) ** 2 + (qy - y) ** 2 < rc * rc))
        assert within[k] == n, (k, within[k], n)
        assert cand[k] >= within[k]
    # the square box visits 4 / pi as many particles as the disc holds, a few more for
    # the bins it cuts (7 x 7 bins at 2 x 2 particles per cell: 49 against 26.5)
    assert within.sum() < cand.sum() < 2.0 * within.sum()


def test_roofline_json_end_to_end():
    out = subprocess.run([sys.executable, str(ROOT / "tools" / "bench.py"), "--roofline",
                          "--particles", "2e4", "--steps", "2", "--warm", "1", "--json",
                          "--stream-mib", "16", "--method", "picard"],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    r = json.loads(out.stdout.strip().splitlines()[-1])
    lim = r["limits"]
    assert lim["bandwidth_taichi"] > 0 and lim["bandwidth_numpy"] > 0 and lim["flops"] > 0
    phases = {row["phase"]: row for row in r["roofline"]}
    assert set(phases) == {"p2g", "viscosities", "sweeps", "g2p", "drift", "sort",
                           "density", "thickness"}
    n = r["particles"]
    assert phases["density"]["bytes"] == n * 10 * 8            # f64: 10 floats a particle
    pairs = r["sph"]["pairs_per_particle"]
    assert 20 < pairs < 40          # ~pi (3 l)^2 / spacing^2 = 28 in the interior
    for row in phases.values():
        assert row["seconds"] > 0
        assert np.isclose(row["bandwidth"], row["bytes"] / row["seconds"])
        assert np.isclose(row["bandwidth_fraction"], row["bandwidth"] / lim["bandwidth"])
        assert np.isclose(row["flops_fraction"], row["flop_rate"] / lim["flops"])
