"""The rules of a run directory, in one place: runs, resumes, ensembles and ``render``
all go through here (the README's *Command line* section states them for the user).

* **Paths.** A path the user gives (``--out``, a case file, ``--resume``, ``render``)
  whose component is longer than :data:`NAME_MAX` bytes is a bad input
  (:func:`check_path`): one line, not the system's ``File name too long``.
* **Marker.** :data:`RUN_MARKER` marks a run directory (an ensemble's directory has a
  marker of its own): an ``--out`` must be new, empty or marked (:func:`check_own_dir`),
  so a typo cannot overwrite a folder of other work.
* **Lock.** :class:`DirectoryLock`: the one process that writes a directory -- a run, a
  resume, an ensemble, a ``render`` -- holds it; another is refused with one line.  A
  directory that cannot be written (read-only) is refused the same way.
* **What a run owns.** A new run (not a resume) into an earlier run's directory first
  removes what that run wrote there (:data:`OWNED`, :func:`claim`): no stale pictures or
  series beside the new data.  Whatever else the directory holds is left alone.
* **Inputs.** :func:`record_inputs` writes the size and SHA-256 of every file the case
  names to :data:`INPUTS`; :func:`check_inputs` refuses a resume whose inputs changed.
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from ..errors import ConfigError

RUN_MARKER = ".taichi_ice_run"      # marks a run directory: --out may overwrite only these
LOCK = ".taichi_ice_lock"           # held (flock) by the process writing the directory
INPUTS = "inputs.json"              # the input files' sizes and checksums
NAME_MAX = 255                      # bytes of one path component (Linux, macOS, Windows)
PATH_MAX = 4096                     # bytes of a whole path (Linux)

# what a run writes in its directory (globs), removed when a new run starts there; not
# inputs/ (the in-memory inputs, written before the run) and nothing else of the user's
OWNED = ("fields.nc", "fields.nc.tmp", "tracks.nc", "tracks.nc.tmp", "particles.nc",
         "summary.json", "run.log", INPUTS, "series_*.nc", "loads_*.nc",
         "records/fields_*.nc*", "records/tracks_*.nc*", "checkpoints/restart_*.nc*",
         *(f"{stem}.{ext}" for ext in ("png", "pdf", "svg")     # every still's format
           for stem in ("thickness_*", "shear", "profile", "series_*", "loads_*",
                        "particles_*", "sea_level_map", "tide_channel_amplitude",
                        "ice_thickness_maps", "ice_concentration_maps", "sheet_*")),
         "movie_*.mp4", "movie_*.gif")


def check_path(path: str | Path, what: str) -> None:
    """Refuse ``path`` (the option or key ``what``) whose components the system cannot
    name: one over :data:`NAME_MAX` bytes, or the whole over :data:`PATH_MAX`."""
    text = os.fsencode(str(path))
    if len(text) > PATH_MAX:
        raise ConfigError(f"{what} {_short(path)}: the path is {len(text)} bytes long; "
                          f"allowed: at most {PATH_MAX}")
    for part in text.split(b"/"):
        if len(part) > NAME_MAX:
            raise ConfigError(f"{what} {_short(path)}: a component of the path is "
                              f"{len(part)} bytes long ({os.fsdecode(part[:24])}...); "
                              f"allowed: at most {NAME_MAX} bytes a name")


def _short(path) -> str:
    text = str(path)
    return text if len(text) <= 80 else text[:40] + "..." + text[-20:]


def check_run_dir(out: str | Path) -> None:
    """Refuse an output directory that holds something other than a taichi_ice run:
    allowed are a new or empty directory, or one with the run marker."""
    check_own_dir(out, RUN_MARKER, "run")


def check_own_dir(out: str | Path, marker: str, what: str) -> None:
    """Refuse an ``--out`` that is not new, not empty and not marked by ``marker``: a
    typo must not overwrite other work (files named like a run's included: only the
    marker says a run wrote them)."""
    out = Path(out)
    check_path(out, "--out")
    try:
        if not out.exists():
            return
        if not out.is_dir():
            raise ConfigError(f"--out {out}: exists and is not a directory")
        if (out / marker).is_file() or not any(p.name != LOCK for p in out.iterdir()):
            return
    except OSError as exc:
        raise ConfigError(f"--out {out}: cannot read it ({exc.strerror or exc}); allowed: "
                          "a directory this user can read and write") from None
    raise ConfigError(f"--out {out}: exists and is not a taichi_ice {what} directory (no "
                      f"{marker}); allowed: a new or empty directory, or an earlier {what}'s")


class DirectoryLock:
    """An advisory lock on a run directory (``flock`` on :data:`LOCK` in it), held by
    the one process that writes there: a second run -- into the same ``--out``, or a
    ``--resume`` of it, an ensemble into the same directory, a ``render`` -- is refused
    with one line naming the holder, before it touches anything.  The system drops the
    lock when its process ends, however it ends (SIGKILL included), so a stale file holds
    nothing.  Taken again by the same process, it counts (:func:`taichi_ice.run` holds it
    while it writes in-memory inputs).  A directory that cannot be made or written
    (read-only, say) is refused the same way: one line, a :class:`ConfigError`."""

    _held: dict = {}                # resolved directory -> [fd, count]

    def __init__(self, out: Path, what: str = "run"):
        self.out = Path(out)
        self.what = what
        self.key = None

    def __enter__(self):
        import datetime as _dt
        import socket
        try:
            import fcntl
        except ImportError:         # (no flock: Windows) -- no lock
            return self
        check_path(self.out, "--out")
        try:
            self.out.mkdir(parents=True, exist_ok=True)
            self.key = str(self.out.resolve())
            if self.key in self._held:
                self._held[self.key][1] += 1
                return self
            fd = os.open(self.out / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            self.key = None
            raise ConfigError(f"{self.out}: cannot write in it ({exc.strerror or exc}); "
                              "allowed: a directory this user can write") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.read(fd, 200).decode(errors="replace").strip() or "another run"
            os.close(fd)
            self.key = None
            raise ConfigError(f"{self.out}: in use by {holder}; allowed: a run directory "
                              "no other run is writing (wait for it to end, or choose "
                              "another --out)") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"the {self.what} of pid {os.getpid()} on {socket.gethostname()}, "
                     f"started {_dt.datetime.now(_dt.timezone.utc):%Y-%m-%dT%H:%M:%SZ}\n"
                     .encode())
        self._held[self.key] = [fd, 1]
        return self

    def __exit__(self, *exc):
        if self.key is None:
            return
        entry = self._held[self.key]
        entry[1] -= 1
        if entry[1] == 0:
            import fcntl
            del self._held[self.key]
            fcntl.flock(entry[0], fcntl.LOCK_UN)
            os.close(entry[0])


def mark(out: Path) -> None:
    """Write the run marker (the directory exists)."""
    from .. import __version__
    (Path(out) / RUN_MARKER).write_text(f"taichi_ice {__version__}\n")


def claim(out: Path) -> None:
    """Make ``out`` a new run's: marked, and without what an earlier run wrote there
    (:data:`OWNED`); anything else in it is left as it is."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    mark(out)
    for pattern in OWNED:
        for old in out.glob(pattern):
            if old.is_file():
                old.unlink()


# --------------------------------------------------------------------------- inputs

def _digest(path: Path) -> dict:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return {"size": path.stat().st_size, "sha256": h.hexdigest()}


def input_files(cfg: dict) -> dict:
    """``section.key`` -> path of every input file the (resolved) case names."""
    from ..schema import FILE_KEYS
    return {f"{s}.{k}": cfg[s][k] for s, k in FILE_KEYS if cfg.get(s, {}).get(k)}


def record_inputs(out: Path, cfg: dict) -> None:
    """Write :data:`INPUTS`: each input file's path, size and SHA-256, for
    :func:`check_inputs` on a resume."""
    rows = {key: {"path": str(path), **_digest(Path(path))}
            for key, path in input_files(cfg).items()}
    tmp = Path(out) / (INPUTS + ".tmp")
    tmp.write_text(json.dumps(rows, indent=1) + "\n", encoding="utf-8")
    os.replace(tmp, Path(out) / INPUTS)


def check_inputs(out: Path, allow: bool = False) -> str | None:
    """Refuse (one line naming the file) a resume of ``out`` whose input files are not
    those the run started with: missing, or of another size or checksum; with ``allow``
    (``--allow-changed-inputs``) return that line instead (None: unchanged).  A run
    directory of an earlier version has no :data:`INPUTS`: nothing to compare."""
    path = Path(out) / INPUTS
    if not path.is_file():
        return None
    how = "--allow-changed-inputs to continue with it anyway"
    try:
        rows = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ConfigError(f"--resume {out}: {INPUTS} is unreadable ({exc}); allowed: the "
                          f"file the run wrote, or {how}") from None
    for key, row in rows.items():
        where = Path(row.get("path", ""))
        try:
            now = _digest(where)
        except OSError as exc:
            why = (f"{key} = {str(where)!r} cannot be read ({exc.strerror or exc})")
        else:
            if now == {"size": row.get("size"), "sha256": row.get("sha256")}:
                continue
            why = (f"{key} = {str(where)!r} changed since the run started ({row.get('size')}"
                   f" bytes, sha256 {str(row.get('sha256'))[:12]}... then; {now['size']} "
                   f"bytes, sha256 {now['sha256'][:12]}... now)")
        if not allow:
            raise ConfigError(f"--resume {out}: {why}; allowed: the file the run started "
                              f"with, or {how}")
        return why
    return None
