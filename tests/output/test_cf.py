"""CF-1.8 output and its writers: the tide model's files pass the CF checker (cfchecker,
with UDUNITS-2; the basin, lonlat and Arctic files are checked by test_restart, test_bohai
and test_arctic on the runs they make, with tests/cfcheck.py); a lonlat grid's land
fraction, cell areas and bounds; fields.nc and tracks.nc are written a whole file per
record (each readable at once, even under SIGKILL), combined at the end, and continue an
earlier run from a given time (keep_until)."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import xarray as xr

from cfcheck import assert_run_is_cf_clean
from conftest import ROOT
from taichi_ice.config import load_case

CASES = ROOT / "cases"


@pytest.fixture(scope="module")
def tide_run(tmp_path_factory, cpu_module):
    """The tide model alone (the other kinds of run are checked where they are run
    anyway: the basin in test_restart, lonlat in test_bohai, Arctic in test_arctic)."""
    from taichi_ice.driver.simulation import Simulation
    d = tmp_path_factory.mktemp("tide")
    sim = Simulation(load_case(CASES / "tide_channel.toml",
                               ["time.duration=3577.1328", "tide.spinup=1788.5664",
                                "tide.ramp=1788.5664", "output.pictures=false"]), d)
    sim.run()
    return d


def test_tide_files_are_cf_clean_and_open_in_xarray(tide_run, cf):
    assert_run_is_cf_clean(tide_run, ["fields.nc"], cf, calendar=False)


# --- the writers on their own: a stand-in model (no Taichi), small and quick ---------------

def fake_model(nx=12, ny=8, n=30, seed=0):
    """What FieldSeries and TrackSeries read of a model, without Taichi: a basin."""
    n_ = n
    cfg = load_case(CASES / "ridging.toml", ["grid.dx=2000", "grid.dy=2500"])
    rng = np.random.default_rng(seed)
    state = {"x": rng.uniform(0, 2e4, n), "y": rng.uniform(0, 2e4, n), "t": 0.0}

    class FakeParticles:          # fixed positions; u grows with state["t"]
        n = n_

        def to_numpy(self, names):
            out = {k: state[k].copy() if k in state else np.ones(n_) for k in names}
            if "u" in names:
                out["u"] = np.full(n_, state["t"] * 1e-3)
            return out

    grid = SimpleNamespace(x_centres=lambda: (np.arange(nx) + 0.5) * 2000.0,
                           y_centres=lambda: (np.arange(ny) + 0.5) * 2500.0,
                           x_origin=0.0, y_origin=0.0)
    return SimpleNamespace(cfg=cfg, grid=grid, ice_enabled=True, tide=None, start=None,
                           geography=None, land_mask=np.zeros((nx, ny), np.int32),
                           particles=FakeParticles(), time=0.0, state=state)


def lonlat_model(overrides=()):
    """What FieldSeries reads of a model on a lonlat grid, without Taichi: the Bohai
    case's 0.1 degree grid and coastline, no tide, bathymetry or forcing files."""
    from taichi_ice.domain.lonlat import LonLatGeography
    cfg = load_case(CASES / "bohai.toml", ["tide.enabled=false", "ocean.bathymetry=''",
                                           "ice.file=''", "wind.file=''", "output.series=''",
                                           *overrides])
    geo = LonLatGeography(cfg)
    nx, ny = geo.land.shape
    grid = SimpleNamespace(x_centres=lambda: np.arange(nx) + 0.5,
                           y_centres=lambda: np.arange(ny) + 0.5, x_origin=0.0, y_origin=0.0)
    return SimpleNamespace(cfg=cfg, grid=grid, ice_enabled=True, tide=None, start=None,
                           geography=geo, land_mask=geo.land, particles=None, time=0.0)


def snap(model, t):
    from taichi_ice.output.registry import ICE_FIELDS
    nx, ny = len(model.grid.x_centres()), len(model.grid.y_centres())
    return {k: np.full((ny, nx), t + i) for i, k in enumerate(ICE_FIELDS)}


def _fields(d, **kw):
    from taichi_ice.output.result import open_fields
    with open_fields(d, decode_times=False, **kw) as ds:
        return ds.load()


def test_field_series_writes_a_file_per_record_and_continues_from_keep_until(tmp_path):
    from taichi_ice.output.fields import FieldSeries
    from taichi_ice.output.records import record_files
    m = fake_model()
    fs = FieldSeries(m, tmp_path, {"title": "t", "history": "first run"})
    stamps = []
    for k in range(5):
        fs.append(10.0 * k, snap(m, 10.0 * k))
        ds = _fields(tmp_path)                          # every record readable at once
        np.testing.assert_array_equal(ds["time"], 10.0 * np.arange(k + 1))
        assert float(ds["mass"][-1, 0, 0]) == 10.0 * k + 5
        assert not list(tmp_path.rglob("*.tmp"))
        files = record_files(tmp_path, "fields")
        # a record does not touch the earlier ones: its cost does not grow with their number
        stamps.append(files[-1][1].stat().st_mtime_ns)
        assert [p.stat().st_mtime_ns for _, p in files] == stamps
    # a write that fails half-way (a full disk) leaves no record file and no temporary
    put = fs.layout.put

    def half_written(nc, k, rec):
        nc["time"][k] = rec["time"]
        raise OSError(28, "No space left on device")
    fs.layout.put = half_written
    with pytest.raises(OSError):
        fs.append(50.0, snap(m, 50.0))
    fs.layout.put = put
    assert len(record_files(tmp_path, "fields")) == 5 and fs.count == 5
    assert not list(tmp_path.rglob("*.tmp"))
    # resume at t = 20 (+ round-off): records 0, 10, 20 kept, 30 and 40 written anew
    fs2 = FieldSeries(m, tmp_path, {"title": "t", "history": "resumed"},
                      keep_until=20.0 * (1 + 1e-14))
    assert fs2.count == 3 and len(record_files(tmp_path, "fields")) == 3
    for t in (30.0, 40.0):
        fs2.append(t, snap(m, t + 100.0))
    path = fs2.finish()                                 # the end: one fields.nc
    assert path == tmp_path / "fields.nc" and not record_files(tmp_path, "fields")
    assert not (tmp_path / "records").exists()
    with xr.open_dataset(path) as ds:
        np.testing.assert_array_equal(ds["time"], [0.0, 10.0, 20.0, 30.0, 40.0])
        np.testing.assert_array_equal(ds["mass"][:, 0, 0], [5, 15, 25, 135, 145])
        assert ds.attrs["history"] == "first run\nresumed"
        assert ds["mass"].encoding["zlib"] and ds["mass"].encoding["chunksizes"] == (1, 8, 12)
    # extended after the end: the combined file, then new record files, then combined again
    fs3 = FieldSeries(m, tmp_path, {"title": "t", "history": "extended"}, keep_until=40.0)
    fs3.append(50.0, snap(m, 50.0))
    np.testing.assert_array_equal(_fields(tmp_path)["time"], 10.0 * np.arange(6))
    # killed after combining, before the record files were removed: they are not repeated
    import shutil
    rec = record_files(tmp_path, "fields")[0][1]
    keep = tmp_path / "copy.nc"
    shutil.copy(rec, keep)
    fs3.finish()
    (tmp_path / "records").mkdir()
    shutil.copy(keep, rec)
    fs4 = FieldSeries(m, tmp_path, {"title": "t"}, keep_until=50.0)
    assert fs4.count == 6 and not record_files(tmp_path, "fields")
    # resumed from before the combined file's end: it is cut back
    fs5 = FieldSeries(m, tmp_path, {"title": "t"}, keep_until=25.0)
    assert fs5.count == 3
    with xr.open_dataset(path) as ds:
        np.testing.assert_array_equal(ds["time"], [0.0, 10.0, 20.0])
        assert ds.attrs["history"] == "first run\nresumed\nextended"
    # a new run removes the earlier one's series
    assert FieldSeries(m, tmp_path, {}).count == 0 and not path.exists()


def test_record_files_are_cf_files_of_their_own(tmp_path, cf):
    """A record file, read alone (a run going, or killed), passes the checker as the
    combined file does."""
    from taichi_ice.output.fields import FieldSeries, TrackSeries
    from taichi_ice.output.records import record_files
    m = fake_model(n=20)
    attrs = {"Conventions": "CF-1.8", "title": "t", "history": "h", "source": "s",
             "references": "r"}
    fs, ts = FieldSeries(m, tmp_path, attrs), TrackSeries(m, tmp_path, attrs)
    for k in range(2):
        fs.append(600.0 * k, snap(m, 600.0 * k))
        ts.append(600.0 * k)
    def clean(path):
        msgs = cf(path)
        assert not (msgs["FATAL"] or msgs["ERROR"] or msgs["WARN"]), (path.name, msgs)
    for stem in ("fields", "tracks"):
        clean(record_files(tmp_path, stem)[1][1])
    clean(fs.finish())
    clean(ts.finish())


def test_lonlat_fields_have_land_fraction_cell_area_and_bounds(tmp_path, cf):
    """On a lonlat grid fields.nc has the coastline's land fraction (the mask is it above
    one half, without the tide's extra land), each cell's area on the model's sphere --
    summing to the analytic area of the band, 2 pi R^2 (sin b - sin a) x span / 360 --,
    lon/lat bounds, and cell_measures on every field; it and its record files are
    CF-clean."""
    import math

    from taichi_ice.config import EARTH_RADIUS
    from taichi_ice.output.fields import FieldSeries
    from taichi_ice.output.records import record_files
    m = lonlat_model()
    attrs = {"Conventions": "CF-1.8", "title": "t", "history": "h", "source": "s",
             "references": "r"}
    fs = FieldSeries(m, tmp_path, attrs)
    ny, nx = len(m.geography.lat), len(m.geography.lon)
    for k in range(2):
        fs.append(600.0 * k, {key: np.full((ny, nx), 1.0 + k) for key in fs.names})
    def clean(path):
        msgs = cf(path)
        assert not (msgs["FATAL"] or msgs["ERROR"] or msgs["WARN"]), (path.name, msgs)
    later = record_files(tmp_path, "fields")[1][1]
    clean(later)
    # a later record leaves the grid's worth of static values to record 0, naming its
    # cell_area as an external variable; read together they have them all
    with xr.open_dataset(later) as one:
        assert "land_fraction" not in one and "cell_area" not in one
        assert one.attrs["external_variables"] == "cell_area"
        assert one["thickness"].attrs["cell_measures"] == "area: cell_area"
    from taichi_ice.output.result import open_fields
    readme = dict(combine="nested", concat_dim="time", data_vars="minimal",
                  coords="minimal", compat="override", join="override")   # README's
    known = "use_new_combine_kwarg_defaults" in xr.get_options()      # xarray >= 2025.8
    for new_defaults in ((False, True) if known else (None,)):
        opts = {} if new_defaults is None else {"use_new_combine_kwarg_defaults": new_defaults}
        with xr.set_options(**opts), \
                xr.open_mfdataset(str(tmp_path / "records" / "fields_*.nc"), **readme) as live, \
                open_fields(tmp_path) as api:
            for ds in (live, api):
                assert ds.sizes["time"] == 2 and ds["cell_area"].dims == ("lat", "lon")
                assert float(ds["land_fraction"].mean()) > 0
                assert ds.attrs.get("external_variables") is None
    clean(fs.finish())
    with xr.open_dataset(tmp_path / "fields.nc") as ds:
        assert "external_variables" not in ds.attrs
        frac, mask = ds["land_fraction"].values, ds["land_mask"].values
        assert ds["land_fraction"].attrs["standard_name"] == "land_area_fraction"
        assert ds["land_fraction"].dims == ("lat", "lon") and 0 < frac.mean() < 1
        np.testing.assert_array_equal(mask, (frac > 0.5).astype(mask.dtype))
        area = ds["cell_area"]
        assert area.attrs == {"units": "m2", "standard_name": "cell_area",
                              "long_name": area.attrs["long_name"]}
        band = 2 * math.pi * EARTH_RADIUS ** 2 * (math.sin(math.radians(41.0))
                                                 - math.sin(math.radians(37.0))) * 8.0 / 360.0
        assert float(area.sum()) == pytest.approx(band, rel=1e-12)
        row = 2 * math.pi * EARTH_RADIUS ** 2 * (math.sin(math.radians(37.1))
                                                - math.sin(math.radians(37.0))) / 3600.0
        np.testing.assert_allclose(area.values[0], row, rtol=1e-12)    # 0.1 x 0.1 degree
        for name in ("thickness", "concentration", "land_mask", "land_fraction"):
            assert ds[name].attrs["cell_measures"] == "area: cell_area", name
        for axis, lo, hi in (("lon", 117.5, 125.5), ("lat", 37.0, 41.0)):
            assert ds[axis].attrs["bounds"] == f"{axis}_bnds"
            b = ds[f"{axis}_bnds"].values
            assert b[0, 0] == lo and b[-1, 1] == pytest.approx(hi, abs=1e-9)
            np.testing.assert_allclose(b.mean(axis=1), ds[axis].values, atol=1e-12)
            np.testing.assert_array_equal(b[1:, 0], b[:-1, 1])
    # the checkers look at the new variables: cell_area in metres is flagged by both,
    # a bounds attribute naming no variable by cfchecker
    import shutil

    import netCDF4
    bad = tmp_path / "bad.nc"
    shutil.copy(tmp_path / "fields.nc", bad)
    with netCDF4.Dataset(bad, "a") as nc:
        nc["cell_area"].units = "m"
        nc["lon"].bounds = "lon_edges"
    found = " ".join(f"{where}: {text}" for cat in ("ERROR", "WARN")
                     for where, text in cf(bad)[cat])
    assert "cell_area" in found and (cf.name == "ioos" or "lon_edges" in found), found


def test_lonlat_land_fraction_keeps_5x5_points():
    """The lonlat coastline stays at 5 x 5 points a cell (the validated Bohai case), and
    is the same processed a few rows at a time as all at once."""
    from taichi_ice.domain import lonlat as geo
    m = lonlat_model()
    g = m.geography
    np.testing.assert_allclose(g.land_fraction * 25, np.round(g.land_fraction * 25),
                               rtol=0, atol=1e-12)
    old = geo.CHUNK
    try:
        geo.CHUNK = 1000
        again = geo.land_fraction(g.lon, g.lat, g.dlon, g.dlat)
    finally:
        geo.CHUNK = old
    np.testing.assert_array_equal(again, g.land_fraction)


def test_field_series_writes_the_chosen_variables(tmp_path):
    from taichi_ice.config import ConfigError
    from taichi_ice.output.fields import FieldSeries
    from taichi_ice.output.variables import field_names
    m = fake_model()
    names = field_names(m, " u, thickness ")
    assert names == ("thickness", "u")                 # the file's order
    fs = FieldSeries(m, tmp_path, {}, names=names)
    fs.append(0.0, snap(m, 0.0))
    fs.finish()
    with xr.open_dataset(tmp_path / "fields.nc") as ds:
        assert {k for k in ds.data_vars if "time" in ds[k].dims} == {"thickness", "u"}
    for bad in ("u,ssh", "u,u"):                          # no ocean in this case; repeated
        with pytest.raises(ConfigError, match="output.fields"):
            field_names(m, bad)
    with pytest.raises(ConfigError, match="output.fields.*unknown variable 'velocity'"):
        load_case(CASES / "ridging.toml", ["output.fields=thickness,velocity"])


def test_track_series_writes_a_file_per_record_and_continues_from_keep_until(tmp_path, cf):
    from taichi_ice.output.fields import TrackSeries
    m = fake_model(n=30)
    attrs = {"Conventions": "CF-1.8", "title": "t", "history": "first run"}
    ts = TrackSeries(m, tmp_path, attrs)
    for k in range(5):
        m.state["t"] = 10.0 * k
        ts.append(10.0 * k)
        assert not list(tmp_path.rglob("*.tmp"))
    from taichi_ice.output.result import _open_series, stream_paths
    with _open_series(stream_paths(tmp_path, "tracks"), "obs") as ds:
        assert ds.sizes["obs"] == 5 and ds.sizes["trajectory"] == 30
        assert ds["mass"].dims == ("trajectory",)
    ts2 = TrackSeries(m, tmp_path, {**attrs, "history": "resumed"}, keep_until=20.0)
    assert ts2.count == 3
    for t in (30.0, 40.0):
        m.state["t"] = t + 100.0
        ts2.append(t)
    path = ts2.finish()
    msgs = cf(path)
    assert not (msgs["FATAL"] or msgs["ERROR"] or msgs["WARN"]), msgs
    with xr.open_dataset(path) as ds:
        np.testing.assert_array_equal(ds["time"].isel(trajectory=7),
                                      [0.0, 10.0, 20.0, 30.0, 40.0])
        np.testing.assert_allclose(ds["u"].isel(trajectory=3),
                                   [0.0, 0.01, 0.02, 0.13, 0.14], rtol=1e-6)
        np.testing.assert_array_equal(ds["x"].isel(obs=4), m.state["x"])
        assert ds.attrs["history"] == "first run\nresumed"
    # every 7th particle by ident
    sub = TrackSeries(m, tmp_path / "sub", attrs, stride=7)
    sub.append(0.0)
    sub.finish()
    with xr.open_dataset(tmp_path / "sub" / "tracks.nc") as ds:
        np.testing.assert_array_equal(ds["trajectory"], [0, 7, 14, 21, 28])
        np.testing.assert_array_equal(ds["x"].isel(obs=0), m.state["x"][::7])
    # in memory only (no run directory)
    mem = TrackSeries(m, None, attrs)
    mem.append(0.0)
    mem.append(5.0)
    ds = mem.dataset()
    assert ds["x"].dims == ("trajectory", "obs") and ds.sizes["obs"] == 2


CHILD = """
import sys
sys.path[:0] = [{tests!r}, {helpers!r}]
from test_cf import fake_model, snap
from taichi_ice.output.fields import FieldSeries, TrackSeries
m = fake_model(nx=200, ny=150, n=10000)
fs = FieldSeries(m, {out!r}, {{"title": "t"}})
ts = TrackSeries(m, {out!r}, {{"title": "t"}})
print("ready", flush=True)
for k in range(100000):
    fs.append(float(k), snap(m, float(k)))
    ts.append(float(k))
"""


def test_sigkill_at_any_moment_leaves_whole_files(tmp_path):
    """A writer killed with SIGKILL in the middle of its appends, three times: every record
    file opens, the records are consecutive, and a resumed writer combines them."""
    from taichi_ice.output.fields import FieldSeries, TrackSeries
    from taichi_ice.output.result import open_run
    code = CHILD.format(tests=str(Path(__file__).resolve().parent), helpers=str(ROOT / "tests"),
                        out=str(tmp_path))
    env = dict(os.environ,
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    rng = np.random.default_rng(1)
    for _ in range(3):
        proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, env=env)
        ready = any(line.strip() == "ready" for line in proc.stdout)   # (Taichi's banner)
        if ready:
            time.sleep(rng.uniform(0.3, 1.5))
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        assert ready, proc.stderr.read()
        res = open_run(tmp_path, decode_times=False)
        t = res.fields["time"].values
        np.testing.assert_array_equal(t, np.arange(len(t)))
        assert len(t) >= 1                         # it was killed while writing
        tt = res.tracks["time"].values[0]
        np.testing.assert_array_equal(tt, np.arange(len(tt)))
        res.close()
    m = fake_model(nx=200, ny=150, n=10000)
    n = min(len(t), len(tt))
    fs = FieldSeries(m, tmp_path, {}, keep_until=n - 1.0)
    ts = TrackSeries(m, tmp_path, {}, keep_until=n - 1.0)
    assert fs.count == ts.count == n and not list(tmp_path.rglob("*.tmp"))
    fs.finish(), ts.finish()
    with xr.open_dataset(tmp_path / "fields.nc", decode_times=False) as ds:
        np.testing.assert_array_equal(ds["time"], np.arange(n))
        assert float(ds["mass"][-1, 3, 4]) == n - 1 + 5


def test_the_checkers_find_what_is_wrong(tmp_path, cf):
    """Each CF checker flags a file with an unknown standard name and units that are no
    units, and passes the same file made right: the clean runs above are not a checker
    that says nothing."""
    def write(standard_name, units):
        ds = xr.Dataset(
            {"thickness": (("lat", "lon"), np.ones((3, 4)),
                           {"standard_name": standard_name, "units": units})},
            coords={"lat": ("lat", [60.0, 61.0, 62.0], {"standard_name": "latitude",
                                                        "units": "degrees_north"}),
                    "lon": ("lon", [0.0, 1.0, 2.0, 3.0], {"standard_name": "longitude",
                                                          "units": "degrees_east"})},
            attrs={"Conventions": "CF-1.8", "title": "t", "history": "h",
                   "institution": "i", "source": "s", "references": "r", "comment": "c"})
        path = tmp_path / f"{standard_name}.nc"
        ds.to_netcdf(path, encoding={"thickness": {"_FillValue": None},
                                     "lat": {"_FillValue": None},
                                     "lon": {"_FillValue": None}})
        return cf(path)
    good = write("sea_ice_thickness", "m")
    assert not (good["FATAL"] or good["ERROR"] or good["WARN"]), good
    bad = write("sea_ice_thicknes", "wibble")
    found = " ".join(text for cat in ("ERROR", "WARN") for _, text in bad[cat])
    assert "sea_ice_thicknes" in found and "wibble" in found, bad
