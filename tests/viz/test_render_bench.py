"""tools/render_bench.py: the SPH picture of a uniform sheet on each backend (small: the
1e6-particle, 2000 x 2000 px timing is in the README), coverage uniform to 1 %."""
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))


def test_render_bench_runs_on_each_backend(arch):
    import render_bench
    r = render_bench.bench(2e4, 160)
    assert r["arch"] == arch and r["particles"] == 141 ** 2
    assert r["rgb_shape"] == [160, 160, 3]
    assert r["coverage_max_deviation"] < 0.01
    assert r["splat_s"] > 0 and r["total_s"] >= r["splat_s"]
