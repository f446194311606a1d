"""The Python API: taichi_ice.run returns a RunResult whose datasets are those of the run's
files, decoded the same way."""
import numpy as np
import pytest

import taichi_ice
import taichi_ice.config


def test_run_api_in_memory(cpu_arch, capsys):
    """...with a progress bar (tqdm.auto: text here, a widget in a notebook) of its 20
    steps (it leaves no line behind when done)."""
    case = {"domain": {"length_x": 4000.0, "length_y": 2000.0},
            "grid": {"dx": 400.0, "dy": 400.0},
            "time": {"dt": 9.0, "duration": 180.0}, "output": {"interval": 90.0},
            "wind": {"speed": 10.0, "direction": 270.0}}
    capsys.readouterr()
    res = taichi_ice.run(case, overrides={"ice.thickness": 0.3}, arch="cpu", progress=True)
    ds = res.fields
    bar = capsys.readouterr().err
    assert "0/20 [" in bar and "1/20 [" in bar and "step/s" in bar
    # summary.json's grid in the files' order of dimensions, and says so
    assert res.summary["grid_dims"] == ["y", "x"] and res.summary["grid"] == [5, 10]
    assert res.summary["cell_size"] == [400.0, 400.0]
    assert list(ds["time"].values) == [0.0, 90.0, 180.0]
    assert ds["thickness"].shape == (3, 5, 10)
    assert ds["thickness"].attrs["units"] == "m"
    # the ice volume is conserved: mean thickness integrates to 0.3 m over the basin
    vol = ds["thickness"].sum(("x", "y")).values * 400.0 * 400.0
    np.testing.assert_allclose(vol, 0.3 * 4000.0 * 2000.0, rtol=1e-12)
    assert "configuration" in ds.attrs and "thickness = 0.3" in ds.attrs["configuration"]


def test_run_threads_refuses_a_backend_already_running_another_count(cpu_arch):
    """threads= initialises the backend when this process has none; the fixture's backend
    runs with all the cores, so another count is one line, before anything is built."""
    from taichi_ice.backend import BackendError, current
    have = current()["threads"]
    with pytest.raises(BackendError) as exc:
        taichi_ice.run("ridging", threads=(have or 0) + 3)
    assert "\n" not in str(exc.value) and "already runs with" in str(exc.value)
    with pytest.raises(BackendError, match="allowed: an integer >= 1"):
        taichi_ice.run("ridging", threads=0)


def test_run_threads_initialises_a_fresh_process(tmp_path):
    import subprocess
    import sys
    # (the simulation itself stood in for: what is tested is the backend it finds)
    code = ("import taichi_ice, taichi_ice.driver.simulation as s; "
            "from taichi_ice import backend; "
            "s.Simulation = lambda cfg, out, progress: type('S', (), {'run': lambda self: "
            "backend.current()})(); "
            "print(taichi_ice.run('ridging', threads=1)['threads'])")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[-1] == "1"


def test_import_does_not_initialise_taichi():
    import subprocess
    import sys
    code = ("import taichi_ice, taichi_ice.config, taichi_ice.core.analytic, sys; "
            "assert 'taichi' not in sys.modules or not "
            "__import__('taichi').lang.impl.get_runtime().prog, 'initialised'")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       cwd=str(__import__("conftest").ROOT))
    assert r.returncode == 0, r.stderr


def _inputs():
    """A gridded wind (three records, linear in x, y and t) and an initial ice file on a
    basin of 40 km x 30 km, as xarray Datasets."""
    import xarray as xr
    x, y, t = np.linspace(0.0, 40e3, 6), np.linspace(0.0, 30e3, 5), np.array([0.0, 1800.0,
                                                                               3600.0])
    T, Y, X = np.meshgrid(t, y, x, indexing="ij")
    wind = xr.Dataset({"u": (("time", "y", "x"), 8.0 + 1e-4 * X - 2e-3 * T / 60.0,
                             {"units": "m s-1"}),
                       "v": (("time", "y", "x"), -3.0 + 5e-5 * Y, {"units": "m s-1"})},
                      coords={"time": ("time", t, {"units": "seconds"}),
                              "x": ("x", x, {"units": "m"}), "y": ("y", y, {"units": "m"})})
    Y2, X2 = np.meshgrid(y, x, indexing="ij")
    ice = xr.Dataset({"sit": (("y", "x"), 30.0 + 2e-4 * X2, {"units": "cm"}),
                      "sic": (("y", "x"), 0.6 + 1e-5 * Y2, {"units": "1"})},
                     coords={"x": ("x", x, {"units": "m"}), "y": ("y", y, {"units": "m"})})
    return wind, ice


INPUT_CASE = {"domain": {"length_x": 40e3, "length_y": 30e3}, "grid": {"dx": 2000.0},
              "time": {"dt": 120.0, "duration": 1200.0},
              "output": {"interval": 600.0, "pictures": False, "particle_interval": 600.0,
                         "series": "P@20000,15000"}}


def test_in_memory_inputs_give_the_files_result(cpu_arch, tmp_path):
    """wind.file and ice.file as Datasets give the same run as the same data in files, in
    memory and into a run directory (which keeps them in inputs/, for --resume)."""
    import xarray as xr
    wind, ice = _inputs()
    wind.to_netcdf(tmp_path / "wind.nc")
    ice.to_netcdf(tmp_path / "ice.nc")
    files = taichi_ice.run(INPUT_CASE, {"wind.file": str(tmp_path / "wind.nc"),
                                        "ice.file": str(tmp_path / "ice.nc")}, arch="cpu")
    mem = taichi_ice.run(INPUT_CASE, arch="cpu", inputs={"wind.file": wind, "ice.file": ice})
    disk = taichi_ice.run(INPUT_CASE, arch="cpu", out=tmp_path / "run",
                          inputs={"wind.file": wind, "ice.file": ice})
    assert (tmp_path / "run" / "inputs" / "wind_file.nc").is_file()
    for res in (mem, disk):
        for name in ("fields", "tracks", "particles"):
            xr.testing.assert_identical(getattr(files, name).drop_attrs(deep=False),
                                        getattr(res, name).drop_attrs(deep=False))
    # the wind is not uniform: the ice moved, and not as one block
    u = files.fields["u"].isel(time=-1).values
    assert np.nanstd(u[u != 0]) > 1e-4
    assert files.fields["concentration"].isel(time=0).max() < 0.95   # from ice.file
    with pytest.raises(taichi_ice.config.ConfigError, match="inputs: key 'tide.file'"):
        taichi_ice.run(INPUT_CASE, arch="cpu", inputs={"tide.file": wind})


def test_result_times_are_decoded_as_the_files_are(cpu_arch, tmp_path):
    """With a calendar, run(out=None) gives dates, the same as xr.open_dataset of the
    run's files; the particles, tracks and point series are there too."""
    import xarray as xr
    case = dict(INPUT_CASE, time={"dt": 120.0, "duration": 1200.0,
                                  "start": "2004-01-22T13:40:00+08:00"},
                wind={"speed": 10.0, "direction": 270.0})
    mem = taichi_ice.run(case, arch="cpu")
    disk = taichi_ice.run(case, arch="cpu", out=tmp_path / "run")
    t = mem.fields["time"].values
    assert t.dtype.kind == "M" and str(t[0]) == "2004-01-22T05:40:00.000000000"
    with xr.open_dataset(tmp_path / "run" / "fields.nc") as f:
        np.testing.assert_array_equal(t, f["time"].values)
    with xr.open_dataset(tmp_path / "run" / "tracks.nc") as f:
        np.testing.assert_array_equal(mem.tracks["time"].values, f["time"].values)
    with xr.open_dataset(tmp_path / "run" / "series_P.nc") as f:
        xr.testing.assert_identical(mem.series["P"].drop_attrs(deep=False),
                                    f.drop_attrs(deep=False))
    assert mem.particles.sizes["particle"] == disk.particles.sizes["particle"] > 0
    assert mem.tracks.sizes["obs"] == 3 and mem.summary["steps"] == 10
    tree = mem.to_datatree()
    assert set(tree.children) == {"fields", "particles", "tracks", "series"}
    assert disk.summary == taichi_ice.open_run(tmp_path / "run").summary


def test_chosen_fields_and_particle_stride_in_a_run(cpu_arch, tmp_path):
    """output.fields writes only the variables named (and the pictures that need others
    are left out, not failed); output.particle_stride follows every k-th particle."""
    case = dict(INPUT_CASE, wind={"speed": 10.0, "direction": 270.0},
                output={**INPUT_CASE["output"], "pictures": True, "fields": "thickness,shear",
                        "particle_stride": 5})
    res = taichi_ice.run(case, arch="cpu", out=tmp_path / "run")
    timed = {k for k in res.fields.data_vars if "time" in res.fields[k].dims}
    assert timed == {"thickness", "shear", "solver_iterations", "solver_residual",
                     "solver_unconverged"}
    n = res.particles.sizes["particle"]
    assert res.tracks.sizes["trajectory"] == -(-n // 5)
    np.testing.assert_array_equal(res.tracks["trajectory"].values[:3], [0, 5, 10])
    np.testing.assert_array_equal(res.tracks["x"].isel(obs=-1).values,
                                  res.particles["x"].values[::5])
    assert (tmp_path / "run" / "particles_thickness.png").is_file()
    assert not list((tmp_path / "run").glob("thickness_*.png"))   # needs u, v
