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


def test_report_and_only_read_the_results_they_keep(tmp_path):
    """--report writes report.md from results.json alone (the solver box's table from
    its figures); --only refuses an unknown step, and a results.json it cannot read, in
    one line with exit 2, before running anything."""
    flat = {"quick": 0, "solver_box.hours": 6.0, "solver_box.shear_localisation": 0.5,
            "solver_box.history_cells": 128, "took.solver_box": 60.0,
            "rerun": "solver_box"}
    for n in (32, 128):
        p = f"solver_box.{n}."
        flat.update({p + "reference.wall_seconds": 10.0, p + "reference.unconverged": 0,
                     p + "reference.shear_half_area": 0.1})
        for name in ("jfnk", "picard", "aevp", "picard,_2_iterations"):
            flat.update({p + name + "." + k: v for k, v in (
                ("error", 0.001), ("wall_seconds", 4.0), ("wall_over_reference", 0.4),
                ("iterations_mean", 12.5), ("unconverged", 0), ("solves", 72))})
    (tmp_path / "results.json").write_text(json.dumps(flat))
    tool = [sys.executable, str(ROOT / "tools" / "validate.py"), "--out", str(tmp_path)]
    r = subprocess.run(tool + ["--report"], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    report = (tmp_path / "report.md").read_text()
    assert "## The momentum solve: the solver box" in report
    assert "| 128^2 | jfnk | 0.10 % | 4.0 | 0.40 | 12.5 | 0 of 72 |" in report
    assert "Re-run last with `--only solver_box`" in report
    assert "## Slotted cylinder" not in report          # nothing it does not hold
    for args, words in ((["--only", "solver_bx"], "unknown step 'solver_bx'"),
                        (["--only", "box", "--quick"], "holds a full run")):
        r = subprocess.run(tool + args, capture_output=True, text=True, cwd=tmp_path)
        assert r.returncode == 2 and words in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    (tmp_path / "results.json").write_text("{trunc")
    r = subprocess.run(tool + ["--only", "box"], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 2 and "cannot read the earlier figures" in r.stderr, r.stderr
    assert (tmp_path / "results.json").read_text() == "{trunc"     # left as it was
