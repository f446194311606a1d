"""taichi_ice: sea-ice dynamics with the modified particle-in-cell method
(Wang, Ji & Yue), in Taichi kernels for CPUs and GPUs.

The backend is chosen by the caller, once per process::

    import taichi_ice
    res = taichi_ice.run("cases/ridging.toml", arch="cpu")
    res.fields, res.particles, res.tracks, res.series     # decoded as xr.open_dataset would

Importing the package does not initialise Taichi.
"""
from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["__version__", "init", "run", "resume", "open_run", "load_case"]


def init(arch: str = "cpu", fp: str | None = None, threads: int | None = None) -> dict:
    """Choose the Taichi backend (``cpu``, ``vulkan``, ``cuda``, ``metal``) and float
    precision for this process; see :func:`taichi_ice.backend.init`."""
    from . import backend
    return backend.init(arch, fp, threads)


def load_case(case, overrides=None) -> dict:
    """Read and check a case (path or dict); see :func:`taichi_ice.config.load_case`."""
    from .config import load_case as _load
    return _load(case, overrides)


def run(case, overrides=None, arch: str = "cpu", out=None, fp: str | None = None,
        inputs: dict | None = None):
    """Run a case to its end; returns a :class:`taichi_ice.output.result.RunResult`: ``.fields``,
    ``.particles``, ``.tracks``, ``.series`` (by point name) and ``.summary``, with times
    decoded exactly as ``xr.open_dataset`` decodes the run's files.

    Parameters
    ----------
    case : path of a TOML case file, or a dict of the same tables.
    overrides : ``["section.key=value", ...]`` or ``{"section.key": value}``.
    arch : Taichi backend; initialised here if this process has not chosen one yet.
    out : run directory to write (fields.nc, particles.nc, summary.json, PNGs); the result's
        datasets are its files, opened lazily.  None keeps everything in memory.
    fp : ``"f32"`` or ``"f64"`` (default: f64 on cpu, f32 on GPU backends).
    inputs : in-memory ``xarray.Dataset``s in place of input files, by key:
        ``{"wind.file": ds, "current.file": ds, "ice.file": ds, "ocean.bathymetry": ds}``;
        each is read as the same data in a NetCDF file would be (it is written to
        ``out/inputs/``, where a resumed run finds it again, or to a temporary directory).
    """
    from . import backend
    from .config import load_case as _load
    from .forcing.inputs import materialised
    from .driver.simulation import Simulation
    with materialised(inputs, out) as extra:
        cfg = _load(case, _merged(overrides, extra))
        backend.init(arch, fp)
        return Simulation(cfg, out).run()


def _merged(overrides, extra: dict):
    if not extra:
        return overrides
    if isinstance(overrides, dict):
        return {**overrides, **extra}
    import json
    return list(overrides or []) + [f"{k}={json.dumps(v)}" for k, v in extra.items()]


def resume(run_dir, overrides=None, arch: str = "cpu", fp: str | None = None,
           allow_changed_inputs: bool = False):
    """Continue the run in ``run_dir`` from its newest checkpoint to its ``time.duration``
    (``overrides=["time.duration=..."]`` extends it), as ``taichi-ice run --resume``;
    returns its :class:`taichi_ice.output.result.RunResult`.  ``fp`` defaults to the checkpoint's
    precision.  An input file changed since the run started is refused (a ConfigError)
    unless ``allow_changed_inputs``."""
    from . import backend
    from .output import checkpoint
    from .driver.simulation import Simulation
    found = checkpoint.latest(run_dir)
    backend.init(arch, fp or found[1]["fp"])
    return Simulation.resume(run_dir, overrides, found=found,
                             allow_changed_inputs=allow_changed_inputs).run()


def open_run(run_dir, decode_times: bool = True):
    """The output of a run directory -- finished, going or killed -- as a
    :class:`taichi_ice.output.result.RunResult` (files opened lazily; no Taichi needed)."""
    from .output.result import open_run as _open
    return _open(run_dir, decode_times)
