"""The three scripts of examples/ run as a modeller would start them, with tiny
durations, and say what they should (slow layer: each pays its kernels' compilation, the
sweep four members on two Dask workers)."""
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

from conftest import ROOT

pytestmark = pytest.mark.slow


def example(name, *args, cwd):
    r = subprocess.run([sys.executable, str(ROOT / "examples" / name), *args], cwd=cwd,
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-4000:]
    return r.stdout


def test_hindcast_from_files(tmp_path):
    """The Bohai case copied out of the package and driven by an ERA5-layout wind file
    (u10/v10, descending latitudes, hours since 1900): a northerly moves the ice south."""
    out = example("hindcast_from_files.py", "--hours", "1", "--coarse", "--out", "hc",
                  cwd=tmp_path)
    assert "JZ20-2" in out and (tmp_path / "hc" / "bohai" / "tides_nao99b.csv").is_file()
    with xr.open_dataset(tmp_path / "hc" / "run" / "fields.nc") as f:
        assert "era5_wind.nc" in f.attrs["configuration"] and f.sizes["time"] == 2
    with xr.open_dataset(tmp_path / "hc" / "run" / "series_JZ20-2.nc") as s:
        u, v = float(s["u_ice"][1:].mean()), float(s["v_ice"][1:].mean())
    assert v < -0.05 and abs(u) < abs(v)


def test_run_from_datasets(tmp_path):
    """Wind and ice as Datasets: the ice file's cm and % read as a file's would be (mean
    thickness N h = 0.9 x 0.35 m over the basin), the volume conserved, a westerly
    drift; the Datasets are kept in the run's inputs/."""
    out = example("run_from_datasets.py", "--hours", "0.5", "--out", "run", cwd=tmp_path)
    assert "conserved" in out
    with xr.open_dataset(tmp_path / "run" / "fields.nc") as f:
        volume = f["thickness"].sum(("x", "y")).values * 2000.0 ** 2
        u = f["u"].isel(time=-1).values
    np.testing.assert_allclose(volume, 0.9 * 0.35 * 40e3 * 30e3, rtol=1e-3)
    np.testing.assert_allclose(volume, volume[0], rtol=1e-10)
    assert np.nanmean(u) > 0.05
    assert sorted(p.name for p in (tmp_path / "run" / "inputs").iterdir())


def test_sweep_on_dask(tmp_path):
    """Four members (wind 10 and 20 m/s x flexural strength 0.5 and 0.7 MPa) on two
    workers: a peak force on the leg for each, larger for the stronger ice at either
    wind."""
    out = example("sweep_on_dask.py", "--hours", "0.25", "--workers", "2", "--out", "sw",
                  cwd=tmp_path)
    assert out.count("peak ice force") == 4
    with xr.open_dataset(tmp_path / "sw" / "ensemble" / "statistics.nc") as st:
        peak = st["load_force_peak"].sel(structure="leg").values
    assert peak.shape == (4,) and (peak > 0).all()
    assert peak[1] > peak[0] and peak[3] > peak[2]        # 0.7 MPa above 0.5 MPa
