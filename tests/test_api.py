"""The Python API: taichi_ice.run returns a RunResult whose datasets are those of the run's
files, decoded the same way."""
import numpy as np

import taichi_ice


def test_run_api_in_memory(cpu_arch):
    case = {"domain": {"length_x": 4000.0, "length_y": 2000.0},
            "grid": {"dx": 400.0, "dy": 400.0},
            "time": {"dt": 9.0, "duration": 180.0}, "output": {"interval": 90.0},
            "wind": {"speed": 10.0, "direction": 270.0}}
    ds = taichi_ice.run(case, overrides={"ice.thickness": 0.3}, arch="cpu").fields
    assert list(ds["time"].values) == [0.0, 90.0, 180.0]
    assert ds["thickness"].shape == (3, 5, 10)
    assert ds["thickness"].attrs["units"] == "m"
    # the ice volume is conserved: mean thickness integrates to 0.3 m over the basin
    vol = ds["thickness"].sum(("x", "y")).values * 400.0 * 400.0
    np.testing.assert_allclose(vol, 0.3 * 4000.0 * 2000.0, rtol=1e-12)
    assert "configuration" in ds.attrs and "thickness = 0.3" in ds.attrs["configuration"]


def test_import_does_not_initialise_taichi():
    import subprocess
    import sys
    code = ("import taichi_ice, taichi_ice.config, taichi_ice.analytic, sys; "
            "assert 'taichi' not in sys.modules or not "
            "__import__('taichi').lang.impl.get_runtime().prog, 'initialised'")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       cwd=str(__import__("conftest").ROOT))
    assert r.returncode == 0, r.stderr
