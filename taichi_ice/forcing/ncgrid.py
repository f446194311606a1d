"""The file side of the gridded readers: opening a NetCDF input whole, its 1-D
horizontal axes, a variable's layout on them, reading records, locating model points
between nodes and interpolating from the finite ones.  :mod:`taichi_ice.forcing.gridded`
(wind and current) and :mod:`taichi_ice.forcing.ice` (the initial ice) both read through
here, so neither imports the other.  A bad file raises
:class:`taichi_ice.config.ConfigError` with one line naming the file, the case key and
what is allowed."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .units import (_LAT_UNITS, _LENGTH_ALLOWED, _LON_UNITS, _METRE_UNITS, _fail,
                    _norm_unit, _why, unit_converter)

GRID_TOL = 1e-9          # relative slack when checking that a grid covers a point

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
