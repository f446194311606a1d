"""tools/bench.py works end to end (its numbers are for the README, not asserted here):
the JSON has every field the issue lists, the phases add up to about the half-step, and
the NumPy / Numba baselines compute the same transfers as taichi_ice."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
KEYS = {"particles", "grid", "arch", "fp", "seconds_per_half_step",
        "particle_half_steps_per_second", "phases", "kernel_launches_per_half_step",
        "bytes_per_particle", "peak_rss_bytes"}
PHASES = {"p2g", "momentum", "g2p", "drift", "density", "thickness", "sort"}


def test_bench_json_and_peers():
    out = subprocess.run([sys.executable, str(ROOT / "tools" / "bench.py"), "--particles", "2e4",
                          "--steps", "2", "--warm", "1", "--json", "--peers",
                          "--method", "picard"],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert KEYS <= set(r) and set(r["phases"]) == PHASES
    assert abs(r["particles"] - 2e4) < 0.1 * 2e4
    assert r["bytes_per_particle"] <= 136 and r["fp"] == "f64"
    # P2G, G2P, the first residual and the rigid-start test (the ice moves after the
    # warm-up step: no free-drift start), then 4 sweeps + 1 residual per iteration, plus
    # one reorder every 10 steps
    its = r["solver"]["iterations_per_half_step"]
    assert 1 <= its <= 2 and r["solver"]["method"] == "picard"
    assert 4 + 5 * its <= r["kernel_launches_per_half_step"] < 4 + 5 * its + 0.1
    assert r["particle_half_steps_per_second"] * r["seconds_per_half_step"] == \
        pytest.approx(r["particles"])
    for lib in ("numpy", "numba"):
        # taichi_ice's polynomial exp has 3e-10 relative error; the sums add a little
        assert r["peers"][lib]["max_rel_diff"] < 1e-8, r["peers"][lib]
        assert r["peers"][lib]["speedup"]["transfer"] > 0


@pytest.mark.slow       # a minute of wall time by design: CI's 10 minutes
def test_gpu_check_keeps_its_budget_and_writes_as_it_goes(tmp_path):
    """tools/gpu_check.sh, tried on the cpu with a 60 s budget: it ends within the budget
    (plus the kill grace); the benchmark comes first and leaves its row in the file, with
    numbers, or, where compiling took the bench's whole share (a cold kernel cache on a
    loaded machine), a row that says the bench stopped it; the kernel tests, which need
    minutes, get the rest of the time and say they were cut; the steps after them say
    they were not run."""
    import os
    import time
    out = tmp_path / "gpu_check.txt"
    env = dict(os.environ, GPU_CHECK_ARCH="cpu", GPU_CHECK_SIZES="1e4", GPU_CHECK_BUDGET="60")
    t0 = time.monotonic()
    proc = subprocess.run(["bash", str(ROOT / "tools" / "gpu_check.sh"), str(out)], env=env,
                          capture_output=True, text=True, timeout=120)
    wall = time.monotonic() - t0
    assert proc.returncode == 0, proc.stderr
    assert wall < 60 + 15, wall
    text = out.read_text()
    bench = text.index("## benchmark, cpu f32")
    tests = text.index("## kernel tests on cpu")
    assert bench < tests
    rows = [line for line in text.splitlines() if line.startswith("| 1e+04 |")]
    assert len(rows) == 1, text
    assert "cpu/f32" in rows[0] or "| stopped at the " in rows[0], text
    # the bench ended by itself (its own budget), never by the step's timeout
    assert "(cut at " not in text[bench:tests], text
    assert "(cut at " in text[tests:], text
    assert text.count("(not run: the 60 s budget is spent)") == 3, text
