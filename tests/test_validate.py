"""`tools/validate.py --quick`: every benchmark case, particles against the Eulerian
baselines, with the figures of merit inside their bounds (the tool exits 1 otherwise).
The cpu-vs-vulkan part is left to test_cli.py's comparison (lavapipe compiles for a
minute); the full report, vulkan included, is validation/report.md."""
import json
import subprocess
import sys

import pytest

from conftest import ROOT


@pytest.mark.slow
def test_quick_validation_within_bounds(tmp_path):
    # 2400 s: the solver box and Test 1 with three solvers (issue 16) took --quick from
    # about 2 minutes to more than 20 here (measured beside another run)
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "validate.py"), "--quick",
                           "--no-vulkan", "--out", str(tmp_path)],
                          capture_output=True, text=True, cwd=tmp_path, timeout=2400)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    res = json.loads((tmp_path / "results.json").read_text())
    # the paper's claim, as the issue states it: the particles keep the edge within 2
    # cells where first-order upwind smears it over many
    assert res["slotted_cylinder.particles_midpoint.edge_cells"] <= 2.0
    assert res["patch_kinematic.particles.edge_change_cells"] <= 0.3    # no diffusion
    assert res["slotted_cylinder.upwind.edge_cells"] > 4 * res[
        "slotted_cylinder.particles_midpoint.edge_cells"]
    report = (tmp_path / "report.md").read_text()
    for figure in ("slotted_cylinder.png", "patch_drift_width.png", "box_hunke2001.png"):
        assert f"({figure})" in report and (tmp_path / figure).is_file()
