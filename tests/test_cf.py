"""CF-1.8 output and its writers: the tide model's files pass the CF checker (cfchecker,
with UDUNITS-2; the basin, lonlat and Arctic files are checked by test_restart, test_bohai
and test_arctic on the runs they make, with tests/cfcheck.py); fields.nc and tracks.nc
are rewritten atomically (whole after every record, even under SIGKILL) and continue an
earlier file from a given time (keep_until)."""
import os
import signal
import subprocess
import sys
import time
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
    from taichi_ice.simulation import Simulation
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


def snap(model, t):
    from taichi_ice.output import ICE_FIELDS
    nx, ny = len(model.grid.x_centres()), len(model.grid.y_centres())
    return {k: np.full((ny, nx), t + i) for i, k in enumerate(ICE_FIELDS)}


def test_field_series_rewrites_atomically_and_continues_from_keep_until(tmp_path):
    from taichi_ice.output import FieldSeries
    m = fake_model()
    path = tmp_path / "fields.nc"
    fs = FieldSeries(m, path, {"title": "t", "history": "first run"})
    with xr.open_dataset(path) as ds:                  # whole from the start: no records
        assert ds.sizes["time"] == 0
    for k in range(5):
        fs.append(10.0 * k, snap(m, 10.0 * k))
        with xr.open_dataset(path) as ds:              # whole after every record
            np.testing.assert_array_equal(ds["time"], 10.0 * np.arange(k + 1))
            assert float(ds["mass"][-1, 0, 0]) == 10.0 * k + 5
        assert not list(tmp_path.glob("*.tmp"))
    fs.close()
    # a write that fails half-way leaves the previous file and no temporary
    from taichi_ice.output import _replace

    def half_written(nc):
        nc["time"][5] = 50.0
        raise OSError("disk full")
    with pytest.raises(OSError):
        _replace(path, half_written, base=path)
    with xr.open_dataset(path) as ds:
        assert ds.sizes["time"] == 5
    assert not list(tmp_path.glob("*.tmp"))
    # resume at t = 20 (+ round-off): records 0, 10, 20 kept, 30 and 40 written anew
    fs2 = FieldSeries(m, path, {"title": "t", "history": "resumed"},
                      keep_until=20.0 * (1 + 1e-14))
    assert fs2.times == [0.0, 10.0, 20.0]
    with xr.open_dataset(path) as ds:
        assert ds.sizes["time"] == 3
    for t in (30.0, 40.0):
        fs2.append(t, snap(m, t + 100.0))
    with xr.open_dataset(path) as ds:
        np.testing.assert_array_equal(ds["time"], [0.0, 10.0, 20.0, 30.0, 40.0])
        np.testing.assert_array_equal(ds["mass"][:, 0, 0], [5, 15, 25, 135, 145])
        assert ds.attrs["history"] == "first run\nresumed"
    assert list(fs2.dataset()["time"].values) == [0.0, 10.0, 20.0, 30.0, 40.0]
    # keep_until before the first record: nothing kept
    assert FieldSeries(m, path, {}, keep_until=-1.0).times == []


def test_track_series_rewrites_atomically_and_continues_from_keep_until(tmp_path, cf):
    from taichi_ice.output import TrackSeries
    m = fake_model(n=30)
    path = tmp_path / "tracks.nc"
    attrs = {"Conventions": "CF-1.8", "title": "t", "history": "first run"}
    ts = TrackSeries(m, path, attrs)
    for k in range(5):
        m.state["t"] = 10.0 * k
        ts.append(10.0 * k)
        with xr.open_dataset(path) as ds:
            assert ds.sizes["obs"] == k + 1 and ds.sizes["trajectory"] == 30
        assert not list(tmp_path.glob("*.tmp"))
    ts.close()
    msgs = cf(path)
    assert not (msgs["FATAL"] or msgs["ERROR"] or msgs["WARN"]), msgs
    ts2 = TrackSeries(m, path, {**attrs, "history": "resumed"}, keep_until=20.0)
    assert ts2.times == [0.0, 10.0, 20.0]
    for t in (30.0, 40.0):
        m.state["t"] = t + 100.0
        ts2.append(t)
    with xr.open_dataset(path) as ds:
        np.testing.assert_array_equal(ds["time"].isel(trajectory=7),
                                      [0.0, 10.0, 20.0, 30.0, 40.0])
        np.testing.assert_allclose(ds["u"].isel(trajectory=3),
                                   [0.0, 0.01, 0.02, 0.13, 0.14], rtol=1e-6)
        np.testing.assert_array_equal(ds["x"].isel(obs=4), m.state["x"])
        assert ds.attrs["history"] == "first run\nresumed"
    # in memory only (no run directory)
    mem = TrackSeries(m, None, attrs)
    mem.append(0.0)
    mem.append(5.0)
    ds = mem.dataset()
    assert ds["x"].dims == ("trajectory", "obs") and ds.sizes["obs"] == 2


CHILD = """
import sys
sys.path.insert(0, {tests!r})
from test_cf import fake_model, snap
from taichi_ice.output import FieldSeries, TrackSeries
m = fake_model(nx=200, ny=150, n=10000)
fs = FieldSeries(m, {fields!r}, {{"title": "t"}})
ts = TrackSeries(m, {tracks!r}, {{"title": "t"}})
print("ready", flush=True)
for k in range(100000):
    fs.append(float(k), snap(m, float(k)))
    ts.append(float(k))
"""


def test_sigkill_at_any_moment_leaves_whole_files(tmp_path):
    """A writer killed with SIGKILL in the middle of its appends, three times: fields.nc and
    tracks.nc always open, with consecutive records."""
    fields, tracks = tmp_path / "fields.nc", tmp_path / "tracks.nc"
    code = CHILD.format(tests=str(ROOT / "tests"), fields=str(fields), tracks=str(tracks))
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
        counts = []
        for path, dim in ((fields, "time"), (tracks, "obs")):
            with xr.open_dataset(path, decode_times=False) as ds:
                t = ds["time"].values if dim == "time" else ds["time"].values[0]
                np.testing.assert_array_equal(t, np.arange(len(t)))
                counts.append(len(t))
        assert counts[0] >= 1, counts               # it was killed while writing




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
