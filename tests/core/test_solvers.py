"""The momentum solvers (taichi_ice/core/solvers.py): the residual against a problem whose exact
discrete solution is known, each method falling to the tolerance there, the methods
agreeing with each other, and the diagnostics a run writes (summary.json, run.log,
fields.nc) with solver.stop_unconverged's exit 3."""
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

from conftest import ROOT
from taichi_ice.core import solvers
from taichi_ice.config import load_case
from taichi_ice.core.model import Model

METHODS = ("picard", "jfnk", "mevp", "aevp")


def _basin(**over):
    cfg = {"domain": {"length_x": 8000.0, "length_y": 6000.0},
           "grid": {"dx": 400.0, "dy": 400.0}, "time": {"dt": 60.0, "duration": 600.0},
           "wind": {"speed": 12.0, "direction": 270.0}, "physics": {"coriolis": 0.0}}
    for key, value in over.items():
        section, name = key.split("__")
        cfg.setdefault(section, {})[name] = value
    return load_case(cfg)


def _free_drift_speed(cfg) -> float:
    """1-D free drift under a wind along x: rho_a C_a (W - U)^2 = rho_w C_w U^2."""
    ph = cfg["physics"]
    ka, kw = ph["rho_air"] * ph["drag_air"], ph["rho_water"] * ph["drag_water"]
    return cfg["wind"]["speed"] * math.sqrt(ka) / (math.sqrt(ka) + math.sqrt(kw))


@pytest.mark.parametrize("method", METHODS)
def test_residual_vanishes_at_the_exact_discrete_solution(arch, method, fp_tol):
    """No internal stress (strength 0), a wind along x, no Coriolis, no current, and the
    half-step starting from free drift: every row is 1-D and U = the free drift, V = 0 is
    the exact discrete solution.  The residual is round-off there and the drift's inertia
    plus the wind stress at rest; from rest, the solver drives it below the tolerance, and U to free drift."""
    tol = 1e-6 if fp_tol < 1e-9 else 1e-4
    cfg = _basin(solver__method=method, solver__tolerance=tol, solver__iterations=50,
                 solver__evp_iterations=2000, solver__residual_floor=0.0,
                 solver__evp_alpha=30.0,     # no stress to keep stable; mevp's error falls
                 physics__advection=False)   # as (1 - 1/beta)^p; (U.grad)U of the drift
                                             # is not 0 at the walls
    m = Model(cfg)
    g = m.grid
    nx, ny = g.nx, g.ny
    g.mass.from_numpy(np.full((nx, ny), 900.0 * 0.5))
    g.strength_raw.fill(0.0)
    fd = _free_drift_speed(cfg)
    um = g.umask.to_numpy()
    g.u_old.from_numpy(fd * um.astype(float))
    g.v_old.fill(0.0)
    dt = 0.5 * m.dt
    g.u.from_numpy(fd * um.astype(float))
    g.v.fill(0.0)
    exact, exact_scaled = solvers.residuals(m, dt)
    g.u.fill(0.0)
    at_rest, at_rest_scaled = solvers.residuals(m, dt)
    ph = cfg["physics"]
    # at rest the U rows are left with the drift's inertia and the wind stress; the V
    # rows balance (RMS over both).  Scaled by the row's diagonal: the mass and the
    # wind drag's Newton derivative at rest, 2 rho_a C_a W (the water's is 0 at rest)
    ka = ph["rho_air"] * ph["drag_air"]
    row = 450.0 * fd / dt + ka * 12.0 ** 2
    diag = 450.0 / dt + 2.0 * ka * 12.0
    n_u, n_v = int(um.sum()), int(g.vmask.to_numpy().sum())
    share = math.sqrt(n_u / (n_u + n_v))
    assert at_rest == pytest.approx(row * share, rel=1e-5)
    assert at_rest_scaled == pytest.approx(row / diag * share, rel=1e-5)
    assert exact <= 1e3 * fp_tol * at_rest, (exact, at_rest)
    assert exact_scaled <= 1e3 * fp_tol * at_rest_scaled, (exact_scaled, at_rest_scaled)
    res = m.solver.solve(dt, True)
    assert res.converged and res.final <= tol * res.initial, res
    assert res.initial == pytest.approx(at_rest_scaled, rel=1e-9)
    u = g.u.to_numpy()[1:-1]
    np.testing.assert_allclose(u, fd, rtol=30 * tol)
    assert np.abs(g.v.to_numpy()).max() <= 1e-6 * fd


def test_methods_agree_at_convergence(cpu_arch):
    """Compact ice with Hibler's strength pushed against a wall: picard, jfnk, mevp and aevp,
    each converged to a relative residual of 1e-3 in every solve of 10 steps, end within
    1 % of each other (relative L2 of the velocity)."""
    out = {}
    for method in METHODS:
        m = Model(_basin(physics__strength="hibler", ice__thickness=0.3,
                         solver__tolerance=1e-3, solver__iterations=400,
                         solver__evp_iterations=4000, solver__method=method))
        for _ in range(10):
            m.step()
        st = m.solver_stats
        assert st["unconverged"] == 0 and st["relative_max"] <= 1e-3, (method, st)
        out[method] = np.concatenate([m.grid.u.to_numpy().ravel(), m.grid.v.to_numpy().ravel()])
    ref = out["picard"]
    scale = np.linalg.norm(ref)
    assert scale > 0
    for method in METHODS[1:]:
        assert np.linalg.norm(out[method] - ref) / scale < 0.01, method


@pytest.mark.parametrize("method", ("picard", *(pytest.param(m, marks=pytest.mark.slow)
                                                for m in ("aevp", "jfnk"))))
def test_line_layouts_give_the_same_velocities(cpu_arch, method):
    """solver.lines: the CPU's blocks of x-lines and the GPU's coalesced layout (one line
    per thread, y-line scratch [face, column]) do the same arithmetic on every line, so
    picard (the sweeps themselves) and aevp (which parks its new V in the y-line
    scratch; slow layer: vulkan, coalesced by default, runs aevp in the default layer's
    test_residual_vanishes_at_the_exact_discrete_solution) end 3 steps of compact Hibler ice the same, to round-off.  Not bitwise in
    general: the two layouts' Thomas loops are different code, which the compiler may
    contract differently (an ulp), and tolerance-stopped solves carry such an ulp on
    (jfnk here: ~1e-11 of the speed, measured; 32 s, so in the slow layer; JFNK's
    preconditioner runs the same line functions); 1e-9 still catches any indexing slip,
    which is O(1)."""
    out = {}
    for lines in ("blocks", "coalesced"):
        m = Model(_basin(physics__strength="hibler", ice__thickness=0.3,
                         solver__tolerance=1e-3, solver__method=method,
                         solver__lines=lines))
        assert m.grid.coalesced == (lines == "coalesced")
        for _ in range(3):
            m.step()
        out[lines] = np.concatenate([m.grid.u.to_numpy().ravel(), m.grid.v.to_numpy().ravel()])
    scale = np.max(np.abs(out["blocks"]))
    assert scale > 0.01                                   # the ice moves
    assert np.max(np.abs(out["coalesced"] - out["blocks"])) <= 1e-9 * scale


def _cli(*args, cwd):
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "taichi_ice", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)


def test_unconverged_solves_are_reported_or_stop_the_run(tmp_path):
    """One Picard iteration against a tolerance it cannot meet: summary.json counts the
    unconverged solves, run.log warns once and then once per output record, fields.nc
    carries the iterations and residuals per record; with solver.stop_unconverged the run
    stops at the first with one line and exit code 3."""
    case = ROOT / "cases" / "ridging.toml"
    sets = ["time.duration=360", "output.interval=126", "output.pictures=false",
            "domain.length_x=8000", "domain.length_y=8000", 'physics.strength="hibler"',
            "solver.method=\"picard\"", "solver.iterations=1", "solver.tolerance=1e-6",
            "solver.residual_floor=0",
            'solver.rigid_start="previous"']        # every solve exactly 1 iteration
    args = [a for s in sets for a in ("--set", s)]
    r = _cli("run", str(case), "--out", str(tmp_path / "a"), *args, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "a" / "summary.json").read_text())["solver"]
    assert s["method"] == "picard" and s["solves"] == 2 * 40
    assert s["unconverged"] == s["solves"] and s["iterations_max"] == 1
    assert s["iterations_mean"] == 1.0 and 0 < s["relative_residual_max"]
    assert s["free_drift_starts"] == 0
    log = (tmp_path / "a" / "run.log").read_text().splitlines()
    warnings = [line for line in log if line.startswith("warning:")]
    assert len(warnings) == 1 + 3, warnings          # the first, then one per record
    assert "did not converge in 1 iterations" in warnings[0]
    with xr.open_dataset(tmp_path / "a" / "fields.nc", decode_times=False) as ds:
        assert ds["solver_iterations"].values.tolist() == [0, 1, 1, 1]
        counts = ds["solver_unconverged"].values
        assert counts[0] == 0 and (counts[1:] > 0).all() and counts.sum() == s["solves"]
        assert (ds["solver_residual"].values[1:] > 0).all()
    r = _cli("run", str(case), "--out", str(tmp_path / "b"), *args,
             "--set", "solver.stop_unconverged=true", cwd=tmp_path)
    assert r.returncode == 3, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "step 1 " in lines[0] and "did not converge" in lines[0], lines
    assert "Traceback" not in r.stderr


def _rest_box(rule: str, tolerance: float, iterations: int) -> Model:
    """The solver box of tools/solver_study.py at 8 km (64^2 cells), compact 0.3 m ice
    at rest under the moving cyclone: the start where every viscosity is capped."""
    return Model(load_case(ROOT / "cases" / "box_hunke2001.toml", [
        "domain.length_x=512000", "domain.length_y=512000", "grid.dx=8000", "time.dt=600",
        "time.duration=600", "ice.pattern='uniform'", "ice.thickness=0.3",
        "ice.concentration=1.0", "current.speed=0", "solver.residual_floor=0",
        "solver.method='picard'", f"solver.tolerance={tolerance}",
        f"solver.iterations={iterations}", f"solver.rigid_start='{rule}'"]))


def _first_solve(m: Model):
    """(the result of the model's first solve, U after it); later solves take 1
    iteration (only the first starts rigid)."""
    seen = []
    solve = m.solver.solve

    def first(dt, x_first):
        res = solve(dt, x_first)
        if not seen:
            seen.append((res, np.concatenate([m.grid.u.to_numpy().ravel(),
                                              m.grid.v.to_numpy().ravel()])))
            m.solver.max_iterations = 1
        return res
    m.solver.solve = first
    m.step()
    return seen[0]


def test_a_rigid_start_converges_from_the_free_drift(cpu_arch):
    """From rest Picard creeps: 150 iterations leave the ice far slower than the solution
    (the scaled residual at rest is already as small as at the solution, so the
    tolerance is neither met nor much missed).  Started from the free drift, the first
    solve converges to 1e-3 in a few hundred iterations, at the cyclone's drift."""
    slow = _first_solve(_rest_box("previous", 1e-3, 150))
    res, u = _first_solve(_rest_box("free_drift", 1e-3, 1500))
    assert not slow[0].free_drift and not slow[0].converged, slow[0]
    assert res.free_drift and res.converged and res.iterations < 1000, res
    top = float(np.abs(u).max())
    assert 0.03 < top < 0.1, top
    assert float(np.abs(slow[1]).max()) < 0.3 * top

