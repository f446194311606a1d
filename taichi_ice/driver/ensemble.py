"""Ensembles and parameter sweeps of one case, run on a Dask cluster: :func:`run_ensemble`
and the combined results.  The members are described in :mod:`taichi_ice.driver.members`
(:func:`load_ensemble`, importable from here too) and run by the tasks of
:mod:`taichi_ice.driver.worker`.

:func:`run_ensemble` runs the members on a ``dask.distributed`` cluster (a
:class:`~dask.distributed.LocalCluster` of processes, or the scheduler at an address).
A worker process keeps one backend (the requested one; on a LocalCluster with GPUs, its
own GPU) and runs its members one after another into ``OUT/members/NNN/`` (ordinary run
directories), resetting Taichi after each to free its fields
(:func:`~taichi_ice.driver.worker._release`).  After the members, the workers write their
parts of ``OUT/ensemble.zarr`` (a ``member`` dimension,
the perturbed values as coordinates; a failed member's part stays missing, NaN): the
fields, the point series (``series_<var>``) and, for a case with ``[[structure]]``
tables, the structure loads (``load_<var>``).  The driver writes ``OUT/statistics.nc``
(ensemble mean, spread and percentiles of thickness and concentration, of the loads'
force and the ice at the structures, and the fraction of members in each failure mode
and lock-in state: :mod:`taichi_ice.driver.loadstats`) and a picture of each output
point and each structure with the ensemble spread.
"""
from __future__ import annotations

import json
import os
import sys
import time as _time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import SCHEMA, ConfigError, load_case, structure_key
from ..output.rundir import DirectoryLock, check_own_dir
from .members import (Ensemble, EnsembleError, Member, load_ensemble, members_of,
                      write_perturbations)
from .worker import (TIME_DIMS, _member_dataset, _one_line, _seconds, _write_json,
                     probe_backend, run_member, write_part)

__all__ = ["Ensemble", "EnsembleError", "Result", "load_ensemble", "run_ensemble"]

MARKER = ".taichi_ice_ensemble"
STAT_VARS = ("thickness", "concentration")


@dataclass
class Result:
    out: Path
    records: list                       # per member: index, status, overrides, error
    store: Path | None
    statistics: Path | None
    pictures: list
    dashboard: str | None

    @property
    def failed(self) -> list:
        return [r for r in self.records if r["status"] != "done"]


def check_out_dir(out: Path) -> None:
    check_own_dir(out, MARKER, "ensemble")


def _same(a, b) -> bool:
    return json.dumps(a, sort_keys=True, default=str) == json.dumps(b, sort_keys=True,
                                                                    default=str)


def _previous(run_dir: Path) -> dict | None:
    path = run_dir / "member.json"
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def gpu_count() -> int:
    """NVIDIA GPUs here (``nvidia-smi -L``), 0 when none or no driver tool."""
    import shutil
    import subprocess
    if shutil.which("nvidia-smi") is None:
        return 0
    try:
        r = subprocess.run(["nvidia-smi", "-L"], capture_output=True, text=True, timeout=20)
    except (OSError, subprocess.SubprocessError):
        return 0
    return sum(1 for line in r.stdout.splitlines() if line.startswith("GPU "))


def run_ensemble(ens: Ensemble, out: str | Path, scheduler: str | None = None,
                 workers: int | None = None, arch: str = "cpu", fp: str | None = None,
                 threads: int | None = None, progress: bool = False,
                 dashboard: str | None = ":8787", retries: int = 2, echo=None) -> Result:
    """Run the members of ``ens`` on Dask and combine them.

    Parameters
    ----------
    out : the ensemble directory (new, empty or an earlier run of the same ensemble:
        members already done are kept, not run again).
    scheduler : address of a running ``dask.distributed`` scheduler; None starts a
        LocalCluster of ``workers`` processes (default: the GPUs with ``arch="cuda"``,
        else 2 or the cores, whichever is fewer), ``threads`` CPU threads each.
    progress : draw one progress bar (members done, running, failed) on stderr.
    dashboard : LocalCluster dashboard address (None: no dashboard).
    retries : Dask retries of a member whose task raised (a worker that dies has its
        member rescheduled by the scheduler in any case).
    echo : callable for one-line messages (the dashboard address); default: stderr.

    The ensemble holds its directory (:class:`~taichi_ice.output.rundir.DirectoryLock`)
    while it runs: a second ensemble into the same ``out`` is refused with one line.
    """
    out = Path(out)
    check_out_dir(out)                          # before the lock: nothing made in a refused one
    with DirectoryLock(out, "ensemble"):
        return _run_held(ens, out, scheduler, workers, arch, fp, threads, progress,
                         dashboard, retries, echo)


def _run_held(ens: Ensemble, out: Path, scheduler, workers, arch, fp, threads, progress,
              dashboard, retries, echo) -> Result:
    """:func:`run_ensemble` once it holds ``out``."""
    from .. import backend
    echo = echo or (lambda s: print(s, file=sys.stderr, flush=True))
    fp = fp or backend.default_fp(arch)
    members = members_of(ens)
    dirs = [out / "members" / ens.label(m.index) for m in members]
    for m, d in zip(members, dirs):             # a different ensemble's members: refuse
        prev = _previous(d)
        if prev is not None and not _same(prev.get("overrides"), _comparable(m)):
            raise EnsembleError(f"{d}: that member was run with other overrides "
                                f"({json.dumps(prev.get('overrides'))}); allowed: the same "
                                "ensemble again, or a new --out")
    out.mkdir(parents=True, exist_ok=True)
    (out / MARKER).write_text("taichi_ice ensemble\n")
    write_perturbations(ens, members, out)
    records: dict[int, dict] = {}
    for m, d in zip(members, dirs):
        try:
            load_case(ens.case, m.overrides)
        except ConfigError as exc:               # a bad drawn value: the member fails
            records[m.index] = {"index": m.index, "overrides": _comparable(m),
                                "status": "failed", "error": str(exc)}
            continue
        prev = _previous(d)
        if prev is not None and prev.get("status") == "done":
            records[m.index] = dict(prev, skipped=True)
    todo = [m for m in members if m.index not in records]
    _save_index(out, ens, members, records)

    from distributed import Client, LocalCluster
    import logging
    cluster = None
    gpus = gpu_count() if arch == "cuda" else 0
    if scheduler is None:
        n = workers or (gpus if gpus else min(2, os.cpu_count() or 1))
        if threads is None and arch == "cpu":
            threads = max(1, (os.cpu_count() or 1) // n)
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=dashboard, silence_logs=logging.ERROR)
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout="30s")
        except (OSError, TimeoutError) as exc:
            raise EnsembleError(f"--scheduler {scheduler}: cannot connect ({_one_line(exc)}); "
                                "allowed: the address a dask scheduler prints, e.g. "
                                "tcp://10.0.0.5:8786") from None
    link = None
    try:
        link = _dashboard(client) if dashboard is not None or cluster is None else None
        if link:
            echo(f"dask dashboard: {link}")
        job0 = {"case": str(ens.case), "arch": arch, "fp": fp, "threads": threads,
                "gpus": gpus, "pictures": ens.pictures}
        if todo and not client.scheduler_info().get("workers"):
            echo(f"waiting for workers to join the scheduler at {client.scheduler.address}")
        if todo:                                 # an unusable backend: one line, not N
            why = client.submit(probe_backend, job0, pure=False).result()
            if why:
                raise EnsembleError(f"--arch {arch}: {why}")
        futures = {}
        for m in todo:
            job = dict(job0, index=m.index, overrides=m.overrides, recorded=_comparable(m),
                       out=str(dirs[m.index].resolve()))
            futures[client.submit(run_member, job, key=f"taichi-ice-member-{ens.label(m.index)}"
                                  f"-{os.getpid()}-{_time.time_ns()}", pure=False,
                                  retries=retries)] = m.index
        _follow(client, futures, records, {m.index: ens.label(m.index) for m in members},
                progress and sys.stderr.isatty(), echo)
        for m in members:                       # a task lost with its worker: no record
            if not records[m.index].get("overrides"):
                records[m.index]["overrides"] = _comparable(m)
        _save_index(out, ens, members, records)
        store = stats = None
        pics: list = []
        done = [i for i in sorted(records) if records[i]["status"] == "done"]
        if done:
            store, stats, pics = _combine(client, ens, members, records, dirs, out)
        _save_index(out, ens, members, records)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return Result(out, [records[m.index] for m in members], store, stats, pics, link)


def _comparable(m: Member) -> dict:
    """A member's overrides as recorded (the ar1 file's name is a path under out)."""
    return {k: (Path(v).name if k == "wind.perturbation" and v else v)
            for k, v in m.overrides.items()}


def _dashboard(client) -> str | None:
    try:
        import bokeh  # noqa: F401   the dashboard needs it
    except ImportError:
        return None
    try:
        if "dashboard" not in client.scheduler_info().get("services", {}):
            return None
        return client.dashboard_link
    except (KeyError, AttributeError, ValueError, OSError):
        return None


def _follow(client, futures: dict, records: dict, labels: dict, progress: bool, echo) -> None:
    """Wait for the member tasks: one progress bar (done, running, failed) on a terminal,
    else a line per member."""
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(labels), initial=sum(r["status"] == "done"
                                                  for r in records.values()),
                   unit="member", desc="ensemble", dynamic_ncols=True)
    pending = dict(futures)
    try:
        while pending:
            finished = [f for f in pending if f.done()]
            for f in finished:
                i = pending.pop(f)
                try:
                    rec = f.result()
                except Exception as exc:            # retries spent, or the worker died
                    rec = {"index": i, "status": "failed",       # too often
                           "error": f"the member's task failed: {_one_line(exc)}"}
                records[i] = rec
                if bar is not None:
                    if rec["status"] == "done":
                        bar.update(1)
                elif rec["status"] == "done":
                    echo(f"member {labels[i]} done in {rec.get('wall_seconds', 0):.1f} s")
                # (a failure is said once, by the command at the end, with its overrides)
            if bar is not None:
                try:
                    busy = {k for keys in client.processing().values() for k in keys}
                except Exception:                   # the scheduler is busy restarting
                    busy = set()
                running = sum(1 for f in pending if f.key in busy)
                failed = sum(r["status"] != "done" for r in records.values())
                bar.set_postfix_str(f"running {running}, failed {failed}", refresh=True)
            if pending:
                _time.sleep(0.25)
    finally:
        if bar is not None:
            bar.close()


def _save_index(out: Path, ens: Ensemble, members: list, records: dict) -> None:
    """``ensemble.json``: the case, the table, and every member's overrides and state."""
    rows = []
    for m in members:
        r = records.get(m.index, {})
        rows.append({"index": m.index, "directory": f"members/{ens.label(m.index)}",
                     "overrides": _comparable(m), "status": r.get("status", "pending"),
                     "error": r.get("error"), "wall_seconds": r.get("wall_seconds")})
    _write_json(out / "ensemble.json", {"case": str(ens.case), "source": ens.source,
                                        "seed": ens.seed, "ensemble": ens.table,
                                        "members": rows})


def _coordinates(ens: Ensemble, members: list) -> dict:
    """The perturbed values, one coordinate per key (``section_name``)."""
    base = ens.base
    keys = []
    for m in members:
        for k in m.values:
            if not k.startswith("_") and k not in keys:
                keys.append(k)
    coords = {}
    for k in keys:
        st = structure_key(k)
        if st is not None:                      # structure.NAME.KEY: the structure's key
            table = next(t for t in base["structure"] if t["name"] == st[0])
            vals = [m.values.get(k, table.get(st[1])) for m in members]
            attrs = {"long_name": f"case key {k} of the member", "case_key": k}
            unit = st[2].unit
            if unit:
                attrs["units"] = unit
        elif "." in k:
            section, name = k.split(".")
            vals = [m.values.get(k, base[section][name]) for m in members]
            attrs = {"long_name": f"case key {k} of the member", "case_key": k}
            unit = SCHEMA[section][name].unit
            if unit:
                attrs["units"] = unit
        else:
            vals = [m.values.get(k, np.nan) for m in members]
            attrs = {"long_name": "RMS of the member's wind perturbation", "units": "m s-1"}
        arr = np.asarray(vals)
        if arr.dtype.kind in "US":
            arr = arr.astype(object)
        coords[k.replace(".", "_")] = ("member", arr, attrs)
    return coords


def _combine(client, ens: Ensemble, members: list, records: dict, dirs: list, out: Path):
    """The combined Zarr store (template by the driver, parts by the workers), the
    statistics and the point-series pictures."""
    import dask.array as da
    import xarray as xr
    first = min(i for i in records if records[i]["status"] == "done")
    from ..output.points import parse_points
    stations = [p[0] for p in parse_points(ens.base["output"]["series"])]
    structures = tuple(t["name"] for t in ens.base.get("structure") or ())
    tmpl = _member_dataset(dirs[first], stations, structures)
    n = len(members)
    store = out / "ensemble.zarr"
    data = {}
    for v in tmpl.data_vars:
        var = tmpl[v]
        when = [d for d in TIME_DIMS if d in var.dims]
        if not when:
            data[v] = var                       # static fields: mask, crs, ...
            continue
        shape = (n,) + var.shape
        per = max(1, int(var.size // max(1, var.sizes[when[0]])))
        t_chunk = max(1, min(var.shape[0], (4 << 20) // max(1, per)))
        chunks = (1, t_chunk) + var.shape[1:]
        dtype = var.dtype if var.dtype.kind == "f" else np.float64
        data[v] = (("member",) + var.dims,
                   da.full(shape, np.nan, chunks=chunks, dtype=dtype), var.attrs)
    coords = {k: c for k, c in tmpl.coords.items()}
    coords["member"] = ("member", np.arange(n, dtype=np.int32),
                        {"long_name": "ensemble member (OUT/members/NNN)"})
    coords.update(_coordinates(ens, members))
    attrs = dict(tmpl.attrs)
    attrs.update(title=f"{attrs.get('title', ens.case.stem)}: ensemble of {n} members",
                 ensemble_source=ens.source, ensemble_seed=ens.seed,
                 ensemble_table=json.dumps(ens.table, default=str))
    ds = xr.Dataset(data, coords=coords, attrs=attrs)
    for v in ds.data_vars:
        ds[v].encoding = {}
        if ds[v].dtype.kind == "f":
            ds[v].encoding["_FillValue"] = np.nan
    series = _ar1(members)
    if series is not None:
        ds = ds.assign(series)
    ds = _status_vars(ds, members, records)
    import shutil
    if store.exists():
        shutil.rmtree(store)                    # rebuilt whole from the member runs
    ds.to_zarr(store, mode="w", compute=False, zarr_format=2, consolidated=True)
    times = _seconds(tmpl["time"]).tolist()
    stimes = _seconds(tmpl["series_time"]).tolist() if "series_time" in tmpl.dims else None
    ltimes = _seconds(tmpl["load_time"]).tolist() if "load_time" in tmpl.dims else None
    futs = {client.submit(write_part, str(store.resolve()), i, str(dirs[i].resolve()),
                          times, stimes, stations, ltimes, structures, pure=False,
                          retries=2): i
            for i in sorted(records) if records[i]["status"] == "done"}
    for f, i in futs.items():
        try:
            why = f.result()
        except Exception as exc:
            why = f"writing its part failed ({_one_line(exc)})"
        if why:
            records[i] = dict(records[i], status="failed", error=f"not combined: {why}")
    _status_vars(ds, members, records)[["member_status", "member_error"]].to_zarr(
        store, mode="r+", region={"member": slice(0, n)}, zarr_format=2)
    import zarr
    zarr.consolidate_metadata(str(store))
    stats, pics = _statistics(store, out, stations, ens.percentiles, structures)
    return store, stats, pics


def _ar1(members: list):
    rows = [m.values.get("_series") for m in members]
    if not any(r is not None for r in rows):
        return None
    t = next(r for r in rows if r is not None)[0]
    du = np.full((len(members), len(t)), np.nan)
    dv = du.copy()
    for k, r in enumerate(rows):
        if r is not None:
            du[k], dv[k] = r[1], r[2]
    a = {"units": "m s-1"}
    return {"wind_perturbation_u": (("member", "perturbation_time"), du,
                                    dict(a, long_name="wind perturbation, x component")),
            "wind_perturbation_v": (("member", "perturbation_time"), dv,
                                    dict(a, long_name="wind perturbation, y component")),
            "perturbation_time": ("perturbation_time", t,
                                  {"units": "s", "long_name": "time since the run start"})}


def _status_vars(ds, members: list, records: dict):
    status = np.array([records.get(m.index, {}).get("status", "failed") for m in members],
                      dtype=object)
    error = np.array([records.get(m.index, {}).get("error") or "" for m in members],
                     dtype=object)
    return ds.assign(member_status=("member", status, {"long_name": "done or failed"}),
                     member_error=("member", error,
                                   {"long_name": "why the member failed (empty: it did not)"}))


def _statistics(store: Path, out: Path, stations: list, percentiles: tuple,
                structures: tuple = ()):
    """``statistics.nc``: mean, spread (standard deviation, ddof = 1) and percentiles over
    the members that finished, and for the structure loads' flags the fraction of those
    members in each state (:mod:`taichi_ice.driver.loadstats`); and
    ``series_<point>_ensemble.png``, ``loads_<structure>_ensemble.png``."""
    import xarray as xr
    from ..output.fields import write_netcdf
    from .loadstats import flag_fractions, load_stat_names, peak_force
    from ..viz.series import ensemble_loads_picture, ensemble_series_picture
    ds = xr.open_zarr(store, decode_times=False)
    ok = ds["member_status"].load() == "done"
    sub = ds.isel(member=np.flatnonzero(ok.values))
    q = np.asarray(percentiles, float)
    data = {}
    names = [v for v in STAT_VARS if v in sub] + [f"series_{v}" for v in STAT_VARS
                                                   if f"series_{v}" in sub]
    for v in names + load_stat_names(sub):
        x = sub[v].load()
        a = {k: x.attrs[k] for k in ("units", "standard_name", "grid_mapping") if k in x.attrs}
        long = x.attrs.get("long_name", v)
        data[f"{v}_mean"] = x.mean("member", skipna=False).assign_attrs(
            a, long_name=f"ensemble mean of {long}", cell_methods="member: mean")
        data[f"{v}_spread"] = x.std("member", ddof=1 if x.sizes["member"] > 1 else 0,
                                    skipna=False).assign_attrs(
            {k: a[k] for k in a if k != "standard_name"},
            long_name=f"ensemble spread (standard deviation) of {long}",
            cell_methods="member: standard_deviation")
        data[f"{v}_percentile"] = x.quantile(q / 100.0, "member", skipna=False).rename(
            quantile="percentile").assign_coords(percentile=q).assign_attrs(
            {k: a[k] for k in a if k != "standard_name"},
            long_name=f"ensemble percentiles of {long}", cell_methods="member: percentile")
    data.update(flag_fractions(sub))
    data.update(peak_force(sub, q))
    st = xr.Dataset(data)
    st["percentile"].attrs.update(units="percent", long_name="percentile over the members")
    st.attrs = {k: v for k, v in ds.attrs.items() if k != "ensemble_table"}
    st.attrs.update(ensemble_members=int(ok.sum()), ensemble_members_total=int(ds.sizes["member"]))
    path = out / "statistics.nc"
    write_netcdf(path, st)
    pics = [ensemble_series_picture(sub, st, k, name, out) for k, name in enumerate(stations)]
    pics += [ensemble_loads_picture(sub, st, k, name, out) for k, name in enumerate(structures)]
    return path, pics
