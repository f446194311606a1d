"""Ensembles on Dask (taichi_ice.driver.ensemble): the [ensemble] table, a 4-member ensemble on a
2-worker LocalCluster (bit for bit against the same override runs alone, its structure
loads too), failures, a worker killed during a member, and a rerun that skips what is
done.  The combined loads' numbers in the default layer: test_ensemble_loads.py."""
import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr

from conftest import ROOT
from taichi_ice import backend
from taichi_ice.config import ConfigError
from taichi_ice.driver.members import (ar1_series, load_ensemble, members_of,
                                       write_wind_series)
from taichi_ice.forcing.series import read_wind_csv

# a 10 x 10 basin, a 10 km square floe, 30 steps: a member takes seconds
BASE = """
[case]
name = "small"
[domain]
length_x = 20000.0
length_y = 20000.0
[grid]
dx = 2000.0
[time]
dt = 60.0
duration = 1800.0
[output]
interval = 600.0
pictures = false
series = "P@9000,11000"
series_interval = 300.0
[ice]
thickness = 0.3
concentration = 0.9
pattern = "square"
size = 10000.0
[wind]
speed = 10.0
direction = 250.0
[physics]
coriolis = 1.0e-4
"""

SWEEP = """
[ensemble]
members = 4
seed = 7
[ensemble.perturb]
"wind.speed" = [6.0, 14.0]
"physics.drag_air" = "normal(0.0015, 0.0002)"
"wind.perturbation" = "ar1(2.0, 900)"
"""
PILE = """
[[structure]]
name = "pile"
kind = "vertical"
x = 9000.0
y = 11000.0
diameter = 2.0
natural_frequency = 0.8
"""


def _case(tmp_path, table=SWEEP, name="small.toml"):
    path = tmp_path / name
    path.write_text(BASE + table)
    return path


def _cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "taichi_ice", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT, **kw)


# ----------------------------------------------------------------------- the table

def test_draws_depend_on_seed_and_index_only(tmp_path):
    ens = load_ensemble(_case(tmp_path))
    assert ens.n_members == 4 and ens.seed == 7
    ms = members_of(ens)
    # the sweep cycles (the last list fastest), the draws come from default_rng([seed, i])
    assert [m.overrides["wind.speed"] for m in ms] == [6.0, 14.0, 6.0, 14.0]
    for m in ms:
        rng = np.random.default_rng([7, m.index])
        assert m.overrides["physics.drag_air"] == rng.normal(0.0015, 0.0002)
        t, du, dv = ar1_series(rng, 2.0, 900.0, 225.0, 1800.0)
        got = m.values["_series"]
        assert np.array_equal(got[1], du) and np.array_equal(got[2], dv)
        assert m.overrides["wind.perturbation"] == f"{m.index:03d}_wind.csv"
    one = _case(tmp_path, "[ensemble]\nmembers = 1\n[[ensemble.member]]\n\"wind.speed\" = 1.0\n",
                "one.toml")
    assert load_ensemble(one).n_members == 1
    with pytest.raises(ConfigError, match="3 members asked for"):      # --members wins
        load_ensemble(one, members=3)
    more = members_of(load_ensemble(_case(tmp_path), members=8))
    assert [m.overrides for m in more[:4]] == [m.overrides for m in ms]
    assert len({m.overrides["physics.drag_air"] for m in more}) == 8


def test_ar1_statistics_and_its_csv_round_trip(tmp_path):
    """The series' standard deviation and lag-k autocorrelation exp(-k dt / tau): a
    50 000-record sample; the tolerance is 4 standard errors of each estimate."""
    rng = np.random.default_rng(3)
    sd, tau, dt = 1.5, 6 * 3600.0, 3600.0
    t, du, dv = ar1_series(rng, sd, tau, dt, dt * 49999)
    assert t.size == 50000 and t[1] - t[0] == dt
    phi = math.exp(-dt / tau)
    n_eff = t.size * (1 - phi) / (1 + phi)          # independent records in the sample
    for x in (du, dv):
        assert abs(x.std() / sd - 1) < 4 / math.sqrt(2 * n_eff)
        for lag in (1, 3, 6):
            r = np.corrcoef(x[:-lag], x[lag:])[0, 1]
            assert abs(r - phi ** lag) < 4 * (1 - phi ** (2 * lag)) / math.sqrt(t.size)
    assert abs(np.corrcoef(du, dv)[0, 1]) < 4 / math.sqrt(n_eff)
    path = tmp_path / "p.csv"
    write_wind_series(path, t[:50], du[:50], dv[:50], "test")
    back = read_wind_csv(path, "wind.perturbation", None, t[49])
    assert np.allclose(back.u, du[:50], atol=1e-12) and np.allclose(back.v, dv[:50], atol=1e-12)


@pytest.mark.parametrize("table, match", [
    ("[ensemble]\nmembers = 2\n", "perturbs nothing"),
    ("[ensemble]\nmembers = 2\nfoo = 1\n[ensemble.perturb]\n\"wind.speed\" = [1.0]\n",
     "unknown key 'ensemble.foo'"),
    ("[ensemble]\nmembers = 2\n[ensemble.perturb]\n\"wind.speeed\" = [1.0]\n",
     "unknown case key 'wind.speeed'"),
    ("[ensemble]\nmembers = 2\n[ensemble.perturb]\n\"grid.dx\" = [1000.0, 2000.0]\n",
     "cannot vary between members"),
    ("[ensemble]\nmembers = 2\n[ensemble.perturb]\n\"time.dt\" = [30.0, 60.0]\n",
     "cannot vary between members"),
    ("[ensemble]\nmembers = 3\n[ensemble.perturb]\n\"wind.speed\" = [1.0, 2.0]\n",
     "allowed: a multiple of 2"),
    ("[ensemble]\n[ensemble.perturb]\n\"wind.speed\" = \"normal(10, 2)\"\n",
     "random perturbations need ensemble.members"),
    ("[ensemble]\nmembers = 2\n[ensemble.perturb]\n\"wind.speed\" = \"normal(10)\"\n",
     "expected 2 finite numbers"),
    ("[ensemble]\nmembers = 2\n[ensemble.perturb]\n\"wind.speed\" = \"normal(10, -1)\"\n",
     "needs sd >= 0"),
    ("[ensemble]\nmembers = 2\n[ensemble.perturb]\n\"wind.speed\" = \"uniform(3, 1)\"\n",
     "needs lo < hi"),
    ("[ensemble]\nmembers = 2\n[ensemble.perturb]\n\"wind.speed\" = \"gauss(1, 2)\"\n",
     r"allowed: \"normal\(mean, sd\)\""),
    ("[ensemble]\nmembers = 2\n[ensemble.perturb]\n\"wind.speed\" = \"ar1(1, 100)\"\n",
     "allowed only for wind.perturbation"),
    ("[ensemble]\nmembers = 2\n[ensemble.perturb]\n\"solver.iterations\" = \"uniform(1, 5)\"\n",
     "allowed: a list of values"),
    ("[ensemble]\nmembers = 2\n[ensemble.perturb]\n\"physics.strength\" = [\"shen\", \"mohr\"]\n",
     "physics.strength"),
    ("[ensemble]\nmembers = 0\n[ensemble.perturb]\n\"wind.speed\" = \"normal(10, 2)\"\n",
     "allowed: an integer >= 1"),
    ("[ensemble]\nmembers = 3\n[[ensemble.member]]\n\"wind.speed\" = 1.0\n", "allowed: 1"),
    ("[ensemble]\n[[ensemble.member]]\n\"wind.speed\" = 1.0\n[ensemble.perturb]\n"
     "\"wind.speed\" = [1.0]\n", "allowed: one of them"),
    ("[ensemble]\n[[ensemble.member]]\n\"ocean.depthh\" = 1.0\n", "unknown case key"),
    ("[ensemble]\n[[ensemble.member]]\n\"time.duration\" = 60.0\n", "cannot vary"),
])
def test_bad_tables_fail_with_one_line(tmp_path, table, match):
    _fails_with_one_line(tmp_path, table, match)


def _fails_with_one_line(tmp_path, table, match):
    with pytest.raises(ConfigError, match=match) as exc:
        load_ensemble(_case(tmp_path, table))
    assert "\n" not in str(exc.value) and "small.toml" in str(exc.value)


@pytest.mark.parametrize("table, match", [
    (PILE + "[ensemble]\nmembers = 2\n[ensemble.perturb]\n\"structure.pile.kind\" = "
     "[\"vertical\", \"cone\"]\n", "'structure.pile.kind' cannot vary between members"),
    (PILE + "[ensemble]\nmembers = 2\n[ensemble.perturb]\n\"structure.piles.diameter\" = "
     "[1.0, 2.0]\n", r"unknown case key 'structure.piles.diameter'.*\(pile\)"),
    (PILE + "[ensemble]\nmembers = 2\n[ensemble.perturb]\n\"structure.pile.diameter\" = "
     "[1.0, -2.0]\n", "out of range"),
])
def test_bad_structure_keys_fail_with_one_line(tmp_path, table, match):
    _fails_with_one_line(tmp_path, table, match)


def test_members_vary_a_structures_key(tmp_path):
    """``structure.NAME.KEY`` in [ensemble.perturb]: each member's case has its value at
    that structure, and the combined dataset's coordinate carries it with its unit."""
    from taichi_ice.config import load_case
    from taichi_ice.driver.ensemble import _coordinates
    ens = load_ensemble(_case(tmp_path, PILE + "[ensemble]\nmembers = 4\n[ensemble.perturb]\n"
                              "\"structure.pile.natural_frequency\" = [0.5, 1.25]\n"
                              "\"structure.pile.crushing_strength\" = [1.0e6, 2.0e6]\n"))
    members = members_of(ens)
    got = [(s["natural_frequency"], s["crushing_strength"])
           for s in (load_case(ens.case, m.overrides)["structure"][0] for m in members)]
    assert got == [(0.5, 1e6), (0.5, 2e6), (1.25, 1e6), (1.25, 2e6)]
    coords = _coordinates(ens, members)
    dims, vals, attrs = coords["structure_pile_natural_frequency"]
    assert dims == "member" and vals.tolist() == [0.5, 0.5, 1.25, 1.25]
    assert attrs["units"] == "Hz" and attrs["case_key"] == "structure.pile.natural_frequency"


def test_cli_errors_before_any_work(tmp_path):
    case = _case(tmp_path, "")
    r = _cli("ensemble", case, "--out", tmp_path / "o", "--dashboard", "none")
    assert r.returncode == 2 and "no [ensemble] table" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "o").exists()
    thesis = tmp_path / "thesis"
    thesis.mkdir()
    (thesis / "a.tex").write_text("precious")
    r = _cli("ensemble", _case(tmp_path), "--out", thesis, "--dashboard", "none")
    assert r.returncode == 2 and "not a taichi_ice ensemble directory" in r.stderr
    assert [p.name for p in thesis.iterdir()] == ["a.tex"]
    r = _cli("ensemble", _case(tmp_path), "--members", "0")
    assert r.returncode == 2 and "--members 0" in r.stderr
    other = tmp_path / "ens.toml"
    other.write_text("[ensemble]\nmembers = 2\n[ensemble.perturb]\n\"wind.scale\" = [0.5, 2]\n"
                     "[wind]\nspeed = 3.0\n")
    r = _cli("ensemble", case, "--ensemble", other)
    assert r.returncode == 2 and "allowed in an ensemble file: [ensemble]" in r.stderr


# ----------------------------------------------------------------------- runs on Dask

def _alone(case, overrides, out):
    """The member's overrides run alone, in this process (Taichi reset first: a new
    process's field ids, so the kernels come from the offline cache)."""
    import taichi_ice
    backend.reset()
    return taichi_ice.run(case, dict(overrides, **{"output.pictures": False}), arch="cpu",
                          out=out)


@pytest.fixture
def own_taichi():
    """Tests that reset Taichi give the backend back as they found it (the session's
    ``arch`` fixture keeps its backend)."""
    state = backend.current()
    backend.reset()
    yield
    backend.reset()
    if state:
        backend.init(state["arch"], state["fp"], state.get("threads"))


@pytest.mark.slow
def test_a_member_killed_half_way_continues_from_its_checkpoint(tmp_path, own_taichi):
    """A member's directory with a checkpoint of the same configuration and no
    member.json (a worker died in it): the member resumes there and ends bit for bit
    with the member run straight through."""
    from taichi_ice.config import load_case
    from taichi_ice.driver.worker import run_member
    from taichi_ice.driver.simulation import Simulation
    case = _case(tmp_path, "")
    over = {"wind.speed": 12.0, "output.checkpoint_interval": 600.0}
    job = {"case": str(case), "arch": "cpu", "fp": "f64", "pictures": False, "index": 0,
           "overrides": over}
    straight = run_member(dict(job, out=str(tmp_path / "straight")))
    assert straight["status"] == "done" and not straight["restarted"], straight.get("error")
    backend.init("cpu")
    half = Simulation(load_case(case, dict(over, **{"output.pictures": False})),
                      tmp_path / "killed")
    half.n_steps = 10                  # stops at step 10 (an output time), checkpointed
    half.run()
    backend.reset()
    rec = run_member(dict(job, out=str(tmp_path / "killed")))
    assert rec["status"] == "done" and rec["restarted"], rec.get("error")
    assert rec["resumed_from"] == "restart_000000010.nc"      # the end of the half run
    with xr.open_dataset(tmp_path / "straight" / "fields.nc") as a, \
            xr.open_dataset(tmp_path / "killed" / "fields.nc") as b:
        assert a.sizes["time"] == b.sizes["time"] == 4
        for v in ("thickness", "concentration", "u", "v"):
            assert np.array_equal(a[v].values, b[v].values, equal_nan=True), v


@pytest.mark.slow
def test_four_members_on_two_workers_match_runs_alone(tmp_path, own_taichi):
    """... and their loads on a pile (docs/loads.md) too, with the loads' statistics."""
    case = _case(tmp_path, SWEEP + PILE)
    out = tmp_path / "ens"
    r = _cli("ensemble", case, "--workers", 2, "--out", out, "--dashboard", "none")
    assert r.returncode == 0, r.stderr
    assert "4 of 4 members done" in r.stdout
    index = json.loads((out / "ensemble.json").read_text())
    assert [m["status"] for m in index["members"]] == ["done"] * 4
    ds = xr.open_zarr(out / "ensemble.zarr", decode_times=False).load()
    assert ds.sizes["member"] == 4 and list(ds["member"].values) == [0, 1, 2, 3]
    ms = members_of(load_ensemble(case))
    assert list(ds["wind_speed"].values) == [m.overrides["wind.speed"] for m in ms]
    assert list(ds["physics_drag_air"].values) == [m.overrides["physics.drag_air"] for m in ms]
    assert ds["physics_drag_air"].attrs["case_key"] == "physics.drag_air"
    assert np.array_equal(ds["wind_perturbation_u"].values,
                          np.stack([m.values["_series"][1] for m in ms]))
    assert list(ds["member_status"].values) == ["done"] * 4
    pids = {json.loads((out / "members" / f"{i:03d}" / "member.json").read_text())["pid"]
            for i in range(4)}
    assert len(pids) == 2                               # both workers ran members
    for m in ms:                                    # bit for bit, every member
        over = dict(m.overrides)
        over["wind.perturbation"] = str(out / "perturbations" / over["wind.perturbation"])
        alone = _alone(case, over, tmp_path / f"alone{m.index}")
        for v in ("thickness", "concentration", "u", "v", "ice_thickness"):
            assert np.array_equal(ds[v].sel(member=m.index).values, alone.fields[v].values,
                                  equal_nan=True), v   # u, v: NaN in open water
        with xr.open_dataset(tmp_path / f"alone{m.index}" / "series_P.nc") as s:
            assert np.array_equal(ds["series_thickness"].sel(member=m.index, station="P")
                                  .values, s["thickness"].values)
        with xr.open_dataset(tmp_path / f"alone{m.index}" / "loads_pile.nc") as s:
            for v in ("force", "ice_thickness", "failure_mode", "lockin"):
                assert np.array_equal(ds[f"load_{v}"].sel(member=m.index, structure="pile")
                                      .values, s[v].values, equal_nan=True), v
    assert not np.array_equal(ds["thickness"].sel(member=0), ds["thickness"].sel(member=2))
    with xr.open_dataset(out / "statistics.nc") as st:  # against numpy over the members
        h = ds["thickness"].values
        assert np.allclose(st["thickness_mean"].values, h.mean(0), rtol=1e-13, atol=1e-15)
        assert np.allclose(st["thickness_spread"].values, h.std(0, ddof=1), rtol=1e-10,
                           atol=1e-15)
        p = np.percentile(h, [10, 50, 90], axis=0)
        assert np.allclose(st["thickness_percentile"].values, p, rtol=1e-12, atol=1e-15)
        assert list(st["percentile"].values) == [10, 50, 90]
        assert st.attrs["ensemble_members"] == 4
        f = ds["load_force"].sel(structure="pile").values
        assert f.max() > 0
        assert np.allclose(st["load_force_mean"].sel(structure="pile"), f.mean(0),
                           rtol=1e-13, atol=0)
        assert np.allclose(st["load_force_percentile"].sel(structure="pile"),
                           np.percentile(f, [10, 50, 90], axis=0), rtol=1e-12, atol=0)
        mode = ds["load_failure_mode"].sel(structure="pile").values
        assert np.array_equal(st["load_failure_mode_fraction"].sel(
            structure="pile", failure_mode_state="crushing").values * 4, (mode == 2).sum(0))
    assert (out / "series_P_ensemble.png").stat().st_size > 10000
    assert (out / "loads_pile_ensemble.png").stat().st_size > 10000
    # a rerun skips the members done: no member runs again, the results are rebuilt
    stamps = [(out / "members" / f"{i:03d}" / "fields.nc").stat().st_mtime_ns for i in range(4)]
    r = _cli("ensemble", case, "--workers", 1, "--out", out, "--dashboard", "none")
    assert r.returncode == 0, r.stderr
    assert "4 of 4 members done (4 from an earlier run)" in r.stdout
    assert stamps == [(out / "members" / f"{i:03d}" / "fields.nc").stat().st_mtime_ns
                      for i in range(4)]
    again = xr.open_zarr(out / "ensemble.zarr", decode_times=False).load()
    assert np.array_equal(again["thickness"].values, ds["thickness"].values)
    # another ensemble into the same directory is refused, nothing touched
    r = _cli("ensemble", _case(tmp_path, SWEEP.replace("seed = 7", "seed = 8"), "b.toml"),
             "--out", out, "--dashboard", "none")
    assert r.returncode == 2 and "run with other overrides" in r.stderr


KILL = """
[ensemble]
[[ensemble.member]]
"wind.speed" = 8.0
[[ensemble.member]]
"physics.drag_air" = 0.5
[[ensemble.member]]
"wind.speed" = 12.0
[[ensemble.member]]
"solver.cfl_max" = 1.0e-4
"""


@pytest.mark.slow
def test_killed_worker_and_failed_members(tmp_path):
    """Member 0's worker is killed while it runs (the run has started: its run.log is
    there) and the scheduler runs it again.  Member 1 has an impossible value (found
    before the runs), member 3 trips the CFL guard on its worker: both are reported with
    their overrides, the others finish, and the combined dataset marks them missing."""
    from distributed import Client, LocalCluster
    case = _case(tmp_path, KILL)
    out = tmp_path / "ens"
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=None)
    client = Client(cluster)
    try:
        proc = subprocess.Popen([sys.executable, "-m", "taichi_ice", "ensemble", str(case),
                                 "--scheduler", cluster.scheduler_address, "--out", str(out)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                cwd=ROOT)
        started = out / "members" / "000" / "run.log"
        deadline = time.time() + 240
        killed = None
        while killed is None and time.time() < deadline and proc.poll() is None:
            if started.is_file():
                pids = client.run(os.getpid)
                for addr, keys in client.processing().items():
                    if any("member-000" in str(k) for k in keys):
                        killed = pids[addr]
                        os.kill(killed, signal.SIGKILL)
            time.sleep(0.1)
        assert killed is not None, "member 0 never ran"
        stdout, stderr = proc.communicate(timeout=300)
    finally:
        client.close()
        cluster.close()
    assert proc.returncode == 3, stderr
    assert "2 of 4 members done, 2 failed" in stdout
    lines = [l for l in stderr.splitlines() if l.startswith("taichi-ice: member")]
    assert len(lines) == 2
    assert "member 001 failed (physics.drag_air=0.5)" in lines[0] and "<= 0.1" in lines[0]
    assert "member 003 failed (solver.cfl_max=0.0001)" in lines[1]
    assert "cells" in lines[1]
    rec0 = json.loads((out / "members" / "000" / "member.json").read_text())
    assert rec0["status"] == "done" and rec0["restarted"] and rec0["pid"] != killed
    ds = xr.open_zarr(out / "ensemble.zarr", decode_times=False).load()
    assert list(ds["member_status"].values) == ["done", "failed", "done", "failed"]
    assert "physics.drag_air" in ds["member_error"].values[1]
    h = ds["thickness"].values
    assert np.isfinite(h[[0, 2]]).all() and np.isnan(h[[1, 3]]).all()
    assert not [v for v in ds.variables if v.startswith("load_")]     # no structures
    assert "structure" not in ds.dims and not list(out.glob("loads_*"))
    assert list(ds["wind_speed"].values) == [8.0, 10.0, 12.0, 10.0]   # the case's 10
    with xr.open_dataset(out / "statistics.nc") as st:
        assert st.attrs["ensemble_members"] == 2
        assert np.allclose(st["thickness_mean"].values, h[[0, 2]].mean(0), rtol=1e-13)


# ----------------------------------------------------------------------- perturbed wind

def test_wind_scale_and_perturbation_on_every_wind(arch, tmp_path):
    """wind = wind.scale x the case's wind + the wind.perturbation series (linear in time,
    at the middle of the coming step), for the uniform wind (set once, so the perturbation
    must not accumulate over steps) and for the analytic Hunke wind (a kernel fills it:
    the scale-and-add kernel of forcing/sources.py)."""
    from conftest import FIXED_SOLVE_TABLE
    from taichi_ice.config import load_case
    from taichi_ice.core.model import Model
    from taichi_ice.forcing.sources import wind_vector
    path = tmp_path / "pert.csv"
    times = np.array([0.0, 600.0, 1200.0])
    du, dv = np.array([1.0, -2.0, 0.5]), np.array([0.0, 3.0, -1.0])
    write_wind_series(path, times, du, dv, "test")
    small = {"domain": {"length_x": 8000.0, "length_y": 8000.0}, "grid": {"dx": 2000.0},
             "time": {"dt": 200.0, "duration": 1200.0}, "solver": FIXED_SOLVE_TABLE}
    base = {**small, "wind": {"speed": 8.0, "direction": 200.0}}
    pert = {**small, "wind": {"speed": 8.0, "direction": 200.0, "scale": 0.75,
                              "perturbation": str(path)}}
    m0, m = Model(load_case(base)), Model(load_case(pert))
    u0, v0 = wind_vector(8.0, 200.0)
    for step in range(4):               # the wind of the step taken last (or the first)
        t = (max(step, 1) - 0.5) * 200.0
        eu, ev = np.interp(t, times, du), np.interp(t, times, dv)
        np.testing.assert_allclose(m.grid.wind_u.to_numpy(), 0.75 * u0 + eu, rtol=1e-6)
        np.testing.assert_allclose(m.grid.wind_v.to_numpy(), 0.75 * v0 + ev, rtol=1e-6)
        np.testing.assert_allclose(m0.grid.wind_u.to_numpy(), u0, rtol=1e-6)
        m.step()
        m0.step()
    hunke = {**small, "wind": {"kind": "hunke2001"}}
    h0 = Model(load_case(hunke))
    h = Model(load_case({**hunke, "wind": {"kind": "hunke2001", "scale": 0.5,
                                           "perturbation": str(path)}}))
    eu, ev = np.interp(100.0, times, du), np.interp(100.0, times, dv)
    np.testing.assert_allclose(h.grid.wind_u.to_numpy(), 0.5 * h0.grid.wind_u.to_numpy() + eu,
                               rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(h.grid.wind_v.to_numpy(), 0.5 * h0.grid.wind_v.to_numpy() + ev,
                               rtol=1e-6, atol=1e-6)
