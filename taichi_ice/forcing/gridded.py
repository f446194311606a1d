"""Forcing files: gridded wind, current and initial ice in NetCDF.

* :func:`read_vector_netcdf` -- a gridded wind or current (u, v) field, steady or
  time-dependent, on an x/y grid in metres or a longitude/latitude grid in degrees, as a
  :class:`GriddedForcing` (bilinear in space, linear in time);
* :func:`read_ice_netcdf` -- a gridded initial ice thickness and concentration,
  interpolated to the model's water cells (:mod:`taichi_ice.forcing.ice`, which reads
  the thickness by its meaning).

Every file is checked when it is read, as :mod:`taichi_ice.forcing.units` describes (its
units, times and calendars are read there); here the 1-D horizontal coordinates, the
variables' dimensions, the grid's cover of the model points and the values those points
need.  A bad file raises :class:`taichi_ice.config.ConfigError` with one line naming the
file, the case key and what is allowed.
"""
from __future__ import annotations

from datetime import datetime
from pathlib import Path

import numpy as np

from .units import (SPEED_LIMIT, THICKNESS_LIMIT, _FRACTION_UNITS, _LAT_UNITS,
                    _LENGTH_ALLOWED, _LON_UNITS, _METRE_UNITS, _SPEED_ALLOWED, _SPEED_UNITS,
                    _THICKNESS_UNITS, _aware, _bracket, _decode_times, _fail, _needed_records,
                    _norm_unit, _units_converter, _when, _why, unit_converter)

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


def _node(xa: _Axis, ya: _Axis, flat: int) -> str:
    j, i = divmod(int(flat), xa.values.size)
    return (f"{xa.label}={xa.values[i]:.9g} {xa.unit}, {ya.label}={ya.values[j]:.9g} "
            f"{ya.unit}")


class _Prepared:
    __slots__ = ("component", "idx", "w", "shape", "cache")

    def __init__(self, component, idx, w, shape):
        self.component, self.idx, self.w, self.shape = component, idx, w, shape
        self.cache: dict[int, np.ndarray] = {}


class GriddedForcing:
    """A gridded vector field (u, v in m/s), bilinear in space and linear in time.

    Use :meth:`prepare` once per set of target points, then :meth:`at` every step.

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
        ``"xy"`` (metres) or ``"lonlat"`` (degrees).
    names : dict
        The file's variable names of the ``"u"`` and ``"v"`` components.
    extent : tuple
        (x0, x1, y0, y1) of the file's grid, in its coordinates.
    """

    def __init__(self, *, source, key, kind, coords, names, times, u, v, xaxis, yaxis,
                 start=None):
        self.source = str(source)
        self.key = key
        self.kind = kind
        self.coords = coords
        self.names = dict(names)
        self.times = np.asarray(times, dtype=float)
        self._t = self.times.tolist()
        self._data = {"u": u.reshape(u.shape[0], -1), "v": v.reshape(v.shape[0], -1)}
        self._x, self._y = xaxis, yaxis
        self._start = start
        self._prepared: dict[str, _Prepared] = {}
        self.extent = (xaxis.values[0], xaxis.values[-1], yaxis.values[0], yaxis.values[-1])

    @property
    def steady(self) -> bool:
        """True for a single record (the same field at all times)."""
        return len(self._t) == 1

    def prepare(self, name: str, px, py, component: str | None = None) -> None:
        """Precompute the interpolation of one component to a set of points.

        Parameters
        ----------
        name : str
            Label under which :meth:`at` finds these points (e.g. ``"u"``).
        px, py : array_like
            Point coordinates, of one shape, in the file's coordinates: metres, or
            degrees longitude/latitude.
        component : {"u", "v"}, optional
            The component wanted at these points; defaults to ``name`` when that is
            ``"u"`` or ``"v"``.

        Raises
        ------
        ConfigError
            A point outside the file's grid, or a NaN/Inf among the grid values any point
            needs over the records kept.
        """
        if component is None:
            component = name
        if component not in ("u", "v"):
            raise ValueError(f"component must be 'u' or 'v', not {component!r}")
        idx, w, shape = _locate(self.source, self.key, self._x, self._y, px, py,
                                self.coords == "lonlat")
        data = self._data[component]
        used = np.unique(idx)
        limit = SPEED_LIMIT[self.kind]
        for k in range(data.shape[0]):
            vals = data[k, used]
            good = np.abs(vals) <= limit            # False for NaN too
            if not good.all():
                node = int(used[np.flatnonzero(~good)[0]])
                point = int(np.flatnonzero((idx == node).any(axis=0))[0])
                when = "steady field" if self.steady else \
                    f"time {_when(self._t[k], self._start)}"
                where = _node(self._x, self._y, node)
                raise _fail(self.source, self.key, f"variable '{self.names[component]}' = "
                            f"{data[k, node]:.6g} m/s at {when}, grid node ({where}), needed by "
                            f"point {point}; allowed: finite values within +-{limit:g} m/s "
                            "around every model point")
        self._prepared[name] = _Prepared(component, idx, w, shape)

    def _record(self, p: _Prepared, k: int) -> np.ndarray:
        vals = p.cache.get(k)
        if vals is None:
            vals = np.einsum("ij,ij->j", self._data[p.component][k][p.idx], p.w)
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
                       coords: str) -> GriddedForcing:
    """Read a gridded wind or current field from NetCDF.

    Parameters
    ----------
    path : str or Path
        NetCDF file with u and v components on dims (time, y, x) -- 1-D coordinates x, y
        in a length unit -- or (time, lat, lon) in degrees; without a time dim (or with one record)
        the field is steady.  Coordinates may descend.  Components are found by CF
        standard_name (``eastward_wind``/``northward_wind``, ``x_wind``/``y_wind``;
        ``eastward_sea_water_velocity``/..., ``sea_water_x_velocity``/...) or by name
        (wind: u/v, uas/vas, u10/v10; current: u/v, uo/vo, water_u/water_v); units any
        UDUNITS speed (m/s, ``cm s-1``, ``km/h``, knots, ...; ``ms-1`` is m/s), x and y
        any UDUNITS length (m, km, ...).  Time is CF ``<unit> since <date>`` or a plain
        time since the run start, the unit any UDUNITS time of fixed length (``ms``, s,
        minutes, hours, days, ...; months and years are refused, their length depends on
        the calendar).  Calendars standard, gregorian and proleptic_gregorian are real
        time; julian, noleap/365_day, all_leap/366_day and 360_day are put on the run's
        clock (the real calendar from ``start``) by their date labels: a record of
        2005-03-01 00:00 in any calendar is at 2005-03-01 00:00 UTC (like xarray's
        ``convert_calendar(align_on="date")``).  A record dated where the real calendar
        has no such day (360_day's Feb 30, all_leap's Feb 29 of a common year, julian's
        1900-02-29) is an error only when the run needs it -- when it lies among the
        records from the last at or before the run start to the first at or after its
        end, or is the nearest record beyond the real-dated ones where those stop short
        of the run -- and is otherwise left out with the other records the run does not
        need.  The records kept must increase strictly and cover the run.  Other
        dimensions must have length 1.
    key : str
        The case key naming the file, for messages.
    kind : {"wind", "current"}
    start : datetime or None
        The run start (timezone-aware), or None when the case has no calendar start.
    duration : float
        Run length in s; a field of several records must cover [0, duration].
    coords : {"xy", "lonlat"}
        The model grid's coordinates; the file's must match.

    Returns
    -------
    GriddedForcing
        Holding the records that cover the run.

    Raises
    ------
    ConfigError
        For a missing, unreadable or bad file.
    """
    _check_mode(kind, coords)
    start = _aware(start)
    (uspec, vspec) = _VECTOR_VARS[kind]
    ds = _open(path, key)
    with ds:
        xa, ya = _axes(ds, path, key, coords)
        what = "wind" if kind == "wind" else "sea water velocity"
        names = {"u": _find_var(ds, path, key, uspec, f"eastward {what}"),
                 "v": _find_var(ds, path, key, vspec, f"northward {what}")}
        layouts = {c: _layout(ds, path, key, n, xa, ya) for c, n in names.items()}
        tdim, tvar, _ = layouts["u"]
        vtdim = layouts["v"][0]
        if vtdim != tdim:
            raise _fail(path, key, f"variables '{names['u']}' and '{names['v']}' have "
                        f"different time dimensions ({tdim}, {vtdim})")
        to_ms = {c: _units_converter(path, key, ds[n], _SPEED_UNITS, _SPEED_ALLOWED,
                                     f"{c} component", "m/s") for c, n in names.items()}
        records = None
        if tdim is None:
            times = np.zeros(1)
        else:
            times, missing = _decode_times(path, key, tvar, start)
            if times.size != ds[names["u"]].sizes[tdim]:
                raise _fail(path, key, f"time variable '{tvar.name}' has {times.size} values "
                            f"but dimension '{tdim}' has {ds[names['u']].sizes[tdim]}")
            records = _needed_records(path, key, times, missing, start, duration)
            times = times[records]
        data = {c: to_ms[c](_load(path, key, ds[n], tdim, xa, ya, layouts[c][2], records))
                for c, n in names.items()}
    return GriddedForcing(source=path, key=key, kind=kind, coords=coords, names=names,
                          times=times, u=data["u"], v=data["v"], xaxis=xa, yaxis=ya,
                          start=start)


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


def read_ice_netcdf(*args, **kwargs):
    """The initial-ice reader, :func:`taichi_ice.forcing.ice.read_ice_netcdf` (kept
    importable from here)."""
    from .ice import read_ice_netcdf as read
    return read(*args, **kwargs)
