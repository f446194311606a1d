"""The landfast-ice steps of ``tools/validate.py`` (issue 21, part 3): the seabed stress of
grounded ridges (Lemieux et al. 2015; CICE's LKD) against its formula, a shoal basin that
holds its ice under an offshore wind and lets it go under a stronger one, and the Bohai
case with the stress on and off.  See docs/landfast.md.

Each step has validate.py's signature ``step(quick, out, res, figs)``; :func:`report`
gives their section of report.md.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

CASES = Path(__file__).resolve().parents[1] / "cases"
K1, K2, ALPHA, U0, MAX_DEPTH = 7.5, 15.0, 20.0, 5e-5, 30.0      # CICE's defaults

# the shoal basin: 24 x 6 cells of 1 km; 1.5 m of water west of the grounding line at
# x = 8 km, 40 m east of it; compact 0.25 m ice west of x = 16 km, open water beyond
LX, LY, DX, XG, X_ICE = 24000.0, 6000.0, 1000.0, 8000.0, 16000.0
H_SHOAL, H_DEEP, THICK = 1.5, 40.0, 0.25
SHALLOW = 10.0            # m: the Liaodong Bay fast-ice belt lies in water shallower
FAST_SPEED = 5e-4         # m/s: landfast where the day's mean speed is below (Lemieux 2015)

BOUNDS = {
    "seabed_0d.max_relative_error": (0.0, 1e-9),
    "seabed_0d.creep_relative_error": (0.0, 0.05),
    "shoal.10.shoal_speed_max": (0.0, 1e-4),
    "shoal.10.deep_over_free_drift": (0.95, 1.05),
    "shoal.10.fast_extent_km": (7.0, 8.0),
    "shoal.14.shoal_speed_max": (0.0, 1e-4),
    "shoal.14.fast_extent_km": (7.0, 8.0),
    "shoal_persist.14.fast_extent_km": (6.0, 8.0),
    "shoal_persist.14.shoal_speed_max": (0.0, 1e-4),
    "shoal_persist.10.fast_extent_km": (8.0, 8.0),
    "shoal_persist.10.shoal_speed_max": (0.0, 1e-4),
    "shoal.24.shoal_speed_min": (0.2, math.inf),
    "shoal.30.shoal_speed_min": (0.3, math.inf),
    "bohai_landfast.x5.off.fast_area_shallow_km2": (0.0, 0.0),
    "bohai_landfast.x5.off.fast_area_deep_km2": (0.0, 0.0),
    "bohai_landfast.x5.on.fast_area_deep_km2": (0.0, 0.0),
    "bohai_landfast.x5.on.fast_area_shallow_km2": (1.0, math.inf),
}
PERSIST = {14.0: (12.0, 48.0), 10.0: (None, 48.0)}   # wind: hours (quick, full)


def stress_factor(h, n, hw):
    """Lemieux et al. (2015), Eq. 11-12 (numpy): T_b in N/m2."""
    tb = K2 * np.maximum(0.0, h - n * hw / K1) * np.exp(-ALPHA * (1.0 - n))
    return np.where(hw < MAX_DEPTH, tb, 0.0)


def seabed_0d(quick: bool, out: Path, res: dict, figs: dict) -> None:
    """The kernel's T_b on 2000 faces of random (h, N, h_w) against the formula; and one
    face of grounded ice under a steady wind (a 1 x 1 slab on a 4 x 4 grid's interior:
    every cell alike, no internal force) against the creep speed where the seabed stress
    balances the wind, u = u0 tau / (T_b - tau)."""
    from taichi_ice import backend
    from taichi_ice.config import load_case
    from taichi_ice.core.grid import Grid
    from taichi_ice.core.kernels import seabed
    from taichi_ice.core.model import Physics
    backend.restart()
    phys = Physics(load_case({"physics": {"seabed_stress": True}}))
    rng = np.random.default_rng(3)
    nx, ny = 41, 50
    h = rng.uniform(0.0, 4.0, (nx, ny))
    n = rng.uniform(0.5, 1.0, (nx, ny))
    d = rng.uniform(1.0, 40.0, (nx, ny))
    g = Grid(nx, ny, 1000.0, 1000.0)
    g.thickness.from_numpy(h)
    g.concentration.from_numpy(n)
    g.enable_seabed(d)
    g.rx = g.ry = 0                # a footprint of the face's two cells: CICE's rule
    seabed.factors(g, phys)
    tu = g.seabed_u.to_numpy()[1:-1]
    ref = stress_factor(np.maximum(h[1:], h[:-1]), np.maximum(n[1:], n[:-1]),
                        np.minimum(d[1:], d[:-1]))
    err = float(np.max(np.abs(tu - ref) / np.maximum(ref, 1e-30)) if (ref > 0).any() else 0)
    res["seabed_0d"] = {"faces": int(tu.size), "grounded_faces": int((ref > 0).sum()),
                        "max_relative_error": err}
    # the creep of the interior of a uniform grounded sheet: the shoal basin all shoal
    tb, speed = _uniform_creep(out, 10.0)
    tau = 1.29 * 0.0015 * 100.0
    creep = U0 * tau / (tb - tau)
    res["seabed_0d"].update(creep_model=speed, creep_analytic=creep, stress_factor=tb,
                            creep_relative_error=abs(speed - creep) / creep)


def _files(out: Path, depth_x) -> tuple[Path, Path]:
    """Bathymetry and ice of the shoal basin (NetCDF on (y, x) in metres)."""
    import xarray as xr
    x = (np.arange(LX / DX) + 0.5) * DX
    y = (np.arange(LY / DX) + 0.5) * DX
    coords = {"x": ("x", x, {"units": "m"}), "y": ("y", y, {"units": "m"})}
    ones = np.ones((len(y), 1))
    folder = out / "runs" / "landfast"
    folder.mkdir(parents=True, exist_ok=True)
    xr.Dataset({"depth": (("y", "x"), depth_x(x)[None, :] * ones, {"units": "m"})},
               coords=coords).to_netcdf(folder / "shoal_depth.nc")
    on = (x < X_ICE)[None, :] * ones
    xr.Dataset({"thickness": (("y", "x"), THICK * on,
                              {"units": "m", "standard_name": "sea_ice_thickness",
                               "cell_methods": "area: mean where sea_ice"}),
                "concentration": (("y", "x"), on, {"units": "1"})},
               coords=coords).to_netcdf(folder / "shoal_ice.nc")
    return folder / "shoal_depth.nc", folder / "shoal_ice.nc"


def _shoal_case(out: Path, wind: float, depth_x, hours: float = 1.0):
    from taichi_ice.config import load_case
    bathy, ice = _files(out, depth_x)
    return load_case({
        "domain": {"length_x": LX, "length_y": LY}, "grid": {"dx": DX},
        "time": {"dt": 60.0, "duration": hours * 3600.0},
        "ice": {"file": str(ice)}, "ocean": {"bathymetry": str(bathy)},
        "wind": {"speed": wind, "direction": 270.0},
        "physics": {"seabed_stress": True, "coriolis": 0.0},
        "solver": {"method": "picard", "tolerance": 1e-6}})


def _model(cfg, every=None, call=None):
    """The case's model after its duration; ``call(model)`` every ``every`` steps."""
    from taichi_ice import backend
    from taichi_ice.core.model import Model
    backend.restart()
    m = Model(cfg)
    for k in range(round(cfg["time"]["duration"] / cfg["time"]["dt"])):
        m.step()
        if every and (k + 1) % every == 0:
            call(m)
    return m


def _extent(m) -> float:
    """The fast ice's extent (km): the coast to the last x-face of row 0 that moves at
    most 1e-4 m/s before the first that moves faster."""
    u = m.grid.u.to_numpy()
    moving = np.flatnonzero(np.abs(u[1:, 0]) > 1e-4)
    return float(moving[0] if len(moving) else len(u) - 1) * DX / 1000.0


def _uniform_creep(out: Path, wind: float) -> tuple[float, float]:
    m = _model(_shoal_case(out, wind, lambda x: np.full_like(x, H_SHOAL), 0.5))
    u, tb = m.grid.u.to_numpy(), m.grid.seabed_u.to_numpy()
    return float(tb[3, 3]), float(u[3, 3])


def shoal(quick: bool, out: Path, res: dict, figs: dict) -> None:
    """The shoal basin for an hour under offshore winds of 10 to 30 m/s: the shoal's
    interior (x = 2 to 5 km) holds while the wind stress is below T_b (0.75 N/m2: 19.7
    m/s) and slides beyond; the floe over the deep water drifts with the free-drift
    speed of the drag balance (its mean particle velocity).  The fast ice's extent: the
    distance from the coast to the last x-face of row 0 that moves at most 1e-4 m/s
    before the first that moves faster; then the fast ice kept for hours (:func:`_persist`)."""
    from taichi_ice.core.analytic import free_drift
    winds = (10.0, 14.0, 24.0) if quick else (10.0, 14.0, 24.0, 30.0)
    rows = {}
    for wind in winds:
        cfg = _shoal_case(out, wind, lambda x: np.where(x < XG, H_SHOAL, H_DEEP))
        m = _model(cfg)
        u, tb = m.grid.u.to_numpy(), m.grid.seabed_u.to_numpy()
        p = m.particles.to_numpy()
        deep = p["x"] > XG + 2000.0
        ue, _ = free_drift(cfg)
        shoal_u = np.abs(u[2:6])
        extent = _extent(m)
        key = f"shoal.{wind:g}"
        res[key] = {"wind_stress": 1.29 * 0.0015 * wind * wind,
                    "stress_factor": float(tb[2:6].mean()),
                    "shoal_speed_max": float(shoal_u.max()),
                    "shoal_speed_min": float(shoal_u.min()), "fast_extent_km": extent,
                    "deep_speed": float(np.mean(p["u"][deep])), "free_drift": ue,
                    "deep_over_free_drift": float(np.mean(p["u"][deep]) / ue),
                    "unconverged": int(m.solver_stats["unconverged"])}
        rows[wind] = m.grid.cell_velocity()[0].mean(axis=1)
    series = {}
    for wind, hours in PERSIST.items():
        hours = hours[0] if quick else hours[1]
        if hours:
            series[wind] = _persist(out, wind, hours, res)
    figs["shoal"] = _shoal_figure(out / "landfast_shoal.png", rows, series)


def _persist(out: Path, wind: float, hours: float, res: dict) -> list:
    """The shoal basin for ``hours`` under ``wind``: the fast ice's extent each hour.  The
    grounding line's flaw lead opens over the G2P footprint (the particles there see the
    floe's faces) and the fast ice behind it must stay (kernels/seabed.py)."""
    cfg = _shoal_case(out, wind, lambda x: np.where(x < XG, H_SHOAL, H_DEEP), hours)
    per_hour = round(3600.0 / cfg["time"]["dt"])
    track = [(0.0, XG / 1000.0)]
    m = _model(cfg, per_hour, lambda m: track.append((len(track), _extent(m))))
    u = m.grid.u.to_numpy()
    res[f"shoal_persist.{wind:g}"] = {
        "hours": hours, "wind_stress": 1.29 * 0.0015 * wind * wind,
        "fast_extent_km": _extent(m), "shoal_speed_max": float(np.abs(u[2:6]).max()),
        "min_extent_km": min(e for _, e in track),
        "unconverged": int(m.solver_stats["unconverged"])}
    return track


def _bohai_files(out: Path, factor: float) -> Path:
    """The Bohai stand-in ice with its thickness times ``factor``."""
    import xarray as xr
    ds = xr.open_dataset(CASES / "bohai" / "ice_standin_20040122.nc").load()
    ds["thickness"] = (ds["thickness"] * factor).assign_attrs(ds["thickness"].attrs)
    path = out / "runs" / "landfast" / f"bohai_ice_x{factor:g}.nc"
    path.parent.mkdir(parents=True, exist_ok=True)
    ds.to_netcdf(path)
    return path


def bohai_landfast(quick: bool, out: Path, res: dict, figs: dict) -> None:
    """The Bohai case (72 h) with the seabed stress on and off, with the shipped stand-in
    ice (at most 0.2 m: below h_c = N h_w / k1 >= 0.38 m in the case's >= 3 m of water,
    so nothing can ground) and with that ice five times as thick (1 m at most).  Landfast: a
    cell with ice (N > 0.15) whose mean speed over the last 24 h is below 5e-4 m/s; its
    area in water shallower than 10 m and deeper."""
    variants = {"x5": ["ice.file=" + repr(str(_bohai_files(out, 5.0)))]}
    if not quick:
        variants["shipped"] = []
    maps = {}
    for name, over in variants.items():
        for on in (True, False):
            flag = ["physics.seabed_stress=" + ("true" if on else "false")]
            ds, summary = _run_case("bohai.toml", over + flag, out,
                                   f"bohai_landfast_{name}_{'on' if on else 'off'}")
            fast, depth, area = _fast_ice(ds)
            speed = _day_speed(ds)
            ice = _ice(ds)
            tag = f"bohai_landfast.{name}.{'on' if on else 'off'}"
            res[tag] = {"fast_area_shallow_km2": float(area[fast & (depth < SHALLOW)].sum() / 1e6),
                        "fast_area_deep_km2": float(area[fast & (depth >= SHALLOW)].sum() / 1e6),
                        "ice_area_shallow_km2": float(area[ice & (depth < SHALLOW)].sum() / 1e6),
                        "speed_shallow": float(np.mean(speed[ice & (depth < SHALLOW)])),
                        "speed_deep": float(np.mean(speed[ice & (depth >= SHALLOW)])),
                        "slowest_shallow": float(np.min(speed[ice & (depth < SHALLOW)])),
                        "unconverged": int(summary.get("solver", {}).get("unconverged", 0))}
            maps[(name, on)] = (ds, fast)
    figs["bohai_landfast"] = _bohai_figure(out / "landfast_bohai.png", maps)


def _run_case(case: str, overrides: list, out: Path, name: str):
    """A case run in this process into ``out/runs/name``: (fields, summary)."""
    from taichi_ice import backend
    from taichi_ice.config import load_case
    from taichi_ice.driver.simulation import Simulation
    cfg = load_case(CASES / case, ["output.pictures=false", *overrides])
    backend.restart()
    sim = Simulation(cfg, out / "runs" / name)
    return sim.run().fields.load(), sim.summary


def _ice(ds):
    return ds["concentration"].isel(time=-1).values > 0.15


def _day_speed(ds):
    """The ice's mean speed over the run's last 24 h (m/s), (lat, lon)."""
    last = ds.isel(time=slice(-25, None))
    return np.hypot(last["u"], last["v"]).mean("time").values


def _fast_ice(ds):
    """(landfast cells, depth, cell area), (lat, lon): ice whose mean speed over the
    run's last 24 h is below FAST_SPEED."""
    fast = _ice(ds) & (_day_speed(ds) < FAST_SPEED)
    return fast, ds["depth"].values, ds["cell_area"].values


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _shoal_figure(path: Path, rows: dict, series: dict) -> str:
    plt = _plt()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 3.6), width_ratios=(3, 2))
    x = (np.arange(len(next(iter(rows.values())))) + 0.5) * DX / 1000.0
    for wind, u in rows.items():
        ax.semilogy(x, np.maximum(np.abs(u), 1e-7), marker="o", ms=3, label=f"{wind:g} m/s")
    ax.axvline(XG / 1000.0, color="k", ls="--", lw=0.8)
    ax.axhline(1e-4, color="grey", ls=":", lw=0.8)
    ax.set_xlabel("x (km): 1.5 m of water west of the dashed line, 40 m east")
    ax.set_ylabel("|u| (m/s), row mean")
    ax.set_title("Shoal basin after 1 h of offshore wind (seabed stress on)", fontsize=10)
    ax.legend(fontsize=8)
    for wind, track in series.items():
        t, e = zip(*track)
        bx.plot(t, e, marker=".", label=f"{wind:g} m/s")
    bx.set_ylim(0, XG / 1000.0 + 0.5)
    bx.set_xlabel("hours")
    bx.set_ylabel("fast ice from the coast (km)")
    bx.set_title("Does it stay fast? (grounding line 8 km)", fontsize=10)
    bx.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path.name


def _red():
    from matplotlib.colors import ListedColormap
    return ListedColormap(["red"])


def _bohai_figure(path: Path, maps: dict) -> str:
    plt = _plt()
    fig, axes = plt.subplots(1, len(maps), figsize=(4.2 * len(maps), 3.6), squeeze=False)
    for ax, ((name, on), (ds, fast)) in zip(axes[0], maps.items()):
        lon, lat = ds["lon"].values, ds["lat"].values
        land = ds["land_mask"].values > 0
        ax.pcolormesh(lon, lat, ds["concentration"].isel(time=-1).values, cmap="Blues",
                      vmin=0, vmax=1, shading="auto")
        ax.pcolormesh(lon, lat, np.ma.masked_where(~land, land), cmap="Greys", vmin=0,
                      vmax=2, shading="auto")
        ax.contour(lon, lat, np.where(land, np.nan, ds["depth"].values), levels=[SHALLOW],
                   colors="k", linewidths=0.6)
        ax.pcolormesh(lon, lat, np.ma.masked_where(~fast, fast), cmap=_red(), vmin=0,
                      vmax=1, shading="auto")
        ax.set_xlim(119.5, 122.5)
        ax.set_ylim(39.0, 41.0)
        ax.set_title(f"{name} ice, seabed stress {'on' if on else 'off'}", fontsize=9)
    fig.suptitle("Liaodong Bay at 72 h: ice concentration (blue), landfast ice (red), "
                 "10 m isobath (black), land (grey)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path.name


def report(flat: dict, g) -> list[str]:
    """The landfast section of report.md (empty without its figures)."""
    if not any(k.startswith(("seabed_0d.", "shoal.", "bohai_landfast.")) for k in flat):
        return []
    lines = ["## Landfast ice: seabed stress (docs/landfast.md)", ""]
    if "seabed_0d.max_relative_error" in flat:
        lines += [f"0-D: the kernel's T_b on {flat['seabed_0d.faces']} faces of random h, N, "
                  f"h_w ({flat['seabed_0d.grounded_faces']} grounded) against Lemieux et al. "
                  f"(2015) Eq. 11-12: largest relative error "
                  f"{g('seabed_0d.max_relative_error')}.  A uniform grounded sheet (T_b = "
                  f"{g('seabed_0d.stress_factor')} N/m2) under 10 m/s creeps at "
                  f"{g('seabed_0d.creep_model')} m/s against u0 tau / (T_b - tau) = "
                  f"{g('seabed_0d.creep_analytic')} m/s.", ""]
    winds = sorted({float(k.split(".")[1]) for k in flat if k.startswith("shoal.")})
    kept = sorted({float(k.split(".")[1]) for k in flat if k.startswith("shoal_persist.")})
    if winds:
        lines += ["Shoal basin, 1 h (1.5 m of water west of x = 8 km, 40 m east; 0.25 m "
                  "compact ice west of 16 km): the shoal's interior speed (x = 2-5 km), the "
                  "fast ice's extent from the coast and the deep floe's mean speed against "
                  "free drift.", "",
                  "| wind (m/s) | tau_a (N/m2) | T_b at the end (N/m2) | shoal's fastest "
                  "(m/s) | shoal's slowest (m/s) | fast extent (km) | deep / free drift |",
                  "|---|---|---|---|---|---|---|"]
        for w in winds:
            p = f"shoal.{w:g}."
            lines.append(f"| {w:g} | {g(p + 'wind_stress')} | {g(p + 'stress_factor')} | "
                         f"{g(p + 'shoal_speed_max')} | {g(p + 'shoal_speed_min')} | "
                         f"{g(p + 'fast_extent_km')} | {g(p + 'deep_over_free_drift')} |")
        if kept:
            lines += ["", "Kept under the wind: the fast ice's extent (of the 8 km shoal) "
                      "at the end and its least on the hour.", "",
                      "| wind (m/s) | tau_a (N/m2) | hours | extent at the end (km) | "
                      "least (km) | shoal's fastest, x = 2-5 km (m/s) |",
                      "|---|---|---|---|---|---|"]
            for w in kept:
                p = f"shoal_persist.{w:g}."
                lines.append(f"| {w:g} | {g(p + 'wind_stress')} | {g(p + 'hours')} | "
                             f"{g(p + 'fast_extent_km')} | {g(p + 'min_extent_km')} | "
                             f"{g(p + 'shoal_speed_max')} |")
        lines += ["", "![shoal](landfast_shoal.png)", ""]
    rows = sorted({k.split(".")[1] for k in flat if k.startswith("bohai_landfast.")})
    if rows:
        lines += ["Bohai, 72 h: landfast area (mean speed below 5e-4 m/s over the last day, "
                  "N > 0.15) in water shallower and deeper than 10 m.", "",
                  "| ice | seabed stress | fast < 10 m (km2) | fast >= 10 m (km2) | "
                  "ice < 10 m (km2) | mean speed < 10 m (m/s) | slowest < 10 m | "
                  "mean speed >= 10 m |", "|---|---|---|---|---|---|---|---|"]
        for name in rows:
            for on in ("on", "off"):
                p = f"bohai_landfast.{name}.{on}."
                lines.append(f"| {name} | {on} | {g(p + 'fast_area_shallow_km2')} | "
                             f"{g(p + 'fast_area_deep_km2')} | "
                             f"{g(p + 'ice_area_shallow_km2')} | {g(p + 'speed_shallow')} | "
                             f"{g(p + 'slowest_shallow')} | {g(p + 'speed_deep')} |")
        lines += ["", "![bohai landfast](landfast_bohai.png)", ""]
    return lines
