"""taichi_ice: sea-ice dynamics with the modified particle-in-cell method
(Wang, Ji & Yue), in Taichi kernels for CPUs and GPUs.

The backend is chosen by the caller, once per process::

    import taichi_ice
    res = taichi_ice.run("cases/ridging.toml", arch="cpu")
    res.fields, res.particles, res.tracks, res.series     # decoded as xr.open_dataset would

Importing the package does not initialise Taichi.
"""
from __future__ import annotations

from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Sequence, Union

from ._version import __version__

if TYPE_CHECKING:
    import xarray

    from .output.result import RunResult

__all__ = ["__version__", "init", "run", "resume", "open_run", "load_case"]

CaseLike = Union[str, "PathLike[str]", Mapping[str, Any]]
"""A case: a TOML file's path, a shipped case's name (``"ridging"``), or a dict of tables."""
Overrides = Union[Sequence[str], Mapping[str, Any], None]
"""``["section.key=value", ...]`` (values as TOML) or ``{"section.key": value}``."""


def init(arch: str = "cpu", fp: str | None = None,
         threads: int | None = None) -> dict[str, Any]:
    """Choose the Taichi backend (``cpu``, ``vulkan``, ``cuda``, ``metal``) and float
    precision for this process; see :func:`taichi_ice.backend.init`."""
    from . import backend
    return backend.init(arch, fp, threads)


def load_case(case: CaseLike, overrides: Overrides = None) -> dict[str, Any]:
    """Read and check a case (path, shipped name or dict); see
    :func:`taichi_ice.config.load_case`."""
    from .config import load_case as _load
    return _load(_case_arg(case), _overrides_arg(overrides))


def run(case: CaseLike, overrides: Overrides = None, arch: str = "cpu",
        out: str | PathLike[str] | None = None, fp: str | None = None,
        inputs: Mapping[str, xarray.Dataset] | None = None, threads: int | None = None,
        progress: bool = False) -> RunResult:
    """Run a case to its end; returns a :class:`taichi_ice.output.result.RunResult`: ``.fields``,
    ``.particles``, ``.tracks``, ``.series`` (by point name) and ``.summary``, with times
    decoded exactly as ``xr.open_dataset`` decodes the run's files.

    Parameters
    ----------
    case : path of a TOML case file, the name of a shipped case (``taichi-ice cases``
        lists them), or a dict of the same tables.
    overrides : ``["section.key=value", ...]`` or ``{"section.key": value}``.
    arch : Taichi backend; initialised here if this process has not chosen one yet.
    out : run directory to write (fields.nc, particles.nc, summary.json, PNGs); the result's
        datasets are its files, opened lazily.  None keeps everything in memory.
    fp : ``"f32"`` or ``"f64"`` (default: f64 on cpu, f32 on GPU backends).
    inputs : in-memory ``xarray.Dataset``s in place of input files, by key:
        ``{"wind.file": ds, "current.file": ds, "ice.file": ds, "ocean.bathymetry": ds}``;
        each is read as the same data in a NetCDF file would be (it is written to
        ``out/inputs/``, where a resumed run finds it again, or to a temporary directory).
    threads : CPU threads of the cpu backend, set when this call initialises it; a
        backend already running with another count is refused
        (:class:`taichi_ice.backend.BackendError`, one line).
    progress : a progress bar of the steps (``tqdm.auto``: a widget in a notebook, text in
        a terminal).
    """
    from .config import load_case as _load
    from .driver.simulation import Simulation
    from .forcing.inputs import materialised
    with materialised(dict(inputs) if inputs else None, out) as extra:
        cfg = _load(_case_arg(case), _merged(_overrides_arg(overrides), extra))
        _init(arch, fp, threads)
        return Simulation(cfg, None if out is None else Path(out), progress=progress).run()


def _init(arch: str, fp: str | None, threads: int | None) -> None:
    """:func:`taichi_ice.backend.init`, with ``threads`` checked against a backend this
    process already runs."""
    from . import backend
    if threads is not None and (not isinstance(threads, int) or threads < 1):
        raise backend.BackendError(f"threads={threads!r}; allowed: an integer >= 1")
    state = backend.current()
    if threads is not None and state and state.get("threads") != threads:
        have = state.get("threads") or "all the cores'"
        raise backend.BackendError(
            f"threads={threads}: Taichi already runs with {have} CPU threads in this process "
            f"(set by the first init or run); allowed: threads=None or {have}")
    backend.init(arch, fp, threads)


def _case_arg(case: CaseLike) -> Any:
    return dict(case) if isinstance(case, Mapping) else case


def _overrides_arg(overrides: Overrides) -> list[str] | dict[str, Any] | None:
    if overrides is None or isinstance(overrides, (list, dict)):
        return overrides
    if isinstance(overrides, Mapping):
        return dict(overrides)
    return list(overrides)


def _merged(overrides: list[str] | dict[str, Any] | None,
            extra: dict[str, Any]) -> list[str] | dict[str, Any] | None:
    if not extra:
        return overrides
    if isinstance(overrides, dict):
        return {**overrides, **extra}
    import json
    return list(overrides or []) + [f"{k}={json.dumps(v)}" for k, v in extra.items()]


def resume(run_dir: str | PathLike[str], overrides: Sequence[str] | None = None,
           arch: str = "cpu", fp: str | None = None, threads: int | None = None,
           progress: bool = False, allow_changed_inputs: bool = False) -> RunResult:
    """Continue the run in ``run_dir`` from its newest checkpoint to its ``time.duration``
    (``overrides=["time.duration=..."]`` extends it), as ``taichi-ice run --resume``;
    returns its :class:`taichi_ice.output.result.RunResult`.  ``fp`` defaults to the checkpoint's
    precision; ``threads`` and ``progress`` as for :func:`run`.  An input file changed
    since the run started is refused (a ConfigError) unless ``allow_changed_inputs``."""
    from .driver.simulation import Simulation
    from .output import checkpoint
    found = checkpoint.latest(Path(run_dir))
    _init(arch, fp or found[1]["fp"], threads)
    return Simulation.resume(Path(run_dir), list(overrides) if overrides else None,
                             progress=progress, found=found,
                             allow_changed_inputs=allow_changed_inputs).run()


def open_run(run_dir: str | PathLike[str], decode_times: bool = True) -> RunResult:
    """The output of a run directory -- finished, going or killed -- as a
    :class:`taichi_ice.output.result.RunResult` (files opened lazily; no Taichi needed)."""
    from .output.result import open_run as _open
    return _open(run_dir, decode_times)
