"""The API reference (tools/api_docs.py, pdoc) builds offline from the docstrings without
a warning, and holds the public API: run's parameters, RunResult, the shipped cases."""
import subprocess
import sys

import pytest

from conftest import ROOT

pytestmark = pytest.mark.slow


def test_the_api_reference_builds_without_warnings(tmp_path):
    pytest.importorskip("pdoc")
    r = subprocess.run([sys.executable, str(ROOT / "tools" / "api_docs.py"), "--out",
                        str(tmp_path / "api")], cwd=ROOT, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0 and "warning" not in r.stderr.lower(), r.stderr
    main = (tmp_path / "api" / "taichi_ice.html").read_text()
    for text in ('id="run"', "threads", "progress", "open_run", "Parameters"):
        assert text in main, text
    result = (tmp_path / "api" / "taichi_ice" / "output" / "result.html").read_text()
    assert "RunResult" in result and "to_datatree" in result
    assert (tmp_path / "api" / "taichi_ice" / "cases_data.html").is_file()
