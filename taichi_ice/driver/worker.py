"""The ensemble's Dask tasks, run in the worker processes: :func:`run_member` (one
member into its run directory), :func:`probe_backend` (whether this worker can start
the backend) and :func:`write_part` (a member's fields, point series and structure
loads into its region of the combined Zarr store); and the reading of a member's output
(:func:`_member_dataset`), which the driver shares.

Dask pickles these tasks by reference (module and name): they stay module-level
functions of this module, which imports nothing of the driver side
(:mod:`taichi_ice.driver.ensemble`) or of the description
(:mod:`taichi_ice.driver.members`).
"""
from __future__ import annotations

import json
import os
import threading
import time as _time
from pathlib import Path

import numpy as np

from ..config import ConfigError, load_case

TIME_DIMS = ("time", "series_time", "load_time")   # a member's records
_RUN_LOCK = threading.Lock()       # a worker with several threads runs one member at a time


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    if isinstance(exc, ConfigError) or type(exc).__name__ in ("SimulationError",
                                                              "CheckpointError",
                                                              "RecordsLost"):
        return text
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _gpu_slot(job: dict) -> None:
    """On a LocalCluster with GPUs: worker k takes GPU k mod n (before Taichi starts)."""
    from .. import backend
    if job["arch"] != "cuda" or not job.get("gpus") or backend.current() \
            or "CUDA_VISIBLE_DEVICES" in os.environ:
        return
    try:
        from distributed import get_worker
        name = get_worker().name
    except (ImportError, ValueError):
        return
    if isinstance(name, int):
        os.environ["CUDA_VISIBLE_DEVICES"] = str(name % job["gpus"])


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=1, default=str) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def run_member(job: dict) -> dict:
    """Run one member in this worker process (a Dask task): Taichi is initialised on the
    first call, the run goes to ``job["out"]``; its record ``member.json`` says done or
    failed.  A run killed half-way (its directory has no record) continues from its
    newest checkpoint when that belongs to the same configuration."""
    os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "false")
    os.environ.setdefault("TI_LOG_LEVEL", "warn")
    with _RUN_LOCK:
        t0 = _time.perf_counter()
        out = Path(job["out"])
        record = {"index": job["index"], "overrides": job.get("recorded", job["overrides"]),
                  "status": "failed",
                  "host": _host(), "pid": os.getpid()}
        restarted = out.is_dir() and any(out.iterdir())
        try:
            from .. import backend
            from ..output import checkpoint
            from ..config import to_toml
            from ..output.rundir import check_inputs
            from .simulation import Simulation
            _gpu_slot(job)
            backend.init(job["arch"], job["fp"], threads=job.get("threads"))
            overrides = dict(job["overrides"])
            if not job["pictures"]:
                overrides["output.pictures"] = False
            cfg = load_case(job["case"], overrides)
            sim = None
            if restarted:
                try:
                    path, head = checkpoint.latest(out)
                    if head["configuration"] == to_toml(cfg) and check_inputs(out) is None:
                        sim = Simulation(cfg, out, restart=(path, head))
                        record["resumed_from"] = path.name
                except (checkpoint.CheckpointError, ConfigError, KeyError, OSError):
                    sim = None                  # (changed inputs: the member anew)
            if sim is None:
                sim = Simulation(cfg, out)
            sim.run()
            record.update(status="done", summary=sim.summary)
            del sim
        except Exception as exc:        # reported as the member's failure, others go on
            record["error"] = _one_line(exc)
        finally:
            _release()
        record["restarted"] = restarted
        record["wall_seconds"] = _time.perf_counter() - t0
        if out.is_dir():
            _write_json(out / "member.json", record)
        return record


def probe_backend(job: dict) -> str | None:
    """Initialise Taichi on a worker as a member would; None, or why it cannot."""
    from .. import backend
    with _RUN_LOCK:
        try:
            _gpu_slot(job)
            backend.init(job["arch"], job["fp"], threads=job.get("threads"))
        except Exception as exc:
            return _one_line(exc)
        finally:
            _release()
    return None


def _release() -> None:
    """Free a member's Taichi fields (``ti.reset``: Taichi frees fields no other way);
    the next member initialises the same backend again and finds its kernels in the
    offline cache, as after :func:`taichi_ice.backend.restart`."""
    from .. import backend
    backend.reset()


def _host() -> str:
    import socket
    return socket.gethostname()


def write_part(store: str, index: int, run_dir: str, times: list, series_times: list | None,
               stations: list, load_times: list | None = None,
               structures: tuple = ()) -> str | None:
    """Write member ``index``'s fields (and point series, and structure loads) into its
    region of the combined Zarr store (a Dask task, on any worker that sees ``run_dir``);
    None, or why the member cannot join."""
    try:
        part = _member_dataset(Path(run_dir), stations, structures)
    except (OSError, ValueError, KeyError) as exc:
        return f"its output cannot be read ({_one_line(exc)})"
    for dim, ref, what in (("time", times, "output"),
                           ("series_time", series_times, "point-series"),
                           ("load_time", load_times, "structure-load")):
        if ref is None:
            continue
        have = part.sizes.get(dim, 0)
        if have < len(ref):             # a file cut short, or the combined file gone
            src = {"time": "fields.nc and records/", "series_time": "series_*.nc",
                   "load_time": "loads_*.nc"}[dim]
            why = "a file missing or cut short"
            if dim == "time" and not (Path(run_dir) / "fields.nc").is_file():
                why = "its fields.nc is missing"
            return (f"its {src} hold {have} of the ensemble's {len(ref)} {what} times "
                    f"({why}; run the member again)")
        if have != len(ref) or not np.array_equal(_seconds(part[dim]), np.asarray(ref, float)):
            return f"its {what} times differ from the ensemble's"
    keep = [v for v in part.data_vars if set(part[v].dims) & set(TIME_DIMS)]
    part = part[keep].drop_vars([c for c in part.coords], errors="ignore")
    for v in part.data_vars:            # the store's variables are float (NaN: missing)
        if part[v].dtype.kind != "f":
            part[v] = part[v].astype(np.float64)
        part[v].encoding = {}
    part = part.expand_dims(member=1)
    part.to_zarr(store, region={"member": slice(index, index + 1)}, mode="r+",
                 zarr_format=2, consolidated=False)
    return None


def _seconds(t) -> np.ndarray:
    """Times as float seconds (since 0 or since the first, for datetimes: only their
    spacing and identity matter here)."""
    v = np.asarray(t.values)
    if np.issubdtype(v.dtype, np.datetime64):
        return (v - np.datetime64("1970-01-01")).astype("timedelta64[ms]").astype(float) / 1e3
    return v.astype(float)


def _member_dataset(run_dir: Path, stations: list, structures: tuple = ()):
    """The fields of a member, with its point series (``series_<var>`` on
    (station, series_time)) and its structure loads (``load_<var>`` on
    (structure, load_time), from ``loads_<name>.nc``) joined."""
    import xarray as xr

    from ..output.result import open_fields
    with open_fields(run_dir) as ds:              # (also with output.combine = false)
        ds = ds.load()
    if stations:
        parts = []
        for name in stations:
            with xr.open_dataset(run_dir / f"series_{name}.nc") as s:
                s = s.load()
            keep = [v for v in s.data_vars if s[v].dims == ("time",)]
            parts.append(s[keep].drop_vars([c for c in s.coords if c != "time"]))
        ser = xr.concat(parts, dim="station").rename({"time": "series_time"})
        ser = ser.assign_coords(station=("station", np.array(stations, dtype=object),
                                         {"long_name": "output point (output.series)"}))
        ser = ser.rename({v: f"series_{v}" for v in ser.data_vars})
        ds = ds.merge(ser, compat="override", combine_attrs="override")   # fields' attrs
    if structures:
        ds = ds.merge(_member_loads(run_dir, structures), compat="override",
                      combine_attrs="override")
    return ds


def _member_loads(run_dir: Path, structures: tuple):
    """A member's ``loads_<name>.nc`` files as one dataset: ``load_<var>`` on (structure,
    load_time), each variable's attributes (units, long_name, flag_values and
    flag_meanings) kept.  A variable that only some structures have (a cone's force
    components, a pile's stress rate) is NaN at the others; the flags stay integers."""
    import xarray as xr
    files = []
    for name in structures:
        with xr.open_dataset(run_dir / f"loads_{name}.nc") as s:
            files.append(s.load())
    t = files[0]["time"]
    for name, s in zip(structures, files):
        if s.sizes["time"] != t.size or not np.array_equal(s["time"].values, t.values):
            raise ValueError(f"loads_{name}.nc: its times differ from loads_"
                             f"{structures[0]}.nc's")
    names = []
    for s in files:
        names += [v for v in s.data_vars if s[v].dims == ("time",) and v not in names]
    data = {}
    for v in names:
        have = [s[v] for s in files if v in s]
        arr = np.stack([s[v].values if v in s else np.full(t.size, np.nan) for s in files])
        data[f"load_{v}"] = (("structure", "load_time"), arr, dict(have[0].attrs))
    when = xr.Variable(("load_time",), t.values, dict(t.attrs), dict(t.encoding))
    return xr.Dataset(data, coords={
        "structure": ("structure", np.array(structures, dtype=object),
                      {"long_name": "structure ([[structure]] name)"}),
        "load_time": when})
