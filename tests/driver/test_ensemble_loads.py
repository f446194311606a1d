"""The structure loads in an ensemble's combined files (taichi_ice.driver.ensemble,
docs/ensembles.md): ``load_<var>`` in ensemble.zarr, their statistics and flag fractions
in statistics.nc, ``loads_<structure>_ensemble.png``; and an ensemble without structures
as before.

A member run costs its kernels' compilation (about 15 s from an empty kernel cache), so
the default layer runs the model once: member 000 is that run (a cone and a pile in a
4 x 4 cell basin, 10 steps), members 001-003 are copies of it whose loads files are
changed (the forces and thicknesses scaled, the flags drawn anew, so the members
differ), member 004 a copy whose load times are shifted by a second (it cannot join,
as a member whose point-series times differ cannot), member 005 a member that failed.
The driver's combination (``_combine``: the store's template, the workers'
``write_part`` on an in-process Dask client, the statistics and pictures) runs on
those, and every number is checked against the members' own files with numpy.  The
whole path on a two-worker cluster, against runs alone, is the slow
``test_four_members_on_two_workers_match_runs_alone`` of test_ensemble.py."""
import shutil

import numpy as np
import pytest
import xarray as xr

from conftest import FIXED_SOLVE_TABLE
from taichi_ice.driver.ensemble import _combine
from taichi_ice.driver.members import load_ensemble, members_of

CASE = """
[case]
name = "loads"
[domain]
length_x = 8000.0
length_y = 8000.0
[grid]
dx = 2000.0
[time]
dt = 60.0
duration = 600.0
start = "2004-01-22T13:40:00+08:00"
[output]
interval = 300.0
pictures = false
series = "P@4000,4000"
series_interval = 120.0
loads_interval = 60.0
[ice]
thickness = 0.3
concentration = 0.9
[wind]
speed = 15.0
direction = 270.0
"""
STRUCTURES = """
[[structure]]
name = "cone"
kind = "cone"
x = 4000.0
y = 4000.0
diameter = 8.0
natural_frequency = 1.0
[[structure]]
name = "pile"
kind = "vertical"
x = 3000.0
y = 5000.0
diameter = 2.0
natural_frequency = 0.8
"""
# six members (the values are labels here: 001-004 are copies of 000's run)
TABLE = "[ensemble]\npercentiles = [10, 50, 90]\n" + "".join(
    f"[[ensemble.member]]\n\"wind.speed\" = {s}\n" for s in (15, 16, 17, 18, 19, 20))
NAMES = ("cone", "pile")
GOOD = [0, 1, 2, 3]
SCALED = {"force", "force_x", "force_y", "H_B", "H_P", "H_R", "H_L", "H_T"}


@pytest.fixture(scope="module")
def members(tmp_path_factory, cpu_module):
    import taichi_ice
    tmp = tmp_path_factory.mktemp("ensloads")
    case = tmp / "loads.toml"
    case.write_text(CASE + STRUCTURES + TABLE)
    plain = tmp / "plain.toml"                  # the same case without structures
    plain.write_text(CASE + TABLE)
    over = {f"solver.{k}": v for k, v in FIXED_SOLVE_TABLE.items()}
    dirs = [tmp / "ens" / "members" / f"{i:03d}" for i in range(6)]
    taichi_ice.run(case, over, arch="cpu", out=dirs[0])
    rng = np.random.default_rng(11)
    for i in (1, 2, 3, 4):
        shutil.copytree(dirs[0], dirs[i])
        for name in NAMES:
            path = dirs[i] / f"loads_{name}.nc"
            with xr.open_dataset(path) as ds:
                ds = ds.load()
            f, g = 1.0 + 0.3 * i, 1.0 - 0.1 * i
            for v in ds.data_vars:
                if v in SCALED:
                    ds[v] = ds[v].copy(data=ds[v].values * f)       # attributes kept
                elif v in ("thickness", "ice_thickness"):
                    ds[v] = ds[v].copy(data=ds[v].values * g)
                elif v in ("failure_mode", "lockin"):
                    flags = ds[v].attrs["flag_values"]
                    ds[v].values[:] = rng.choice(flags, ds.sizes["time"]).astype(np.int8)
            if i == 4:
                ds = ds.assign_coords(time=ds["time"] + np.timedelta64(1, "s")
                                      if ds["time"].dtype.kind == "M" else ds["time"] + 1.0)
            path.unlink()
            ds.to_netcdf(path)
    records = {i: {"index": i, "status": "done"} for i in range(5)}
    records[5] = {"index": 5, "status": "failed", "error": "a failed member"}
    files = {i: {n: xr.load_dataset(dirs[i] / f"loads_{n}.nc") for n in NAMES}
             for i in range(5)}
    return {"case": case, "plain": plain, "dirs": dirs, "records": records,
            "files": files, "tmp": tmp}


def _run_combine(m, case, out):
    from distributed import Client
    ens = load_ensemble(case)
    ms = members_of(ens)
    records = {i: dict(r) for i, r in m["records"].items()}
    out.mkdir()
    with Client(processes=False, n_workers=1, threads_per_worker=1,
                dashboard_address=None) as client:
        store, stats, pics = _combine(client, ens, ms, records, m["dirs"], out)
    return store, stats, pics, records


@pytest.fixture(scope="module")
def combined(members):
    return _run_combine(members, members["case"], members["tmp"] / "out")


def test_store_holds_every_members_loads_as_in_its_files(members, combined):
    store, _, _, records = combined
    ds = xr.open_zarr(store).load()
    assert list(ds["structure"].values) == list(NAMES)
    files = members["files"]
    assert np.array_equal(ds["load_time"].values, files[0]["cone"]["time"].values)
    assert [r["status"] for r in (records[i] for i in range(6))] == ["done"] * 4 + ["failed"] * 2
    assert "structure-load times differ" in records[4]["error"]
    assert list(ds["member_status"].values) == ["done"] * 4 + ["failed"] * 2
    # every (time,) variable of every file, at its member and structure, exactly
    for k, name in enumerate(NAMES):
        for v in files[0][name].data_vars:
            if files[0][name][v].dims != ("time",):
                continue
            got = ds[f"load_{v}"]
            for i in GOOD:
                want = files[i][name][v].values.astype(float)
                assert np.array_equal(got.sel(member=i, structure=name).values, want,
                                      equal_nan=True), (name, v, i)
            assert np.isnan(got.sel(member=[4, 5], structure=name).values).all()
            for a in ("units", "long_name"):
                if a in files[0][name][v].attrs:
                    assert got.attrs[a] == files[0][name][v].attrs[a], (v, a)
    # a variable of the cone's method only is NaN at the pile; the pile's stress rate too
    assert np.isnan(ds["load_H_B"].sel(structure="pile").values).all()
    assert "H_B" not in files[0]["pile"] and "stress_rate" not in files[0]["cone"]
    assert np.isfinite(ds["load_H_B"].sel(member=GOOD, structure="cone").values).all()
    for v, meanings in (("failure_mode", "open_water ice_at_rest crushing bending"),
                        ("lockin", "not_assessed no_lockin lockin_possible")):
        assert ds[f"load_{v}"].attrs["flag_meanings"] == meanings
        assert list(ds[f"load_{v}"].attrs["flag_values"]) == list(
            files[0]["cone"][v].attrs["flag_values"])
    # the members differ (not copies of one series)
    f = ds["load_force"].sel(structure="cone", member=GOOD).values
    assert f.max() > 0 and not np.array_equal(f[0], f[1])


def test_statistics_of_the_loads_are_numpys_over_the_finished_members(members, combined):
    _, stats, _, _ = combined
    files = members["files"]
    st = xr.load_dataset(stats)
    assert st.attrs["ensemble_members"] == 4 and st.attrs["ensemble_members_total"] == 6
    q = [10.0, 50.0, 90.0]
    for v in ("force", "force_x", "force_y", "thickness", "ice_thickness",
              "concentration", "ice_speed", "H_B"):
        for k, name in enumerate(NAMES):
            if v not in files[0][name]:
                assert np.isnan(st[f"load_{v}_mean"].sel(structure=name)).all()
                continue
            x = np.stack([files[i][name][v].values for i in GOOD])
            mean = st[f"load_{v}_mean"].sel(structure=name).values
            assert np.allclose(mean, x.mean(0), rtol=1e-13, atol=0, equal_nan=True), v
            assert np.allclose(st[f"load_{v}_spread"].sel(structure=name).values,
                               x.std(0, ddof=1), rtol=1e-10, atol=1e-12 * np.nanmax(
                                   np.abs(x)), equal_nan=True), v
            assert np.allclose(st[f"load_{v}_percentile"].sel(structure=name).values,
                               np.percentile(x, q, axis=0), rtol=1e-12, atol=0,
                               equal_nan=True), v
        assert st[f"load_{v}_mean"].attrs["units"] == files[0]["cone"][v].attrs["units"]
    assert st["load_force_mean"].sel(structure="cone").max() > 0
    assert "load_failure_mode_mean" not in st and "load_force_direction_mean" not in st
    # the flags: the fraction of the 4 finished members in each state, counted here
    for v in ("failure_mode", "lockin"):
        frac = st[f"load_{v}_fraction"]
        assert frac.dims == ("structure", "load_time", f"{v}_state")
        flags = files[0]["cone"][v].attrs["flag_values"]
        assert list(frac[f"{v}_flag"].values) == list(flags)
        assert list(frac[f"{v}_state"].values) == \
            files[0]["cone"][v].attrs["flag_meanings"].split()
        for name in NAMES:
            x = np.stack([files[i][name][v].values for i in GOOD])
            for j, flag in enumerate(flags):
                count = (x == flag).sum(0)
                assert np.array_equal(frac.sel(structure=name).values[:, j] * 4, count)
        assert np.allclose(frac.sum(f"{v}_state"), 1.0, rtol=0, atol=1e-15)
    # the design figure: each member's largest force, and its statistics over the members
    for name in NAMES:
        peaks = np.array([files[i][name]["force"].values.max() for i in GOOD])
        got = st["load_force_peak"].sel(structure=name).values
        assert np.array_equal(got, peaks) and peaks.max() > 0 and len(set(peaks)) > 1
        assert float(st["load_force_peak_mean"].sel(structure=name)) == pytest.approx(
            peaks.mean(), rel=1e-14)
        assert float(st["load_force_peak_spread"].sel(structure=name)) == pytest.approx(
            peaks.std(ddof=1), rel=1e-12)
        assert np.allclose(st["load_force_peak_percentile"].sel(structure=name).values,
                           np.percentile(peaks, q), rtol=1e-13, atol=0)
    assert st["load_force_peak"].attrs["units"] == "N"
    risk = st["load_lockin_fraction"].sel(lockin_state="lockin_possible")
    assert 0 < float(risk.sel(structure="pile").max()) <= 1


def test_a_picture_per_structure(combined, members):
    _, _, pics, _ = combined
    out = members["tmp"] / "out"
    assert out / "loads_cone_ensemble.png" in pics and out / "loads_pile_ensemble.png" in pics
    assert out / "series_P_ensemble.png" in pics
    for name in NAMES:
        assert (out / f"loads_{name}_ensemble.png").stat().st_size > 10000


def test_an_ensemble_without_structures_is_unchanged(members, combined):
    """The same member directories (their loads files ignored): no load variable, no
    structure dimension, the statistics and pictures of the point series only."""
    out = members["tmp"] / "plain_out"
    store, stats, pics, records = _run_combine(members, members["plain"], out)
    plain = xr.open_zarr(store)
    full = xr.open_zarr(combined[0])
    assert set(plain.variables) == {v for v in full.variables
                                    if not v.startswith("load_") and v != "structure"}
    assert "structure" not in plain.dims and "load_time" not in plain.dims
    assert records[4]["status"] == "done"           # its loads do not matter here
    st = xr.open_dataset(stats)
    assert sorted(st.data_vars) == sorted(f"{p}{v}_{s}" for p in ("", "series_")
                                          for v in ("thickness", "concentration")
                                          for s in ("mean", "spread", "percentile"))
    assert pics == [out / "series_P_ensemble.png"]
    assert sorted(p.name for p in out.iterdir()) == ["ensemble.zarr", "series_P_ensemble.png",
                                                     "statistics.nc"]
    st.close()
