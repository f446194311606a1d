"""What every map of a fields dataset shares (matplotlib's Agg backend).

:func:`seconds` (output times since the run start), :func:`map_axes` (coordinates, axis
labels and aspect: km, or degrees with the aspect of the middle latitude),
:func:`land_overlay` (land cells in the one land colour of :data:`taichi_ice.viz.splat.LAND`)
and :func:`save_map` (label, keep the aspect, write, close).  The grid maps of
:mod:`taichi_ice.viz.render` and the tide and lonlat figures of
:mod:`taichi_ice.viz.tide_figures` draw with them; this module imports neither.
"""
from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .splat import LAND  # noqa: E402  (one land colour for maps and splats)


def seconds(ds) -> np.ndarray:
    """Output times in seconds since the run start, whether decoded to dates or not."""
    t = ds["time"].values
    if np.issubdtype(t.dtype, np.datetime64):
        return (t - t[0]).astype("timedelta64[ms]").astype(float) / 1000.0
    return np.asarray(t, float)


def map_axes(ds):
    """(x, y, xlabel, ylabel, aspect) of a fields dataset's map: km, or degrees with the
    aspect of the middle latitude."""
    if "lon" in ds.dims:
        lat0 = float(np.mean(ds["lat"].values))
        return (ds["lon"].values, ds["lat"].values, "longitude (degrees east)",
                "latitude (degrees north)", 1.0 / math.cos(math.radians(lat0)))
    return ds["x"].values / 1000.0, ds["y"].values / 1000.0, "x (km)", "y (km)", "equal"


def land_overlay(ax, ds, x, y) -> None:
    """Land cells of a map in the one land colour (none when the grid has no land)."""
    if "land_mask" in ds and int(ds["land_mask"].max()) > 0:
        land = ds["land_mask"].values
        ax.pcolormesh(x, y, np.where(land > 0, 1.0, np.nan), shading="nearest",
                      cmap=matplotlib.colors.ListedColormap([LAND]), vmin=0.0, vmax=1.0)


def save_map(fig, ax, path: Path, xlabel: str, ylabel: str, aspect) -> Path:
    """Label a map's axes, keep its aspect, write it and close it."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_aspect(aspect)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
