"""Test fixtures: the Taichi backend is a session parameter.

Kernel tests take the ``arch`` fixture and run once per backend in ``--arch`` or
``TAICHI_ICE_TEST_ARCHS`` (default ``cpu,vulkan``); pytest groups them by backend, re-initialising Taichi between
groups.  Where no Vulkan driver exists the vulkan group is skipped with the reason --
except under CI (``CI`` set), where a missing driver is a failure.
Tests that only need some backend take ``cpu_arch``.
"""
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# Taichi's kernel cache keeps 100 MB by default and then drops a quarter of it (least
# recently used): the suite compiles more than that (every backend, fp and template
# instance), so each run used to evict what the next one needed and compile it again.
# backend.init raises the limit to 1 GiB (backend.CACHE_BYTES); the environment carries
# it to Taichi processes that do not start through taichi_ice.
from taichi_ice import backend  # noqa: E402

os.environ.setdefault("TI_OFFLINE_CACHE_MAX_SIZE_OF_FILES", str(backend.CACHE_BYTES))

# The momentum solve of the tests that are about something else (land masks, output,
# file forcing, transport, guards): 2 Picard iterations, unchecked -- the default before
# issue 16.  The default (jfnk, converged to 1e-3) costs seconds a half-step on the Arctic
# at 25 km, and each new model compiles its Krylov kernels: with it everywhere the suite
# took 12:41 here (warm kernel cache) against CI's 10 minutes.  Its convergence is what
# tests/core/test_solvers.py and tools/validate.py measure; the restart tests, the shipped
# Bohai case and the CLI's own run keep it.
FIXED_SOLVE_TABLE = {"method": "picard", "tolerance": 0.0, "iterations": 2}
FIXED_SOLVE = [f"solver.{k}={v!r}" for k, v in FIXED_SOLVE_TABLE.items()]   # overrides
FIXED_SOLVE_ARGS = [a for s in FIXED_SOLVE for a in ("--set", s)]     # for the CLI

ARCHS = [a for a in os.environ.get("TAICHI_ICE_TEST_ARCHS", "cpu,vulkan").split(",") if a]
_available: dict[str, bool] = {}


def _start(arch: str) -> str:
    if arch not in _available:
        _available[arch] = backend.available(arch)
    if not _available[arch]:
        msg = f"no {arch} driver on this machine (for vulkan: apt-get install mesa-vulkan-drivers libvulkan1)"
        if os.environ.get("CI"):
            pytest.fail(msg + "; CI must run the vulkan tests")
        pytest.skip(msg)
    state = backend.current()
    if state.get("arch") != arch or state.get("fp") != backend.default_fp(arch):
        backend.reset()
        backend.init(arch)
    return arch


def pytest_addoption(parser):
    parser.addoption("--arch", default=None,
                     help="comma-separated backends for the kernel tests (default: "
                          "$TAICHI_ICE_TEST_ARCHS or cpu,vulkan), e.g. --arch cuda")


# The order files start in under pytest-xdist (--dist loadfile --no-loadscope-reorder):
# whole files go to the workers in collection order, two each at first (with three
# workers, worker 1 gets the 1st and 4th, worker 2 the 2nd and 5th, ...), then one more to
# whichever frees up; so the longest files go first and no long file comes last.
SLOW_FILES = ("test_restart.py", "test_kernels.py", "test_bohai.py", "test_model.py",
              "test_cli.py", "test_solvers.py", "test_constituents.py", "test_ridging_more.py",
              "test_arctic.py", "test_ensemble.py", "test_ensemble_loads.py", "test_guards.py",
              "test_model_files.py", "test_bench.py", "test_eulerian.py", "test_cf.py",
              "test_phases.py")
# (default layer, longest first by the durations of a CI run; the slow layer's files
# are short in it)


def pytest_collection_modifyitems(config, items):
    rank = {name: k for k, name in enumerate(SLOW_FILES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(SLOW_FILES)))   # stable


def pytest_generate_tests(metafunc):
    if "arch" in metafunc.fixturenames:
        opt = metafunc.config.getoption("--arch")
        archs = [a for a in opt.split(",") if a] if opt else ARCHS
        metafunc.parametrize("arch", archs, indirect=True, scope="session")


@pytest.fixture(autouse=True, scope="module")
def _fresh_taichi_per_module():
    """Taichi again from scratch at the start of every test file, so the fields a file
    makes get the same ids whatever ran before it in the process.  Taichi's kernel cache
    is keyed by them: without this, a file's kernels were found in the cache only when
    the worker had run the same files before it, which under pytest-xdist depends on
    timing (measured: the cpu free-drift test 26 s alone, 57 s after another test file,
    compiling 160 kernels again; the suite 8 to 15.6 minutes on the same commit)."""
    if backend.current():
        backend.restart()
    yield


@pytest.fixture(scope="session")
def arch(request):
    return _start(request.param)


@pytest.fixture
def cpu_arch():
    return _start("cpu")


@pytest.fixture
def fp_tol(arch):
    """Round-off scale of the backend's default precision."""
    return 1e-12 if backend.default_fp(arch) == "f64" else 2e-6


@pytest.fixture(scope="module")
def cpu_module():
    """``cpu_arch`` for module-scoped fixtures (e.g. one run shared by several tests)."""
    return _start("cpu")


@pytest.fixture(scope="session")
def cf_tables(tmp_path_factory):
    """cfchecker's tables, offline (tests/cfcheck.py)."""
    from cfcheck import offline_tables
    return offline_tables(tmp_path_factory.mktemp("cf_tables"))


@pytest.fixture(params=["ioos", "cfchecker"])
def cf(request):
    """A CF-1.8 checker of NetCDF files (tests/cfcheck.py); a test that takes it runs once
    with each.  The IOOS suite runs wherever pip does; cfchecker needs the system's
    UDUNITS-2 and skips with that reason without it -- except under CI, where both run."""
    from cfcheck import CF, missing
    why = missing(request.param)
    if why:
        if os.environ.get("CI"):
            pytest.fail(why + "; CI must run both CF checkers")
        pytest.skip(why)
    tables = request.getfixturevalue("cf_tables") if request.param == "cfchecker" else None
    return CF(request.param, tables)
