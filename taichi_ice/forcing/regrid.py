"""From a file's horizontal grid to the model's faces: where, with which weights, turned how.

A gridded wind or current file may come on any CF grid (:func:`source_grid` reads it):

* 1-D ``x``/``y`` in a length unit: the model's own plane (a basin, or the Arctic's
  EPSG:3413 when the file names no ``grid_mapping``), or a projected grid whose CF
  ``grid_mapping`` pyproj reads (``CRS.from_cf``);
* 1-D ``lon``/``lat`` in degrees, either longitude convention (0 .. 360 or -180 .. 180),
  ascending or descending; a grid that goes round the Earth is periodic in longitude, so a
  model crossing 0 or 180 degrees takes the cells across the seam;
* 2-D ``lon``/``lat`` (a curvilinear grid: CICE, TOPAZ, NEMO).

Every model point gets the file nodes of the source cell it lies in and their bilinear
weights: by ``searchsorted`` on 1-D axes (the points first taken into the file's CRS), and
on a curvilinear grid by a KD-tree (``scipy.spatial.cKDTree``) on the nodes' unit vectors
-- the nearest nodes' cells are the candidates, and the point's bilinear coordinates in
each are solved by Newton's method on the plane tangent to the sphere at the point.

Vectors are turned from the file's frame to the model's.  Each frame is the bearing of
its x axis from the local east (radians, counter-clockwise): 0 for eastward/northward
components; for a projected grid the ground direction of its x axis (from the CRS, at
the point); for a curvilinear grid's own x/y components an angle variable (CICE
``ANGLE``/``angle``, NEMO-style ``angle``; radians or degrees) or, without one, the
direction of the grid's i lines from its longitudes and latitudes; for the model, 0 on a
lonlat grid and the direction of EPSG:3413's x axis on the Arctic (it turns with
longitude).  A vector (a, b) in a frame at bearing s is (a, b) turned by s - m in a frame
at bearing m.
"""
from __future__ import annotations

import math

import numpy as np

from .units import _LAT_UNITS, _LENGTH_ALLOWED, _LON_UNITS, _METRE_UNITS, _fail, _why, \
    unit_converter

EARTH_RADIUS = 6371.0e3          # m: mean radius, for distances between nodes
CELL_TOL = 1e-6                  # slack of a point's bilinear coordinates in its cell
LONLAT = "EPSG:4326"


def unit_vectors(lon, lat) -> np.ndarray:
    """Points on the unit sphere (..., 3) of longitudes and latitudes in degrees."""
    lo, la = np.radians(lon), np.radians(lat)
    c = np.cos(la)
    return np.stack([c * np.cos(lo), c * np.sin(lo), np.sin(la)], axis=-1)


def local_basis(lon, lat):
    """(east, north) unit vectors (..., 3) at longitudes and latitudes in degrees."""
    lo, la = np.radians(lon), np.radians(lat)
    east = np.stack([-np.sin(lo), np.cos(lo), np.zeros_like(lo)], axis=-1)
    north = np.stack([-np.sin(la) * np.cos(lo), -np.sin(la) * np.sin(lo), np.cos(la)],
                     axis=-1)
    return east, north


def bearing(lon, lat, lon0, lat0, lon1, lat1):
    """Direction (radians from east, counter-clockwise) at (lon, lat) of the chord from
    (lon0, lat0) to (lon1, lat1), all in degrees."""
    d = unit_vectors(lon1, lat1) - unit_vectors(lon0, lat0)
    east, north = local_basis(lon, lat)
    return np.arctan2((d * north).sum(-1), (d * east).sum(-1))


def _transformer(src, dst):
    from pyproj import Transformer
    return Transformer.from_crs(src, dst, always_xy=True)


def plane_angle(crs, X, Y, step: float = 1.0):
    """Bearing from east (radians) of a projected CRS's x axis at plane points (m)."""
    to_ll = _transformer(crs, LONLAT)
    X, Y = np.asarray(X, float), np.asarray(Y, float)
    lon, lat = to_ll.transform(X, Y)
    lon0, lat0 = to_ll.transform(X - step, Y)
    lon1, lat1 = to_ll.transform(X + step, Y)
    return bearing(lon, lat, lon0, lat0, lon1, lat1)


class ModelFrame:
    """The model's points on the Earth.

    ``coords`` is the points' coordinates (``"xy"`` metres or ``"lonlat"`` degrees);
    ``crs`` the CRS of an ``"xy"`` plane that has one (the Arctic's EPSG:3413), None for a
    basin, which is a plane of its own (no longitudes, no turning).
    """

    def __init__(self, coords: str, crs=None):
        self.coords, self.crs = coords, crs

    @property
    def geographic(self) -> bool:
        return self.coords == "lonlat" or self.crs is not None

    def lonlat(self, a, b):
        if self.coords == "lonlat":
            return np.asarray(a, float), np.asarray(b, float)
        return _transformer(self.crs, LONLAT).transform(np.asarray(a, float),
                                                        np.asarray(b, float))

    def angle(self, a, b):
        """Bearing of the model's x axis from east (radians) at the points."""
        if self.coords == "lonlat":
            return np.zeros(np.shape(a))
        return plane_angle(self.crs, a, b)


# --------------------------------------------------------------------------- the grids

class SourceGrid:
    """A file's horizontal grid: its dims, where model points fall, how its frame turns.

    ``dims`` is (y-dim, x-dim) of the file's variables; ``shape`` their sizes; ``label``
    what its coordinates are, for messages; ``geographic`` whether nodes have longitudes
    and latitudes (else they are on the model's own plane); ``frame`` the frame of its
    x/y components ("grid": the grid's own; "east": eastward/northward; "model").
    """

    dims: tuple
    shape: tuple
    geographic = True
    periodic = False

    def locate(self, path, key, frame: ModelFrame, a, b):
        """Corner nodes (rows (4, n), cols (4, n)) and bilinear weights (4, n) of points
        (a, b) given in ``frame.coords``."""
        raise NotImplementedError

    def grid_angle(self, frame: ModelFrame, a, b, rows, cols, w):
        """Bearing of the grid's own x axis from east (radians) at the points."""
        raise NotImplementedError

    def node_angle(self):
        """Bearing of the grid's own x axis at every node (ny, nx), or None when it is
        one frame over the points (then :meth:`grid_angle` turns it there)."""
        return None

    def positions(self, rows, cols) -> np.ndarray:
        """Node positions for distances (m): 3-D on the sphere or 2-D on the plane."""
        raise NotImplementedError

    def describe(self, row: int, col: int) -> str:
        raise NotImplementedError


class Axis:
    """A 1-D coordinate: its values in the file's order, sorted view and units label."""

    def __init__(self, name, dim, values, label, unit):
        self.name, self.dim, self.label, self.unit = name, dim, label, unit
        self.file_values = values
        self.descending = values[1] < values[0]
        self.sorted = values[::-1].copy() if self.descending else values.copy()
        self.n = values.size

    def file_index(self, i):
        return self.n - 1 - i if self.descending else i


class RegularGrid(SourceGrid):
    """1-D axes: the model's plane (``crs`` None, ``geographic`` False), longitude and
    latitude (``crs`` EPSG:4326) or a projected CRS from the file's grid_mapping."""

    def __init__(self, xa: Axis, ya: Axis, kind: str, crs=None, frame="grid"):
        self.x, self.y, self.kind, self.crs, self.frame = xa, ya, kind, crs, frame
        self.dims = (ya.dim, xa.dim)
        self.shape = (ya.n, xa.n)
        self.geographic = kind != "plane"
        if kind == "lonlat":
            xs = xa.sorted
            step = (xs[-1] - xs[0]) / (xs.size - 1)
            self.periodic = bool(abs(xs[-1] - xs[0] + step - 360.0) < 1e-6 * 360.0)

    def _points(self, frame: ModelFrame, a, b):
        if self.kind == "plane":
            return np.asarray(a, float), np.asarray(b, float)
        lon, lat = frame.lonlat(a, b)
        if self.kind == "lonlat":
            return lon, lat
        return _transformer(LONLAT, self.crs).transform(lon, lat)

    def locate(self, path, key, frame, a, b):
        from .gridded import GRID_TOL
        px, py = self._points(frame, a, b)
        fx, fy = np.array(px, float).ravel(), np.array(py, float).ravel()
        x, y = self.x.sorted, self.y.sorted
        tolx = GRID_TOL * max(x[-1] - x[0], abs(x[0]), abs(x[-1]))
        toly = GRID_TOL * max(y[-1] - y[0], abs(y[0]), abs(y[-1]))
        nx = x.size
        if self.kind == "lonlat":
            if self.periodic:      # into [x0, x0 + 360): the seam is a cell like others
                fx = x[0] + np.mod(fx - x[0], 360.0)
                fx = np.where(fx >= x[0] + 360.0, x[0], fx)
                x = np.append(x, x[0] + 360.0)
                hy = 0.5 * (y[-1] - y[0]) / (y.size - 1)     # to the poles' half cells
                fy = np.where((fy > y[-1]) & (fy <= min(y[-1] + hy, 90.0) + toly), y[-1], fy)
                fy = np.where((fy < y[0]) & (fy >= max(y[0] - hy, -90.0) - toly), y[0], fy)
            else:                  # the same longitude in another 360-degree range
                out = (fx < x[0] - tolx) | (fx > x[-1] + tolx)
                if out.any():
                    shifted = x[0] + np.mod(fx[out] - x[0], 360.0)
                    fx[out] = np.where(shifted <= x[-1] + tolx, shifted, fx[out])
        bad = ~((fx >= x[0] - tolx) & (fx <= x[-1] + tolx) & (fy >= y[0] - toly)
                & (fy <= y[-1] + toly))
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            xa, ya = self.x, self.y
            u = xa.unit
            raise _fail(path, key, f"the file's grid does not cover the model: point {k} at "
                        f"({xa.label}={np.ravel(px)[k]:.9g} {u}, {ya.label}="
                        f"{np.ravel(py)[k]:.9g} {u}) is outside {xa.label} "
                        f"[{x[0]:.9g}, {x[-1]:.9g}] {u}, {ya.label} [{y[0]:.9g}, "
                        f"{y[-1]:.9g}] {u}")
        fx = np.clip(fx, x[0], x[-1])
        fy = np.clip(fy, y[0], y[-1])
        i = np.clip(np.searchsorted(x, fx, side="right") - 1, 0, x.size - 2)
        j = np.clip(np.searchsorted(y, fy, side="right") - 1, 0, y.size - 2)
        wx = np.clip((fx - x[i]) / (x[i + 1] - x[i]), 0.0, 1.0)
        wy = np.clip((fy - y[j]) / (y[j + 1] - y[j]), 0.0, 1.0)
        i1 = np.mod(i + 1, nx)
        cols = np.stack([i, i1, i, i1])
        rows = np.stack([j, j, j + 1, j + 1])
        w = np.stack([(1 - wx) * (1 - wy), wx * (1 - wy), (1 - wx) * wy, wx * wy])
        return self.y.file_index(rows), self.x.file_index(cols), w

    def grid_angle(self, frame, a, b, rows, cols, w):
        if self.kind == "lonlat" or self.frame == "east":
            return np.zeros(np.size(a))
        if self.kind == "plane":
            return None                       # the model's own frame: nothing to turn
        X, Y = self._points(frame, a, b)
        return plane_angle(self.crs, np.ravel(X), np.ravel(Y))

    def lonlat_nodes(self, rows, cols):
        X, Y = self.x.file_values[cols], self.y.file_values[rows]
        if self.kind == "lonlat":
            return X, Y
        return _transformer(self.crs, LONLAT).transform(X, Y)

    def positions(self, rows, cols):
        if self.kind == "plane":
            return np.stack([self.x.file_values[cols], self.y.file_values[rows]], axis=-1)
        return EARTH_RADIUS * unit_vectors(*self.lonlat_nodes(rows, cols))

    def describe(self, row, col):
        xa, ya = self.x, self.y
        return (f"{xa.label}={xa.file_values[col]:.9g} {xa.unit}, {ya.label}="
                f"{ya.file_values[row]:.9g} {ya.unit}")


class CurvilinearGrid(SourceGrid):
    """2-D longitudes and latitudes (ny, nx) in the file's order."""

    def __init__(self, names, dims, lon, lat, frame="east", angle=None):
        self.names, self.dims = names, dims
        self.lon, self.lat = lon, lat
        self.shape = lon.shape
        self.frame = frame
        self._angle = angle
        self._xyz = unit_vectors(lon, lat)
        ny, nx = self.shape
        # periodic in i when the last column is as near the first as neighbours are
        gap = np.linalg.norm(self._xyz[:, -1] - self._xyz[:, 0], axis=-1).mean()
        step = np.linalg.norm(np.diff(self._xyz, axis=1), axis=-1).mean()
        self.periodic = bool(nx > 2 and gap <= 1.5 * step)
        self._tree = None

    def tree(self):
        if self._tree is None:
            from scipy.spatial import cKDTree
            self._tree = cKDTree(self._xyz.reshape(-1, 3))
        return self._tree

    def locate(self, path, key, frame, a, b):
        lon, lat = frame.lonlat(a, b)
        lon, lat = np.ravel(lon), np.ravel(lat)
        n = lon.size
        ny, nx = self.shape
        p = unit_vectors(lon, lat)
        east, north = local_basis(lon, lat)
        k = min(4, ny * nx)
        _, near = self.tree().query(p, k=k)
        near = near.reshape(n, k)
        jn, in_ = np.divmod(near, nx)
        # candidate cells: the four with each near node as a corner (south-west corners)
        dj = np.array([0, 0, -1, -1])
        di = np.array([0, -1, 0, -1])
        cj = (jn[:, :, None] + dj).reshape(n, -1)
        ci = (in_[:, :, None] + di).reshape(n, -1)
        if self.periodic:
            ci = np.mod(ci, nx)
            okc = (cj >= 0) & (cj <= ny - 2)
        else:
            okc = (cj >= 0) & (cj <= ny - 2) & (ci >= 0) & (ci <= nx - 2)
        cj, ci = np.clip(cj, 0, ny - 2), np.clip(ci, 0, nx - 1)
        ci1 = np.mod(ci + 1, nx)

        def plane(j, i):          # corners on the tangent plane at the point (radians)
            q = self._xyz[j, i] - p[:, None, :]
            return (q * east[:, None, :]).sum(-1), (q * north[:, None, :]).sum(-1)

        x00, y00 = plane(cj, ci)
        x10, y10 = plane(cj, ci1)
        x01, y01 = plane(cj + 1, ci)
        x11, y11 = plane(cj + 1, ci1)
        s = np.full(cj.shape, 0.5)
        t = np.full(cj.shape, 0.5)
        for _ in range(8):        # Newton on F(s, t) = bilinear corner sum - point (0, 0)
            fx = ((1 - s) * (1 - t) * x00 + s * (1 - t) * x10 + (1 - s) * t * x01
                  + s * t * x11)
            fy = ((1 - s) * (1 - t) * y00 + s * (1 - t) * y10 + (1 - s) * t * y01
                  + s * t * y11)
            xs = (1 - t) * (x10 - x00) + t * (x11 - x01)
            xt = (1 - s) * (x01 - x00) + s * (x11 - x10)
            ys = (1 - t) * (y10 - y00) + t * (y11 - y01)
            yt = (1 - s) * (y01 - y00) + s * (y11 - y10)
            det = xs * yt - xt * ys
            det = np.where(np.abs(det) > 0, det, np.inf)
            s = np.clip(s - (fx * yt - fy * xt) / det, -1.0, 2.0)
            t = np.clip(t - (xs * fy - ys * fx) / det, -1.0, 2.0)
        inside = (okc & np.isfinite(s) & (s >= -CELL_TOL) & (s <= 1 + CELL_TOL)
                  & (t >= -CELL_TOL) & (t <= 1 + CELL_TOL))
        found = inside.any(axis=1)
        if not found.all():
            m = int(np.flatnonzero(~found)[0])
            raise _fail(path, key, f"the file's grid does not cover the model: point {m} at "
                        f"(lon={lon[m]:.9g} deg, lat={lat[m]:.9g} deg) is in none of the "
                        f"cells of its 2-D {self.names[0]}/{self.names[1]}")
        c = np.argmax(inside, axis=1)
        r = np.arange(n)
        s, t = np.clip(s[r, c], 0, 1), np.clip(t[r, c], 0, 1)
        j, i, i1 = cj[r, c], ci[r, c], ci1[r, c]
        rows = np.stack([j, j, j + 1, j + 1])
        cols = np.stack([i, i1, i, i1])
        w = np.stack([(1 - s) * (1 - t), s * (1 - t), (1 - s) * t, s * t])
        return rows, cols, w

    def node_angle(self):
        if self.frame != "grid":
            return None
        if self._angle is None:
            self._angle = self._line_angle()
        return self._angle

    def _line_angle(self):
        lon, lat = self.lon, self.lat          # along i, centred (one-sided at the ends)
        if self.periodic:
            lo0, la0 = np.roll(lon, 1, axis=1), np.roll(lat, 1, axis=1)
            lo1, la1 = np.roll(lon, -1, axis=1), np.roll(lat, -1, axis=1)
        else:
            lo0 = np.concatenate([lon[:, :1], lon[:, :-1]], axis=1)
            la0 = np.concatenate([lat[:, :1], lat[:, :-1]], axis=1)
            lo1 = np.concatenate([lon[:, 1:], lon[:, -1:]], axis=1)
            la1 = np.concatenate([lat[:, 1:], lat[:, -1:]], axis=1)
        return bearing(lon, lat, lo0, la0, lo1, la1)

    def grid_angle(self, frame, a, b, rows, cols, w):
        return np.zeros(np.size(a))          # turned to east at the nodes already

    def positions(self, rows, cols):
        return EARTH_RADIUS * self._xyz[rows, cols]

    def describe(self, row, col):
        return (f"{self.names[0]}={self.lon[row, col]:.9g} deg, {self.names[1]}="
                f"{self.lat[row, col]:.9g} deg, [{self.dims[0]}={row}, {self.dims[1]}={col}]")


# --------------------------------------------------------------------------- reading

def _find(ds, names, stdnames):
    for name in ds.variables:
        var = ds[name]
        if str(name).lower() in names or var.attrs.get("standard_name") in stdnames:
            return str(name)
    return None


def _numbers(path, key, var, convert):
    try:
        values = convert(np.asarray(var.values, dtype=float))
    except Exception as e:  # non-numeric, or a read error in a damaged file
        raise _fail(path, key, f"cannot read coordinate '{var.name}' as numbers "
                    f"({_why(e)})") from None
    if not np.isfinite(values).all():
        k = np.unravel_index(int(np.flatnonzero(~np.isfinite(values))[0]), values.shape)
        raise _fail(path, key, f"coordinate '{var.name}'{list(map(int, k))} = "
                    f"{values[k]}; allowed: finite")
    return values


def _axis(path, key, ds, name, label, unit):
    var = ds[name]
    units = var.attrs.get("units")
    if label in ("x", "y"):
        target, spellings, hint = "m", _METRE_UNITS, _LENGTH_ALLOWED
    elif label == "lon":
        target, spellings, hint = None, _LON_UNITS, "degrees_east"
    else:
        target, spellings, hint = None, _LAT_UNITS, "degrees_north"
    convert = None if units is None else unit_converter(units, target, spellings)
    if convert is None:
        got = "no units attribute" if units is None else f"units {str(units)!r}"
        raise _fail(path, key, f"coordinate '{name}' has {got}; allowed: {hint}")
    values = _numbers(path, key, var, convert)
    if var.ndim == 1:
        if values.size < 2:
            raise _fail(path, key, f"coordinate '{name}' has {values.size} value(s); needed: "
                        "at least 2")
        steps = np.diff(values)
        if not ((steps > 0).all() or (steps < 0).all()):
            i = int(np.flatnonzero(steps <= 0 if steps[0] > 0 else steps >= 0)[0])
            raise _fail(path, key, f"coordinate '{name}' is not strictly monotonic "
                        f"({name}[{i}] = {var.values[i]:g}, {name}[{i + 1}] = "
                        f"{var.values[i + 1]:g})")
        return Axis(name, str(var.dims[0]), values, label, unit)
    return values


def _crs(path, key, ds, names):
    """The CRS of the file's grid_mapping (named by the variables ``names``), or None."""
    gms = []
    for n in names:
        var = ds[n]
        gm = var.attrs.get("grid_mapping") or var.encoding.get("grid_mapping")
        if gm:
            gm = str(gm).split(":")[0].strip()
            if gm not in ds.variables:
                raise _fail(path, key, f"variable '{n}' has grid_mapping '{gm}', which names "
                            "no variable of the file")
            gms.append(gm)
    if not gms:
        return None
    if len(set(gms)) > 1:
        raise _fail(path, key, f"the components have different grid_mappings "
                    f"({', '.join(gms)}); allowed: one grid")
    gm = gms[0]
    from pyproj import CRS
    try:
        return CRS.from_cf(dict(ds[gm].attrs))
    except Exception as e:  # pyproj raises CRSError and others for what it cannot read
        raise _fail(path, key, f"grid_mapping '{gm}' is not a CRS pyproj can read "
                    f"({_why(e)}); allowed: CF grid-mapping attributes") from None


_ANGLE_NAMES = ("angle", "anglet", "angle_t", "angleu")


def _angle(path, key, ds, dims, lon_name):
    """A curvilinear grid's angle variable (radians, (ny, nx)) on ``dims``, or None: CICE's
    ANGLET with T-point longitudes (TLON), else ANGLE (its U points) or angle."""
    lower = {str(n).lower(): str(n) for n in ds.variables}
    order = (("anglet", "angle_t") if lon_name.lower() == "tlon" else ()) + _ANGLE_NAMES
    for key_name in order:
        name = lower.get(key_name)
        if name is None:
            continue
        var = ds[name]
        if tuple(map(str, var.dims)) == dims:
            units = str(var.attrs.get("units", "radians")).strip().lower()
            if units in ("radian", "radians", "rad", ""):
                factor = 1.0
            elif units in ("degree", "degrees", "deg"):
                factor = math.pi / 180.0
            else:
                raise _fail(path, key, f"angle variable '{name}' has units {units!r}; "
                            "allowed: radians or degrees")
            return _numbers(path, key, var, lambda v: v * factor)
    return None


def source_grid(ds, path, key, names, frame: ModelFrame, stdnames) -> SourceGrid:
    """The grid of the file's variables ``names`` (a dict component -> name), checked
    against the model's ``frame``; ``stdnames`` their standard names (the frame of the
    components: eastward_* is east, x_* the grid's own)."""
    # the variable's own CF coordinates first (CICE's uvel: "ULON ULAT", not TLON)
    uvar = ds[names["u"]]            # (xarray moves the attribute into the encoding)
    listed = str(uvar.attrs.get("coordinates") or uvar.encoding.get("coordinates")
                 or "").split()
    own = [n for n in listed if n in ds.variables]
    for n in own:
        std = ds[n].attrs.get("standard_name")
        low = n.lower()
        if std == "longitude" or low.endswith("lon") or low.startswith("lon"):
            ds_lon = n
            break
    else:
        ds_lon = None
    ds_lat = next((n for n in own if ds[n].attrs.get("standard_name") == "latitude"
                   or n.lower().endswith("lat") or n.lower().startswith("lat")), None)
    found = {"x": _find(ds, ("x", "xc"), ("projection_x_coordinate",)),
             "y": _find(ds, ("y", "yc"), ("projection_y_coordinate",)),
             "lon": _find(ds, ("lon", "longitude", "nav_lon", "tlon", "ulon"), ("longitude",)),
             "lat": _find(ds, ("lat", "latitude", "nav_lat", "tlat", "ulat"), ("latitude",))}
    if ds_lon and ds_lat:
        found["lon"], found["lat"] = ds_lon, ds_lat
    var = ds[names["u"]]
    vdims = tuple(map(str, var.dims))
    east = any(s and s.startswith(("eastward", "northward")) for s in stdnames)
    gridwise = any(s and s.startswith(("x_", "y_", "sea_water_x", "sea_water_y"))
                   for s in stdnames)
    lonlat_1d = (found["lon"] and found["lat"] and ds[found["lon"]].ndim == 1
                 and ds[found["lat"]].ndim == 1)
    xy_1d = (found["x"] and found["y"] and ds[found["x"]].ndim == 1
             and ds[found["y"]].ndim == 1 and str(ds[found["x"]].dims[0]) in vdims
             and str(ds[found["y"]].dims[0]) in vdims)
    if not frame.geographic:                         # a basin: the file on its plane
        need = "1-D coordinate variables x, y in m"
        if xy_1d:
            xa = _axis(path, key, ds, found["x"], "x", "m")
            ya = _axis(path, key, ds, found["y"], "y", "m")
            return _checked(path, key, RegularGrid(xa, ya, "plane"), need)
        if found["lon"] and found["lat"]:
            raise _fail(path, key, f"the file's grid is longitude/latitude ({found['lon']}, "
                        f"{found['lat']}) but the case's grid is x/y in metres; needed: {need}")
        raise _fail(path, key, f"no horizontal coordinates (variables: "
                    f"{', '.join(map(str, ds.variables)) or 'none'}); needed: {need}")
    need = ("1-D lon/lat (or longitude/latitude) in degrees, 2-D lon/lat, or 1-D x/y in m "
            "with a CF grid_mapping")
    if xy_1d:
        crs = _crs(path, key, ds, names.values())
        xa = _axis(path, key, ds, found["x"], "x", "m")
        ya = _axis(path, key, ds, found["y"], "y", "m")
        if crs is None:
            if frame.crs is None:
                raise _fail(path, key, f"the file's grid is x/y in metres ({found['x']}, "
                            f"{found['y']}) without a grid_mapping but the case's grid is "
                            f"longitude/latitude; needed: {need}")
            return _checked(path, key, RegularGrid(xa, ya, "plane"), need)  # the model's plane
        return _checked(path, key, RegularGrid(xa, ya, "projected", crs,
                                               "east" if east else "grid"), need)
    if lonlat_1d:
        xa = _axis(path, key, ds, found["lon"], "lon", "deg")
        ya = _axis(path, key, ds, found["lat"], "lat", "deg")
        return _checked(path, key, RegularGrid(xa, ya, "lonlat", LONLAT, "east"), need)
    if found["lon"] and found["lat"]:
        lon_v, lat_v = ds[found["lon"]], ds[found["lat"]]
        dims = tuple(map(str, lon_v.dims))
        if lon_v.ndim == 2 and tuple(map(str, lat_v.dims)) == dims:
            if not set(dims) <= set(vdims):
                raise _fail(path, key, f"variable '{names['u']}' has dims {vdims}, not the "
                            f"dims {dims} of its 2-D coordinates {found['lon']}, "
                            f"{found['lat']}")
            lon = _axis(path, key, ds, found["lon"], "lon", "deg")
            lat = _axis(path, key, ds, found["lat"], "lat", "deg")
            angle = _angle(path, key, ds, dims, found["lon"])
            grid_frame = "east" if east else ("grid" if gridwise or angle is not None
                                              else "east")
            return CurvilinearGrid((found["lon"], found["lat"]), dims, lon, lat, grid_frame,
                                   angle)
        raise _fail(path, key, f"coordinates '{found['lon']}' and '{found['lat']}' have dims "
                    f"{dims} and {tuple(map(str, lat_v.dims))}; needed: {need}")
    raise _fail(path, key, f"no horizontal coordinates (variables: "
                f"{', '.join(map(str, ds.variables)) or 'none'}); needed: {need}")


def _checked(path, key, grid: RegularGrid, need):
    if grid.x.dim == grid.y.dim:
        raise _fail(path, key, f"coordinates '{grid.x.name}' and '{grid.y.name}' share the "
                    f"dimension '{grid.x.dim}'; needed: {need}")
    return grid
