"""Restart files: the complete state of a run, written atomically, read back exactly.

A checkpoint holds every Taichi field of the grid, the particles (in memory order, with
``ident`` and the cell lists) and the tide model, their Python-side clocks, the point
series and structure loads sampled so far and the simulation's output schedule, with the resolved
configuration and the versions as attributes.  Restoring it into a model built from the
same configuration gives the same state bit for bit, so a restarted run continues exactly
as the uninterrupted one (``tests/output/test_restart.py``).

Files are ``checkpoints/restart_<step>.nc`` (NetCDF4, one group per object), written to a
temporary name and renamed, so a file with the final name is complete; the newest two are
kept.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import taichi as ti
from taichi.lang.field import ScalarField

from .records import CheckpointError

FORMAT = 1
DIRNAME = "checkpoints"
KEEP = 2
# keys that --resume may change: they do not enter the state (time.duration extends a run)
RESUME_KEYS = (("time", "duration"), ("output", "checkpoint_interval"), ("output", "pictures"),
               ("output", "combine"), ("output", "background"),
               ("solver", "check_interval"), ("solver", "cfl_max"),
               ("solver", "stop_unconverged"))


_NP = {ti.f64: np.float64, ti.f32: np.float32, ti.i32: np.int32, ti.i8: np.int8}


def _fields(obj) -> dict:
    return {k: v for k, v in vars(obj).items() if isinstance(v, ScalarField)}


def _objects(model) -> dict:
    out = {"grid": model.grid}
    if model.particles is not None:
        out["particles"] = model.particles
    if model.tide is not None:
        out["tide"] = model.tide
    return out


# Python-side state next to the fields: clocks and counters
_SCALARS = {"model": ("time", "steps", "launches", "solver_stats"), "tide": ("time", "steps")}


def path_for(run_dir: Path, steps: int) -> Path:
    return Path(run_dir) / DIRNAME / f"restart_{steps:09d}.nc"


def write(run_dir: Path, model, schedule: dict, series=None, attrs: dict | None = None,
          writer=None, loads=None) -> Path:
    """Write the checkpoint of ``model`` at its current step; returns its path.

    ``schedule``: the simulation's bookkeeping (next output times, initial mass, wall
    time so far), stored as JSON.  ``series``: a :class:`taichi_ice.output.points.PointSeries`
    whose samples are stored too.  ``writer``: a :class:`taichi_ice.output.records.Writer` that
    writes the file (after the records before it) from a copy of the state taken now.
    ``loads``: a :class:`taichi_ice.output.loads.StructureLoads`, whose samples are stored
    in the group ``loads`` as the series' are in ``series``."""
    from .records import write_new
    path = path_for(run_dir, model.steps)
    content = _capture(model, schedule, series, attrs, loads)

    def job():
        path.parent.mkdir(parents=True, exist_ok=True)
        write_new(path, lambda nc: _fill(nc, content), fsync=True)
        for old in sorted(path.parent.glob("restart_*.nc"))[:-KEEP]:
            old.unlink()
    if writer is None:
        job()
    else:
        writer.submit(job)
    return path


def _samples(series):
    """A copy of a :class:`PointSeries`' samples: (point names, times, {name: {var:
    values}}), or None."""
    if series is None:
        return None
    return (list(series.data), np.asarray(series.times, float),
            {name: {var: np.asarray(values, float) for var, values in series.data[name].items()}
             for name in series.data})


def _capture(model, schedule: dict, series, attrs, loads=None) -> dict:
    """A copy of everything a checkpoint holds: global attributes, the fields by group,
    the series' samples."""
    from .. import backend
    from .._version import __version__
    from ..config import to_toml
    state = backend.current()
    kept = {k: v for k, v in (attrs or {}).items() if k != "Conventions"}   # not CF data
    out = {"attrs": {**kept,
                     "title": "taichi_ice restart file", "checkpoint_format": FORMAT,
                     "taichi_ice_version": __version__,
                     "taichi_version": ".".join(map(str, ti.__version__)),
                     "arch": state.get("arch", ""), "fp": state.get("fp", ""),
                     "configuration": to_toml(model.cfg),
                     "schedule": json.dumps(schedule),
                     "scalars": json.dumps(_scalars(model))},
           "groups": {name: {key: field.to_numpy() for key, field in _fields(obj).items()}
                      for name, obj in _objects(model).items()},
           "series": _samples(series),
           "loads": _samples(loads.series if loads is not None else None)}
    return out


def _fill(nc, content: dict) -> None:
    """The checkpoint's contents (:func:`_capture`), into the open (new) NetCDF4 file."""
    nc.setncatts(content["attrs"])
    for name, arrays in content["groups"].items():
        grp = nc.createGroup(name)
        for key, arr in arrays.items():
            dims = tuple(f"{key}_{a}" for a in range(arr.ndim))
            for d, size in zip(dims, arr.shape):
                grp.createDimension(d, size)
            grp.createVariable(key, arr.dtype, dims)[...] = arr
    for group in ("series", "loads"):
        if content.get(group) is None:
            continue
        names, times, data = content[group]
        grp = nc.createGroup(group)
        grp.setncattr("points", json.dumps(names))
        grp.createDimension("sample", len(times))
        grp.createVariable("time", "f8", ("sample",))[:] = times
        for idx, name in enumerate(names):
            for var, values in data[name].items():
                grp.createVariable(f"p{idx}_{var}", "f8", ("sample",))[:] = values
    nc.setncattr("complete", 1)                 # last: a readable file has it


def _scalars(model) -> dict:
    out = {"model": {k: getattr(model, k) for k in _SCALARS["model"]}}
    if model.tide is not None:
        out["tide"] = {k: getattr(model.tide, k) for k in _SCALARS["tide"]}
    return out


def _header(path: Path) -> dict:
    import netCDF4
    with netCDF4.Dataset(path) as nc:
        if int(nc.getncattr("complete")) != 1 or int(nc.checkpoint_format) != FORMAT:
            raise ValueError("incomplete or of another format")
        return {k: nc.getncattr(k) for k in ("configuration", "schedule", "scalars", "arch",
                                              "fp", "taichi_ice_version")}


def latest(run_dir: Path) -> tuple[Path, dict]:
    """The newest readable checkpoint of a run directory and its header (configuration,
    schedule, clocks); a damaged newest file falls back to the one before."""
    folder = Path(run_dir) / DIRNAME
    found = sorted(folder.glob("restart_*.nc"), reverse=True) if folder.is_dir() else []
    problems = []
    for path in found:
        try:
            head = _header(path)
        except (OSError, AttributeError, KeyError, ValueError) as exc:
            problems.append(f"{path.name} ({type(exc).__name__})")
            continue
        head["schedule"] = json.loads(head["schedule"])
        head["scalars"] = json.loads(head["scalars"])
        return path, head
    why = f"; unreadable: {', '.join(problems)}" if problems else ""
    raise CheckpointError(f"--resume {run_dir}: no checkpoint in {folder}{why}; allowed: a run "
                          "directory written by taichi-ice run (restart files are written at "
                          "the end and every output.checkpoint_interval)")


def restore(path: Path, model, head: dict, series=None, loads=None) -> None:
    """Put the state of checkpoint ``path`` into ``model`` (built from the checkpoint's
    configuration) and its samples into ``series`` (and ``loads``' point series)."""
    import netCDF4
    with netCDF4.Dataset(path) as nc:
        for name, obj in _objects(model).items():
            if name not in nc.groups:
                raise CheckpointError(f"{path}: no '{name}' group; the run's configuration "
                                      "does not match this checkpoint")
            grp = nc.groups[name]
            for key, field in _fields(obj).items():
                if key not in grp.variables:
                    raise CheckpointError(f"{path}: '{name}/{key}' is missing")
                arr = grp.variables[key][...]
                arr = np.ma.getdata(arr)
                if tuple(arr.shape) != tuple(field.shape):
                    raise CheckpointError(f"{path}: '{name}/{key}' has shape {arr.shape}, the "
                                          f"model {field.shape}; allowed: the run's own "
                                          "configuration")
                field.from_numpy(np.ascontiguousarray(arr, dtype=_NP[field.dtype]))
        for group, into in (("series", series),
                            ("loads", loads.series if loads is not None else None)):
            if into is not None and group in nc.groups:
                _restore_samples(nc.groups[group], into)
    for key, value in head["scalars"]["model"].items():
        setattr(model, key, value)
    if model.tide is not None:
        for key, value in head["scalars"]["tide"].items():
            setattr(model.tide, key, value)


def _restore_samples(grp, series) -> None:
    """A checkpoint group's samples into a :class:`PointSeries`."""
    names = json.loads(grp.getncattr("points"))
    series.times = [float(t) for t in np.ma.getdata(grp.variables["time"][:])]
    for idx, name in enumerate(names):
        for var in series.data.get(name, {}):
            series.data[name][var] = [float(v) for v in
                                      np.ma.getdata(grp.variables[f"p{idx}_{var}"][:])]
