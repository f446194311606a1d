"""Pictures without a display (matplotlib's Agg backend), in the style of
:mod:`taichi_ice.viz.style`.

``thickness_NNNN.png``: the mean-thickness map with ice velocity arrows and a quiver key at
each output time (Fig. 3 of the paper); ``profile.png``: for a ridging case (drag along x,
no Coriolis), the width-averaged thickness at several times against the analytic ridge
of Eq. (21) (Fig. 2); ``shear.png``: the maximum shear strain rate at the last output
time, on a log scale (linear kinematic features).  With particle data (in memory or
``particles.nc``): ``particles_thickness.png`` and ``particles_concentration.png``, the
SPH picture of the particles (:mod:`taichi_ice.viz.sph`: each particle's own Gaussian
kernel and smoothing length, normalised) at exactly the image's pixel size, and
``particles_*_figure.png``, the same picture on the domain's map with a colour bar.
``series_<name>.png`` and ``loads_<name>.png``: the point series and the structure loads
(:mod:`taichi_ice.viz.series`).  The map frames (coastline, graticule, degrees) are in
:mod:`taichi_ice.viz.maps`; the tide and lonlat figures in
:mod:`taichi_ice.viz.tide_figures`.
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
from .maps import land_overlay, map_frame, map_ratio, plane_extent, seconds  # noqa: E402
from .style import (DEFAULT, LAND, WATER, FigureOptions, RunStyle, colorbar,  # noqa: E402
                    field_norm, figure, ice_quiver, map_size, save,
                    surface_legend)


def is_ridging_case(cfg: dict) -> bool:
    """Closed basin, uniform ice, drag along x only and no Coriolis: Eq. (21) applies."""
    def along_x(speed, direction):
        return speed == 0.0 or abs(math.cos(math.radians(direction))) < 1e-9
    return (cfg["physics"]["coriolis"] == 0.0
            and along_x(cfg["wind"]["speed"], cfg["wind"]["direction"])
            and along_x(cfg["current"]["speed"], cfg["current"]["direction"])
            and (cfg["wind"]["speed"] > 0.0 or cfg["current"]["speed"] > 0.0))


def _ice(ds, index: int) -> np.ndarray:
    return np.nan_to_num(ds["concentration"].isel(time=index).values) > 1e-3


def field_map(ds, index: int, path: Path, style: RunStyle, field: str = "thickness",
              vrange=None) -> Path:
    """:func:`draw_field`, written to ``path`` in the style's format; returns the path."""
    return save(draw_field(ds, index, style, field, vrange), path, style.opts)


def draw_field(ds, index: int, style: RunStyle, field: str = "thickness", vrange=None):
    """One field of one output as a map in the run's style: the field where there is ice
    (open water and land as legend patches), ice velocity arrows with a quiver key where
    there is ice, the frame of the domain (coastline, graticule or degrees); ``vrange``:
    the colour range (default: the field's over the whole dataset).  Returns the
    figure."""
    fig, ax = figure(style.opts, size=map_size(style.opts, map_ratio(style.cfg)))
    x, y = map_coords(ds)
    factor, _ = style.units(field)
    ice = _ice(ds, index)
    if field == "speed":
        val = np.hypot(ds["u"].isel(time=index).values, ds["v"].isel(time=index).values)
    else:
        val = ds[field].isel(time=index).values
    if vrange is None:          # (a given range: no pass over every record per frame)
        whole = val if field == "speed" else ds[field].values
        cmap, norm = field_norm(field, np.asarray(whole, float) * factor)
    else:
        cmap, norm = field_norm(field, [], *vrange)
    val = np.where(ice, np.asarray(val, float) * factor, np.nan)
    ax.set_facecolor(WATER)
    pc = ax.pcolormesh(x, y, val, shading="nearest", cmap=cmap, norm=norm)
    has_land = "land_mask" in ds and int(ds["land_mask"].max()) > 0
    land_overlay(ax, ds, x, y)
    if field in ("thickness", "concentration", "ice_thickness", "speed") and have(ds, "u", "v"):
        ice_quiver(ax, x, y, ds["u"].isel(time=index).values, ds["v"].isel(time=index).values,
                   ice)
    map_frame(ax, style.cfg)
    colorbar(fig, pc, ax, style.label(field))
    surface_legend(ax, water=True, land=has_land)
    ax.set_title(style.title(field, float(seconds(ds)[index])), fontsize=10)
    fig.tight_layout()
    return fig


def thickness_map(ds, index: int, path: Path, title: str = "", style: RunStyle | None = None):
    """The mean-thickness map of one output (Fig. 3 of the paper)."""
    return field_map(ds, index, path, style or _style_of(ds, title))


def shear_map(ds, index: int, path: Path, title: str = "", style: RunStyle | None = None):
    """The maximum shear strain rate (1/s) on a logarithmic scale, where linear kinematic
    features show first; cells without ice are open water."""
    return field_map(ds, index, path, style or _style_of(ds, title), "shear")


def _style_of(ds, name: str) -> RunStyle:
    """A style for a dataset drawn without its case (its configuration attribute)."""
    from ..config import load_case, tomllib
    cfg = load_case(tomllib.loads(ds.attrs["configuration"]), check_files=False)
    return RunStyle(cfg, ds)


def map_coords(ds):
    """The map's 1-d axes: km (the Arctic's EPSG:3413 plane or a basin) or degrees."""
    if "lon" in ds.dims:
        return ds["lon"].values, ds["lat"].values
    return ds["x"].values / 1000.0, ds["y"].values / 1000.0


def have(ds, *names) -> bool:
    return all(k in ds for k in names)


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


PARTICLE_FIELDS = ("x", "y", "mass", "density", "ice_thickness", "concentration",
                   "smoothing_length")
REQUIRED_PARTICLE_FIELDS = PARTICLE_FIELDS[:6]       # (files before the smoothing length)
# picture -> the particle values it shows
PARTICLE_QUANTITIES = ("thickness", "concentration")


def load_particles(path: Path) -> dict:
    """The splat inputs from a ``particles.nc`` (and the smoothing length where the file
    has it); OSError / KeyError / ValueError if the file is unreadable or lacks a
    variable."""
    import xarray as xr
    with xr.open_dataset(path) as pds:
        names = REQUIRED_PARTICLE_FIELDS + (("smoothing_length",) if "smoothing_length"
                                            in pds else ())
        data = {k: np.asarray(pds[k].values).reshape(-1) for k in names}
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


def particle_values(particles: dict) -> dict:
    """The per-particle values of the particle pictures: mean thickness N h_i and
    concentration N."""
    n = np.asarray(particles["concentration"], float)
    return {"thickness": n * np.asarray(particles["ice_thickness"], float),
            "concentration": n}


def sph_arrays(particles: dict, cfg: dict, width: int, height: int,
               use_taichi: bool = True) -> dict:
    """The SPH picture arrays (:func:`taichi_ice.viz.sph.particle_sums`) of a run's
    particles over its domain."""
    from ..config import origin
    from .sph import particle_sums
    return particle_sums(particles, cfg["domain"]["length_x"], cfg["domain"]["length_y"],
                         width, height, particle_values(particles), origin=origin(cfg),
                         use_taichi=use_taichi)


def compose(value, coverage, cmap, norm, land=None) -> np.ndarray:
    """``(height, width, 3)`` uint8: the field's colour blended with open water by the
    coverage ``min(C / FULL_COVER, 1)`` (:mod:`taichi_ice.viz.sph`), land pixels
    (``land``: bool (height, width)) in the land colour."""
    from .sph import FULL_COVER
    rgba = cmap(norm(np.nan_to_num(np.asarray(value, float))))[..., :3]
    alpha = np.clip(np.nan_to_num(coverage) / FULL_COVER, 0.0, 1.0)[..., None]
    rgb = alpha * rgba + (1.0 - alpha) * np.asarray(WATER)
    if land is not None:
        rgb[land] = LAND
    return np.clip(np.rint(rgb * 255.0), 0, 255).astype(np.uint8)


def land_pixels(land_mask, width: int, height: int):
    """The model's land mask (nx, ny), 1 = land, on the picture's pixels (row 0 north)."""
    if land_mask is None or not np.any(np.asarray(land_mask) > 0.5):
        return None
    lm = np.asarray(land_mask) > 0.5
    ci = np.minimum(((np.arange(width) + 0.5) * lm.shape[0] / width).astype(int),
                    lm.shape[0] - 1)
    cj = np.minimum(((np.arange(height) + 0.5) * lm.shape[1] / height).astype(int),
                    lm.shape[1] - 1)
    return lm[np.ix_(ci, cj)].T[::-1]


def particle_pictures(particles: dict, cfg: dict, out: Path, land_mask=None,
                      long_side: int = 1000, style: RunStyle | None = None,
                      use_taichi: bool = True, t_end: float | None = None) -> list[Path]:
    """``particles_<q>.png`` (the SPH picture at exactly its pixel size, row 0 north) and
    ``particles_<q>_figure.<fmt>`` (the same on the domain's map, with colour bar, legend
    and title) for mean thickness and concentration."""
    from .. import backend
    from .splat import image_size, save_png
    if use_taichi:
        backend.require()                      # the caller chose the backend
    style = style or RunStyle(cfg)
    lx, ly = cfg["domain"]["length_x"], cfg["domain"]["length_y"]
    w, h = image_size(lx, ly, long_side)
    arr = sph_arrays(particles, cfg, w, h, use_taichi)
    land = land_pixels(land_mask, w, h)
    n = np.asarray(particles["x"]).size
    paths = []
    for q in PARTICLE_QUANTITIES:
        factor, _ = style.units(q)
        val = arr[q] * factor
        cmap, norm = field_norm(q, val[arr["coverage"] > 0.5] if (arr["coverage"] > 0.5).any()
                                else [0.0])
        rgb = compose(val, arr["coverage"], cmap, norm, land)
        paths.append(save_png(rgb, out / f"particles_{q}.png", norm.vmin, norm.vmax,
                              style.label(q)))
        extent = plane_extent(cfg)
        fig, ax = figure(style.opts, size=map_size(style.opts, map_ratio(cfg, extent)))
        ax.imshow(rgb, extent=extent, origin="upper", interpolation="antialiased")
        map_frame(ax, cfg, extent)
        sm = matplotlib.cm.ScalarMappable(norm, cmap)
        colorbar(fig, sm, ax, style.label(q))
        surface_legend(ax, water=True, land=land is not None)
        ax.set_title(style.title(q, t_end, f"SPH of {n} particles"), fontsize=10)
        fig.tight_layout()
        paths.append(save(fig, out / f"particles_{q}_figure.png", style.opts))
    return paths


def render_run(ds, cfg: dict, out: Path, particles: dict | None = None,
               opts: FigureOptions = DEFAULT) -> list[Path]:
    """All pictures of a run into ``out``; returns their paths.  ``particles``: dict of
    numpy arrays (x, y, mass, density, ice_thickness, concentration, smoothing_length);
    None reads ``out/particles.nc`` where it exists (no particle pictures otherwise)."""
    from ..output.variables import native_fields
    out = Path(out)
    ds = native_fields(ds)                           # output.names = "simip" too
    for old in out.glob("thickness_*.png"):         # no stale frames from an earlier run
        old.unlink()
    paths = []
    style = RunStyle(cfg, ds, opts)
    name = cfg["case"]["name"]
    dom = domain_class(cfg)                          # which maps the domain draws

    if have(ds, "thickness", "u", "v", "concentration") and dom.plane_maps:
        top = float(np.nanmax(ds["thickness"].values)) * style.thickness_scale
        for k in range(ds.sizes["time"]):
            paths.append(field_map(ds, k, out / f"thickness_{k:04d}.png", style,
                                   vrange=(0.0, max(top, 1e-6))))
    if have(ds, "shear", "concentration"):
        paths.append(field_map(ds, ds.sizes["time"] - 1, out / "shear.png", style, "shear"))
    if have(ds, "ssh", "u_ocean", "v_ocean"):
        from .tide_figures import tide_pictures
        paths += tide_pictures(ds, cfg, out, style)
    if have(ds, "thickness", "concentration") and dom.lonlat_maps:
        from .tide_figures import lonlat_ice_pictures
        paths += lonlat_ice_pictures(ds, cfg, out, style)
    if "thickness" in ds and is_ridging_case(cfg):
        p = out / "profile.png"
        ridge_figure(ds, cfg, p)
        paths.append(p)
    from .series import loads_figure, series_figure
    for spath in sorted(out.glob("series_*.nc")):
        import xarray as xr
        with xr.open_dataset(spath) as sds:
            paths.append(series_figure(sds.load(), spath.with_suffix(".png"),
                                       f"{name}: {sds.attrs.get('station_name', spath.stem)}",
                                       style))
    for lpath in sorted(out.glob("loads_*.nc")):
        import xarray as xr
        with xr.open_dataset(lpath) as lds:
            paths.append(loads_figure(lds.load(), lpath.with_suffix(".png"),
                                      f"{name}: ice load on "
                                      f"{lds.attrs.get('station_name', lpath.stem)}", style))
    if particles is None and (out / "particles.nc").is_file():
        particles = load_particles(out / "particles.nc")
    if particles is not None:
        paths += particle_pictures(particles, cfg, out, land_mask_of(ds), style=style,
                                   t_end=float(seconds(ds)[-1]))
    return paths
