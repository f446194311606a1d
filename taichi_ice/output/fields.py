"""The writers of a run directory: the fields, the tracks and the final particles.

Every file follows CF-1.8, its variables and attributes described in
:mod:`taichi_ice.output.variables` (docs/output.md lists the files):
``fields.nc`` on the grid (:class:`FieldSeries`), ``particles.nc`` the final particles
(:func:`particles_dataset`), ``tracks.nc`` the particles' trajectories, a CF
discrete-sampling-geometry file (:class:`TrackSeries`).  Each is written through a
temporary name and renamed, so a run killed at any moment -- SIGKILL included -- leaves
every file whole: the previous version or the new one.  While a run goes, each record of
``fields.nc`` and ``tracks.nc`` is a file of its own, combined at the end
(:mod:`taichi_ice.output.records`).
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import xarray as xr

from ..domain.base import domain_of
from .records import Layout, RecordStream, Writer
from .registry import (FILL_VALUE, IDENT_ATTRS, PARTICLE_VARS, SINGLE, SOLVER_DTYPES,
                       SOLVER_VARS, TRACK_VARS)
from .variables import (_attrs, axes, axis_attrs, crs_attrs, dims_of, field_names,
                        file_vars, ice_present, lonlat_of, position_attrs, solver_names,
                        static_fields, time_attrs, var_attrs)


def solver_record(model) -> dict:
    """The solver diagnostics of the window since the previous record (which starts
    again), for :meth:`FieldSeries.append`."""
    if not solver_names(model):
        return {}
    from ..core.solvers import take_window
    w = take_window(model.solver_stats)
    return {"solver_iterations": w["iterations_max"], "solver_residual": w["relative_max"],
            "solver_unconverged": w["unconverged"]}


def deformation(model) -> tuple[np.ndarray, np.ndarray]:
    """Divergence and maximum shear strain rate at the cell centres (1/s), (nx, ny) each,
    from the model's current velocities (a kernel: :func:`rheology.deformation_rates`)."""
    from ..core.kernels import rheology
    g = model.grid
    rheology.deformation_rates(g, g.out_divergence, g.out_shear)
    return g.out_divergence.to_numpy(), g.out_shear.to_numpy()


def grid_snapshot(model) -> dict[str, np.ndarray]:
    """The model's cell-centre fields, each (ny, nx) -- y first, as plotted and as
    NetCDF readers expect."""
    g = model.grid
    raw = {}
    if model.ice_enabled:
        u, v = g.cell_velocity()
        raw.update({
            "thickness": g.thickness.to_numpy(),
            "ice_thickness": g.ice_thickness.to_numpy(),
            "concentration": g.concentration.to_numpy(),
            "u": u, "v": v,
            "mass": g.mass.to_numpy(),
            "strength": g.pressure.to_numpy(),
        })
        div, shear = deformation(model)
        raw.update({"divergence": div, "shear": shear,
                    "total_deformation": np.hypot(div, shear)})
    if model.tide is not None:
        uo, vo = model.tide.cell_velocity()
        raw.update({"ssh": model.tide.eta.to_numpy(), "u_ocean": uo, "v_ocean": vo})
    return {k: np.ascontiguousarray(a.T) for k, a in raw.items()}


# compression of the time-dependent variables (zlib with byte shuffle, which every NetCDF4
# reader has): on the Hunke box's fields level 1 writes 1.9x faster than level 4 for files
# 6 % larger (tools/output_bench.py --levels; docs/output.md); tiles of at most
# TILE x TILE cells per record, in equal parts (tile())
COMPLEVEL = 1
TILE = 512


def tile(n: int) -> int:
    """The chunk length of an axis of ``n`` cells: at most :data:`TILE`, in equal parts
    (no chunk mostly past the edge: HDF5 stores every chunk whole)."""
    parts = -(-n // TILE)
    return -(-n // parts)


class FieldLayout(Layout):
    """``fields.nc`` and its record files: (time, y, x) variables -- (time, lat, lon) on a
    lonlat grid -- chunked one record by tiles of :data:`TILE` cells, zlib-compressed, with
    the grid's axes and static fields (:func:`static_fields`)."""

    def __init__(self, model, names: tuple):
        self.model = model
        self.axes = axes(model)
        self.dims = dims_of(model)
        self.names = names
        self.scalars = solver_names(model)
        self.time_attrs = time_attrs(model)
        self.static = static_fields(model)
        self.geographic = domain_of(model).lonlat_2d       # 2-D lon, lat: coordinates
        self.shape = tuple(len(self.axes[d]) for d in self.dims)
        self.vars = file_vars(model, names, self.static)   # names, attrs, mask in the file

    def dtype(self, name: str) -> str:
        return "f4" if name in SINGLE else "f8"

    def check(self, nc, path: Path) -> None:
        for k in (self.vars[n].name for n in self.names):
            if k not in nc.variables or nc[k].shape[1:] != self.shape:
                raise ValueError(f"{path}: no variable {k} of shape {self.shape}; it is not "
                                 "the output of this run")

    def static_in(self, first: bool) -> dict:
        """The static fields a file holds: all in the series' first file (record 0, or
        the combined ``fields.nc``); a later record file leaves out those that are a
        grid's worth of values and no field's coordinate -- ``land_fraction``,
        ``cell_area`` and the Arctic grid's corners, 10 values a cell, which tripled
        an Arctic record -- and names ``cell_area`` in ``external_variables`` (CF 2.6.3)."""
        if first:
            return self.static
        grid = set(self.dims)
        return {k: v for k, v in self.static.items()
                if not (grid <= set(v[0]) and k not in ("lon", "lat", "land_mask", "depth"))}

    def create(self, nc, attrs: dict, first: bool = True) -> None:
        static = self.static_in(first)
        gone = [k for k in self.static if k not in static]
        if "cell_area" in gone:
            attrs = {**attrs, "external_variables": "cell_area"}
        nc.setncatts(attrs)
        nc.createDimension("time", None)
        for name in self.dims:
            nc.createDimension(name, len(self.axes[name]))
        for dims, vals, _ in static.values():     # the bounds' bnds, vertices
            for name, n in zip(dims, np.shape(vals)):
                if name not in nc.dimensions:
                    nc.createDimension(name, n)
        for name in self.dims:
            var = nc.createVariable(name, "f8", (name,))
            var.setncatts(axis_attrs(self.model, name))
            var[:] = self.axes[name]
        t = nc.createVariable("time", "f8", ("time",))
        t.setncatts(self.time_attrs)
        for name, (dims, vals, vattrs) in static.items():
            if vattrs.get("bounds") in gone:
                vattrs = {k: v for k, v in vattrs.items() if k != "bounds"}
            var = nc.createVariable(name, np.asarray(vals).dtype, dims, zlib=bool(dims),
                                    complevel=COMPLEVEL, shuffle=True)
            var.setncatts({**vattrs, "coordinates": "lat lon"}
                          if self.geographic and dims == ("y", "x") and name not in
                          ("lon", "lat") else vattrs)
            var[...] = vals
        chunks = (1,) + tuple(tile(n) for n in self.shape)
        for name in self.names:
            fv, dtype = self.vars[name], self.dtype(name)
            fill = np.dtype(dtype).type(FILL_VALUE) if fv.ice_only else None
            var = nc.createVariable(fv.name, dtype, ("time",) + self.dims, zlib=COMPLEVEL > 0,
                                    complevel=COMPLEVEL, shuffle=True, chunksizes=chunks,
                                    fill_value=fill)
            var.setncatts(fv.attrs)
        for name in self.scalars:
            var = nc.createVariable(name, SOLVER_DTYPES[name], ("time",))
            var.setncatts(_attrs(SOLVER_VARS[name]))

    def put(self, nc, k: int, rec: dict) -> None:
        """Write record ``rec`` (:meth:`FieldSeries.record`'s: as the file holds it)."""
        nc["time"][k] = rec["time"]
        for name in self.names:
            nc[self.vars[name].name][k] = rec[name]
        for name in self.scalars:
            nc[name][k] = rec[name]

    def get(self, nc, k: int) -> dict:
        """Record ``k`` of ``nc`` as :meth:`put` takes it (raw: fill values kept)."""
        rec = {"time": float(nc["time"][k])}
        for name in self.names:
            rec[name] = nc[self.vars[name].name][k]
        for name in self.scalars:                  # (absent from a run's older files)
            rec[name] = nc[name][k] if name in nc.variables else 0
        return rec


class _Series:
    """What the fields and the tracks share: records to a :class:`RecordStream` of the run
    directory through a :class:`Writer`, or to memory without one."""

    stem = ""

    def _start(self, out, attrs: dict, keep_until, writer, expect) -> None:
        self.writer = writer or Writer()
        self.memory: list[dict] | None = None
        self.stream = None
        if out is None:
            self.memory = []
        else:
            self.stream = RecordStream(out, self.stem, self.layout, attrs, keep_until,
                                       expect)
        self.written = self.count        # records handed to the writer (restart files)

    @property
    def count(self) -> int:
        return self.stream.count if self.stream is not None else len(self.memory)

    def write(self, rec: dict) -> None:
        """Write a record (:meth:`record`'s) -- a file of its own, or into memory."""
        if self.stream is not None:
            stream = self.stream
            self.writer.submit(lambda: stream.append(rec))
        else:
            self.memory.append(rec)
        self.written += 1

    def finish(self) -> Path | None:
        """Combine the record files into ``<stem>.nc`` after the writes before it; its
        path (None in memory)."""
        if self.stream is None:
            return None
        self.writer.submit(self.stream.combine)
        self.writer.flush()
        return self.stream.base


class FieldSeries(_Series):
    """Field snapshots on (time, y, x) -- (time, lat, lon) on a lonlat grid: with a run
    directory ``out``, each :meth:`append` writes a record file and :meth:`finish` combines
    them into ``fields.nc`` (:mod:`taichi_ice.output.records`); without one, the records are kept
    in memory (:meth:`dataset`).

    Parameters
    ----------
    model : the model whose grid is recorded.
    out : the run directory, or None to keep the records in memory only.
    attrs : global attributes (:func:`taichi_ice.output.variables.global_attrs`).
    keep_until : when resuming a run (s): the records of the run directory at times up to
        ``keep_until`` are kept, so that appends continue the series without repeating or
        losing an output time; later records are removed.
    names : the variables written (default: :func:`field_names`).
    """

    stem = "fields"

    def __init__(self, model, out: Path | None, attrs: dict,
                 keep_until: float | None = None, names: tuple | None = None,
                 writer: Writer | None = None, expect: int | None = None):
        self.model = model
        self.layout = FieldLayout(model, names if names is not None else field_names(model))
        self.names, self.scalars = self.layout.names, self.layout.scalars
        self._start(out, attrs, keep_until, writer, expect)
        self.attrs = dict(self.stream.attrs if self.stream is not None else attrs)

    def record(self, time: float, snap: dict[str, np.ndarray]) -> dict:
        """The record of ``snap`` at ``time``: its variables of this file as the file
        holds them (in its units; the ice velocity, and with SIMIP names every "where
        sea_ice" variable, the fill value where there is no ice), the solver diagnostics
        (0 if not given)."""
        rec = {"time": float(time)}
        ice = ice_present(snap)
        rec.update({k: self.layout.vars[k].encode(snap[k], ice) for k in self.names})
        rec.update({k: snap.get(k, 0) for k in self.scalars})
        return rec

    def append(self, time: float, snap: dict[str, np.ndarray]) -> None:
        self.write(self.record(time, snap))

    def dataset(self) -> xr.Dataset:
        """The records in memory as the file would hold them, before CF decoding."""
        dims = ("time",) + self.layout.dims
        lay, recs = self.layout, self.memory or []

        def values(k):
            if not recs:
                return np.zeros((0,) + lay.shape, lay.dtype(k))
            return np.stack([r[k] for r in recs]).astype(lay.dtype(k))

        def attrs(k):
            fv = lay.vars[k]
            return {**fv.attrs, "_FillValue": np.dtype(lay.dtype(k)).type(FILL_VALUE)} \
                if fv.ice_only else dict(fv.attrs)
        data = {lay.vars[k].name: (dims, values(k), attrs(k)) for k in lay.names}
        data.update({k: (("time",), np.asarray([r[k] for r in recs], dtype=SOLVER_DTYPES[k]),
                         _attrs(SOLVER_VARS[k])) for k in lay.scalars})
        data.update({k: v for k, v in lay.static.items()
                     if not (lay.geographic and k in ("lon", "lat"))})
        coords = {"time": ("time", np.array([r["time"] for r in recs], float),
                           dict(lay.time_attrs))}
        coords.update({d: (d, lay.axes[d], axis_attrs(self.model, d)) for d in lay.dims})
        if lay.geographic:
            coords.update({k: v for k, v in lay.static.items() if k in ("lon", "lat")})
        return xr.Dataset(data, coords=coords, attrs=self.attrs)


class TrackLayout(Layout):
    """``tracks.nc`` and its record files: CF-1.8 trajectories (appendix H.4.1), dimension
    ``trajectory`` (the coordinate is the particle's ``ident``, ``cf_role =
    "trajectory_id"``) by ``obs``, ``mass`` per trajectory."""

    dim = "obs"

    def __init__(self, model, idents: np.ndarray, mass: np.ndarray):
        self.model = model
        self.grid_mapping = domain_of(model).grid_mapping
        self.idents, self.mass = idents, mass
        self.n = len(idents)
        self.time_attrs = time_attrs(model)
        self.pos_attrs = position_attrs(model, "particle")
        self.names = TRACK_VARS + (("lon", "lat") if "lon" in self.pos_attrs else ())

    def attrs_of(self, name: str) -> dict:
        if name in self.pos_attrs:
            return dict(self.pos_attrs[name])
        a = var_attrs(self.model, PARTICLE_VARS[name])
        if name == "mass":                 # one value per trajectory: no place, no mapping
            a.pop("grid_mapping", None)
        return a

    def coordinates(self) -> str:
        """The spatiotemporal coordinates of the data: lat, lon where there are degrees."""
        return "time lat lon" if "lon" in self.pos_attrs else "time y x"

    def check(self, nc, path: Path) -> None:
        have = nc.dimensions["trajectory"].size
        if have != self.n:
            raise ValueError(f"{path}: {have} trajectories, the run writes {self.n}; it is not "
                             "the output of this run")

    def times(self, nc) -> np.ndarray:
        t = np.asarray(nc["time"][:], float)               # (trajectory, obs)
        return t[0] if len(t) else np.zeros(t.shape[1])

    def create(self, nc, attrs: dict, first: bool = True) -> None:
        nc.setncatts({**attrs, "featureType": "trajectory"})
        nc.createDimension("trajectory", self.n)
        nc.createDimension("obs", None)
        ident = nc.createVariable("trajectory", "i4", ("trajectory",))
        ident.setncatts({**IDENT_ATTRS, "cf_role": "trajectory_id"})
        ident[:] = self.idents
        chunks = (max(1, min(self.n, 1 << 20)), 1)
        t = nc.createVariable("time", "f8", ("trajectory", "obs"), zlib=True, complevel=1,
                              shuffle=True, chunksizes=chunks)
        t.setncatts(self.time_attrs)
        mass = nc.createVariable("mass", "f8", ("trajectory",), zlib=True, complevel=1)
        mass.setncatts(self.attrs_of("mass"))
        mass[:] = self.mass
        for name in self.names:
            var = nc.createVariable(name, "f8" if name in ("x", "y", "lon", "lat") else "f4",
                                    ("trajectory", "obs"), zlib=COMPLEVEL > 0,
                                    complevel=COMPLEVEL, shuffle=True, chunksizes=chunks)
            a = self.attrs_of(name)
            if name not in self.coordinates().split():
                a["coordinates"] = self.coordinates()
            var.setncatts(a)
        if self.grid_mapping:
            crs = nc.createVariable(self.grid_mapping, "i4", ())
            crs.setncatts(crs_attrs())

    def put(self, nc, k: int, rec: dict) -> None:
        nc["time"][:, k] = rec["time"]
        for name in self.names:
            nc[name][:, k] = rec[name]

    def get(self, nc, k: int) -> dict:
        rec = {"time": float(nc["time"][0, k])}
        for name in self.names:
            rec[name] = nc[name][:, k]
        return rec


class TrackSeries(_Series):
    """Particle trajectories, ``tracks.nc`` (:class:`TrackLayout`): every ``stride``-th
    particle by ident (``output.particle_stride``), a record per :meth:`append` -- a record
    file with a run directory (:mod:`taichi_ice.output.records`; :meth:`finish` combines them),
    else in memory.

    Parameters
    ----------
    model : the model whose particles are followed.
    out : the run directory, or None to keep the records in memory (:meth:`dataset`).
    attrs : global attributes (:func:`taichi_ice.output.variables.global_attrs`).
    keep_until : when resuming a run (s): the records at times up to ``keep_until`` are
        kept, later ones removed.
    stride : follow particles 0, stride, 2 stride, ... (by ident).
    """

    stem = "tracks"

    def __init__(self, model, out: Path | None, attrs: dict,
                 keep_until: float | None = None, stride: int = 1,
                 writer: Writer | None = None, expect: int | None = None):
        self.model = model
        self.stride = int(stride)
        n = model.particles.n
        idents = np.arange(0, n, self.stride, dtype=np.int32)
        mass = model.particles.to_numpy(("mass",))["mass"][::self.stride]
        self.layout = TrackLayout(model, idents, mass)
        self.n, self.names = self.layout.n, self.layout.names
        self._start(out, attrs, keep_until, writer, expect)
        self.attrs = {**(self.stream.attrs if self.stream is not None else attrs),
                      "featureType": "trajectory"}

    def record(self, time: float) -> dict:
        """The followed particles now."""
        state = particle_state(self.model, TRACK_VARS)
        rec = {k: np.ascontiguousarray(state[k][::self.stride]) for k in self.names}
        rec["time"] = float(time)
        return rec

    def append(self, time: float) -> None:
        self.write(self.record(time))

    def dataset(self) -> xr.Dataset:
        """The records in memory as the file would hold them, before CF decoding."""
        lay, recs = self.layout, self.memory or []
        dims = ("trajectory", "obs")
        pos = lay.coordinates().split()[1:]            # as in the file

        def stack(k):
            dtype = "f8" if k in ("x", "y", "lon", "lat") else "f4"
            if not recs:
                return np.zeros((lay.n, 0), dtype)
            return np.stack([r[k] for r in recs], axis=1).astype(dtype)
        times = np.broadcast_to(np.array([r["time"] for r in recs], float),
                                (lay.n, len(recs))).copy()
        coords = {"trajectory": ("trajectory", lay.idents,
                                 {**IDENT_ATTRS, "cf_role": "trajectory_id"}),
                  "time": (dims, times, dict(lay.time_attrs))}
        coords.update({k: (dims, stack(k), lay.attrs_of(k)) for k in pos})
        data = {k: (dims, stack(k), {**lay.attrs_of(k), "coordinates": lay.coordinates()})
                for k in lay.names if k not in pos}
        data["mass"] = (("trajectory",), lay.mass, lay.attrs_of("mass"))
        if lay.grid_mapping:
            data[lay.grid_mapping] = ((), np.int32(0), crs_attrs())
        return xr.Dataset(data, coords=coords, attrs=self.attrs)


def particle_state(model, names=None) -> dict[str, np.ndarray]:
    """The particles now, in seeding order: ``names`` (default
    :data:`taichi_ice.core.particles.Particles.NAMES`), with ``x``, ``y`` in the fields'
    coordinates and, on a geographic grid, ``lon``, ``lat``."""
    p = model.particles
    d = p.to_numpy() if names is None else p.to_numpy(names)
    d["x"] = d["x"] + model.grid.x_origin
    d["y"] = d["y"] + model.grid.y_origin
    ll = lonlat_of(model, d["x"], d["y"])
    if ll is not None:
        d["lon"], d["lat"] = (np.asarray(a, float) for a in ll)
    return d


def particles_dataset(model, attrs: dict) -> xr.Dataset:
    """The particles at the model's time on dimension ``particle`` (in seeding order: the
    coordinate ``particle`` is the ``ident``), with a scalar ``time`` coordinate and the
    positions ``x``, ``y`` in the fields' coordinates (and ``lon``, ``lat`` on a
    geographic grid) as coordinates."""
    data = particle_state(model)
    pos = position_attrs(model, "particle")
    coords = {"particle": ("particle", np.arange(model.particles.n, dtype=np.int32),
                           dict(IDENT_ATTRS)),
              "time": ((), float(model.time), time_attrs(model))}
    coords.update({k: (("particle",), data[k], a) for k, a in pos.items()})
    out = {k: (("particle",), data[k], var_attrs(model, e))
           for k, e in PARTICLE_VARS.items() if k not in pos}
    grid_mapping = domain_of(model).grid_mapping
    if grid_mapping:
        out[grid_mapping] = ((), np.int32(0), crs_attrs())
    return without_coordinates(xr.Dataset(out, coords=coords, attrs=dict(attrs)))


def without_coordinates(ds: xr.Dataset) -> xr.Dataset:
    """Keep xarray from giving dimensionless data variables (the ``crs`` grid mapping,
    a station's x and y) a ``coordinates`` attribute when written."""
    for name, var in ds.data_vars.items():
        if not var.dims:
            ds[name].encoding["coordinates"] = None
    return ds


def write_netcdf(path: Path, ds: xr.Dataset) -> None:
    """Write ``ds`` through a temporary name and a rename, so the file is whole or absent
    (the previous version); float variables without missing values get no
    ``_FillValue``."""
    path = Path(path)
    enc = {k: {"_FillValue": None} for k, v in ds.variables.items()
           if v.dtype.kind == "f" and not np.isnan(v.values).any()}
    tmp = path.with_name(path.name + ".tmp")
    try:
        ds.to_netcdf(tmp, format="NETCDF4", encoding=enc)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


write_particles = write_netcdf


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write a file through a temporary name and rename, so it is whole or absent."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def write_summary(path: Path, summary: dict) -> None:
    atomic_write_bytes(path, (json.dumps(summary, indent=2) + "\n").encode())
