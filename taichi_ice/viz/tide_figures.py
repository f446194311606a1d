"""Pictures of the tide model and of ice on a longitude-latitude grid.

``tide_channel_amplitude.png``: for a channel case (a basin of uniform depth open at its
west or east end), the fitted amplitude along the channel against the analytic curve of
:func:`taichi_ice.ocean.tide.channel_amplitude`.  ``sea_level_map.png``: sea level and current at
the last output.  On a lonlat grid, ``ice_thickness_maps.png`` (thickness contours with the
coastline, Fig. 4 of the paper) and ``ice_concentration_maps.png`` (Fig. 5) at four times.
"""
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..domain.base import domain_class  # noqa: E402
from ..ocean.tide import channel_amplitude, fit_amplitude  # noqa: E402
from .maps import land_overlay, map_axes, save_map, seconds  # noqa: E402


def is_channel(cfg: dict) -> bool:
    t = cfg["tide"]
    edges = [e.strip() for e in t["open_boundary"].split(",") if e.strip()]
    return (domain_class(cfg).idealised and not t["file"]
            and edges in (["west"], ["east"]))


def channel_fit(ds, cfg: dict) -> dict | None:
    """Fitted and analytic amplitude along the channel (x in m from the open end), over
    the outputs after the spin-up ramp; None when fewer than two periods are there."""
    t = cfg["tide"]
    time = seconds(ds)
    use = time >= t["ramp"] - t["spinup"] - 1e-6
    if use.sum() < 8 or np.ptp(time[use]) < 2 * t["period"]:
        return None
    ssh = ds["ssh"].values[use].mean(axis=1)                 # width mean, (nt, nx)
    amp, _ = fit_amplitude(time[use], ssh.T, t["period"])
    dx, length = cfg["grid"]["dx"], cfg["domain"]["length_x"]
    x = (np.arange(len(amp)) + 0.5) * dx
    if t["open_boundary"].strip() == "east":
        x, amp = x[::-1].copy(), amp[::-1].copy()
    analytic = channel_amplitude(x, length, 0.5 * dx, cfg["ocean"]["depth"], t["period"],
                                 t["amplitude"], cfg["physics"]["gravity"])
    k = 2 * math.pi / t["period"] / math.sqrt(cfg["physics"]["gravity"] * cfg["ocean"]["depth"])
    return {"x": x, "model": amp, "analytic": analytic, "kL": k * (length - 0.5 * dx)}


def channel_figure(fit: dict, cfg: dict, path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=100)
    xf = np.linspace(fit["x"][0], cfg["domain"]["length_x"], 400)
    t = cfg["tide"]
    ax.plot(xf / 1000, channel_amplitude(xf, cfg["domain"]["length_x"], fit["x"][0],
                                         cfg["ocean"]["depth"], t["period"], t["amplitude"],
                                         cfg["physics"]["gravity"]),
            "k-", lw=1, label="analytic a0 |cos k(L-x) / cos k(L-x0)|")
    ax.plot(fit["x"] / 1000, fit["model"], "o", ms=3, color="C3", label="tide model (fit)")
    err = np.max(np.abs(fit["model"] - fit["analytic"])) / np.max(fit["analytic"])
    ax.set_title(f"channel kL = {fit['kL']:.2f}: max error {100 * err:.2f} % of the peak")
    ax.set_xlabel("distance from the open end (km)")
    ax.set_ylabel("elevation amplitude (m)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def _land(ax, ds, x, y):
    """The land of :func:`maps.land_overlay` with its coastline drawn."""
    land_overlay(ax, ds, x, y)
    if "land_mask" in ds and int(ds["land_mask"].max()) > 0:
        ax.contour(x, y, ds["land_mask"].values, levels=[0.5], colors="k", linewidths=0.6)


def sea_level_map(ds, path: Path, title: str = "", style=None) -> Path:
    """The tide model's sea level at the last output (diverging, symmetric about 0) and
    its current, on the domain's map."""
    from .style import colorbar, field_norm, figure, save, surface_legend
    x, y, xlabel, ylabel, aspect = map_axes(ds)
    ssh = ds["ssh"].isel(time=-1).values
    u, v = ds["u_ocean"].isel(time=-1).values, ds["v_ocean"].isel(time=-1).values
    water = ds["land_mask"].values == 0 if "land_mask" in ds else np.ones_like(ssh, bool)
    if style is None:
        fig, ax = plt.subplots(figsize=(7.0, 4.8), dpi=100)
    else:
        from .maps import map_ratio
        from .style import map_size
        fig, ax = figure(style.opts, size=map_size(style.opts, map_ratio(style.cfg)))
    cmap, norm = field_norm("ssh", ssh[water])
    pc = ax.pcolormesh(x, y, np.where(water, ssh, np.nan), shading="nearest", cmap=cmap,
                       norm=norm)
    if style is None:
        _land(ax, ds, x, y)
    else:                       # the map frame draws the coastline
        land_overlay(ax, ds, x, y)
    step = max(1, int(round(max(len(x), len(y)) / 30)))
    sl = (slice(None, None, step), slice(None, None, step))
    sp = np.where(water, np.hypot(u, v), np.nan)
    top = float(np.nanmax(sp)) if np.isfinite(sp).any() else 0.0
    if top > 0:
        from .style import key_arrow, round_speed
        q = ax.quiver(x[::step], y[::step], np.where(water, u, np.nan)[sl],
                      np.where(water, v, np.nan)[sl], scale_units="width", width=0.002,
                      scale=top * 25)
        ref = round_speed(top)
        key_arrow(ax, q, ref, f"{ref:g} m/s current")
    if style is None:
        fig.colorbar(pc, ax=ax, label="sea level (m)")
        ax.set_title(f"{title}  t = {seconds(ds)[-1] / 3600:.1f} h")
        return save_map(fig, ax, path, xlabel, ylabel, aspect)
    from .maps import map_frame
    map_frame(ax, style.cfg)
    colorbar(fig, pc, ax, "sea-surface elevation of the tide model (m)")
    surface_legend(ax, water=False, land="land_mask" in ds and int(ds["land_mask"].max()) > 0)
    ax.set_title(style.title(None, float(seconds(ds)[-1])), fontsize=10)
    fig.tight_layout()
    return save(fig, path, style.opts)


def tide_pictures(ds, cfg: dict, out: Path, style=None) -> list:
    out = Path(out)
    paths = [sea_level_map(ds, out / "sea_level_map.png", cfg["case"]["name"], style)]
    if is_channel(cfg):
        fit = channel_fit(ds, cfg)
        if fit is not None:
            paths.append(channel_figure(fit, cfg, out / "tide_channel_amplitude.png"))
    return paths


def panel_times(ds, n: int = 4) -> list:
    """Indices of n outputs spread evenly over the run (0, 24, 48, 72 h for 3 days)."""
    t = seconds(ds)
    want = np.linspace(t[0], t[-1], n)
    return [int(np.argmin(np.abs(t - w))) for w in want]


def _ice_box(ds, x, y, margin=3):
    """Index ranges around where there is ice at any output, for a close-up."""
    ice = (np.nan_to_num(ds["concentration"].values) > 1e-3).any(axis=0)
    if not ice.any():
        return slice(None), slice(None)
    jj, ii = np.nonzero(ice)
    return (slice(max(ii.min() - margin, 0), ii.max() + margin + 1),
            slice(max(jj.min() - margin, 0), jj.max() + margin + 1))


def lonlat_ice_pictures(ds, cfg: dict, out: Path, style=None) -> list:
    """Four maps (spread over the run) of the mean thickness and of the concentration in a
    close-up of where the ice is, in degrees with the coastline; cells shaded as they are
    (no contours hugging the coast), the run's thickness unit and times."""
    from .maps import map_frame
    from .style import RunStyle, colorbar, field_norm, figure, save, surface_legend
    style = style or RunStyle(cfg, ds)
    out = Path(out)
    x, y, xlabel, ylabel, aspect = map_axes(ds)
    si, sj = _ice_box(ds, x, y)
    xs, ys = x[si], y[sj]
    sub = ds.isel({ds["thickness"].dims[2]: si, ds["thickness"].dims[1]: sj})
    dlon = float(xs[1] - xs[0]) if len(xs) > 1 else 0.1
    dlat = float(ys[1] - ys[0]) if len(ys) > 1 else 0.1
    extent = (xs[0] - dlon / 2, xs[-1] + dlon / 2, ys[0] - dlat / 2, ys[-1] + dlat / 2)
    idx = panel_times(ds)
    t = seconds(ds)
    has_land = "land_mask" in sub and int(sub["land_mask"].max()) > 0
    paths = []
    for var, fname in (("thickness", "ice_thickness_maps.png"),
                       ("concentration", "ice_concentration_maps.png")):
        factor, _ = style.units(var)
        data = np.asarray(sub[var].values, float) * factor
        cmap, norm = field_norm(var, data)
        fig, axes = figure(style.opts, 2, 2, size=(9.0, 7.0), sharex=True, sharey=True,
                           layout="constrained")
        for ax, k in zip(axes.ravel(), idx):
            ice = np.nan_to_num(sub["concentration"].values[k]) > 1e-3
            ax.set_facecolor("0.85")
            pc = ax.pcolormesh(xs, ys, np.where(ice, data[k], np.nan), shading="nearest",
                               cmap=cmap, norm=norm)
            land_overlay(ax, sub, xs, ys)
            map_frame(ax, cfg, extent)
            ax.set_title(style.when(float(t[k])), fontsize=9)
            ax.label_outer()
        surface_legend(axes[0, 0], water=True, land=has_land)
        colorbar(fig, pc, axes, style.label(var), shrink=0.8)
        fig.suptitle(f"{style.name}: {style.label(var)}")
        paths.append(save(fig, out / fname, style.opts))
    return paths
