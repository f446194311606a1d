"""Time-series pictures: the point series (``series_<name>.png``, Fig. 6 of the paper), the
structure loads (``loads_<name>.png``) and the ensembles' spread
(``series_<name>_ensemble.png``, ``loads_<name>_ensemble.png``).

The writers (:mod:`taichi_ice.output.points`, :mod:`taichi_ice.output.loads`,
:mod:`taichi_ice.driver.loadstats`) write the files; this module draws them, in the style
of :mod:`taichi_ice.viz.style`: stacked panels sharing one time axis -- dates when the case
has ``time.start``, else hours from the start -- with matplotlib's locators.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..output.points import resolved_period
from .style import DEFAULT, WATER, FigureOptions, RunStyle, figure, save


def _seconds(t) -> np.ndarray:
    """A series' times in seconds from its first record (dates, or seconds)."""
    t = np.asarray(t)
    if np.issubdtype(t.dtype, np.datetime64):
        return (t - t[0]).astype("timedelta64[ms]").astype(float) / 1000.0
    t = t.astype(float)
    return t - t[0] if t.size else t


def time_panels(n: int, height: float, opts: FigureOptions = DEFAULT):
    """(figure, axes) of ``n`` stacked panels sharing a time axis, headless (Agg)."""
    return figure(opts, n, 1, size=(7.5, height), sharex=True)


def save_time_figure(fig, axes, title: str, path, style: RunStyle | None = None,
                     opts: FigureOptions | None = None) -> Path:
    """Label and format the bottom panel's time axis, title the figure, write it to
    ``path`` (in the options' format), close it; returns the path written."""
    if style is not None:
        axes[-1].set_xlabel(style.time_axis([0.0])[1])
        style.format_time_axis(axes[-1])
    else:
        axes[-1].set_xlabel("hours from the start")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    return save(fig, path, opts or (style.opts if style is not None else DEFAULT))


def _time(ds, style: RunStyle | None, var: str = "time"):
    """(plotted times, seconds from the first record): the file's dates as they are, or
    the run style's time axis, or hours."""
    raw = np.asarray(ds[var].values)
    s = _seconds(raw)
    if style is None:
        return s / 3600.0, s
    if np.issubdtype(raw.dtype, np.datetime64) and style.start is not None:
        return raw, s
    return style.time_axis(s + _offset(ds, var))[0], s


def _offset(ds, var: str) -> float:
    """Seconds of the first record since the run's start (0 when the file does not say)."""
    t = np.asarray(ds[var].values)
    if t.size and not np.issubdtype(t.dtype, np.datetime64):
        return float(t[0])
    return 0.0


def series_figure(ds, path: Path, title: str = "", style: RunStyle | None = None) -> Path:
    """Fig. 6 of the paper: thickness, concentration, ice speed, sea level and current.
    The ice velocity's dominant period is reported only where the series covers at least
    three of its cycles (:func:`taichi_ice.output.points.resolved_period`)."""
    t, secs = _time(ds, style)
    fig, axes = time_panels(4, 8.5, style.opts if style else DEFAULT)
    axes[0].plot(t, ds["thickness"] * 100, label="mean thickness N h_i")
    axes[0].plot(t, ds["ice_thickness"] * 100, "--", label="h_i")
    axes[0].axhspan(9, 13, color=WATER, zorder=0, label="observed 9-13 cm (paper)")
    axes[0].set_ylabel("thickness (cm)")
    axes[0].legend(fontsize=8, loc="best")
    axes[1].plot(t, ds["concentration"], color="C2")
    axes[1].set_ylabel("concentration")
    axes[1].set_ylim(-0.02, 1.05)
    axes[2].plot(t, ds["ice_speed"], color="C3", label="ice speed")
    axes[2].plot(t, np.hypot(ds["u_ocean"], ds["v_ocean"]), color="C0", lw=0.8,
                 label="current speed")
    per = resolved_period(secs, ds["u_ice"].values, ds["v_ice"].values)
    if np.isfinite(per):
        axes[2].set_title(f"dominant period of the ice velocity: {per / 3600:.1f} h "
                          f"({secs[-1] / per:.0f} cycles in the series)", fontsize=9)
    axes[2].set_ylabel("speed (m/s)")
    axes[2].legend(fontsize=8, loc="best")
    axes[3].plot(t, ds["ssh"], color="C4")
    axes[3].set_ylabel("sea level (m)")
    return save_time_figure(fig, axes, title, path, style)


def loads_figure(ds, path: Path, title: str = "", style: RunStyle | None = None) -> Path:
    """The load series of one structure: force (and its components), the ice thickness
    and concentration, the ice speed and the failure mode."""
    t, _ = _time(ds, style)
    fig, axes = time_panels(4, 8.5, style.opts if style else DEFAULT)
    axes[0].plot(t, ds["force"] / 1e6, color="k", label="total")
    for k in [v for v in ds.data_vars if v.startswith("H_")]:
        axes[0].plot(t, ds[k] / 1e6, lw=0.8, label=k)
    axes[0].set_ylabel("ice force (MN)")
    axes[0].legend(fontsize=8, loc="best", ncol=3)
    axes[1].plot(t, ds["ice_thickness"] * 100, color="C0", label="h_i")
    axes[1].set_ylabel("ice thickness h_i (cm)")
    axes[1].ticklabel_format(axis="y", useOffset=False)
    twin = axes[1].twinx()
    twin.plot(t, ds["concentration"], color="C2", lw=0.8)
    twin.set_ylabel("concentration", color="C2")
    twin.set_ylim(-0.02, 1.05)
    axes[2].plot(t, ds["ice_speed"], color="C3")
    axes[2].set_ylabel("ice speed (m/s)")
    if np.isfinite(ds["load_period"]).any():
        tw = axes[2].twinx()
        tw.plot(t, ds["load_period"], color="C1", lw=0.8)
        tw.set_ylabel("load period (s)", color="C1")
    flags = ds["failure_mode"].attrs.get("flag_meanings", "").split()
    axes[3].step(t, ds["failure_mode"], where="post", color="C4")
    axes[3].set_yticks(range(len(flags)))
    axes[3].set_yticklabels([f.replace("_", " ") for f in flags], fontsize=8)
    axes[3].set_ylabel("failure mode")
    return Path(save_time_figure(fig, axes, title, path, style))


def spread_panels(sub, st, time: str, rows: list, panels: int):
    """A figure of ``panels`` panels over the hours from the start of ``sub[time]``; in
    panel k of each row (k, variable v, selection, scale, y label) every member of
    ``sub[v]`` (grey), the percentile band of ``st[v + "_percentile"]`` and the mean
    ``st[v + "_mean"]``.  Returns (figure, axes, hours)."""
    t = np.asarray(sub[time].values, float)   # seconds (the store read undecoded)
    hours = (t - t[0]) / 3600.0 if t.size else t
    fig, axes = time_panels(panels, 2.5 * panels + 0.5)
    q = st["percentile"].values
    for k, v, where, scale, label in rows:
        ax = axes[k]
        for row in sub[v].isel(where).values * scale:
            ax.plot(hours, row, color="0.6", lw=0.6)
        pct = st[f"{v}_percentile"].isel(where).values * scale
        ax.fill_between(hours, pct[0], pct[-1], color="C0", alpha=0.25,
                        label=f"{q[0]:g}-{q[-1]:g} percentile")
        ax.plot(hours, st[f"{v}_mean"].isel(where).values * scale, color="C0", lw=2,
                label="ensemble mean")
        ax.set_ylabel(label)
        ax.legend(fontsize=8, loc="best")
    return fig, axes, hours


def ensemble_loads_picture(sub, st, k: int, name: str, out: Path) -> Path:
    """``loads_<name>_ensemble.png``: each member's ice force on structure ``k`` (grey),
    the ensemble mean and the percentile band, in MN; the ice thickness h_i it meets; the
    fraction of members loading it (crushing or bending) and with lock-in possible."""
    where = {"structure": k}
    fig, axes, hours = spread_panels(sub, st, "load_time", [
        (0, "load_force", where, 1e-6, "ice force (MN)"),
        (1, "load_ice_thickness", where, 100.0, "ice thickness h_i (cm)")], 3)
    ax = axes[2]
    if "load_failure_mode_fraction" in st:
        fm = st["load_failure_mode_fraction"].isel(structure=k)
        loaded = fm.sel(failure_mode_state=[s for s in ("crushing", "bending")
                                            if s in fm["failure_mode_state"].values])
        ax.step(hours, loaded.sum("failure_mode_state").values, where="post", color="C3",
                label="loading it (crushing or bending)")
    if "load_lockin_fraction" in st:
        lk = st["load_lockin_fraction"].isel(structure=k)
        if "lockin_possible" in lk["lockin_state"].values:
            ax.step(hours, lk.sel(lockin_state="lockin_possible").values, where="post",
                    color="C1", label="lock-in possible")
    ax.set_ylim(-0.03, 1.03)
    ax.set_ylabel("fraction of members")
    ax.legend(fontsize=8, loc="best")
    return save_time_figure(fig, axes, f"{name}: {sub.sizes['member']} members",
                            out / f"loads_{name}_ensemble.png")


def ensemble_series_picture(sub, st, k: int, name: str, out: Path) -> Path:
    """``series_<name>_ensemble.png``: thickness and concentration at point ``k`` of every
    member, their mean and percentile band."""
    where = {"station": k}
    fig, axes, _ = spread_panels(sub, st, "series_time", [
        (0, "series_thickness", where, 100.0, "thickness (cm)"),
        (1, "series_concentration", where, 1.0, "concentration")], 2)
    return save_time_figure(fig, axes, f"{name}: {sub.sizes['member']} members",
                            out / f"series_{name}_ensemble.png")
