"""The one figure style of every picture the package draws (matplotlib's Agg backend).

A run's pictures share one :class:`RunStyle`, built from its fields dataset and case:

* **time**: dates (``2024-01-05 06:00 UTC``) when the case has ``time.start``, else hours
  from the start -- in every title and every time axis of the run;
* **units**: one thickness unit for the whole run (cm when the thickest ice of the run is
  under 0.5 m, as in Bohai; else m), and one kind of map coordinate (km for basins,
  degrees for lonlat domains, the polar stereographic plane for the Arctic);
* **colours**: perceptual colormaps by the kind of field (:data:`FIELD_STYLE`):
  sequential for thickness and concentration, diverging and symmetric about 0 for
  divergence and sea level, a log scale for shear; land and open water are legend patches
  (:func:`surface_legend`), not part of the colour bar's label;
* **ticks** from matplotlib's locators (:func:`colorbar`), never from the data's range;
* **arrows** only where there is ice, NaN-tolerant, with a quiver key
  (:func:`ice_quiver`);
* **titles**: case, time, the field's long name (from the variable registry) and units
  (:meth:`RunStyle.title`).

:class:`FigureOptions` carries the size (inches), DPI and file format (png, pdf, svg) the
command line asks for.  Nothing outside :mod:`taichi_ice.viz` imports matplotlib.
"""
from __future__ import annotations

import datetime as _dt
import math
import re
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import colors as mcolors  # noqa: E402
from matplotlib import ticker  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

WATER = (0.85, 0.85, 0.85)          # open water
LAND = (0.55, 0.45, 0.33)
COAST = "0.15"                      # coastline colour
FORMATS = ("png", "pdf", "svg")

# field -> (kind, colormap); kinds: sequential, diverging (symmetric about 0), log
FIELD_STYLE = {
    "thickness": ("sequential", "viridis"),
    "ice_thickness": ("sequential", "viridis"),
    "concentration": ("sequential", "plasma"),   # (cividis' top is near the water grey)
    "mass": ("sequential", "viridis"),
    "strength": ("sequential", "inferno"),
    "speed": ("sequential", "magma"),
    "divergence": ("diverging", "RdBu_r"),
    "ssh": ("diverging", "RdBu_r"),
    "shear": ("log", "magma"),
    "total_deformation": ("log", "magma"),
}
LONG_NAMES = {"speed": ("m s-1", "sea-ice speed")}


@dataclass(frozen=True)
class FigureOptions:
    """Size (inches), resolution and format of the pictures."""
    size: tuple = (6.4, 5.4)
    dpi: int = 100
    fmt: str = "png"

    def path(self, path) -> Path:
        """``path`` with this format's suffix."""
        return Path(path).with_suffix("." + self.fmt)


DEFAULT = FigureOptions()


def figure(opts: FigureOptions = DEFAULT, nrows: int = 1, ncols: int = 1, size=None,
           **kw):
    """(figure, axes) of the style's size and DPI."""
    return plt.subplots(nrows, ncols, figsize=size or opts.size, dpi=opts.dpi, **kw)


def map_size(opts: FigureOptions, ratio: float):
    """The figure size of one map whose height over width is ``ratio``: the options' size
    when the user gave one, else 6.4 in wide and as tall as the map needs (a long
    channel gets a low figure, not a band in a tall white page)."""
    if opts.size != DEFAULT.size:
        return opts.size
    w = DEFAULT.size[0]
    return (w, min(max(0.78 * w * ratio + 1.0, 3.0), 9.0))


def save(fig, path, opts: FigureOptions = DEFAULT) -> Path:
    """Write the figure in the options' format and close it; returns the path written."""
    path = opts.path(path)
    fig.savefig(path, format=opts.fmt, dpi=opts.dpi)
    plt.close(fig)
    return path


def long_name(field: str) -> tuple[str, str]:
    """(units, long name) of a field from the variable registry, without its notes in
    parentheses."""
    from ..output.registry import FIELD_VARS
    units, name = (FIELD_VARS[field][:2] if field in FIELD_VARS
                   else LONG_NAMES.get(field, ("", field.replace("_", " "))))
    name = re.sub(r"\s*\([^()]*\)\s*$", "", name)          # a closing note in parentheses
    name = re.sub(r",? at cell centres", "", name)
    name = re.split(r"\s+sqrt|,\s+the ", name)[0]            # formulas stay in the files
    return units, name


def pretty_units(units: str) -> str:
    """CF units as a label writes them: ``m s-1`` -> ``m/s``, ``1`` -> ``""``."""
    return {"1": "", "m s-1": "m/s", "s-1": "1/s", "N m-1": "N/m",
            "kg m-2": "kg/m²"}.get(units, units)


def field_norm(field: str, values, vmin=None, vmax=None):
    """(colormap, norm) of a field: sequential from 0 (concentration from 0 to 1),
    diverging symmetric about 0, or logarithmic over three decades below the largest
    value."""
    kind, cmap = FIELD_STYLE.get(field, ("sequential", "viridis"))
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    top = float(np.max(np.abs(v))) if v.size else 1.0
    if kind == "log":
        pos = v[v > 0]
        hi = float(vmax) if vmax is not None else (float(pos.max()) if pos.size else 1e-6)
        lo = float(vmin) if vmin is not None else hi * 1e-3
        return matplotlib.colormaps[cmap], mcolors.LogNorm(lo, hi, clip=True)
    if kind == "diverging":
        top = float(vmax) if vmax is not None else max(top, 1e-12)
        return matplotlib.colormaps[cmap], mcolors.Normalize(-top, top)
    if field == "concentration":
        lo, hi = 0.0, 1.0
    else:
        lo = 0.0 if vmin is None else float(vmin)
        hi = max(top, 1e-6) if vmax is None else float(vmax)
    return matplotlib.colormaps[cmap], mcolors.Normalize(lo, max(hi, lo + 1e-9))


def colorbar(fig, mappable, ax, label: str, **kw):
    """A colour bar with the locator's ticks (at most about 6, at round values)."""
    from matplotlib.axes import Axes
    if isinstance(ax, Axes) and not kw and ax.get_aspect() != "auto":
        # one map of fixed aspect: the bar's fraction scaled by the map's height over its
        # width makes it as tall as the map (not as the figure)
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
        ratio = abs(y1 - y0) * float(ax.get_aspect()) / max(abs(x1 - x0), 1e-300)
        kw = ({"fraction": 0.046 * min(ratio, 5.0), "pad": 0.04} if ratio >= 0.4 else
              {"orientation": "horizontal", "fraction": 0.08, "pad": 0.2, "aspect": 40})
    cb = fig.colorbar(mappable, ax=ax, label=label, **kw)
    if not isinstance(mappable.norm, mcolors.LogNorm):
        cb.locator = ticker.MaxNLocator(nbins=6, steps=[1, 2, 2.5, 5, 10])
        cb.update_ticks()
    return cb


def surface_legend(ax, water: bool = True, land: bool = False, loc="lower left"):
    """Open water and land as legend patches."""
    handles = []
    if water:
        handles.append(Patch(facecolor=WATER, edgecolor="0.5", label="open water"))
    if land:
        handles.append(Patch(facecolor=LAND, edgecolor="0.5", label="land"))
    if not handles:
        return None
    leg = ax.legend(handles=handles, loc=loc, fontsize=8, framealpha=0.85)
    leg.set_gid("surface_legend")
    return leg


def round_speed(v: float) -> float:
    """A round reference speed (1, 2 or 5 times a power of ten) at most ``v``."""
    if not (v > 0 and math.isfinite(v)):
        return 0.0
    e = math.floor(math.log10(v))
    for m in (5.0, 2.0, 1.0):
        if m * 10 ** e <= v:
            return m * 10 ** e
    return 10 ** e


def ice_quiver(ax, x, y, u, v, ice, stride: int | None = None, color="white",
               key_color="k"):
    """Velocity arrows at every ``stride``-th cell where there is ice (NaN velocities,
    as written where there is none, are left out too) and a quiver key of a round speed;
    returns the quiver, or None when no arrow is drawn.  ``x``, ``y``: 1-d axes; ``u``,
    ``v``, ``ice``: (len(y), len(x))."""
    u, v, ice = np.asarray(u, float), np.asarray(v, float), np.asarray(ice, bool)
    ok = ice & np.isfinite(u) & np.isfinite(v)
    if stride is None:
        stride = max(1, int(round(max(len(x), len(y)) / 25)))
    sl = (slice(None, None, stride), slice(None, None, stride))
    uu, vv, ok = u[sl], v[sl], ok[sl]
    speed = np.hypot(uu, vv)
    if not ok.any() or not np.nanmax(np.where(ok, speed, 0.0)) > 0:
        return None
    top = float(np.max(speed[ok]))
    X, Y = np.meshgrid(np.asarray(x)[::stride], np.asarray(y)[::stride])
    across = max(X.shape)                     # the fastest arrow: 0.8 of their spacing
    q = ax.quiver(X[ok], Y[ok], uu[ok], vv[ok], color=color, scale_units="width",
                  width=0.003, scale=top * across * 1.25, edgecolor="k", linewidth=0.3)
    ref = round_speed(top)
    key_arrow(ax, q, ref, f"{ref:g} m/s", key_color)
    return q


def key_arrow(ax, q, ref: float, label: str, color="k"):
    """The quiver key: an arrow of ``ref`` m/s in the lower right corner of the axes, its
    label on a white box."""
    qk = ax.quiverkey(q, 0.80, 0.05, ref, label, labelpos="E", coordinates="axes",
                      color=color, fontproperties={"size": 8})
    qk.text.set_bbox({"facecolor": "white", "alpha": 0.85, "edgecolor": "none", "pad": 1.5})
    qk.set_zorder(8)                            # above coastline and graticule labels
    return qk


class RunStyle:
    """The style of one run's pictures: its time labels, thickness unit and name.

    Parameters
    ----------
    cfg : the run's checked case.
    ds : its fields dataset (or None); its thickness sets the run's thickness unit.
    opts : size, DPI and format of the pictures.
    thickness_max : the run's largest thickness (m), instead of reading ``ds``'s.
    """

    def __init__(self, cfg: dict, ds=None, opts: FigureOptions = DEFAULT,
                 thickness_max: float | None = None):
        self.cfg, self.opts = cfg, opts
        self.name = cfg["case"]["name"]
        start = cfg.get("time", {}).get("start", "")
        self.start = _dt.datetime.fromisoformat(start) if start else None
        if self.start is not None:
            self.start = self.start.astimezone(_dt.timezone.utc)
        top = math.nan if thickness_max is None else float(thickness_max)
        if thickness_max is None and ds is not None and "thickness" in ds:
            th = np.asarray(ds["thickness"].values, float)
            top = float(np.nanmax(th)) if np.isfinite(th).any() else math.nan
        self.cm = bool(top < 0.5)               # thin ice (Bohai: ~10 cm) in cm

    # thickness ---------------------------------------------------------------
    @property
    def thickness_scale(self) -> float:
        return 100.0 if self.cm else 1.0

    @property
    def thickness_unit(self) -> str:
        return "cm" if self.cm else "m"

    def units(self, field: str) -> tuple[float, str]:
        """(factor, label units) of a field in this run's pictures."""
        if field in ("thickness", "ice_thickness"):
            return self.thickness_scale, self.thickness_unit
        return 1.0, pretty_units(long_name(field)[0])

    def label(self, field: str) -> str:
        """The field's long name and units, for a colour bar."""
        _, unit = self.units(field)
        name = long_name(field)[1]
        return f"{name} ({unit})" if unit else name

    # time --------------------------------------------------------------------
    def when(self, seconds: float) -> str:
        """A time of the run: its date and hour with ``time.start``, else hours."""
        if self.start is not None:
            t = self.start + _dt.timedelta(seconds=float(seconds))
            return f"{t:%Y-%m-%d %H:%M} UTC"
        h = float(seconds) / 3600.0
        return f"t = {h:.2f} h" if abs(h) < 10 else f"t = {h:.1f} h"

    def time_axis(self, seconds):
        """(values, label) of a time axis: dates (numpy datetime64) with ``time.start``,
        else hours from the start."""
        s = np.asarray(seconds, float)
        if self.start is not None:
            t0 = np.datetime64(self.start.replace(tzinfo=None), "ms")
            return t0 + (s * 1000).astype("timedelta64[ms]"), "time (UTC)"
        return s / 3600.0, "hours from the start"

    def format_time_axis(self, ax) -> None:
        """Locator and formatter of a time axis (dates: matplotlib's concise dates)."""
        if self.start is not None:
            import matplotlib.dates as mdates
            loc = mdates.AutoDateLocator(minticks=3, maxticks=8)
            ax.xaxis.set_major_locator(loc)
            ax.xaxis.set_major_formatter(mdates.ConciseDateFormatter(loc))
        else:
            ax.xaxis.set_major_locator(ticker.MaxNLocator(nbins=8, steps=[1, 2, 3, 6, 10]))

    def title(self, field: str | None, seconds: float | None, extra: str = "") -> str:
        """``case, time`` on the first line, the field's long name and units on the
        second."""
        head = self.name + ("" if seconds is None else f", {self.when(seconds)}")
        if field is None:
            return head + (f"\n{extra}" if extra else "")
        return head + "\n" + self.label(field) + (f"; {extra}" if extra else "")


def seconds_of(ds) -> np.ndarray:
    """Output times in seconds since the run start, whether decoded to dates or not."""
    t = ds["time"].values
    if np.issubdtype(t.dtype, np.datetime64):
        return (t - t[0]).astype("timedelta64[ms]").astype(float) / 1000.0
    return np.asarray(t, float)
