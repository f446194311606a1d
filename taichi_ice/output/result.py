"""What a run gives back: its fields, final particles, tracks, point series and loads.

:func:`taichi_ice.run` and :func:`taichi_ice.resume` return a :class:`RunResult`; so does
:func:`open_run` for a run directory in any state -- finished, going, or killed.  Every
dataset is decoded exactly as ``xr.open_dataset`` decodes the run's files (times to dates
when the case has a calendar): from a run directory they are those files, opened lazily;
without one (``out=None``) they are the same variables, in memory, decoded by
``xr.decode_cf``, the decoding step of ``xr.open_dataset``.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import xarray as xr

from .records import series_sources


@dataclass
class RunResult:
    """The output of a run.

    Attributes
    ----------
    fields : the cell-centre fields on (time, y, x) -- ``fields.nc``.
    particles : the particles at the end -- ``particles.nc`` (None without particles).
    tracks : the particle trajectories -- ``tracks.nc`` (None without
        ``output.particle_interval``).
    series : point time series by point name -- ``series_<name>.nc``.
    loads : ice load series by structure name -- ``loads_<name>.nc``.
    summary : ``summary.json``: steps, wall time, mass, solver statistics (empty for a run
        that has not finished).
    run_dir : the run directory, or None for a run kept in memory.
    """

    fields: xr.Dataset
    particles: xr.Dataset | None = None
    tracks: xr.Dataset | None = None
    series: dict[str, xr.Dataset] = field(default_factory=dict)
    loads: dict[str, xr.Dataset] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)
    run_dir: Path | None = None

    def to_datatree(self) -> xr.DataTree:
        """The same as one :class:`xarray.DataTree`: ``/fields``, ``/particles``,
        ``/tracks``, ``/series/<name>`` and ``/loads/<name>``."""
        tree: dict[str, xr.Dataset] = {"/fields": self.fields}
        if self.particles is not None:
            tree["/particles"] = self.particles
        if self.tracks is not None:
            tree["/tracks"] = self.tracks
        for name, ds in self.series.items():
            tree[f"/series/{name}"] = ds
        for name, ds in self.loads.items():
            tree[f"/loads/{name}"] = ds
        out: xr.DataTree = xr.DataTree.from_dict(tree)
        return out

    def close(self) -> None:
        """Close the files behind the datasets (a run directory's)."""
        for ds in [self.fields, self.particles, self.tracks, *self.series.values(),
                   *self.loads.values()]:
            if ds is not None:
                ds.close()

    def __enter__(self) -> RunResult:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def decoded(ds: xr.Dataset) -> xr.Dataset:
    """An in-memory dataset of the variables and attributes a file would hold, decoded as
    ``xr.open_dataset`` decodes that file."""
    return xr.decode_cf(ds)


def _open_series(paths: list[Path], dim: str, **kw: Any) -> xr.Dataset:
    if len(paths) == 1:
        return xr.open_dataset(paths[0], **kw)
    return xr.open_mfdataset(paths, combine="nested", concat_dim=dim, data_vars="minimal",
                             coords="minimal", compat="override", join="override", **kw)


def stream_paths(run_dir: Path, stem: str) -> list[Path]:
    """The files of the time series ``stem`` of a run directory, in order: the combined
    ``<stem>.nc`` (if any) and the record files after it."""
    dim = "obs" if stem == "tracks" else "time"
    return [p for p, _ in series_sources(run_dir, stem, dim)]


def open_fields(run_dir: Path, **kw: Any) -> xr.Dataset:
    """The fields of a run directory -- ``fields.nc`` and the record files after it --
    as one dataset (``kw``: for ``xr.open_dataset``, e.g. ``decode_times=False``)."""
    paths = stream_paths(run_dir, "fields")
    if not paths:
        raise FileNotFoundError(f"{Path(run_dir) / 'fields.nc'}: not found, and no record "
                                f"files in {Path(run_dir) / 'records'}")
    return _open_series(paths, "time", **kw)


def open_run(run_dir: str | os.PathLike[str], decode_times: bool = True) -> RunResult:
    """The output of a run directory as a :class:`RunResult`, opened lazily: while the
    run goes, or after it was killed, the records written so far."""
    run_dir = Path(run_dir)
    kw: dict[str, Any] = {"decode_times": decode_times}
    tracks = stream_paths(run_dir, "tracks")
    particles = run_dir / "particles.nc"
    summary = run_dir / "summary.json"
    series = {p.name[len("series_"):-len(".nc")]: xr.open_dataset(p, **kw)
              for p in sorted(run_dir.glob("series_*.nc"))}
    loads = {p.name[len("loads_"):-len(".nc")]: xr.open_dataset(p, **kw)
             for p in sorted(run_dir.glob("loads_*.nc"))}
    return RunResult(
        fields=open_fields(run_dir, **kw),
        particles=xr.open_dataset(particles, **kw) if particles.is_file() else None,
        tracks=_open_series(tracks, "obs", **kw) if tracks else None,
        series=series,
        loads=loads,
        summary=json.loads(summary.read_text()) if summary.is_file() else {},
        run_dir=run_dir)
