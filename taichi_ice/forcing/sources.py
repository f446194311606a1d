"""The forcing of the ice: wind, ocean current and tide, one source object each.

A source puts its field on the ice grid's velocity points: ``start(grid)`` once, when the
model is built, and ``fill(grid, t)`` before each step, with t the middle of the step
(``Model.update_forcing`` is those three calls).  What is set once -- a wind or current
from the case keys, the Hunke (2001) gyre -- is set in ``start``; a source whose field
does not change has a ``fill`` that does nothing.

The wind is a base -- steady (the case keys), a series (CSV) or a field (a NetCDF file,
or an analytic kernel: the Arctic's Beaufort high and cyclone, Hunke's box wind) -- times
``wind.scale`` plus ``wind.perturbation`` (a CSV series); each kind of base applies the
scale and the perturbation in its own way, with as few launches as it can.  The sources launch their Taichi kernels through
the model's ``launch``, so that the model's launch count (kept in checkpoints) includes
them; NumPy copies into fields are not launches.
"""

import math

import numpy as np
import taichi as ti

from . import idealized


def wind_vector(speed: float, direction: float) -> tuple[float, float]:
    """Meteorological direction (where it blows from, degrees) -> (u, v) toward."""
    rad = math.radians(direction)
    return -speed * math.sin(rad), -speed * math.cos(rad)


def current_vector(speed: float, direction: float) -> tuple[float, float]:
    """Oceanographic direction (where it flows to, degrees) -> (u, v)."""
    rad = math.radians(direction)
    return speed * math.sin(rad), speed * math.cos(rad)


@ti.kernel
def scale_add_wind(g: ti.template(), s: float, du: float, dv: float):
    """wind = s wind + (du, dv): wind.scale and wind.perturbation on a varying wind."""
    for i, j in g.wind_u:
        g.wind_u[i, j] = s * g.wind_u[i, j] + du
    for i, j in g.wind_v:
        g.wind_v[i, j] = s * g.wind_v[i, j] + dv


@ti.kernel
def uniform_wind(g: ti.template(), wu: float, wv: float):
    """The wind (wu, wv) at every velocity point."""
    # a field's own fill() re-materialises a kernel per call (~40 ms here)
    for i, j in g.wind_u:
        g.wind_u[i, j] = wu
    for i, j in g.wind_v:
        g.wind_v[i, j] = wv


def _direct(kernel, *args) -> None:
    kernel(*args)


class SteadyWind:
    """The case keys' wind: one vector (already times ``wind.scale``), set at the start
    and set again only when a perturbation varies it."""

    def __init__(self, u: float, v: float):
        self.u, self.v = u, v

    def start(self, g) -> None:
        g.wind_u.fill(self.u)
        g.wind_v.fill(self.v)

    def apply(self, g, t, scale, du, dv, perturbed, launch) -> None:
        if perturbed:
            launch(uniform_wind, g, self.u + du, self.v + dv)


class SeriesWind:
    """A wind series (``at(t) -> (u, v)``, forcing/series.py): one vector, the whole
    wind set at each step, scaled and shifted on the way (one launch)."""

    def __init__(self, series):
        self.series = series

    def start(self, g) -> None:
        pass

    def apply(self, g, t, scale, du, dv, perturbed, launch) -> None:
        wu, wv = self.series.at(t)
        launch(uniform_wind, g, scale * wu + du, scale * wv + dv)


class FieldWind:
    """A wind field that ``source.fill(g, t)`` writes (a kernel or a file), then scaled
    and shifted in place, only where that changes it."""

    def __init__(self, source):
        self.source = source

    def start(self, g) -> None:
        pass

    def apply(self, g, t, scale, du, dv, perturbed, launch) -> None:
        self.source.fill(g, t)
        if scale != 1.0 or du != 0.0 or dv != 0.0:
            launch(scale_add_wind, g, scale, du, dv)


class Wind:
    """``base`` (a :class:`SteadyWind`, :class:`SeriesWind` or :class:`FieldWind`) x
    ``scale`` + ``perturbation`` (a series with ``at(t) -> (du, dv)``, or None)."""

    def __init__(self, base, scale: float = 1.0, perturbation=None, launch=_direct):
        self.base, self.scale, self.perturbation = base, scale, perturbation
        self.launch = launch

    def start(self, g) -> None:
        self.base.start(g)

    def fill(self, g, t: float) -> None:
        pert = self.perturbation
        du, dv = pert.at(t) if pert is not None else (0, 0)
        self.base.apply(g, t, self.scale, du, dv, pert is not None, self.launch)


class KernelWind:
    """An analytic wind, ``kernel(g, t)``, launched at each step."""

    def __init__(self, kernel, launch=_direct):
        self.kernel, self.launch = kernel, launch

    def fill(self, g, t: float) -> None:
        self.launch(self.kernel, g, t)


class CycloneWind:
    """The Arctic's moving wind (:class:`taichi_ice.domain.arctic.ArcticWind`): its
    kernel with the cyclone's centre at t, on the model's projected plane."""

    def __init__(self, wind, launch=_direct):
        self.wind, self.launch = wind, launch

    def fill(self, g, t: float) -> None:
        cx, cy = self.wind.centre(t)
        self.launch(self.wind.fill, g, g.x_origin, g.y_origin, cx, cy)


class GriddedField:
    """A NetCDF wind or current (:func:`taichi_ice.forcing.gridded.read_vector_netcdf`),
    interpolated in time onto the faces and copied into the grid's ``<name>_u``,
    ``<name>_v``."""

    def __init__(self, data, name: str):
        self.data, self.name = data, name

    def fill(self, g, t: float) -> None:
        getattr(g, self.name + "_u").from_numpy(self.data.at(t, "u"))
        getattr(g, self.name + "_v").from_numpy(self.data.at(t, "v"))


class Current:
    """The ocean current: ``steady`` (u, v) face arrays or one vector, set at the start,
    and a :class:`GriddedField` ``varying`` with time, or None."""

    def __init__(self, steady, varying=None):
        self.steady, self.varying = steady, varying

    def start(self, g) -> None:
        u, v = self.steady
        if np.ndim(u):
            g.current_u.from_numpy(u)
            g.current_v.from_numpy(v)
        else:
            g.current_u.fill(u)
            g.current_v.fill(v)

    def fill(self, g, t: float) -> None:
        if self.varying is not None:
            self.varying.fill(g, t)


class Tide:
    """The tide model (:class:`taichi_ice.ocean.tide.Tide`), stepped to t and handed to
    the ice grid: current on the faces, sea level at the centres.  It replaces the
    current of the :class:`Current` source where both are set."""

    def __init__(self, model):
        self.model = model

    def start(self, g) -> None:
        pass

    def fill(self, g, t: float) -> None:
        from ..ocean.shallow_water import couple
        self.model.advance_to(t)
        couple(self.model, g)


class NoForcing:
    """No field (no tide; no wind or current without ice)."""

    def start(self, g) -> None:
        pass

    def fill(self, g, t: float) -> None:
        pass


def make_wind(cfg: dict, start, face_positions, domain, launch=_direct,
              face_water=None) -> Wind:
    """The wind of a case: ``start`` its start (a datetime or None), ``face_positions()``
    the faces in the input files' coordinates, ``domain`` the case's
    :class:`~taichi_ice.domain.base.Domain`, ``face_water()`` (x-faces, y-faces) True
    where a face touches a water cell (None: every face)."""
    from .series import read_wind_csv
    w, duration = cfg["wind"], cfg["time"]["duration"]
    scale = w["scale"]
    if w["kind"] == "arctic":
        from ..domain.arctic import wind_from_config
        base = FieldWind(CycloneWind(wind_from_config(cfg), launch))
    elif w["kind"] == "hunke2001":
        base = FieldWind(KernelWind(idealized.hunke_wind, launch))
    elif w["file"] and w["file"].lower().endswith((".csv", ".txt")):
        base = SeriesWind(read_wind_csv(w["file"], "wind.file", start, duration))
    elif w["file"]:
        base = FieldWind(GriddedField(_gridded(cfg, "wind", start, face_positions, domain,
                                               face_water), "wind"))
    else:
        base = SteadyWind(*wind_vector(w["speed"] * scale, w["direction"]))
    pert = None
    if w["perturbation"]:
        pert = read_wind_csv(w["perturbation"], "wind.perturbation", start, duration)
    return Wind(base, scale, pert, launch)


def make_current(cfg: dict, grid, start, face_positions, domain,
                 face_water=None) -> Current:
    """The ocean current of a case (arguments as :func:`make_wind`'s)."""
    c = cfg["current"]
    if c["kind"] == "gyre":
        steady = idealized.gyre_current(cfg, grid)
    else:
        steady = current_vector(c["speed"], c["direction"])
    varying = None
    if c["file"]:
        varying = GriddedField(_gridded(cfg, "current", start, face_positions, domain,
                                        face_water), "current")
    return Current(steady, varying)


def _gridded(cfg: dict, key: str, start, face_positions, domain, face_water=None):
    """A wind or current file on the faces: read for the domain's points (in
    ``domain.coords``, on the Earth through ``domain.plane_crs`` where it has one),
    components turned to the model's x/y, land in the file filled within
    ``forcing.fill_distance`` cells; ``face_water()`` the faces that need a value."""
    from .gridded import read_vector_netcdf
    path = cfg[key]["file"]
    g = cfg["grid"]
    cell = max(g["dx"], g["dy"])
    data = read_vector_netcdf(path, f"{key}.file", key, start, cfg["time"]["duration"],
                              domain.coords, crs=domain.plane_crs,
                              fill_distance=cfg["forcing"]["fill_distance"], cell=cell)
    (ux, uy), (vx, vy) = face_positions()
    wu, wv = face_water() if face_water is not None else (None, None)
    data.prepare("u", ux, uy, "u", water=wu)
    data.prepare("v", vx, vy, "v", water=wv)
    return data
