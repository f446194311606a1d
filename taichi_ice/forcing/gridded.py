"""Forcing files: gridded wind, current and initial ice in NetCDF.

* :func:`read_vector_netcdf` -- a gridded wind or current (u, v) field, steady or
  time-dependent, on an x/y grid in metres or a longitude/latitude grid in degrees, as a
  :class:`GriddedForcing` (bilinear in space, linear in time);
* :func:`read_ice_netcdf` -- a gridded initial ice thickness and concentration,
  interpolated to the model's water cells.

Every file is checked when it is read, as :mod:`taichi_ice.forcing.units` describes (its
units, times and calendars are read there); here the 1-D horizontal coordinates, the
variables' dimensions, the grid's cover of the model points and the values those points
need.  A bad file raises :class:`taichi_ice.config.ConfigError` with one line naming the
file, the case key and what is allowed.
"""
from __future__ import annotations

from datetime import datetime
import math
from pathlib import Path

import numpy as np

from .units import (SPEED_LIMIT, THICKNESS_LIMIT, _FRACTION_UNITS, _LAT_UNITS,
                    _LENGTH_ALLOWED, _LON_UNITS, _METRE_UNITS, _SPEED_ALLOWED, _SPEED_UNITS,
                    _THICKNESS_UNITS, _aware, _bracket, _decode_times, _fail, _needed_records,
                    _norm_unit, _units_converter, _when, _why, unit_converter)
from .regrid import EARTH_RADIUS, ModelFrame, RegularGrid, source_grid, unit_vectors

__all__ = ["GriddedForcing", "read_vector_netcdf", "read_ice_netcdf"]

GRID_TOL = 1e-9          # relative slack when checking that a grid covers a point

# (names, CF standard names) of the u and v components, by kind
_VECTOR_VARS = {
    "wind": ((("u", "uas", "u10"), ("eastward_wind", "x_wind")),
             (("v", "vas", "v10"), ("northward_wind", "y_wind"))),
    "current": ((("u", "uo", "water_u"), ("eastward_sea_water_velocity",
                                          "sea_water_x_velocity")),
                (("v", "vo", "water_v"), ("northward_sea_water_velocity",
                                          "sea_water_y_velocity"))),
}
_THICKNESS_VAR = (("thickness", "sit", "hi", "ice_thickness"), ("sea_ice_thickness",))
_CONCENTRATION_VAR = (("concentration", "sic", "aice", "siconc"), ("sea_ice_area_fraction",))


def _open(path, key):
    import xarray as xr
    p = Path(path)
    if not p.exists():
        raise _fail(path, key, "file not found")
    if not p.is_file():
        raise _fail(path, key, "not a file")
    from .netcdf3 import truncation
    try:
        cut = truncation(p)
    except OSError as e:
        raise _fail(path, key, f"cannot read ({e.strerror or e})") from None
    if cut:                  # a classic file's missing end would read as zeros
        raise _fail(path, key, cut)
    try:
        return xr.open_dataset(p, decode_times=False, decode_timedelta=False)
    except Exception as e:  # xarray/netCDF4/h5py raise many kinds for a bad file
        why = "no NetCDF reader recognises it" if "did not find a match" in str(e) else _why(e)
        raise _fail(path, key, f"cannot read as NetCDF ({why})") from None


class _Axis:
    """One horizontal coordinate of a file: ascending values, and whether it was flipped."""

    def __init__(self, name, dim, values, flip, label, unit):
        self.name, self.dim, self.values, self.flip = name, dim, values, flip
        self.label, self.unit = label, unit


def _find_coord(ds, names, stdnames):
    for name in ds.variables:
        var = ds[name]
        if str(name).lower() in names or var.attrs.get("standard_name") in stdnames:
            return str(name)
    return None


def _axes(ds, path, key, coords: str) -> tuple[_Axis, _Axis]:
    """The file's x and y (or lon and lat) axes, checked for the model's coordinates."""
    found = {
        "x": _find_coord(ds, ("x",), ("projection_x_coordinate",)),
        "y": _find_coord(ds, ("y",), ("projection_y_coordinate",)),
        "lon": _find_coord(ds, ("lon", "longitude"), ("longitude",)),
        "lat": _find_coord(ds, ("lat", "latitude"), ("latitude",)),
    }
    if coords == "xy":
        want, other = ("x", "y"), ("lon", "lat")
        need = "1-D coordinate variables x, y in m"
        model = "x/y in metres"
    else:
        want, other = ("lon", "lat"), ("x", "y")
        need = "1-D coordinate variables lon (or longitude), lat (or latitude) in degrees"
        model = "longitude/latitude"
    if not all(found[w] for w in want):
        if all(found[o] for o in other):
            kind = "x/y in metres" if coords == "lonlat" else "longitude/latitude"
            raise _fail(path, key, f"the file's grid is {kind} ({found[other[0]]}, "
                        f"{found[other[1]]}) but the case's grid is {model}; needed: {need}")
        raise _fail(path, key, f"no horizontal coordinates (variables: "
                    f"{', '.join(map(str, ds.variables)) or 'none'}); needed: {need}")
    axes = []
    for w in want:
        name = found[w]
        var = ds[name]
        if var.ndim != 1:
            raise _fail(path, key, f"coordinate '{name}' has dims {tuple(map(str, var.dims))}; "
                        f"needed: {need} (curvilinear grids are not supported)")
        units = var.attrs.get("units")
        unit = "m" if coords == "xy" else "deg"
        if coords == "xy":          # metres, from any UDUNITS length
            target, spellings, hint = "m", _METRE_UNITS, _LENGTH_ALLOWED
        elif w == "lon":            # degrees, in the spellings CF allows
            target, spellings, hint = None, _LON_UNITS, "degrees_east"
        else:
            target, spellings, hint = None, _LAT_UNITS, "degrees_north"
        convert = None if units is None else unit_converter(units, target, spellings)
        if convert is None:
            got = "no units attribute" if units is None else f"units {str(units)!r}"
            raise _fail(path, key, f"coordinate '{name}' has {got}; allowed: {hint}")
        try:
            values = convert(np.asarray(var.values, dtype=float))
        except Exception as e:  # non-numeric, or a read error in a damaged file
            raise _fail(path, key, f"cannot read coordinate '{name}' as numbers "
                        f"({_why(e)})") from None
        if values.size < 2:
            raise _fail(path, key, f"coordinate '{name}' has {values.size} value(s); needed: "
                        "at least 2")
        if not np.isfinite(values).all():
            i = int(np.flatnonzero(~np.isfinite(values))[0])
            raise _fail(path, key, f"coordinate '{name}'[{i}] = {values[i]}; allowed: finite")
        steps = np.diff(values)
        if (steps > 0).all():
            flip = False
        elif (steps < 0).all():
            flip, values = True, values[::-1].copy()
        else:
            i = int(np.flatnonzero(steps <= 0 if steps[0] > 0 else steps >= 0)[0])
            raise _fail(path, key, f"coordinate '{name}' is not strictly monotonic "
                        f"({name}[{i}] = {var.values[i]:g}, {name}[{i + 1}] = "
                        f"{var.values[i + 1]:g})")
        axes.append(_Axis(name, str(var.dims[0]), values, flip, w, unit))
    if axes[0].dim == axes[1].dim:
        raise _fail(path, key, f"coordinates '{axes[0].name}' and '{axes[1].name}' share the "
                    f"dimension '{axes[0].dim}'; needed: {need}")
    return axes[0], axes[1]


def _find_var(ds, path, key, spec, what: str) -> str:
    names, stdnames = spec
    for name in ds.data_vars:
        if ds[name].attrs.get("standard_name") in stdnames:
            return str(name)
    lower = {str(n).lower(): str(n) for n in ds.data_vars}
    for n in names:
        if n in lower:
            return lower[n]
    raise _fail(path, key, f"no {what} variable (variables: "
                f"{', '.join(map(str, ds.data_vars)) or 'none'}); allowed names: "
                f"{', '.join(names)} or standard_name {' or '.join(stdnames)}")


def _is_time_var(var) -> bool:
    units = _norm_unit(var.attrs.get("units", ""))
    return (str(var.name).lower() in ("time", "t") or var.attrs.get("standard_name") == "time"
            or var.attrs.get("axis") == "T" or " since " in f" {units} ")


def _layout(ds, path, key, name, xa: _Axis, ya: _Axis):
    """(time dim or None, time variable or None, {length-1 dims: 0}) of variable ``name``."""
    var = ds[name]
    dims = tuple(map(str, var.dims))
    expect = (f"(time, {ya.label}, {xa.label}) or ({ya.label}, {xa.label}), other dimensions "
              "of length 1")
    if xa.dim not in dims or ya.dim not in dims:
        raise _fail(path, key, f"variable '{name}' has dims {dims}; needed: {expect}")
    tdim, tvar, squeeze = None, None, {}
    for d in dims:
        if d in (xa.dim, ya.dim):
            continue
        size = var.sizes[d]
        if size == 1:           # a single time record, level, ...: steady, squeezed
            squeeze[d] = 0
            continue
        cand = None
        if d in ds.variables and ds[d].dims == (d,):
            cand = ds[d]
        else:
            for vname, v in ds.variables.items():
                if v.dims == (d,) and _is_time_var(ds[vname]):
                    cand = ds[vname]
                    break
        if tdim is None and cand is not None and _is_time_var(cand):
            tdim, tvar = d, cand
        else:
            raise _fail(path, key, f"variable '{name}' has dims {dims} (dimension '{d}' of "
                        f"length {size} is neither time nor {ya.label}/{xa.label}); needed: "
                        f"{expect}")
    return tdim, tvar, squeeze


def _load(path, key, var, tdim, xa: _Axis, ya: _Axis, squeeze: dict, records) -> np.ndarray:
    """Values of ``var`` as float64 (time, y, x) with ascending y and x."""
    if squeeze:
        var = var.isel(squeeze)
    if tdim is not None:
        var = var.isel({tdim: records}).transpose(tdim, ya.dim, xa.dim)
    else:
        var = var.transpose(ya.dim, xa.dim)
    try:
        data = np.asarray(var.values, dtype=np.float64)
    except Exception as e:  # a corrupt or non-numeric variable
        raise _fail(path, key, f"cannot read variable '{var.name}' ({_why(e)})") from None
    if tdim is None:
        data = data[None]
    if ya.flip:
        data = data[:, ::-1, :]
    if xa.flip:
        data = data[:, :, ::-1]
    return np.ascontiguousarray(data)


def _locate(path, key, xa: _Axis, ya: _Axis, px, py, lonlat: bool):
    """Flattened corner indices (4, n) and bilinear weights (4, n) of points px, py."""
    px = np.asarray(px, dtype=np.float64)
    py = np.asarray(py, dtype=np.float64)
    if px.shape != py.shape:
        raise ValueError(f"px and py differ in shape: {px.shape} and {py.shape}")
    fx, fy = px.ravel().copy(), py.ravel()
    x, y = xa.values, ya.values
    tolx = GRID_TOL * max(x[-1] - x[0], abs(x[0]), abs(x[-1]))
    toly = GRID_TOL * max(y[-1] - y[0], abs(y[0]), abs(y[-1]))
    if lonlat:  # the same longitude in another 360-degree range
        out = (fx < x[0] - tolx) | (fx > x[-1] + tolx)
        if out.any():
            shifted = x[0] + np.mod(fx[out] - x[0], 360.0)
            fx[out] = np.where(shifted <= x[-1] + tolx, shifted, fx[out])
    bad = ~((fx >= x[0] - tolx) & (fx <= x[-1] + tolx) & (fy >= y[0] - toly)
            & (fy <= y[-1] + toly))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        u = xa.unit
        raise _fail(path, key, f"the file's grid does not cover the model: point {k} at "
                    f"({xa.label}={px.ravel()[k]:.9g} {u}, {ya.label}={fy[k]:.9g} {u}) is "
                    f"outside {xa.label} [{x[0]:.9g}, {x[-1]:.9g}] {u}, {ya.label} "
                    f"[{y[0]:.9g}, {y[-1]:.9g}] {u}")
    fx = np.clip(fx, x[0], x[-1])
    fy = np.clip(fy, y[0], y[-1])
    i = np.clip(np.searchsorted(x, fx, side="right") - 1, 0, x.size - 2)
    j = np.clip(np.searchsorted(y, fy, side="right") - 1, 0, y.size - 2)
    wx = np.clip((fx - x[i]) / (x[i + 1] - x[i]), 0.0, 1.0)
    wy = np.clip((fy - y[j]) / (y[j + 1] - y[j]), 0.0, 1.0)
    nx = x.size
    base = j * nx + i
    idx = np.stack([base, base + 1, base + nx, base + nx + 1])
    w = np.stack([(1 - wx) * (1 - wy), wx * (1 - wy), (1 - wx) * wy, wx * wy])
    return idx, w, px.shape


class _Prepared:
    """One set of target points: their nodes (file rows, cols and window-local flat
    indices, (4, n)), weights and turning."""
    __slots__ = ("component", "rows", "cols", "idx", "w", "turn", "comps", "active", "shape",
                 "cache")

    def __init__(self, component, rows, cols, idx, w, turn, comps, active, shape):
        self.component, self.rows, self.cols, self.idx = component, rows, cols, idx
        self.w, self.turn = w, turn
        self.comps, self.active, self.shape = comps, active, shape
        self.cache: dict[int, np.ndarray] = {}


class _Window:
    """The rows and columns of the file a run reads: rows [r0, r1), and the columns as one
    or two slices (two across a periodic grid's seam); ``local`` maps file (row, col) to
    the flat index in the window's (rows, cols) array."""

    def __init__(self, shape, rows, cols, margin: int, periodic: bool):
        ny, nx = shape
        self.r0 = max(0, int(rows.min()) - margin)
        self.r1 = min(ny, int(rows.max()) + 1 + margin)
        used = np.unique(cols)
        if periodic and used.size > 1:      # the shortest arc of columns holding them all
            gaps = np.diff(np.append(used, used[0] + nx))
            k = int(np.argmax(gaps))
            c0 = int(used[(k + 1) % used.size])
            width = nx - int(gaps[k]) + 1 + 2 * margin
            c0 -= margin
            if width >= nx:
                self.cols = [(0, nx)]
            else:
                c0 %= nx
                self.cols = [(c0, min(nx, c0 + width))]
                if c0 + width > nx:
                    self.cols.append((0, c0 + width - nx))
        else:
            self.cols = [(max(0, int(used.min()) - margin),
                          min(nx, int(used.max()) + 1 + margin))]
        self.nx = nx
        self.width = sum(b - a for a, b in self.cols)
        self._colmap = np.full(nx, -1)
        at = 0
        for a, b in self.cols:
            self._colmap[a:b] = np.arange(at, at + b - a)
            at += b - a

    @property
    def size(self) -> int:
        return (self.r1 - self.r0) * self.width

    def holds(self, rows, cols) -> bool:
        return bool(rows.min() >= self.r0 and rows.max() < self.r1
                    and (self._colmap[cols] >= 0).all())

    def local(self, rows, cols):
        return (rows - self.r0) * self.width + self._colmap[cols]

    def node_values(self, field) -> np.ndarray:
        """A (ny, nx) field of the file's grid at the window's flat nodes (kept)."""
        key = id(field)
        if getattr(self, "_node_key", None) != key:
            r, c = self.file_nodes()
            self._node_key, self._node_vals = key, field[r, c]
        return self._node_vals

    def file_nodes(self):
        """File (rows, cols) of the window's flat nodes."""
        cols = np.concatenate([np.arange(a, b) for a, b in self.cols])
        R, C = np.meshgrid(np.arange(self.r0, self.r1), cols, indexing="ij")
        return R.ravel(), C.ravel()


class _Component:
    """One component variable read lazily: records by their index among those kept."""

    def __init__(self, var, tdim, squeeze, convert, records, dims):
        self.var = var.isel(squeeze) if squeeze else var
        self.tdim, self.convert, self.records, self.dims = tdim, convert, records, dims

    def read(self, k0: int, k1: int, win: _Window) -> np.ndarray:
        """Records [k0, k1) over the window, m/s, (k, rows, cols); NaN kept."""
        ydim, xdim = self.dims
        parts = []
        for a, b in win.cols:
            sel = {ydim: slice(win.r0, win.r1), xdim: slice(a, b)}
            if self.tdim is None:
                part = self.var.isel(sel).transpose(ydim, xdim).values[None]
            else:
                sel[self.tdim] = slice(self.records.start + k0, self.records.start + k1)
                part = self.var.isel(sel).transpose(self.tdim, ydim, xdim).values
            parts.append(np.asarray(part, dtype=np.float64))
        return self.convert(np.concatenate(parts, axis=2) if len(parts) > 1 else parts[0])


class GriddedForcing:
    """A gridded vector field (u, v in m/s) on the model's points: bilinear in space on
    the file's grid, turned into the model's frame, linear in time.

    Use :meth:`prepare` once per set of target points, then :meth:`at` every step.  The
    file stays open: records are read as :meth:`at` needs them, only the window of rows and
    columns the prepared points use, and at most the two around the time asked are kept.

    Attributes
    ----------
    times : np.ndarray
        Times (s since the run start) of the records kept: those covering [0, duration];
        one record for a steady field.
    source : str
        The file read.
    kind : str
        ``"wind"`` or ``"current"``.
    coords : str
        The model's point coordinates, ``"xy"`` (metres) or ``"lonlat"`` (degrees).
    names : dict
        The file's variable names of the ``"u"`` and ``"v"`` components.
    extent : tuple
        (x0, x1, y0, y1) of the file's grid, in its coordinates (lon/lat on a 2-D grid).
    fill_distance : float
        How far (model cells of side ``cell`` m) a point whose source nodes are all land
        may take the nearest source water from.
    """

    def __init__(self, *, source, key, kind, names, times, grid, components, frame,
                 start=None, fill_distance=0.0, cell=None, handle=None):
        self.source = str(source)
        self.key = key
        self.kind = kind
        self.frame = frame
        self.coords = frame.coords
        self.names = dict(names)
        self.times = np.asarray(times, dtype=float)
        self._t = self.times.tolist()
        self.grid = grid
        self._comp = components
        self._start = start
        self.fill_distance, self.cell = float(fill_distance), cell
        self._handle = handle
        self._prepared: dict[str, _Prepared] = {}
        self._window = None
        self._scan: dict = {}
        self._raw: dict[int, dict] = {}
        if isinstance(grid, RegularGrid):
            self.extent = (grid.x.sorted[0], grid.x.sorted[-1], grid.y.sorted[0],
                           grid.y.sorted[-1])
        else:
            self.extent = (grid.lon.min(), grid.lon.max(), grid.lat.min(), grid.lat.max())

    @property
    def steady(self) -> bool:
        """True for a single record (the same field at all times)."""
        return len(self._t) == 1

    def close(self) -> None:
        """Close the file (records already read stay usable)."""
        if self._handle is not None:
            self._handle.close()
            self._handle = None

    # --- the window and its values over the run ---------------------------------------
    def _scanned(self, rows, cols, comps, margin):
        """The window holding ``rows``, ``cols`` and each component's per-node record of
        the run's records over it: (window, {comp: stats}); read in blocks of records."""
        win = self._window
        if win is None or not win.holds(rows, cols):
            if win is not None:                 # the union of the old and the new
                r, c = win.file_nodes()
                rows, cols = np.concatenate([rows.ravel(), r]), np.concatenate([cols.ravel(), c])
            win = _Window(self.grid.shape, rows, cols, margin, self.grid.periodic)
            self._window, self._scan, self._raw = win, {}, {}
            for p in self._prepared.values():        # the points already prepared
                p.idx = win.local(p.rows, p.cols)
                p.cache.clear()
            todo = sorted({c for p in self._prepared.values() for c in p.comps} | set(comps))
            comps = tuple(todo)
        todo = [c for c in comps if c not in self._scan]
        if todo:
            nrec = len(self._t)
            block = max(1, int(2 ** 18 // max(1, win.size)))       # ~2 MB of float64
            limit = SPEED_LIMIT[self.kind]
            for c in todo:
                nan_count = np.zeros(win.size, np.int64)
                first_nan = np.full(win.size, -1)
                bad_rec = np.full(win.size, -1)
                bad_val = np.zeros(win.size)
                for k0 in range(0, nrec, block):
                    k1 = min(nrec, k0 + block)
                    data = self._comp[c].read(k0, k1, win).reshape(k1 - k0, -1)
                    nan = np.isnan(data)
                    nan_count += nan.sum(axis=0)
                    new = (first_nan < 0) & nan.any(axis=0)
                    first_nan[new] = k0 + np.argmax(nan[:, new], axis=0)
                    bad = ~nan & ~(np.abs(data) <= limit)
                    new = (bad_rec < 0) & bad.any(axis=0)
                    kk = np.argmax(bad[:, new], axis=0)
                    bad_rec[new] = k0 + kk
                    bad_val[new] = data[kk, np.flatnonzero(new)]
                self._scan[c] = (nan_count, first_nan, bad_rec, bad_val)
        return win

    def _refuse_node(self, c, node, rec, value, point, win):
        r, col = win.file_nodes()
        when = "steady field" if self.steady else f"time {_when(self._t[rec], self._start)}"
        limit = SPEED_LIMIT[self.kind]
        raise _fail(self.source, self.key, f"variable '{self.names[c]}' = {value:.6g} m/s at "
                    f"{when}, grid node ({self.grid.describe(r[node], col[node])}), needed by "
                    f"point {point}; allowed: finite values within +-{limit:g} m/s around "
                    "every model point (NaN or _FillValue in every record: land)")

    def _place(self, a, b) -> str:
        if self.coords == "lonlat":
            return f"lon={a:.9g} deg, lat={b:.9g} deg"
        text = f"x={a:.9g} m, y={b:.9g} m"
        if self.frame.crs is not None:
            lon, lat = self.frame.lonlat(a, b)
            text += f"; lon={float(lon):.6g} deg, lat={float(lat):.6g} deg"
        return text

    def prepare(self, name: str, px, py, component: str | None = None, water=None) -> None:
        """Precompute the interpolation of one component to a set of points.

        Parameters
        ----------
        name : str
            Label under which :meth:`at` finds these points (e.g. ``"u"``).
        px, py : array_like
            Point coordinates, of one shape, in the model's coordinates (:attr:`coords`:
            metres, or degrees longitude/latitude).
        component : {"u", "v"}, optional
            The component wanted at these points (in the model's x/y frame); defaults to
            ``name`` when that is ``"u"`` or ``"v"``.
        water : array_like of bool, optional
            The points that need a value (the others get 0); default all.

        Raises
        ------
        ConfigError
            A point outside the file's grid; a NaN among the grid values a point needs
            that is not NaN in every record (land is), an Inf, or a speed beyond the
            limit; a point whose source nodes are all land and whose nearest source water
            is farther than :attr:`fill_distance`.
        """
        if component is None:
            component = name
        if component not in ("u", "v"):
            raise ValueError(f"component must be 'u' or 'v', not {component!r}")
        px = np.asarray(px, dtype=np.float64)
        py = np.asarray(py, dtype=np.float64)
        if px.shape != py.shape:
            raise ValueError(f"px and py differ in shape: {px.shape} and {py.shape}")
        shape = px.shape
        active = (np.ones(px.size, bool) if water is None
                  else np.asarray(water, bool).ravel().copy())
        ax, ay = px.ravel()[active], py.ravel()[active]
        points = np.flatnonzero(active)
        grid = self.grid
        if not points.size:                      # nothing needs a value: zeros
            none = np.zeros((4, 0), int)
            self._prepared[name] = _Prepared(component, none, none, none, np.zeros((4, 0)),
                                             None, (component,), active, shape)
            return
        rows, cols, w = grid.locate(self.source, self.key, self.frame, ax, ay)
        s = grid.grid_angle(self.frame, ax, ay, rows, cols, w)
        turns = s is not None or grid.node_angle() is not None
        comps = ("u", "v") if turns else (component,)
        turn = None
        if turns:
            turn = (0.0 if s is None else s) - self.frame.angle(ax, ay)
        # how many source nodes a fill may reach beyond the corners
        margin = 1
        if self.cell and self.fill_distance > 0 and rows.size:
            pos0, pos1 = grid.positions(rows[0], cols[0]), grid.positions(rows[3], cols[3])
            step = np.median(np.linalg.norm(pos1 - pos0, axis=-1)) / math.sqrt(2.0)
            if step > 0:
                margin = min(1000, int(math.ceil(self.fill_distance * self.cell / step)) + 1)
        win = self._scanned(rows, cols, comps, margin)
        idx = win.local(rows, cols)
        nrec = len(self._t)
        land = np.zeros(win.size, bool)
        for c in comps:
            nan_count, first_nan, bad_rec, bad_val = self._scan[c]
            land |= nan_count == nrec
        for c in comps:                                   # the nodes points need, checked
            nan_count, first_nan, bad_rec, bad_val = self._scan[c]
            hole = (nan_count > 0) & ~land
            broken = (hole | (bad_rec >= 0))[idx] & ~land[idx]
            if broken.any():
                m = int(np.flatnonzero(broken.any(axis=0))[0])
                node = int(idx[np.flatnonzero(broken[:, m])[0], m])
                if hole[node] and (bad_rec[node] < 0 or first_nan[node] < bad_rec[node]):
                    self._refuse_node(c, node, int(first_nan[node]), float("nan"),
                                      int(points[m]), win)
                self._refuse_node(c, node, int(bad_rec[node]), float(bad_val[node]),
                                  int(points[m]), win)
        wl = np.where(land[idx], 0.0, w)
        total = wl.sum(axis=0)
        wet = ~land[idx]
        some = wet.any(axis=0)
        zero = some & (total <= 0.0)       # on a land node, its water neighbours weightless
        wl[:, zero] = wet[:, zero]
        total[zero] = wet[:, zero].sum(axis=0)
        wl[:, some] /= total[some]
        dry = np.flatnonzero(~some)
        if dry.size:
            self._fill(dry, idx, wl, rows, cols, land, win, ax, ay, points, comps)
        self._prepared[name] = _Prepared(component, rows, cols, idx, wl, turn, comps, active,
                                         shape)

    def _fill(self, dry, idx, wl, rows, cols, land, win, ax, ay, points, comps):
        """Points with only land around them take the nearest source water node."""
        from scipy.spatial import cKDTree
        r, c = win.file_nodes()
        wet_nodes = np.flatnonzero(~land)
        name = self.names[comps[0]]
        where = lambda m: self._place(ax[m], ay[m])          # noqa: E731
        if not wet_nodes.size:
            m = int(dry[0])
            raise _fail(self.source, self.key, f"variable '{name}' is NaN (land) at every "
                        f"node near point {int(points[m])} ({where(m)}); allowed: water "
                        f"within forcing.fill_distance = {self.fill_distance:g} model cells")
        pos = self.grid.positions(r[wet_nodes], c[wet_nodes])
        here = self._point_positions(ax[dry], ay[dry])
        dist, near = cKDTree(pos).query(here)
        cells = dist / self.cell if self.cell else np.full(dist.shape, np.inf)
        far = ~(cells <= self.fill_distance)
        if far.any():
            k = int(np.flatnonzero(far)[0])
            m = int(dry[k])
            node = int(wet_nodes[near[k]])
            howfar = (f"{cells[k]:.3g} model cells" if self.cell else
                      f"{dist[k]:.6g} m (no fill on this grid)")
            raise _fail(self.source, self.key, f"variable '{name}' is NaN (land) at every "
                        f"source node around point {int(points[m])} ({where(m)}) and the "
                        f"nearest water node ({self.grid.describe(r[node], c[node])}) is "
                        f"{howfar} away; allowed: forcing.fill_distance = "
                        f"{self.fill_distance:g} model cells")
        idx[:, dry] = wet_nodes[near][None, :]
        rows[:, dry] = r[wet_nodes[near]][None, :]
        cols[:, dry] = c[wet_nodes[near]][None, :]
        wl[:, dry] = 0.0
        wl[0, dry] = 1.0

    def _point_positions(self, a, b):
        """Positions of model points for distances to nodes (:meth:`SourceGrid.positions`)."""
        if self.grid.geographic:
            return EARTH_RADIUS * unit_vectors(*self.frame.lonlat(a, b))
        return np.stack([a, b], axis=-1)

    def _records(self, k: int) -> dict:
        raw = self._raw.get(k)
        if raw is None:
            raw = {}
            node = self.grid.node_angle()
            for c in ("u", "v"):
                if any(c in p.comps for p in self._prepared.values()):
                    data = self._comp[c].read(k, k + 1, self._window)[0].ravel()
                    raw[c] = np.where(np.isnan(data), 0.0, data)
            if node is not None:                 # the grid's own x/y -> east/north
                a = self._window.node_values(node)
                u, v = raw["u"], raw["v"]
                raw["u"], raw["v"] = u * np.cos(a) - v * np.sin(a), u * np.sin(a) + v * np.cos(a)
            self._raw[k] = raw
            for old in [j for j in self._raw if abs(j - k) > 1]:
                del self._raw[old]
        return raw

    def _record(self, p: _Prepared, k: int) -> np.ndarray:
        if not p.idx.size:
            return np.zeros(p.active.size)
        vals = p.cache.get(k)
        if vals is None:
            raw = self._records(k)
            got = {c: np.einsum("ij,ij->j", raw[c][p.idx], p.w) for c in p.comps}
            if p.turn is None:
                part = got[p.component]
            elif p.component == "u":
                part = got["u"] * np.cos(p.turn) - got["v"] * np.sin(p.turn)
            else:
                part = got["u"] * np.sin(p.turn) + got["v"] * np.cos(p.turn)
            vals = np.zeros(p.active.size)
            vals[p.active] = part
            p.cache[k] = vals
        return vals

    def at(self, t: float, name: str) -> np.ndarray:
        """The component prepared as ``name`` at time ``t`` (s since the run start).

        Returns an array of the prepared points' shape (m/s); held constant outside
        the records' range.
        """
        try:
            p = self._prepared[name]
        except KeyError:
            raise KeyError(f"no points prepared as {name!r}; call prepare() first") from None
        if len(self._t) == 1:
            return self._record(p, 0).reshape(p.shape).copy()
        k, a = _bracket(self._t, float(t))
        v0, v1 = self._record(p, k), self._record(p, k + 1)
        if len(p.cache) > 2:
            for old in [j for j in p.cache if j not in (k, k + 1)]:
                del p.cache[old]
        return ((1.0 - a) * v0 + a * v1).reshape(p.shape)

    def __repr__(self) -> str:
        return (f"GriddedForcing({self.source!r}, {self.kind}, {self.coords}, "
                f"{len(self._t)} records)")


def _check_mode(kind, coords):
    if kind not in ("wind", "current"):
        raise ValueError(f"kind must be 'wind' or 'current', not {kind!r}")
    if coords not in ("xy", "lonlat"):
        raise ValueError(f"coords must be 'xy' or 'lonlat', not {coords!r}")


def read_vector_netcdf(path, key: str, kind: str, start: datetime | None, duration: float,
                       coords: str, crs=None, fill_distance: float = 0.0,
                       cell: float | None = None) -> GriddedForcing:
    """Open a gridded wind or current file for the run (records are read as needed).

    Parameters
    ----------
    path : str or Path
        NetCDF file with u and v components on dims (time, <grid y>, <grid x>); without a
        time dim (or with one record) the field is steady; other dimensions must have
        length 1 (a depth of one level, say).  The grid (:func:`.regrid.source_grid`) is
        1-D ``x``/``y`` in a length unit (the model's own plane: a basin's, or the
        Arctic's EPSG:3413 without a ``grid_mapping``; with one, any projected CRS pyproj
        reads from CF), 1-D ``lon``/``lat`` in degrees (either longitude convention,
        ascending or descending, periodic when it goes round the Earth), or 2-D
        ``lon``/``lat`` (curvilinear).  Components are found by CF standard_name
        (``eastward_wind``/``northward_wind``, ``x_wind``/``y_wind``;
        ``eastward_sea_water_velocity``/..., ``sea_water_x_velocity``/...) or by name
        (wind: u/v, uas/vas, u10/v10; current: u/v, uo/vo, water_u/water_v).  Their
        frame: eastward/northward on a longitude/latitude grid or by standard name; the
        grid's own x/y on a projected grid, or on a 2-D grid with x_* standard names or an
        angle variable (``angle``/``ANGLE``, radians or degrees, the bearing of the grid's
        x axis from east); they are turned into the model's x/y.  NaN and _FillValue in
        every record the run needs are land (left out of the interpolation); units any
        UDUNITS speed (m/s, ``cm s-1``, ``km/h``, knots, ...; ``ms-1`` is m/s).  Times
        are CF ``<unit> since <date>`` or a plain time since the run start, decoded as
        :func:`taichi_ice.forcing.units._decode_times` does (calendars by their date
        labels); the records kept must increase strictly and cover the run.
    key : str
        The case key naming the file, for messages.
    kind : {"wind", "current"}
    start : datetime or None
        The run start (timezone-aware), or None when the case has no calendar start.
    duration : float
        Run length in s; a field of several records must cover [0, duration].
    coords : {"xy", "lonlat"}
        The model's point coordinates.
    crs : optional
        The CRS of an ``"xy"`` model plane on the Earth (the Arctic's ``"EPSG:3413"``);
        None for a basin (a plane of its own: the file must be on it).
    fill_distance : float
        Model cells (of side ``cell`` m) within which a point whose source nodes are all
        land takes the nearest source water (``forcing.fill_distance``).
    cell : float, optional
        The model's cell side in m (None: no such fill).

    Returns
    -------
    GriddedForcing
        Of the records that cover the run, the file open.

    Raises
    ------
    ConfigError
        For a missing, unreadable or bad file.
    """
    _check_mode(kind, coords)
    start = _aware(start)
    frame = ModelFrame(coords, crs)
    (uspec, vspec) = _VECTOR_VARS[kind]
    ds = _open_streaming(path, key)
    try:
        what = "wind" if kind == "wind" else "sea water velocity"
        names = {"u": _find_var(ds, path, key, uspec, f"eastward {what}"),
                 "v": _find_var(ds, path, key, vspec, f"northward {what}")}
        stdnames = [ds[n].attrs.get("standard_name") for n in names.values()]
        grid = source_grid(ds, path, key, names, frame, stdnames)
        ya, xa = (_DimLabel(d, lab) for d, lab in zip(grid.dims, ("y", "x")))
        layouts = {c: _layout(ds, path, key, n, xa, ya) for c, n in names.items()}
        tdim, tvar, _ = layouts["u"]
        vtdim = layouts["v"][0]
        if vtdim != tdim:
            raise _fail(path, key, f"variables '{names['u']}' and '{names['v']}' have "
                        f"different time dimensions ({tdim}, {vtdim})")
        to_ms = {c: _units_converter(path, key, ds[n], _SPEED_UNITS, _SPEED_ALLOWED,
                                     f"{c} component", "m/s") for c, n in names.items()}
        records = slice(0, 1)
        if tdim is None:
            times = np.zeros(1)
        else:
            times, missing = _decode_times(path, key, tvar, start)
            if times.size != ds[names["u"]].sizes[tdim]:
                raise _fail(path, key, f"time variable '{tvar.name}' has {times.size} values "
                            f"but dimension '{tdim}' has {ds[names['u']].sizes[tdim]}")
            records = _needed_records(path, key, times, missing, start, duration)
            times = times[records]
        comps = {c: _Component(ds[n], tdim, layouts[c][2], to_ms[c], records, grid.dims)
                 for c, n in names.items()}
    except BaseException:
        ds.close()
        raise
    return GriddedForcing(source=path, key=key, kind=kind, names=names, times=times,
                          grid=grid, components=comps, frame=frame, start=start,
                          fill_distance=fill_distance, cell=cell, handle=ds)


CHUNK_CACHE = 8 * 2 ** 20     # bytes of HDF5 chunk cache per variable of a forcing file


def _open_streaming(path, key):
    """:func:`_open` with a small HDF5 chunk cache: the run reads each record once, in
    order, so netCDF-C's default (64 MB a variable) only grows the memory with the
    file's length until it is full."""
    try:
        import netCDF4
    except ImportError:        # another engine reads it: nothing to set
        return _open(path, key)
    old = netCDF4.get_chunk_cache()
    netCDF4.set_chunk_cache(CHUNK_CACHE, old[1], old[2])
    try:
        return _open(path, key)
    finally:
        netCDF4.set_chunk_cache(*old)


class _DimLabel:
    """A grid dimension as :func:`_layout` names it in messages."""

    def __init__(self, dim, label):
        self.dim, self.label = dim, label


def _interp_finite(path, key, xa, ya, name, flat, idx, w, px, py) -> np.ndarray:
    """Bilinear interpolation from the finite corners only, weights renormalised."""
    vals = flat[idx]
    finite = np.isfinite(vals)
    wf = np.where(finite, w, 0.0)
    total = wf.sum(axis=0)
    nfin = finite.sum(axis=0)
    none = nfin == 0
    if none.any():
        k = int(np.flatnonzero(none)[0])
        u = xa.unit
        raise _fail(path, key, f"variable '{name}' has no finite value around point {k} at "
                    f"({xa.label}={np.ravel(px)[k]:.9g} {u}, {ya.label}={np.ravel(py)[k]:.9g} {u});"
                    " allowed: at least one finite grid value next to every water cell")
    # a point on a NaN node whose finite neighbours all have weight 0: their plain mean
    zero = total <= 0.0
    wf[:, zero] = finite[:, zero]
    total[zero] = nfin[zero]
    return (np.where(finite, vals, 0.0) * wf).sum(axis=0) / total


def read_ice_netcdf(path, key: str, coords: str, px, py) -> tuple[np.ndarray, np.ndarray]:
    """Read an initial ice thickness and concentration field and interpolate it to points.

    Parameters
    ----------
    path : str or Path
        NetCDF file with thickness (names thickness, sit, hi, ice_thickness, or
        standard_name sea_ice_thickness; units any UDUNITS length: m, cm, ...) and
        concentration (names
        concentration, sic, aice, siconc, or standard_name sea_ice_area_fraction; units
        ``1``/``""`` (fraction) or ``%``/``percent``) on dims (y, x) or (lat, lon), or with
        a length-1 time dimension.
    key : str
        The case key naming the file, for messages.
    coords : {"xy", "lonlat"}
        The model grid's coordinates; the file's must match.
    px, py : array_like
        Target points (water cells) in the file's coordinates, of one shape.

    Returns
    -------
    thickness, concentration : np.ndarray
        Of the points' shape: thickness >= 0 in m, concentration in [0, 1].  Bilinear;
        NaN corners are left out and the remaining weights renormalised.

    Raises
    ------
    ConfigError
        For a missing, unreadable or bad file, a point outside its grid or with no
        finite value around it, a negative thickness or a concentration outside [0, 1].
    """
    _check_mode("wind", coords)
    ds = _open(path, key)
    with ds:
        xa, ya = _axes(ds, path, key, coords)
        hname = _find_var(ds, path, key, _THICKNESS_VAR, "ice thickness")
        cname = _find_var(ds, path, key, _CONCENTRATION_VAR, "ice concentration")
        fields = {}
        for name, table, allowed, what, target in (
                (hname, _THICKNESS_UNITS, _LENGTH_ALLOWED, "ice thickness", "m"),
                (cname, _FRACTION_UNITS, "'1' or '' (fraction) or '%'/'percent'",
                 "ice concentration", None)):
            tdim, _, squeeze = _layout(ds, path, key, name, xa, ya)
            if tdim is not None:
                raise _fail(path, key, f"variable '{name}' has {ds[name].sizes[tdim]} time "
                            "records; allowed: one (an initial state)")
            convert = _units_converter(path, key, ds[name], table, allowed, what, target)
            fields[name] = convert(_load(path, key, ds[name], None, xa, ya, squeeze, None)[0])
    idx, w, shape = _locate(path, key, xa, ya, px, py, coords == "lonlat")
    h = _interp_finite(path, key, xa, ya, hname, fields[hname].ravel(), idx, w, px, py)
    a = _interp_finite(path, key, xa, ya, cname, fields[cname].ravel(), idx, w, px, py)
    u = xa.unit
    neg = np.flatnonzero(~((h >= 0.0) & (h <= THICKNESS_LIMIT)))
    if neg.size:
        k = int(neg[0])
        raise _fail(path, key, f"variable '{hname}' = {h[k]:.6g} m at point {k} "
                    f"({xa.label}={np.ravel(px)[k]:.9g} {u}, {ya.label}={np.ravel(py)[k]:.9g} "
                    f"{u}); allowed: thickness in [0, {THICKNESS_LIMIT:g}] m")
    off = np.flatnonzero((a < -1e-6) | (a > 1.0 + 1e-6))
    if off.size:
        k = int(off[0])
        raise _fail(path, key, f"variable '{cname}' = {a[k]:.6g} (as a fraction) at point {k} "
                    f"({xa.label}={np.ravel(px)[k]:.9g} {u}, {ya.label}={np.ravel(py)[k]:.9g} "
                    f"{u}); allowed: concentration in [0, 1] (or [0, 100] with units '%')")
    return h.reshape(shape), np.clip(a, 0.0, 1.0).reshape(shape)
