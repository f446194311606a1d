"""Initial ice by meaning, not by name (issue 33, item 5).

A thickness is the cell mean (ice volume per cell area: CICE hi, vice; SIMIP sivol; CMIP5
sit; fields.nc's thickness) or the thickness of the ice-covered part (SIMIP sithick); the
CF cell_methods decide first, then the producer's name, and ``ice.thickness_meaning``
overrides both.  The model must start with the file's volume: sum(h_cell_mean * area) to
1e-12, concentration below 1 included, on a basin and on a longitude-latitude grid, and a
run started from another run's fields.nc starts with that run's volume.
"""
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

from conftest import FIXED_SOLVE_TABLE, ROOT
from taichi_ice.config import ConfigError, load_case
from taichi_ice.forcing.ice import read_ice_netcdf, thickness_meaning

KEY = "ice.file"
NX, NY, DX = 6, 5, 2000.0
XC = (np.arange(NX) + 0.5) * DX              # the basin's cell centres
YC = (np.arange(NY) + 0.5) * DX


def fields():
    """A cell-mean thickness and a concentration below 1 that vary over the cells."""
    Y, X = np.meshgrid(YC, XC, indexing="ij")
    conc = 0.3 + 0.6 * (X / X.max()) * (0.5 + 0.5 * Y / Y.max())
    mean = 0.2 + 1.3 * np.sin(X / 4000.0) ** 2 + 1e-5 * Y
    return mean, conc


def write(path, thick_name, thick, conc_name, conc, tattrs=None, cattrs=None):
    xr.Dataset({thick_name: (("y", "x"), thick, {"units": "m", **(tattrs or {})}),
                conc_name: (("y", "x"), conc, {"units": "1", **(cattrs or {})})},
               coords={"x": ("x", XC, {"units": "m"}), "y": ("y", YC, {"units": "m"})}
               ).to_netcdf(path)
    return path


def read(path, meaning="auto"):
    X, Y = np.meshgrid(XC, YC)                # (y, x): as the file holds them
    return read_ice_netcdf(path, KEY, "xy", X, Y, meaning=meaning)


# --------------------------------------------------------------------------- the reader

@pytest.mark.parametrize("name, attrs, meaning", [
    ("hi", {}, "cell_mean"),                      # CICE: grid cell mean ice thickness
    ("vice", {}, "cell_mean"),                    # CICE: ice volume per unit cell area
    ("sivol", {}, "cell_mean"),                   # SIMIP: sea-ice volume per area
    ("sit", {}, "cell_mean"),                     # CMIP5: mean over the ocean part
    ("sithick", {}, "ice_covered"),               # SIMIP: mean where sea_ice
    # CF first: these descriptions win over the name
    ("hi", {"standard_name": "sea_ice_thickness",
            "cell_methods": "area: time: mean where sea_ice (comment: mask=siconc)"},
     "ice_covered"),
    ("sithick", {"standard_name": "sea_ice_thickness",
                 "cell_methods": "time: mean area: mean where sea"}, "cell_mean"),
    ("thickness", {"standard_name": "sea_ice_thickness", "cell_methods": "area: mean"},
     "cell_mean"),
    ("h", {"standard_name": "sea_ice_thickness", "cell_methods": "area: mean where sea_ice"},
     "ice_covered"),
])
def test_meaning_from_cf_then_name(name, attrs, meaning):
    var = xr.DataArray(np.zeros(2), dims="x", name=name, attrs=attrs)
    assert thickness_meaning(var)[0] == meaning


@pytest.mark.parametrize("name, attrs", [
    ("thickness", {}), ("ice_thickness", {}),
    ("h", {"standard_name": "sea_ice_thickness"}),                  # no cell_methods
    ("thickness", {"standard_name": "sea_ice_thickness", "cell_methods": "area: maximum"}),
])
def test_undecided_meaning(name, attrs):
    var = xr.DataArray(np.zeros(2), dims="x", name=name, attrs=attrs)
    assert thickness_meaning(var)[0] == ""


def test_cice_hi_is_the_cell_mean(tmp_path):
    """hi = 1.0 m with aice = 0.5 is 1.0 m of ice per cell area: h_i = 2.0 m (it was read
    as h_i = 1.0 m, half the volume)."""
    p = write(tmp_path / "cice.nc", "hi", np.ones((NY, NX)), "aice", np.full((NY, NX), 0.5))
    h, n = read(p)
    np.testing.assert_array_equal(n, 0.5)
    np.testing.assert_array_equal(h, 2.0)
    np.testing.assert_array_equal(h * n, 1.0)


def test_simip_sithick_and_sivol_in_percent(tmp_path):
    mean, conc = fields()
    a = write(tmp_path / "sithick.nc", "sithick", mean / conc, "siconc", 100.0 * conc,
              cattrs={"units": "%", "standard_name": "sea_ice_area_fraction"})
    b = write(tmp_path / "sivol.nc", "sivol", mean, "siconc", 100.0 * conc,
              cattrs={"units": "percent"})
    for p in (a, b):
        h, n = read(p)
        np.testing.assert_allclose(n, conc, rtol=1e-15)
        np.testing.assert_allclose(h * n, mean, rtol=1e-14)


def test_case_key_overrides_the_file(tmp_path):
    p = write(tmp_path / "cice.nc", "hi", np.ones((NY, NX)), "aice", np.full((NY, NX), 0.5))
    h, _ = read(p, meaning="ice_covered")
    np.testing.assert_array_equal(h, 1.0)
    q = write(tmp_path / "own.nc", "thickness", np.ones((NY, NX)), "concentration",
              np.full((NY, NX), 0.5))
    np.testing.assert_array_equal(read(q, meaning="cell_mean")[0], 2.0)
    np.testing.assert_array_equal(read(q, meaning="ice_covered")[0], 1.0)


def test_the_cell_mean_is_chosen_of_two_thicknesses(tmp_path):
    mean, conc = fields()
    p = tmp_path / "both.nc"
    xr.Dataset({"sithick": (("y", "x"), 3.0 * np.ones((NY, NX)), {"units": "m"}),
                "sivol": (("y", "x"), mean, {"units": "m"}),
                "siconc": (("y", "x"), conc, {"units": "1"})},
               coords={"x": ("x", XC, {"units": "m"}), "y": ("y", YC, {"units": "m"})}
               ).to_netcdf(p)
    h, n = read(p)
    np.testing.assert_allclose(h * n, mean, rtol=1e-14)
    # the key names the ice-covered part: sithick is read
    np.testing.assert_array_equal(read(p, meaning="ice_covered")[0], 3.0)


def test_nsidc_cdr_flags_and_osi_saf_percent(tmp_path):
    """NSIDC's cdr_seaice_conc: bytes scaled by 0.01 with flags 251-254 (pole hole, coast,
    land) above its valid range: the flagged corners are left out like NaN.  OSI SAF's
    ice_conc in %."""
    raw = np.full((NY, NX), 80, np.uint8)
    raw[0, 0] = 254                                    # land at the first corner
    raw[0, 1] = 251                                    # the pole hole
    p = tmp_path / "nsidc.nc"
    import netCDF4
    with netCDF4.Dataset(p, "w") as nc:            # the bytes as NSIDC stores them
        nc.createDimension("y", NY)
        nc.createDimension("x", NX)
        for name, vals in (("x", XC), ("y", YC)):
            var = nc.createVariable(name, "f8", (name,))
            var.units = "m"
            var[:] = vals
        vol = nc.createVariable("sivol", "f8", ("y", "x"))
        vol.units = "m"
        vol[:] = np.full((NY, NX), 0.4)
        c = nc.createVariable("cdr_seaice_conc", "u1", ("y", "x"), fill_value=255)
        c.setncatts({"units": "1", "scale_factor": 0.01,
                     "flag_values": np.array([251, 252, 253, 254], np.uint8),
                     "valid_range": np.array([0, 100], np.uint8)})
        c.set_auto_maskandscale(False)
        c[:] = raw
    # written as bytes: read back packed, 2.54 and 2.51 after scaling without the flags
    with xr.open_dataset(p) as check:
        assert check["cdr_seaice_conc"].values[0, 0] == pytest.approx(2.54)
    X, Y = np.array([0.75 * DX, 2.5 * DX]), np.array([0.5 * DX, 2.5 * DX])
    h, n = read_ice_netcdf(p, KEY, "xy", X, Y)
    np.testing.assert_allclose(n, 0.8, rtol=1e-12)     # 80 %, flags left out
    np.testing.assert_allclose(h, 0.5, rtol=1e-12)     # 0.4 m / 0.8
    q = write(tmp_path / "osisaf.nc", "sivol", np.full((NY, NX), 0.3), "ice_conc",
              np.full((NY, NX), 60.0), cattrs={"units": "%",
                                               "standard_name": "sea_ice_area_fraction"})
    h, n = read(q)
    np.testing.assert_allclose(n, 0.6, rtol=1e-15)
    np.testing.assert_allclose(h, 0.5, rtol=1e-15)


def test_refusals_are_one_line(tmp_path):
    p = write(tmp_path / "bare.nc", "thickness", np.ones((NY, NX)), "concentration",
              np.full((NY, NX), 0.5))
    with pytest.raises(ConfigError) as e:
        read(p)
    msg = str(e.value)
    assert "\n" not in msg and str(p) in msg and f"({KEY})" in msg
    assert "ice.thickness_meaning" in msg and "cell_mean" in msg and "ice_covered" in msg
    conc = np.full((NY, NX), 0.5)
    conc[2, 3] = 0.0
    q = write(tmp_path / "bare_volume.nc", "sivol", np.ones((NY, NX)), "siconc", conc)
    with pytest.raises(ConfigError, match="ice volume without ice cover") as e:
        read(q)
    assert "\n" not in str(e.value)
    thin = write(tmp_path / "thin.nc", "sivol", np.ones((NY, NX)), "siconc",
                 np.full((NY, NX), 0.005))
    with pytest.raises(ConfigError, match="200 m of ice-covered thickness"):
        read(thin)


def test_cli_refuses_an_undecided_thickness_writing_nothing(tmp_path):
    p = write(tmp_path / "bare.nc", "thickness", np.ones((NY, NX)), "concentration",
              np.full((NY, NX), 0.5))
    case = tmp_path / "case.toml"
    case.write_text(f'[domain]\nlength_x = {NX * DX}\nlength_y = {NY * DX}\n'
                    f'[grid]\ndx = {DX}\n[time]\ndt = 60.0\nduration = 60.0\n'
                    f'[ice]\nfile = "{p}"\n')
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "taichi_ice", "run", str(case), "--out",
                        str(out), "--arch", "cpu"], capture_output=True, text=True,
                       cwd=str(ROOT))
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and "ice.thickness_meaning" in lines[0], r.stderr
    assert not out.exists() or not any(out.iterdir())


# --------------------------------------------------------------------------- the model

BASIN = {"domain": {"length_x": NX * DX, "length_y": NY * DX}, "grid": {"dx": DX},
         "particles": {"per_cell": 3}, "time": {"dt": 60.0, "duration": 120.0},
         "wind": {"speed": 12.0, "direction": 250.0}, "solver": FIXED_SOLVE_TABLE,
         "output": {"interval": 60.0, "pictures": False}}


def _case(base, **sections):
    cfg = {k: dict(v) for k, v in base.items()}
    for k, v in sections.items():
        cfg.setdefault(k, {}).update(v)
    return load_case(cfg)


def particle_volume(model) -> float:
    return float(model.particles.to_numpy(("mass",))["mass"].sum()) / model.phys.rho_ice


def write_fields(model, out, later_scale: float, first_is_real: bool):
    """fields.nc of ``model`` as a run writes it (FieldSeries), two records 600 s apart:
    the model's grid now, and the same with the thickness scaled by ``later_scale`` (the
    other record, which must not be read); returns (record read, dataset)."""
    from taichi_ice.output.fields import FieldSeries, grid_snapshot
    from taichi_ice.output.variables import global_attrs
    snap = grid_snapshot(model)
    other = {**snap, "thickness": snap["thickness"] * later_scale}
    series = FieldSeries(model, out, global_attrs(model.cfg))
    series.append(0.0, snap if first_is_real else other)
    series.append(600.0, other if first_is_real else snap)
    series.finish()
    return xr.open_dataset(out / "fields.nc", decode_times=False)


def test_basin_starts_with_the_files_volume_and_its_fields_nc_too(cpu_arch, tmp_path):
    """A CICE hi/aice file, a SIMIP sithick/siconc (%) file and a sivol file: the particles
    hold sum(h_cell_mean dx dy) to 1e-12 (hi was read as h_i: half the volume).  Then the
    run's fields.nc (times in seconds since its start: its last record is read) gives a run
    the volume sum(thickness dx dy) of that record (13 % was lost on the Bohai case)."""
    from taichi_ice.core.model import Model
    mean, conc = fields()
    want = float(mean.sum()) * DX * DX
    files = {"cice": write(tmp_path / "cice.nc", "hi", mean, "aice", conc),
             "simip": write(tmp_path / "simip.nc", "sithick", mean / conc, "siconc",
                            100.0 * conc, cattrs={"units": "%"}),
             "sivol": write(tmp_path / "sivol.nc", "sivol", mean, "siconc", conc)}
    for what, p in files.items():
        m = Model(_case(BASIN, ice={"file": str(p)}))
        assert particle_volume(m) == pytest.approx(want, rel=1e-12, abs=0), what
    (tmp_path / "a").mkdir()
    with write_fields(m, tmp_path / "a", 0.5, first_is_real=False) as ds:
        last = ds["thickness"].values[-1]
        assert (ds["concentration"].values[-1] < 1).any()
        assert not np.allclose(last, mean)        # the grid's P2G field, not the file's
    b = Model(_case(BASIN, ice={"file": str(tmp_path / "a" / "fields.nc")}))
    assert particle_volume(b) == pytest.approx(float(last.sum()) * DX * DX, rel=1e-12, abs=0)
    # the same from a fields.nc with SIMIP names (sivol, siconc in %, sithick masked)
    m.cfg = load_case(m.cfg, ["output.names='simip'"])
    (tmp_path / "b").mkdir()
    with write_fields(m, tmp_path / "b", 0.5, first_is_real=False) as ds:
        assert "sivol" in ds and "thickness" not in ds
        np.testing.assert_array_equal(ds["sivol"].values[-1], last)
    c = Model(_case(BASIN, ice={"file": str(tmp_path / "b" / "fields.nc")}))
    assert particle_volume(c) == pytest.approx(float(last.sum()) * DX * DX, rel=1e-12, abs=0)


@pytest.mark.slow                   # 35 s here: the lonlat geography and its kernels
def test_lonlat_volume_on_the_sphere_and_from_fields_nc(cpu_arch, tmp_path):
    """On a longitude-latitude grid with land and concentration below 1, the particles of a
    cell carry h times its area on the sphere (fields.nc's cell_area); a run from a dated
    fields.nc starts at the record of its time.start, with that record's volume."""
    pytest.importorskip("global_land_mask")
    from taichi_ice.core.model import Model
    base = {"domain": {"kind": "lonlat", "lon_min": 120.0, "lon_max": 121.0,
                       "lat_min": 39.6, "lat_max": 40.4},
            "grid": {"dlon": 0.1, "dlat": 0.1}, "particles": {"per_cell": 2},
            "time": {"start": "2004-01-22T00:00:00+08:00", "dt": 300.0, "duration": 600.0},
            "ice": {"thickness": 0.3, "concentration": 0.7}, "ocean": {"depth": 20.0},
            "solver": FIXED_SOLVE_TABLE, "output": {"pictures": False}}
    a = Model(_case(base))
    area = a.domain.geography.cell_area
    water = a.land_mask == 0
    assert (~water).any() and water.any()
    assert particle_volume(a) == pytest.approx(0.3 * 0.7 * float(area[water].sum()),
                                               rel=1e-12, abs=0)
    (tmp_path / "a").mkdir()
    with write_fields(a, tmp_path / "a", 0.5, first_is_real=True) as ds:
        first = ds["thickness"].values[0]
        assert "seconds since" in ds["time"].attrs["units"]
        want = float((first * ds["cell_area"].values).sum())
    b = Model(_case(base, ice={"file": str(tmp_path / "a" / "fields.nc")}))
    assert particle_volume(b) == pytest.approx(want, rel=1e-12, abs=0)
