"""Pictures without a display (matplotlib's Agg backend).

``thickness_NNNN.png``: the mean-thickness map with velocity arrows at each output time
(Fig. 3 of the paper); ``profile.png``: for a ridging case (drag along x, no Coriolis),
the width-averaged thickness at several times against the analytic ridge of Eq. (21)
(Fig. 2); ``shear.png``: the maximum shear strain rate at the last output time, on a
log scale (linear kinematic features).  With particle data (in memory or
``particles.nc``): ``particles_thickness.png`` and ``particles_concentration.png``, splatted in Taichi (:mod:`taichi_ice.viz.splat`) at exactly
the image's pixel size, and ``particles_*_figure.png``, the same picture on axes in km with
a colour bar.  ``series_<name>.png`` and ``loads_<name>.png``: the point series and the
structure loads (:mod:`taichi_ice.output.points`, :mod:`taichi_ice.output.loads`).  The axes, the land and the writing that every map shares are in
:mod:`taichi_ice.viz.maps`; the tide and lonlat figures in :mod:`taichi_ice.viz.tide_figures`.
"""
from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..core.analytic import ridge_profile  # noqa: E402
from ..domain.base import domain_class  # noqa: E402
from .maps import land_overlay, map_axes, save_map, seconds  # noqa: E402


def is_ridging_case(cfg: dict) -> bool:
    """Closed basin, uniform ice, drag along x only and no Coriolis: Eq. (21) applies."""
    def along_x(speed, direction):
        return speed == 0.0 or abs(math.cos(math.radians(direction))) < 1e-9
    return (cfg["physics"]["coriolis"] == 0.0
            and along_x(cfg["wind"]["speed"], cfg["wind"]["direction"])
            and along_x(cfg["current"]["speed"], cfg["current"]["direction"])
            and (cfg["wind"]["speed"] > 0.0 or cfg["current"]["speed"] > 0.0))


def thickness_map(ds, index: int, path: Path, title: str = "") -> None:
    x, y, xlabel, ylabel, aspect = map_axes(ds)
    h = ds["thickness"].isel(time=index).values
    u, v = ds["u"].isel(time=index).values, ds["v"].isel(time=index).values
    conc = ds["concentration"].isel(time=index).values
    fig, ax = plt.subplots(figsize=(6.4, 5.4), dpi=100)
    ax.set_facecolor("0.85")                                # open water
    vmax = max(float(np.nanmax(ds["thickness"].values)), 1e-6)
    ice = conc > 1e-3
    pc = ax.pcolormesh(x, y, np.where(ice, h, np.nan), shading="nearest", cmap="viridis",
                       vmin=0.0, vmax=vmax)
    land_overlay(ax, ds, x, y)
    fig.colorbar(pc, ax=ax, label="mean ice thickness (m); grey: open water, tan: land")
    step = max(1, int(round(max(len(x), len(y)) / 25)))
    sl = (slice(None, None, step), slice(None, None, step))
    speed = np.where(ice, np.hypot(u, v), 0.0)
    if np.nanmax(speed) > 0:
        ax.quiver(x[::step], y[::step], np.ma.masked_where(~ice, u)[sl],
                  np.ma.masked_where(~ice, v)[sl],
                  color="white", scale_units="width", width=0.003,
                  scale=max(float(np.nanmax(speed)) * 20, 1e-9))
    t = float(seconds(ds)[index])
    ax.set_title(f"{title}  t = {t / 3600:.2f} h  (max |v| {np.nanmax(speed):.3f} m/s)")
    save_map(fig, ax, path, xlabel, ylabel, aspect)


def shear_map(ds, index: int, path: Path, title: str = "") -> Path:
    """The maximum shear strain rate (1/s) on a logarithmic scale, where linear kinematic
    features show first; cells without ice are open water."""
    x, y, xlabel, ylabel, aspect = map_axes(ds)
    shear = ds["shear"].isel(time=index).values
    ice = ds["concentration"].isel(time=index).values > 1e-3
    fig, ax = plt.subplots(figsize=(6.4, 5.4), dpi=100)
    ax.set_facecolor("0.85")
    vals = np.where(ice & (shear > 0), shear, np.nan)
    top = float(np.nanmax(vals)) if np.isfinite(vals).any() else 1e-6
    norm = matplotlib.colors.LogNorm(vmin=top * 1e-3, vmax=top)
    pc = ax.pcolormesh(x, y, np.clip(vals, top * 1e-3, None), shading="nearest",
                       cmap="magma", norm=norm)
    land_overlay(ax, ds, x, y)
    fig.colorbar(pc, ax=ax, label="maximum shear strain rate (1/s); grey: open water")
    t = float(seconds(ds)[index])
    ax.set_title(f"{title}  shear, t = {t / 3600:.2f} h")
    return save_map(fig, ax, path, xlabel, ylabel, aspect)


def ridge_figure(ds, cfg: dict, path: Path) -> dict:
    """Width-averaged thickness at up to six times against Eq. (21); returns the
    figures of merit of the last time (see :func:`ridge_metrics`)."""
    x = ds["x"].values
    ana, edge = ridge_profile(cfg, x)
    xf = np.linspace(0.0, cfg["domain"]["length_x"], 2001)
    anaf, _ = ridge_profile(cfg, xf)
    fig, ax = plt.subplots(figsize=(7.0, 4.2), dpi=100)
    nt = ds.sizes["time"]
    picks = sorted(set(np.linspace(0, nt - 1, min(nt, 6)).round().astype(int)))
    for k in picks:
        prof = ds["thickness"].isel(time=k).mean("y").values
        ax.plot(x / 1000.0, prof, lw=1.2, label=f"t = {ds['time'].values[k] / 3600:.1f} h")
    ax.plot(xf / 1000.0, anaf, "k--", lw=1.5, label="Eq. (21)")
    metrics = ridge_metrics(ds, cfg)
    ax.set_title(f"width-averaged thickness; final L2 {metrics['relative_l2']:.1%}, "
                 f"wall {metrics['wall_model']:.3f} m vs {metrics['wall_analytic']:.3f} m")
    ax.set_xlabel("x (km)")
    ax.set_ylabel("mean ice thickness (m)")
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return metrics


def ridge_metrics(ds, cfg: dict, index: int = -1) -> dict:
    """Relative L2 of the width-averaged thickness against Eq. (21) over the ridge
    (leaving out the two cells nearest the analytic edge), the model's edge (first cell,
    from the upwind side, above half the initial thickness) and the wall values."""
    x = ds["x"].values
    dx = x[1] - x[0]
    prof = ds["thickness"].isel(time=index).mean("y").values
    ana, edge = ridge_profile(cfg, x)
    sel = (ana > 0) & (np.abs(x - edge) > 2 * dx)
    l2 = float(np.sqrt(np.sum((prof[sel] - ana[sel]) ** 2) / np.sum(ana[sel] ** 2)))
    half = 0.5 * cfg["ice"]["thickness"] * cfg["ice"]["concentration"]
    east = ana[-1] >= ana[0]
    order = np.arange(len(x)) if east else np.arange(len(x))[::-1]
    above = order[prof[order] > half]
    model_edge = float(x[above[0]] - (dx / 2 if east else -dx / 2)) if above.size else math.nan
    wall = -1 if east else 0
    return {"relative_l2": l2, "edge_model": model_edge, "edge_analytic": float(edge),
            "wall_model": float(prof[wall]), "wall_analytic": float(ana[wall])}


PARTICLE_FIELDS = ("x", "y", "mass", "density", "ice_thickness", "concentration")


def load_particles(path: Path) -> dict:
    """The splat inputs from a ``particles.nc``; OSError / KeyError / ValueError if the
    file is unreadable or lacks a variable."""
    import xarray as xr
    with xr.open_dataset(path) as pds:
        data = {k: np.asarray(pds[k].values).reshape(-1) for k in PARTICLE_FIELDS}
    n = {k: v.size for k, v in data.items()}
    if len(set(n.values())) > 1:
        raise ValueError(f"particle variables differ in length: {n}")
    return data


def land_mask_of(ds):
    """The fields dataset's ``land_mask`` (dims (y, x), 1 = land) as (nx, ny), or None."""
    if "land_mask" not in ds:
        return None
    lm = ds["land_mask"]
    if "time" in lm.dims:
        lm = lm.isel(time=-1)
    return np.asarray(lm.values).T             # dims (y, x) or (lat, lon)


def particle_pictures(particles: dict, cfg: dict, out: Path, land_mask=None,
                      long_side: int = 1000) -> list[Path]:
    """``particles_<q>.png`` (the splat, row 0 north) and ``particles_<q>_figure.png`` for
    thickness and concentration."""
    from .. import backend
    backend.require()                          # the caller chose the backend
    from .splat import QUANTITIES, save_figure, save_png, splatter
    from ..config import origin
    lx, ly = cfg["domain"]["length_x"], cfg["domain"]["length_y"]
    x0, y0 = origin(cfg)                       # files hold projected positions
    sp = splatter(lx, ly, long_side=long_side, land_mask=land_mask)
    sp.add(np.asarray(particles["x"]) - x0, np.asarray(particles["y"]) - y0,
           *(particles[k] for k in PARTICLE_FIELDS[2:]))
    paths = []
    for q, (_, label) in QUANTITIES.items():
        rgb, vmin, vmax = sp.rgb(q)
        paths.append(save_png(rgb, out / f"particles_{q}.png", vmin, vmax, label))
        n = np.asarray(particles["x"]).size
        paths.append(save_figure(rgb, out / f"particles_{q}_figure.png", lx, ly, vmin, vmax,
                                 label, title=f"{cfg['case']['name']}: {n} particles"))
    return paths


def render_run(ds, cfg: dict, out: Path, particles: dict | None = None) -> list[Path]:
    """All pictures of a run into ``out``; returns their paths.  ``particles``: dict of
    numpy arrays (x, y, mass, density, ice_thickness, concentration); None reads
    ``out/particles.nc`` where it exists (no particle pictures otherwise)."""
    from ..output.variables import native_fields
    out = Path(out)
    ds = native_fields(ds)                           # output.names = "simip" too
    for old in out.glob("thickness_*.png"):         # no stale frames from an earlier run
        old.unlink()
    paths = []
    name = cfg["case"]["name"]
    dom = domain_class(cfg)                          # which maps the domain draws

    def have(*names):                                # output.fields may leave some out
        return all(k in ds for k in names)
    if have("thickness", "u", "v", "concentration") and dom.plane_maps:
        for k in range(ds.sizes["time"]):
            p = out / f"thickness_{k:04d}.png"
            thickness_map(ds, k, p, title=name)
            paths.append(p)
    if have("shear", "concentration"):
        paths.append(shear_map(ds, ds.sizes["time"] - 1, out / "shear.png", title=name))
    if have("ssh", "u_ocean", "v_ocean"):
        from .tide_figures import tide_pictures
        paths += tide_pictures(ds, cfg, out)
    if have("thickness", "concentration") and dom.lonlat_maps:
        from .tide_figures import lonlat_ice_pictures
        paths += lonlat_ice_pictures(ds, cfg, out)
    if "thickness" in ds and is_ridging_case(cfg):
        p = out / "profile.png"
        ridge_figure(ds, cfg, p)
        paths.append(p)
    for spath in sorted(out.glob("series_*.nc")):
        import xarray as xr
        from ..output.points import series_figure
        with xr.open_dataset(spath) as sds:
            paths.append(series_figure(sds.load(), spath.with_suffix(".png"),
                                       f"{name}: {sds.attrs.get('station_name', spath.stem)}"))
    for lpath in sorted(out.glob("loads_*.nc")):
        import xarray as xr
        from ..output.loads import loads_figure
        with xr.open_dataset(lpath) as lds:
            paths.append(loads_figure(lds.load(), lpath.with_suffix(".png"),
                                      f"{name}: ice load on "
                                      f"{lds.attrs.get('station_name', lpath.stem)}"))
    if particles is None and (out / "particles.nc").is_file():
        particles = load_particles(out / "particles.nc")
    if particles is not None:
        paths += particle_pictures(particles, cfg, out, land_mask_of(ds))
    return paths
