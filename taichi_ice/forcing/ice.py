"""Initial ice from a file: thickness and concentration by their meaning, not their name.

:func:`read_ice_netcdf` reads a gridded ice thickness and concentration (``ice.file``) and
interpolates them to the model's water cells.  A thickness is one of two quantities, and
the producers publish both under similar names:

* the **cell mean**, ice volume per unit cell area (``cell_mean``): CICE's ``hi`` ("grid
  cell mean ice thickness") and ``vice`` ("ice volume per unit grid cell area"),
  CMIP6/SIMIP's ``sivol``, CMIP5's ``sit`` ("the mean thickness of sea ice in the ocean
  portion of the grid cell ... including the ice-free fraction"), and this package's own
  ``thickness`` in ``fields.nc``;
* the thickness of the **ice-covered part** (``ice_covered``): CMIP6/SIMIP's ``sithick``,
  h_i of the model, ``ice_thickness`` in ``fields.nc``.

The meaning is decided, in this order, by

1. the case key ``ice.thickness_meaning`` (``cell_mean`` or ``ice_covered``), when it is
   not ``auto``;
2. the CF description: ``standard_name = sea_ice_thickness`` with a ``cell_methods`` whose
   area method is ``mean where sea_ice`` (the ice-covered part) or ``mean`` /
   ``mean where sea`` (the cell mean; CMIP writes ``area: time: mean where sea_ice``,
   which counts the same);
3. the producers' names above, with their documented meanings.

A thickness that none of them decides is refused with one line naming the key to set.
When a file holds several thicknesses, the cell mean is read (it is the ice volume the run
must start with), else the ice-covered part.  The cell mean h is put on the model's cells
as h_i = h / N with the file's concentration N, so the particles of a cell carry h times
the cell's area of ice (:class:`taichi_ice.core.model.Model`); a cell mean h > 0 with no
concentration is refused, it has no ice-covered part to put the volume in.

Concentrations are found by CF ``standard_name = sea_ice_area_fraction`` or by name
(``concentration``, ``sic``, ``aice``, ``siconc``, OSI SAF's ``ice_conc``, NSIDC's
``cdr_seaice_conc`` and ``seaice_conc_cdr``), in a fraction (units ``1``, ``""``) or in
percent (``%``, ``percent``); values outside the variable's ``valid_range`` or
``valid_min``/``valid_max``, and its ``flag_values`` (NSIDC's land, coast and pole-hole
flags), are left out like NaN.
"""
from __future__ import annotations

import re
from datetime import datetime

import numpy as np

from .units import (THICKNESS_LIMIT, TIME_TOL, _FRACTION_UNITS, _LENGTH_ALLOWED,
                    _THICKNESS_UNITS, _aware, _decode_times, _fail, _units_converter, _when)

__all__ = ["read_ice_netcdf", "thickness_meaning", "MEANINGS"]

MEANINGS = ("cell_mean", "ice_covered")
MEANING_KEY = "ice.thickness_meaning"
# the producers' names, lower case, and their documented meanings
THICKNESS_NAMES = {
    "thickness": "",                 # this package's fields.nc: decided by cell_methods
    "ice_thickness": "",
    "hi": "cell_mean",               # CICE history: grid cell mean ice thickness
    "vice": "cell_mean",             # CICE: ice volume per unit grid cell area
    "sivol": "cell_mean",            # CMIP6/SIMIP: sea-ice volume per area
    "sit": "cell_mean",              # CMIP5 OImon: mean over the ocean part, ice-free too
    "sithick": "ice_covered",        # CMIP6/SIMIP: mean where sea_ice
}
THICKNESS_STANDARD_NAME = "sea_ice_thickness"
CONCENTRATION_NAMES = ("concentration", "sic", "aice", "siconc", "ice_conc",
                       "cdr_seaice_conc", "seaice_conc_cdr")
CONCENTRATION_STANDARD_NAME = "sea_ice_area_fraction"
_CONC_ALLOWED = "'1' or '' (fraction) or '%'/'percent'"


def _area_method(cell_methods: str) -> str | None:
    """The method of ``cell_methods`` that applies to ``area`` (``"mean where sea_ice"``,
    ``"mean"``, ...), comments left out, or None when area has no method there."""
    text = re.sub(r"\([^)]*\)", " ", str(cell_methods))
    # CF 7.3: "name: [name: ...] method [where type] [over type] ..." repeated
    parts = re.split(r"((?:\b[A-Za-z_][\w]*\s*:\s*)+)", text)
    for names, method in zip(parts[1::2], parts[2::2]):
        if "area" in re.findall(r"([A-Za-z_]\w*)\s*:", names):
            return " ".join(method.split()).lower() or None
    return None


def thickness_meaning(var) -> tuple[str, str]:
    """(meaning or "", why) of a thickness variable from its CF description, else its
    name: ``cell_mean``, ``ice_covered``, or "" when neither decides."""
    std = var.attrs.get("standard_name")
    method = _area_method(var.attrs.get("cell_methods", ""))
    if std == THICKNESS_STANDARD_NAME and method is not None:
        words = method.split()
        if words[:1] == ["mean"]:
            where = words[2] if len(words) > 2 and words[1] == "where" else ""
            if where == "sea_ice":
                return "ice_covered", f"cell_methods 'area: {method}'"
            if where in ("", "sea"):
                return "cell_mean", f"cell_methods 'area: {method}'"
    named = THICKNESS_NAMES.get(str(var.name).lower(), "")
    if named:
        return named, f"the name '{var.name}'"
    return "", ""


def _candidates(ds):
    """The thickness variables of a file: by standard name or a producer's name."""
    out = []
    for name in ds.data_vars:
        var = ds[name]
        if (var.attrs.get("standard_name") == THICKNESS_STANDARD_NAME
                or str(name).lower() in THICKNESS_NAMES):
            out.append(str(name))
    return out


def _choose_thickness(ds, path, key, meaning: str) -> tuple[str, str]:
    """(variable, meaning) of the file's ice thickness: the case key's meaning when it is
    set, else the file's; the cell mean before the ice-covered part."""
    names = _candidates(ds)
    if not names:
        raise _fail(path, key, f"no ice thickness variable (variables: "
                    f"{', '.join(map(str, ds.data_vars)) or 'none'}); allowed names: "
                    f"{', '.join(THICKNESS_NAMES)} or standard_name {THICKNESS_STANDARD_NAME}")
    own = {n: thickness_meaning(ds[n])[0] for n in names}
    if meaning in MEANINGS:         # the key: a variable of that meaning, else undescribed
        for want in (meaning, ""):
            for n in names:
                if own[n] == want:
                    return n, meaning
        return names[0], meaning
    for want in MEANINGS:
        for n in names:
            if own[n] == want:
                return n, want
    raise _fail(path, key, f"the meaning of the ice thickness '{names[0]}' is not known: no "
                f"CF standard_name {THICKNESS_STANDARD_NAME} with cell_methods 'area: mean' "
                "(cell mean) or 'area: mean where sea_ice' (ice-covered part), nor a producer's "
                f"name ({', '.join(n for n, m in THICKNESS_NAMES.items() if m)}); set "
                f"{MEANING_KEY} = \"cell_mean\" (ice volume per cell area) or \"ice_covered\" "
                "(thickness of the ice-covered part)")


def _find_concentration(ds, path, key) -> str:
    from .ncgrid import _find_var
    return _find_var(ds, path, key, (CONCENTRATION_NAMES, (CONCENTRATION_STANDARD_NAME,)),
                     "ice concentration")


def _flagged(var, values: np.ndarray) -> np.ndarray:
    """``values`` (as xarray decoded them) with those outside ``valid_range`` /
    ``valid_min`` / ``valid_max`` and those equal to a ``flag_values`` entry set to NaN;
    these attributes are in the packed units, so they are scaled like the data."""
    scale = float(var.encoding.get("scale_factor", 1.0))
    offset = float(var.encoding.get("add_offset", 0.0))
    attrs = {**var.encoding, **var.attrs}

    def unpack(a):
        return np.asarray(a, dtype=float) * scale + offset
    out = values.copy()
    lo, hi = -np.inf, np.inf
    if "valid_range" in attrs and np.size(attrs["valid_range"]) == 2:
        lo, hi = sorted(unpack(attrs["valid_range"]).tolist())
    if "valid_min" in attrs:
        lo = float(unpack(attrs["valid_min"]))
    if "valid_max" in attrs:
        hi = float(unpack(attrs["valid_max"]))
    tol = 1e-6 * max(abs(scale), 1e-30)
    out[(values < lo - tol) | (values > hi + tol)] = np.nan
    for flag in np.atleast_1d(unpack(attrs["flag_values"])) if "flag_values" in attrs else ():
        out[np.abs(values - flag) <= tol] = np.nan
    return out


def _record(ds, path, key, tdim, tvar, n: int, start, name: str) -> int:
    """The record of an initial state in a file of ``n`` records along ``tdim``: the
    only one; with dates, the one at the run's start; with times in seconds since a run's
    start (a ``fields.nc`` without a calendar), the last -- that run's final state."""
    if n == 1:
        return 0
    if tvar is None:
        raise _fail(path, key, f"variable '{name}' has {n} time records and no time "
                    "coordinate; allowed: one record, or dated records with one at the run's "
                    "start (time.start)")
    dated = " since " in f" {str(tvar.attrs.get('units', '')).lower()} "
    if not dated:
        return n - 1
    if start is None:
        raise _fail(path, key, f"variable '{name}' has {n} time records (dates) and the case "
                    "has no calendar start; allowed: one record, or set time.start to the date "
                    "of the record to start from")
    times, _ = _decode_times(path, key, tvar, start)
    at = np.flatnonzero(np.abs(times) <= max(TIME_TOL, 0.5))
    if not at.size:
        finite = times[np.isfinite(times)]
        span = (f"{_when(finite.min(), start)} to {_when(finite.max(), start)}"
                if finite.size else "none")
        raise _fail(path, key, f"variable '{name}' has {n} time records ({span}), none at the "
                    f"run's start {_when(0.0, start)}; allowed: one record, or a record at "
                    "time.start")
    return int(at[0])


def read_ice_netcdf(path, key: str, coords: str, px, py, meaning: str = "auto",
                    start: datetime | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Read an initial ice thickness and concentration field and interpolate it to points.

    Parameters
    ----------
    path : str or Path
        NetCDF file with an ice thickness (any UDUNITS length: m, cm, ...) and
        concentration (a fraction, or percent) on dims (y, x) or (lat, lon), found and
        read as the module docstring says.  A time dimension of several records is read
        at the record of the run's start (dated times), or at the last record (times in
        seconds since a run's start: that run's final state).
    key : str
        The case key naming the file, for messages.
    coords : {"xy", "lonlat"}
        The model grid's coordinates; the file's must match.
    px, py : array_like
        Target points (water cells) in the file's coordinates, of one shape.
    meaning : {"auto", "cell_mean", "ice_covered"}
        ``ice.thickness_meaning``: auto decides from the file.
    start : datetime or None
        The run start (a file of several dated records is read at it).

    Returns
    -------
    ice_thickness, concentration : np.ndarray
        Of the points' shape: the thickness of the ice-covered part h_i >= 0 in m (a cell
        mean h divided by the concentration there, 0 where both are 0), concentration in
        [0, 1].  The file's fields are interpolated bilinearly -- the cell mean h, or h_i,
        as the file gives it, and N -- with NaN, flagged and out-of-range corners left out
        and the remaining weights renormalised.

    Raises
    ------
    ConfigError
        For a missing, unreadable or bad file; a thickness of unknown meaning; a point
        outside its grid or with no finite value around it; a negative thickness, a cell
        mean with no concentration, h_i beyond 100 m or a concentration outside [0, 1].
    """
    from .ncgrid import _axes, _interp_finite, _layout, _load, _locate, _open
    if coords not in ("xy", "lonlat"):
        raise ValueError(f"coords must be 'xy' or 'lonlat', not {coords!r}")
    if meaning not in ("auto",) + MEANINGS:
        raise ValueError(f"meaning must be 'auto', 'cell_mean' or 'ice_covered', not "
                         f"{meaning!r}")
    start = _aware(start)
    ds = _open(path, key)
    with ds:
        xa, ya = _axes(ds, path, key, coords)
        hname, hmeaning = _choose_thickness(ds, path, key, meaning)
        cname = _find_concentration(ds, path, key)
        fields = {}
        for name, table, allowed, what, target in (
                (hname, _THICKNESS_UNITS, _LENGTH_ALLOWED, "ice thickness", "m"),
                (cname, _FRACTION_UNITS, _CONC_ALLOWED, "ice concentration", None)):
            tdim, tvar, squeeze = _layout(ds, path, key, name, xa, ya)
            convert = _units_converter(path, key, ds[name], table, allowed, what, target)
            records = None
            if tdim is not None:
                k = _record(ds, path, key, tdim, tvar, ds[name].sizes[tdim], start, name)
                records = slice(k, k + 1)
            raw = _load(path, key, ds[name], tdim, xa, ya, squeeze, records)[0]
            fields[name] = convert(_flagged(ds[name], raw) if name == cname else raw)
    idx, w, shape = _locate(path, key, xa, ya, px, py, coords == "lonlat")
    h = _interp_finite(path, key, xa, ya, hname, fields[hname].ravel(), idx, w, px, py)
    a = _interp_finite(path, key, xa, ya, cname, fields[cname].ravel(), idx, w, px, py)
    u = xa.unit

    def where(k):
        return (f"at point {k} ({xa.label}={np.ravel(px)[k]:.9g} {u}, "
                f"{ya.label}={np.ravel(py)[k]:.9g} {u})")
    neg = np.flatnonzero(~((h >= 0.0) & (h <= THICKNESS_LIMIT)))
    if neg.size:
        k = int(neg[0])
        raise _fail(path, key, f"variable '{hname}' = {h[k]:.6g} m {where(k)}; allowed: "
                    f"thickness in [0, {THICKNESS_LIMIT:g}] m")
    off = np.flatnonzero((a < -1e-6) | (a > 1.0 + 1e-6))
    if off.size:
        k = int(off[0])
        raise _fail(path, key, f"variable '{cname}' = {a[k]:.6g} (as a fraction) {where(k)}; "
                    "allowed: concentration in [0, 1] (or [0, 100] with units '%')")
    a = np.clip(a, 0.0, 1.0)
    if hmeaning == "cell_mean":
        bare = np.flatnonzero((h > 0.0) & (a <= 0.0))
        if bare.size:
            k = int(bare[0])
            raise _fail(path, key, f"variable '{hname}' (a cell mean) = {h[k]:.6g} m with "
                        f"'{cname}' = 0 {where(k)}: ice volume without ice cover; allowed: a "
                        f"concentration > 0 wherever the cell mean is > 0 (or set {MEANING_KEY})")
        h = np.divide(h, a, out=np.zeros_like(h), where=a > 0.0)
        thick = np.flatnonzero(h > THICKNESS_LIMIT)
        if thick.size:
            k = int(thick[0])
            raise _fail(path, key, f"variable '{hname}' (a cell mean) / '{cname}' = "
                        f"{h[k]:.6g} m of ice-covered thickness {where(k)}; allowed: thickness "
                        f"in [0, {THICKNESS_LIMIT:g}] m")
    return h.reshape(shape), a.reshape(shape)
