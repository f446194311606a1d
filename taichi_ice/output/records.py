"""The on-disk layout of a run's time series: one whole file per record, combined at the end.

A stream (``fields`` or ``tracks``) of a run directory is

* ``<stem>.nc``: the records combined so far -- absent while a new run is going, the whole
  series once it has finished (and the first part of an extended run's);
* ``records/<stem>_<index>.nc``: one complete CF file per record written since, with the
  record dimension of length 1 (``index`` is the record's place in the whole series, eight
  digits, so the names sort in time order).

A record file is written through a temporary name and renamed, so it is whole or absent:
a run killed at any moment -- SIGKILL included -- leaves every record completed before the
kill, and no broken file.  Writing record 1000 costs what writing record 10 costs, and
nothing is held in memory.  At the end of a run :meth:`RecordStream.combine` streams the
base and the record files, a record at a time, into a new ``<stem>.nc`` (temporary name,
rename), then removes the record files; a kill in between leaves record files that the new
base already holds, which :meth:`RecordStream.__init__` recognises by their index.

While a run is going (or after a kill), ``xr.open_mfdataset("RUN/records/fields_*.nc",
combine="nested", concat_dim="time", data_vars="minimal", coords="minimal",
compat="override", join="override")`` opens its fields (a record after the first may leave
static fields to it: ``Layout.create(first=False)``); :func:`taichi_ice.open_run` opens
base and records together.
"""
from __future__ import annotations

import contextlib
import errno
import os
import re
from pathlib import Path

import numpy as np

DIRNAME = "records"
_INDEX = re.compile(r"_(\d{8})\.nc$")


def record_path(out: Path, stem: str, index: int) -> Path:
    return Path(out) / DIRNAME / f"{stem}_{index:08d}.nc"


def record_files(out: Path, stem: str) -> list[tuple[int, Path]]:
    """(index, path) of the record files of ``stem``, in index order."""
    folder = Path(out) / DIRNAME
    if not folder.is_dir():
        return []
    found = []
    for p in folder.glob(f"{stem}_*.nc"):
        m = _INDEX.search(p.name)
        if m and p.name == f"{stem}_{m.group(1)}.nc":
            found.append((int(m.group(1)), p))
    return sorted(found)


def series_sources(out: Path, stem: str, dim: str) -> list[tuple[Path, range]]:
    """(file, record indices in it) of the series ``stem`` of a run directory, in order:
    the combined ``<stem>.nc`` (if any), then the record files after it (record dimension
    ``dim``); record files the combined file already holds are left out."""
    base = Path(out) / f"{stem}.nc"
    found, n_base = [], 0
    if base.is_file():
        with _open(base) as nc:
            n_base = len(nc.dimensions[dim]) if dim in nc.dimensions else 0
        found.append((base, range(n_base)))
    return found + [(p, range(1)) for i, p in record_files(out, stem) if i >= n_base]


def _open(path: Path, mode: str = "r"):
    import netCDF4
    nc = netCDF4.Dataset(path, mode)
    nc.set_auto_mask(False)
    return nc


def write_new(path: Path, fill, fsync: bool = False) -> None:
    """Make ``path`` anew, or leave it as it was: ``fill(nc)`` writes a new NetCDF4 file
    ``path.tmp``, which is then renamed onto ``path`` (atomic on POSIX: readers, and a run
    killed at any moment, see the old file or the new one); ``fsync``: on disk before the
    rename (restart files, which must survive the machine too)."""
    import netCDF4
    tmp = path.with_name(path.name + ".tmp")
    try:
        with netCDF4.Dataset(tmp, "w", format="NETCDF4") as nc:
            fill(nc)
        if fsync:
            with open(tmp, "rb") as fh:
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except RuntimeError as exc:       # netCDF4's word for a failed write: "NetCDF: HDF error"
        tmp.unlink(missing_ok=True)
        raise OSError(errno.EIO, f"writing {path.name} failed ({exc}; {_space(path)})") \
            from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _space(path: Path) -> str:
    """What the disk of ``path`` has left, for an error message."""
    import shutil
    try:
        free = shutil.disk_usage(path.parent).free
    except OSError:
        return "the disk's free space is unknown"
    return "the disk is full" if free < (1 << 20) else f"{free / 1e6:.0f} MB free on the disk"


class CheckpointError(RuntimeError):
    """No usable checkpoint, or a run's files that do not match it, on resume; the
    message is one line.  (Here, where the resume checks the record files, rather than in
    :mod:`taichi_ice.output.checkpoint`, which writes through this module.)"""


class RecordsLost(RuntimeError):
    """Records a run wrote are gone from its directory (deleted while it ran) when it
    combines them: the series would silently miss those times.  A fault during the run,
    the message is one line naming what was lost; the files left stay as they are."""


class Layout:
    """What a stream's files hold: subclasses give the structure of a new file
    (:meth:`create`), and put and get one record (:meth:`put`, :meth:`get`); the record
    dimension is :attr:`dim`."""

    dim = "time"

    def create(self, nc, attrs: dict, first: bool = True) -> None:
        """Make the file's structure; ``first`` False for a record file after the
        series' first file, which may leave out what that file holds once for all."""
        raise NotImplementedError

    def put(self, nc, k: int, rec: dict) -> None:
        raise NotImplementedError

    def get(self, nc, k: int) -> dict:
        raise NotImplementedError

    def times(self, nc) -> np.ndarray:
        return np.asarray(nc["time"][:], float)

    def check(self, nc, path: Path) -> None:
        """Raise ValueError if the file at ``path`` is not of this layout's run."""


class RecordStream:
    """One time series of a run directory (module docstring): :meth:`append` writes a
    record file, :meth:`combine` makes ``<stem>.nc`` of everything.

    Parameters
    ----------
    out : the run directory.
    stem : ``fields`` or ``tracks``.
    layout : a :class:`Layout`.
    attrs : global attributes of the files written.
    keep_until : when resuming (s): the records at times up to ``keep_until`` (to within
        round-off) are kept, later ones removed; None for a new run, which removes an earlier
        run's files.
    expect : when resuming, how many records the checkpoint says were written by then
        (None: not known, a restart file of an earlier version); fewer stop the resume.
    """

    def __init__(self, out: Path, stem: str, layout: Layout, attrs: dict,
                 keep_until: float | None = None, expect: int | None = None):
        self.out, self.stem, self.layout = Path(out), stem, layout
        self.base = self.out / f"{stem}.nc"
        self.attrs = dict(attrs)
        for stale in [self.base.with_name(self.base.name + ".tmp"),
                      *(self.out / DIRNAME).glob(f"{stem}_*.nc.tmp")]:
            stale.unlink(missing_ok=True)       # left by a run killed while writing
        self.count = 0
        self.times: list[float] = []            # of the records 0 .. count - 1
        if keep_until is None:
            self.base.unlink(missing_ok=True)   # an earlier run's
            for _, p in record_files(self.out, stem):
                p.unlink()
            return
        self._reconcile(keep_until)
        if expect is not None and self.count < expect:
            raise CheckpointError(
                f"--resume {self.out}: {stem}.nc and records/ hold {self.count} of the "
                f"{expect} records written before the checkpoint's t = {keep_until:g} s "
                "(deleted or replaced?); they would not be written again; allowed: the "
                "run's files as it wrote them (restore them, or start the run again)")

    def _reconcile(self, keep_until: float) -> None:
        """Keep the records at times up to ``keep_until``; a file that cannot be read, or
        a record missing before that time, stops the resume with one line (they are not
        computed again, so dropping them would lose output silently)."""
        from .variables import continued_attrs
        limit = keep_until + 1e-12 * abs(keep_until)

        def read(path):
            try:
                with _open(path) as nc:
                    self.layout.check(nc, path)
                    history = nc.getncattr("history") if "history" in nc.ncattrs() else ""
                    return self.layout.times(nc), history
            except (OSError, KeyError, IndexError, ValueError) as exc:
                why = " ".join(str(exc).split())[:200]
                raise CheckpointError(
                    f"--resume {self.out}: {path.name if path == self.base else path} is "
                    f"unreadable or not this run's ({why}); allowed: the files the run "
                    "wrote (restore it from a copy, or start the run again)") from None
        n_base, history = 0, None
        if self.base.is_file():
            t, history = read(self.base)
            self.attrs = continued_attrs(self.attrs, history)
            n_base = len(t)
            keep = int(np.searchsorted(t, limit, side="right"))
            if keep < n_base:                   # resumed before the base's end
                self._rewrite([(self.base, range(keep))])
                n_base = keep
        self.count = n_base
        self.times = [float(x) for x in t[:n_base]] if n_base else []
        for index, path in record_files(self.out, self.stem):
            if index < n_base:                  # combined already (a kill after the rename)
                path.unlink()
                continue
            t, first_history = read(path)
            if t[0] > limit:                    # after the checkpoint: written again
                path.unlink()
                continue
            if index != self.count:
                raise CheckpointError(
                    f"--resume {self.out}: {record_path(self.out, self.stem, self.count)} "
                    f"is missing (record {self.count}, before the checkpoint's t = "
                    f"{keep_until:g} s); allowed: the files the run wrote")
            if history is None:                 # the run's history starts here
                history = first_history
                self.attrs = continued_attrs(self.attrs, history)
            self.count += 1
            self.times.append(float(t[0]))

    def append(self, rec: dict) -> None:
        """Write record ``rec`` (``time`` and the layout's variables) as the next file."""
        path = record_path(self.out, self.stem, self.count)
        path.parent.mkdir(parents=True, exist_ok=True)

        first = self.count == 0     # later records lie after record 0 or the base

        def fill(nc):
            self.layout.create(nc, self.attrs, first=first)
            self.layout.put(nc, 0, rec)
        write_new(path, fill)
        self.count += 1
        self.times.append(float(rec["time"]))

    def sources(self) -> list[tuple[Path, range]]:
        """(file, record indices in it) of the whole series, in order."""
        return series_sources(self.out, self.stem, self.layout.dim)

    def combine(self) -> Path:
        """Make ``<stem>.nc`` of the base and the record files (streamed a record at a
        time), then remove the record files; returns the base's path."""
        files = record_files(self.out, self.stem)
        self._check_whole(files)
        if not files and self.base.is_file():
            return self.base
        self._rewrite(self.sources())
        for _, p in files:
            p.unlink()
        with contextlib.suppress(OSError):      # empty now, unless the other stream's
            (self.out / DIRNAME).rmdir()
        return self.base

    def _check_whole(self, files: list) -> None:
        """Raise :class:`RecordsLost` if a record this stream wrote (or found on resume)
        is in neither ``<stem>.nc`` nor ``records/``."""
        n_base = 0
        if self.base.is_file():
            try:
                with _open(self.base) as nc:
                    dim = self.layout.dim
                    n_base = len(nc.dimensions[dim]) if dim in nc.dimensions else 0
            except OSError:
                n_base = 0
        have = set(range(n_base)) | {i for i, _ in files}
        lost = [i for i in range(self.count) if i not in have]
        if not lost:
            return
        a, b = self.times[lost[0]], self.times[lost[-1]]
        span = f"t = {a:g} s" if len(lost) == 1 else f"t = {a:g} to {b:g} s"
        where = f"{DIRNAME}/{self.stem}_{lost[0]:08d}.nc"
        if len(lost) > 1:
            where += f" to {self.stem}_{lost[-1]:08d}.nc"
        raise RecordsLost(
            f"{self.out}: {len(lost)} of the {self.count} {self.stem} records the run wrote "
            f"are gone ({where}, {span}; deleted while it ran?), so {self.stem}.nc is not "
            f"made without them; the files left stay as they are")

    def _rewrite(self, sources) -> None:
        def fill(nc):
            self.layout.create(nc, self.attrs)
            n = 0
            for path, indices in sources:
                with _open(path) as src:
                    for k in indices:
                        self.layout.put(nc, n, self.layout.get(src, k))
                        n += 1
        write_new(self.base, fill)


class Writer:
    """Runs a run's file writes -- records, restart files, the combine -- in order, inline
    (``background=False``) or on one background thread, so that the steps go on while a
    record is compressed and written.  At most one write waits behind the one being
    written: :meth:`submit` blocks until there is room, so memory holds at most two
    records and a step is never held back longer than the write before it takes.  A
    write's exception is raised again, as it was, by the next :meth:`submit` or
    :meth:`flush`.  Every NetCDF write of the run goes through here (the HDF5 library is
    not thread-safe), and the records before a restart file are on disk before it."""

    def __init__(self, background: bool = False):
        self.background = background
        self.error: BaseException | None = None
        self.waited = 0.0                     # s the steps were held by writes
        if background:
            import queue
            import threading
            self.queue = queue.Queue(maxsize=1)
            self.thread = threading.Thread(target=self._loop, name="taichi_ice-writer",
                                           daemon=True)
            self.thread.start()

    def _loop(self) -> None:
        while True:
            job = self.queue.get()
            try:
                if job is None:
                    return
                if self.error is None:        # after a failure, the rest is dropped
                    job()
            except BaseException as exc:      # noqa: BLE001 -- handed to the main thread
                self.error = exc
            finally:
                self.queue.task_done()

    def _raise(self) -> None:
        if self.error is not None:
            exc, self.error = self.error, None
            raise exc

    def submit(self, job) -> None:
        """Run ``job()`` (now, or on the thread after the writes before it)."""
        import time
        self._raise()
        t0 = time.perf_counter()
        if self.background:
            self.queue.put(job)
        else:
            job()
        self.waited += time.perf_counter() - t0

    def flush(self) -> None:
        """Wait until every write submitted is done (and raise its error, if any)."""
        if self.background:
            import time
            t0 = time.perf_counter()
            self.queue.join()
            self.waited += time.perf_counter() - t0
        self._raise()

    def close(self) -> None:
        """Finish the writes and stop the thread; errors are left to :meth:`flush`."""
        if self.background and self.thread.is_alive():
            self.queue.join()
            self.queue.put(None)
            self.thread.join()
