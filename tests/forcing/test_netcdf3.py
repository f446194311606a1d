"""A cut-off NetCDF classic file is refused (issue 18, fault 2): the netCDF library reads
the missing end as zeros, so taichi_ice.forcing.netcdf3 checks the header against the size."""
import subprocess
import sys

import netCDF4
import numpy as np
import pytest

from conftest import FIXED_SOLVE, ROOT
from taichi_ice.config import ConfigError
from taichi_ice.forcing.gridded import read_vector_netcdf
from taichi_ice.forcing.netcdf3 import truncation

CLASSIC = ("NETCDF3_CLASSIC", "NETCDF3_64BIT_OFFSET", "NETCDF3_64BIT_DATA")


def _wind(path, fmt, unlimited=False, u=15.0, v=5.0):
    x = np.arange(-5e3, 14e3, 1e3)
    with netCDF4.Dataset(path, "w", format=fmt) as nc:
        nc.createDimension("time", None if unlimited else 3)
        nc.createDimension("y", x.size)
        nc.createDimension("x", x.size)
        for name, values, units in (("time", np.arange(3) * 1800.0, "seconds"),
                                    ("x", x, "m"), ("y", x, "m")):
            var = nc.createVariable(name, "f8", (name,))
            var.units = units
            var[:] = values
        for name, value in (("u", u), ("v", v)):
            var = nc.createVariable(name, "f8", ("time", "y", "x"))
            var.units = "m/s"
            var[:] = np.full((3, x.size, x.size), value)
    return path


def _mixed(path, fmt):
    """Record variables of several types (padding between them), a scalar, attributes."""
    with netCDF4.Dataset(path, "w", format=fmt) as nc:
        nc.title = "a title of odd length"
        nc.createDimension("t", None)
        nc.createDimension("n", 5)
        a = nc.createVariable("a", "i2", ("t", "n"))
        a.note = "x" * 7
        a[:] = np.arange(15).reshape(3, 5) + 1
        b = nc.createVariable("b", "i1", ("t",))
        b[:] = [1, 2, 3]
        nc.createVariable("c", "f8", ("n",))[:] = np.arange(5) + 0.5
        nc.createVariable("s", "f4", ())[...] = 2.5
    return path


def _values(path):
    with netCDF4.Dataset(path) as nc:
        nc.set_auto_mask(False)
        return {k: np.array(v[...]) for k, v in nc.variables.items()}


@pytest.mark.parametrize("fmt", CLASSIC)
@pytest.mark.parametrize("make", ["fixed", "record", "mixed"])
def test_a_cut_is_found_exactly_when_data_is_lost(tmp_path, fmt, make):
    """Cut k bytes off the end, for many k: whenever the library then reads other values
    than the whole file's (it reads what is missing as zeros or fill values, no error), a
    truncation is reported with the file's size."""
    whole = tmp_path / "whole.nc"
    if make == "mixed":
        _mixed(whole, fmt)
    else:
        _wind(whole, fmt, unlimited=make == "record")
    assert truncation(whole) is None
    data = whole.read_bytes()
    ref = _values(whole)
    cut = tmp_path / "cut.nc"
    step = max(1, len(data) // 200)
    seen = 0
    for k in list(range(1, 40)) + list(range(40, len(data) - 8, step)):
        cut.write_bytes(data[:-k])
        found = truncation(cut)
        try:
            got = _values(cut)
            same = all(np.array_equal(got[n], ref[n]) for n in ref)
        except Exception:  # noqa: BLE001 -- the library refuses a cut header
            same = False
        if not same:
            seen += 1
            assert found is not None, (k, "values lost but no truncation reported")
            assert "cut off" in found and f"{len(data) - k} " in found
    assert seen > 30
    if make == "mixed":        # the last record's padding (fill bytes) holds no data
        assert all(truncation(_cut(cut, data, k)) is None for k in (1, 2, 3))
        assert truncation(_cut(cut, data, 4)) is not None
    cut.write_bytes(data + b"\0")      # longer than the header says is no problem
    assert truncation(cut) is None


def _cut(path, data, k):
    path.write_bytes(data[:-k])
    return path


def test_other_formats_are_left_to_their_library(tmp_path):
    p = _wind(tmp_path / "w4.nc", "NETCDF4")
    assert truncation(p) is None
    (tmp_path / "text.nc").write_text("CDF? no")
    assert truncation(tmp_path / "text.nc") is None


@pytest.mark.parametrize("fmt", CLASSIC)
def test_a_cut_classic_wind_file_is_a_one_line_error(tmp_path, fmt):
    """The issue's case: u = 15, v = 5, the last ~5.8 kB cut; today the run would use
    v = 0 (the values past the end)."""
    whole = _wind(tmp_path / "w.nc", fmt)
    f = read_vector_netcdf(whole, "wind.file", "wind", None, 3600.0, "xy")
    X, Y = np.meshgrid(np.arange(-5e3, 13.5e3, 500.0), np.arange(-5e3, 13.5e3, 500.0))
    f.prepare("u", X, Y)
    f.prepare("v", X, Y)
    for t in (0.0, 1800.0, 3600.0):       # every node of every record the run reads
        assert np.all(f.at(t, "v") == 5.0) and np.all(f.at(t, "u") == 15.0)
    cut = tmp_path / "cut.nc"
    cut.write_bytes(whole.read_bytes()[:-5800])
    with pytest.raises(ConfigError, match=r"cut\.nc \(wind\.file\): cut off: \d+ of the "
                                          r"\d+ bytes its header describes"):
        read_vector_netcdf(cut, "wind.file", "wind", None, 3600.0, "xy")


@pytest.mark.parametrize("fmt", ["NETCDF4", "NETCDF4_CLASSIC"])
def test_a_cut_hdf5_file_fails_in_its_library(tmp_path, fmt):
    """HDF5 keeps the file's end address in its superblock: every cut fails to open,
    and the reader turns that into its one line."""
    whole = _wind(tmp_path / "w.nc", fmt)
    data = whole.read_bytes()
    cut = tmp_path / "cut.nc"
    for k in range(1, len(data) - 8, max(1, len(data) // 60)):
        cut.write_bytes(data[:-k])
        with pytest.raises(ConfigError, match=r"cut\.nc \(wind\.file\): cannot read as "
                                              "NetCDF"):
            read_vector_netcdf(cut, "wind.file", "wind", None, 3600.0, "xy")


def test_the_cli_refuses_a_cut_wind_file(tmp_path):
    whole = _wind(tmp_path / "w.nc", "NETCDF3_CLASSIC")
    cut = tmp_path / "cut.nc"
    cut.write_bytes(whole.read_bytes()[:-5800])
    sets = ["domain.length_x=8000", "domain.length_y=8000", "time.duration=1800",
            "output.pictures=false", f"wind.file={cut}"] + FIXED_SOLVE
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "taichi_ice", "run",
                        str(ROOT / "cases" / "ridging.toml"), "--out", str(out),
                        *[a for s in sets for a in ("--set", s)]],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "cut off" in r.stderr and "wind.file" in r.stderr
    assert not out.exists()


def test_a_cut_classic_bathymetry_is_refused(tmp_path):
    from taichi_ice.domain.lonlat import read_bathymetry
    p = tmp_path / "depth.nc"
    with netCDF4.Dataset(p, "w", format="NETCDF3_CLASSIC") as nc:
        for name, n, units in (("lat", 30, "degrees_north"), ("lon", 40, "degrees_east")):
            nc.createDimension(name, n)
            var = nc.createVariable(name, "f8", (name,))
            var.units = units
            var[:] = np.arange(n) * 0.1
        var = nc.createVariable("depth", "f4", ("lat", "lon"))
        var.units = "m"
        var[:] = np.full((30, 40), 20.0)
    lon, lat, depth = read_bathymetry(p)
    assert depth.shape == (40, 30) and np.all(depth == 20.0)
    p.write_bytes(p.read_bytes()[:-1000])
    with pytest.raises(ConfigError, match=r"depth\.nc \(ocean\.bathymetry\): cut off"):
        read_bathymetry(p)
