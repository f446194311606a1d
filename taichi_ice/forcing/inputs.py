"""In-memory inputs: ``xarray.Dataset``s in place of the NetCDF files a case names.

:func:`taichi_ice.run` takes ``inputs={"wind.file": ds, ...}``; each dataset is written to a
NetCDF file -- ``out/inputs/<key>.nc`` with a run directory, so that ``--resume`` finds it
again, or a temporary directory removed after the run -- and the key set to its path.  The
readers then treat it exactly as the same data in a file: the same checks, the same
interpolation, the same one-line errors.
"""
from __future__ import annotations

import contextlib
import tempfile
from pathlib import Path

# the case keys that name NetCDF files (the others are CSV)
NETCDF_KEYS = ("wind.file", "current.file", "ice.file", "ocean.bathymetry")


@contextlib.contextmanager
def materialised(inputs: dict | None, out):
    """Write ``inputs`` (key -> Dataset) to files; yields {key: path}."""
    import xarray as xr

    from ..config import ConfigError
    inputs = dict(inputs or {})
    if not inputs:
        yield {}
        return
    for key, ds in inputs.items():
        if key not in NETCDF_KEYS:
            raise ConfigError(f"inputs: key {key!r}; allowed: " + ", ".join(NETCDF_KEYS))
        if not isinstance(ds, xr.Dataset):
            raise ConfigError(f"inputs: {key!r} is a {type(ds).__name__}; allowed: an "
                              "xarray.Dataset")
    holder = None
    lock = contextlib.nullcontext()
    if out is not None:
        from .._version import __version__
        from ..driver.simulation import RUN_MARKER, DirectoryLock, check_run_dir
        check_run_dir(out)                    # nothing written into a directory refused
        lock = DirectoryLock(out)
        lock.__enter__()                      # (held on by the run itself)
        (Path(out) / RUN_MARKER).write_text(f"taichi_ice {__version__}\n")
        folder = Path(out) / "inputs"
    else:
        holder = tempfile.TemporaryDirectory(prefix="taichi_ice_inputs_")
        folder = Path(holder.name)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        paths = {}
        for key, ds in inputs.items():
            path = folder / f"{key.replace('.', '_')}.nc"
            _write(path, ds)
            paths[key] = str(path.resolve())
        yield paths
    finally:
        lock.__exit__(None, None, None)
        if holder is not None:
            holder.cleanup()


def _write(path: Path, ds) -> None:
    """``ds`` as its own NetCDF4 file (through a temporary name), as ``ds.to_netcdf``
    would write it for a user."""
    import os
    tmp = path.with_name(path.name + ".tmp")
    try:
        ds.to_netcdf(tmp, format="NETCDF4")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
