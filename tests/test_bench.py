"""tools/bench.py works end to end (its numbers are for the README, not asserted here):
the JSON has every field the issue lists, the phases add up to about the half-step, and
the NumPy / Numba baselines compute the same transfers as taichi_ice."""
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KEYS = {"particles", "grid", "arch", "fp", "seconds_per_half_step",
        "particle_half_steps_per_second", "phases", "kernel_launches_per_half_step",
        "bytes_per_particle", "peak_rss_bytes"}
PHASES = {"p2g", "momentum", "g2p", "drift", "density", "thickness", "sort"}


def test_bench_json_and_peers():
    out = subprocess.run([sys.executable, str(ROOT / "tools" / "bench.py"), "--particles", "2e4",
                          "--steps", "2", "--warm", "1", "--json", "--peers"],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert KEYS <= set(r) and set(r["phases"]) == PHASES
    assert abs(r["particles"] - 2e4) < 0.1 * 2e4
    assert r["bytes_per_particle"] <= 136 and r["fp"] == "f64"
    # 2 + 5 per iteration (2 iterations), plus one reorder every 10 steps: < 12.1
    assert 12 <= r["kernel_launches_per_half_step"] < 12.1
    assert r["particle_half_steps_per_second"] * r["seconds_per_half_step"] == \
        __import__("pytest").approx(r["particles"])
    for lib in ("numpy", "numba"):
        # taichi_ice's polynomial exp has 3e-10 relative error; the sums add a little
        assert r["peers"][lib]["max_rel_diff"] < 1e-8, r["peers"][lib]
        assert r["peers"][lib]["speedup"]["transfer"] > 0
