"""The package others depend on (issue 37): one version that the command, the module,
the output files and the changelog agree on; a licence; type hints that mypy checks on
the public API."""
import re
import subprocess
import sys

import pytest

import taichi_ice
from conftest import ROOT
from taichi_ice.config import load_case, tomllib

PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_one_version_everywhere():
    from taichi_ice._version import __version__
    from taichi_ice.output.variables import global_attrs
    assert taichi_ice.__version__ == __version__
    assert re.fullmatch(r"\d+\.\d+\.\d+(\.dev\d+)?", __version__)
    project = PYPROJECT["project"]
    assert "version" not in project and "version" in project["dynamic"]
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {
        "attr": "taichi_ice._version.__version__"}
    r = subprocess.run([sys.executable, "-m", "taichi_ice", "--version"], cwd=ROOT,
                       capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.startswith(f"taichi_ice {__version__}, Taichi ")
    attrs = global_attrs(load_case(ROOT / "cases" / "ridging.toml"))
    assert f"(taichi_ice {__version__}, taichi" in attrs["history"]
    assert attrs["source"].startswith(f"taichi_ice {__version__} ")
    # the changelog's newest section is this version's, without its .dev suffix
    sections = re.findall(r"^## (\d+\.\d+\.\d+)", (ROOT / "CHANGELOG.md").read_text(), re.M)
    assert sections[0] == __version__.split(".dev")[0] and "0.1.0" in sections


def test_licence_and_typing_marker():
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("MIT License") and "the taichi_ice developers" in text
    assert PYPROJECT["project"]["license"] == "MIT"
    assert (ROOT / "taichi_ice" / "py.typed").is_file()


def test_the_public_api_is_typed():
    """Every public function of the API modules annotates its parameters and return (mypy
    checks them in .ci/run, [tool.mypy]); run() takes threads and progress."""
    import inspect
    from taichi_ice.output import result
    for fn in (taichi_ice.run, taichi_ice.resume, taichi_ice.open_run, taichi_ice.load_case,
               taichi_ice.init, result.open_run, result.RunResult.to_datatree):
        sig = inspect.signature(fn)
        assert sig.return_annotation is not inspect.Signature.empty, fn
        for p in sig.parameters.values():
            assert p.name == "self" or p.annotation is not inspect.Parameter.empty, (fn, p)
    assert {"threads", "progress"} <= set(inspect.signature(taichi_ice.run).parameters)
    assert set(PYPROJECT["tool"]["mypy"]["files"]) >= {"taichi_ice/__init__.py",
                                                       "taichi_ice/output/result.py"}


@pytest.mark.slow
def test_mypy_is_clean_on_the_public_api():
    pytest.importorskip("mypy")
    r = subprocess.run([sys.executable, "-m", "mypy"], cwd=ROOT, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
