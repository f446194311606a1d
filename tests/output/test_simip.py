"""Output a modeller can average (issue 33, item 6): the ice velocity only where there is
ice (concentration > 0 at the cell centre; CMIP's fill value 1e20 elsewhere, as SIMIP's
siu/siv), and ``output.names = "simip"``: the CMIP6/SIMIP names, units and cell_methods,
CF-clean, read back by the package's own readers (open_run, the pictures)."""
import netCDF4
import numpy as np
import pytest
import xarray as xr

from conftest import FIXED_SOLVE, ROOT
from taichi_ice.config import load_case
from taichi_ice.output.registry import FIELD_VARS, ICE_FIELDS, SIMIP_VARS
from test_cf import fake_model, lonlat_model

ATTRS = {"Conventions": "CF-1.8", "title": "t", "history": "h", "source": "s",
         "references": "r"}
SIMIP_NAMES = {"concentration": "siconc", "thickness": "sivol", "ice_thickness": "sithick",
               "mass": "simass", "u": "siu", "v": "siv", "strength": "sicompstren",
               "divergence": "sidivvel", "shear": "sishevel"}


def with_names(model, names):
    model.cfg = load_case(model.cfg, [f"output.names={names!r}"])
    return model


def ice_snap(model, t, seed=0):
    """Fields of (ny, nx) with open water (concentration 0) in the west third."""
    nx, ny = len(model.grid.x_centres()), len(model.grid.y_centres())
    rng = np.random.default_rng(seed + int(t))
    out = {k: rng.uniform(0.1, 2.0, (ny, nx)) for k in ICE_FIELDS}
    conc = rng.uniform(0.2, 1.0, (ny, nx))
    conc[:, : nx // 3] = 0.0
    conc[0, -1] = 1e-12                            # any ice at all counts
    out["concentration"] = conc
    return out


def write_series(model, out, times=(0.0, 600.0)):
    from taichi_ice.output.fields import FieldSeries
    fs = FieldSeries(model, out, ATTRS)
    snaps = [ice_snap(model, t) for t in times]
    for t, s in zip(times, snaps):
        fs.append(t, s)
    return fs, snaps


def test_velocity_is_written_only_where_there_is_ice(tmp_path):
    m = fake_model()
    fs, snaps = write_series(m, tmp_path)
    fs.finish()
    with xr.open_dataset(tmp_path / "fields.nc", decode_times=False) as ds:
        for k, s in enumerate(snaps):
            ice = s["concentration"] > 0
            assert (~ice).any() and ice.any()
            for c in ("u", "v"):
                got = ds[c].values[k]
                np.testing.assert_array_equal(np.isnan(got), ~ice)
                np.testing.assert_array_equal(got[ice], s[c][ice])
            # the other fields are written everywhere, as before
            np.testing.assert_array_equal(ds["thickness"].values[k], s["thickness"])
        assert "concentration > 0" in ds["u"].attrs["comment"]
    with netCDF4.Dataset(tmp_path / "fields.nc") as nc:       # CMIP's fill value
        assert nc["u"]._FillValue == 1e20 and nc["v"]._FillValue == 1e20
        assert "_FillValue" not in nc["thickness"].ncattrs()
        nc.set_auto_mask(False)
        raw = nc["u"][0]
    np.testing.assert_array_equal(raw[snaps[0]["concentration"] == 0], 1e20)


def test_memory_dataset_masks_as_the_file(tmp_path):
    from taichi_ice.output.result import decoded
    m = fake_model()
    mem, snaps = write_series(m, None)
    ds = decoded(mem.dataset())
    ice = snaps[1]["concentration"] > 0
    np.testing.assert_array_equal(np.isnan(ds["u"].values[1]), ~ice)
    np.testing.assert_array_equal(ds["u"].values[1][ice], snaps[1]["u"][ice])


def test_simip_names_units_and_cell_methods(tmp_path, cf):
    m = with_names(fake_model(), "simip")
    fs, snaps = write_series(m, tmp_path)
    from taichi_ice.output.records import record_files
    def clean(path):
        msgs = cf(path)
        assert not (msgs["FATAL"] or msgs["ERROR"] or msgs["WARN"]), (path.name, msgs)
    clean(record_files(tmp_path, "fields")[1][1])        # a record file alone
    clean(fs.finish())
    with xr.open_dataset(tmp_path / "fields.nc", decode_times=False) as ds:
        for native, name in SIMIP_NAMES.items():
            assert name in ds and native not in ds, name
            a = ds[name].attrs
            entry = SIMIP_VARS[native]
            assert a["units"] == entry[1] and a["standard_name"] == entry[3]
            assert a["cell_methods"] == f"area: {entry[4]} time: point"
        # names without a SIMIP counterpart stay
        assert "total_deformation" in ds
        for k, s in enumerate(snaps):
            ice = s["concentration"] > 0
            np.testing.assert_allclose(ds["siconc"].values[k], 100.0 * s["concentration"],
                                       rtol=1e-15)
            assert ds["siconc"].attrs["units"] == "%"
            np.testing.assert_array_equal(ds["sivol"].values[k], s["thickness"])
            for native in ("ice_thickness", "u", "v", "strength", "divergence", "shear"):
                got = ds[SIMIP_NAMES[native]].values[k]
                np.testing.assert_array_equal(np.isnan(got), ~ice, err_msg=native)
                want = s[native][ice].astype(got.dtype)
                np.testing.assert_array_equal(got[ice], want, err_msg=native)
        assert "mean where sea_ice" in ds["sithick"].attrs["cell_methods"]
        assert "mean where sea " in ds["sivol"].attrs["cell_methods"] + " "


@pytest.mark.slow                   # 16 s here: the Bohai grid's coastline
def test_simip_on_a_lonlat_grid_is_eastward_and_cf_clean(tmp_path, cf):
    m = with_names(lonlat_model(), "simip")
    fs, _ = write_series(m, tmp_path, times=(0.0,))
    path = fs.finish()
    msgs = cf(path)
    assert not (msgs["FATAL"] or msgs["ERROR"] or msgs["WARN"]), msgs
    with xr.open_dataset(path, decode_times=False) as ds:
        assert ds["siu"].attrs["standard_name"] == "eastward_sea_ice_velocity"
        assert ds["siv"].attrs["standard_name"] == "northward_sea_ice_velocity"
        assert ds["sivol"].attrs["cell_measures"] == "area: cell_area"


def test_native_fields_reads_simip_back(tmp_path):
    from taichi_ice.output.variables import native_fields
    m = fake_model()
    write_series(m, tmp_path / "a")[0].finish()
    write_series(with_names(fake_model(), "simip"), tmp_path / "b")[0].finish()
    with xr.open_dataset(tmp_path / "a" / "fields.nc", decode_times=False) as a, \
            xr.open_dataset(tmp_path / "b" / "fields.nc", decode_times=False) as b:
        back = native_fields(b)
        ice = a["concentration"].values > 0
        for k in FIELD_VARS:
            if k in a:
                want = a[k].values
                if SIMIP_VARS.get(k, (0,) * 7)[6]:     # "where sea_ice": ice only
                    want = np.where(ice, want, np.nan)
                np.testing.assert_allclose(back[k].values, want, rtol=1e-15,
                                           equal_nan=True, err_msg=k)
                assert back[k].attrs["units"] == a[k].attrs["units"], k


def test_pictures_are_drawn_from_masked_simip_fields(tmp_path):
    """The pictures read fields.nc with SIMIP names and NaN velocities in open water."""
    from taichi_ice.viz.render import render_run
    m = with_names(fake_model(), "simip")
    write_series(m, tmp_path)[0].finish()
    with xr.open_dataset(tmp_path / "fields.nc", decode_times=False) as ds:
        assert np.isnan(ds["siu"].values).any()
        paths = render_run(ds.load(), m.cfg, tmp_path, particles=None)
    names = {p.name for p in paths}
    assert {"thickness_0000.png", "thickness_0001.png", "shear.png"} <= names


@pytest.mark.slow                   # 40 s here: a run's kernels and its pictures
def test_a_run_writes_no_velocity_in_open_water_and_renders(cpu_arch, tmp_path):
    """A square of ice in open water under a 15 m/s wind (the ridging case's open water
    had u = 0.303 m/s): a short run with SIMIP names writes siu, siv only where
    siconc > 0, open_run reads them, and the pictures are drawn from the file."""
    import taichi_ice
    from taichi_ice.driver.simulation import Simulation
    cfg = load_case({"domain": {"length_x": 12000.0, "length_y": 10000.0},
                     "grid": {"dx": 1000.0}, "particles": {"per_cell": 2},
                     "time": {"dt": 60.0, "duration": 240.0},
                     "ice": {"pattern": "square", "size": 5000.0, "thickness": 0.3},
                     "wind": {"speed": 15.0, "direction": 270.0},
                     "output": {"interval": 120.0, "names": "simip", "pictures": True}},
                    FIXED_SOLVE)
    Simulation(cfg, tmp_path).run()
    with taichi_ice.open_run(tmp_path, decode_times=False) as res:
        ds = res.fields.load()
    conc = ds["siconc"].values
    open_water = conc == 0
    assert open_water.any() and (~open_water).any()
    for c in ("siu", "siv"):
        np.testing.assert_array_equal(np.isnan(ds[c].values), open_water)
    assert np.nanmax(np.abs(ds["siu"].values)) > 0.01
    assert list(tmp_path.glob("thickness_*.png"))
