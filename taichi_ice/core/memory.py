"""The memory a case needs, estimated from the case before anything is allocated.

A grid or a particle count too large for the machine otherwise fails deep inside Taichi
(a 13.5 GB allocation, with a traceback) or NumPy (``_ArrayMemoryError``) after the run
directory was made.  :func:`estimate` counts the bytes of the fields the model declares
-- per particle (:mod:`.particles`), per cell (:mod:`.grid`, the momentum solver's
scratch, the tide model's, the seabed's and the Eulerian fluxes) -- and of the NumPy
arrays the seeding and the output make on the host; :func:`check` refuses a case whose
estimate exceeds the memory available, in one line.  The particle count is an upper
bound (every cell seeded; land and open water seed none).  ``tests/driver/
test_faults36b.py`` checks the count of the fields against a built model's.
"""
from __future__ import annotations

from pathlib import Path

from ..config import grid_shape
from ..errors import ConfigError
from . import grid as _grid
from . import particles as _particles

BINS_PER_CELL = 4           # the SPH cell lists: 2 x 2 bins a cell (Model: split = 2)
BYTES_PER_BIN = 8           # cell_count and cell_start (int32 each)
# The host's NumPy arrays (float64 whatever fp): the seeding's positions, cell indices,
# h_i, N, densities and areas and the copies Particles.put makes, then the end's
# particles.nc (9 variables); per cell the masks, h and N of the seeding and an output
# snapshot.  Measured: building the ridging case with 1.28 M particles (f64, cpu) peaked
# 361 MB above the process before it, 180 MB of them the fields: 141 bytes a particle.
HOST_BYTES_PER_PARTICLE = 144
HOST_BYTES_PER_CELL = 128


def solver_floats_per_cell(cfg: dict) -> int:
    """Floats per cell of the momentum solver's own fields (:mod:`.solvers`)."""
    method = cfg["solver"]["method"]
    if cfg["physics"]["dynamics"] == "prescribed" or not cfg["ice"]["enabled"]:
        return 0
    if method == "jfnk":            # Krylov basis v (m + 1) and z (m) of u and v, 6 + 6
        return 4 * cfg["solver"]["jfnk_krylov"] + 2 + 12
    if method in ("mevp", "aevp"):  # s11, s22, s12 (corners), alpha
        return 4
    return 0                        # picard: the grid's own


def estimate(cfg: dict, fp: str) -> dict:
    """The memory of a checked case in float precision ``fp``: ``particles`` (at most),
    ``cells``, ``device`` (the Taichi fields, bytes) and ``host`` (NumPy, bytes)."""
    nx, ny = grid_shape(cfg)
    cells = nx * ny
    size = 4 if fp == "f32" else 8
    floats = _grid.FLOATS_PER_CELL + solver_floats_per_cell(cfg)
    ints = _grid.INTS_PER_CELL
    if cfg["tide"]["enabled"]:      # ocean/tide.py: depths, levels, velocities, scratch
        floats += 24
        ints += 1
    if cfg["physics"]["seabed_stress"]:
        floats += 3                 # depth and the faces' stress factors
    eulerian = cfg["physics"]["transport"] == "eulerian"
    if eulerian and cfg["ice"]["enabled"]:
        floats += 2                 # the face fluxes
    particles = 0
    if cfg["ice"]["enabled"] and not eulerian:
        particles = cells * cfg["particles"]["per_cell"] ** 2
    device = cells * (floats * size + ints * 4
                      + (BINS_PER_CELL * BYTES_PER_BIN if particles else 0))
    device += particles * _particles.bytes_per_particle(fp)
    host = particles * HOST_BYTES_PER_PARTICLE + cells * HOST_BYTES_PER_CELL
    return {"particles": particles, "cells": cells, "device": device, "host": host}


def available_bytes() -> int | None:
    """The memory available to a new process (``MemAvailable`` of /proc/meminfo), or
    None where the system does not say."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def _gb(n: float) -> str:
    return f"{n / 1e9:.3g} GB"


def check(cfg: dict, arch: str, fp: str, src: str = "case") -> None:
    """Refuse a case whose estimate exceeds the memory available (on the CPU backend the
    fields are in that memory too; a GPU's own memory Taichi checks itself)."""
    avail = available_bytes()
    if avail is None:
        return
    est = estimate(cfg, fp)
    need = est["host"] + (est["device"] if arch == "cpu" else 0)
    if need > avail:
        raise ConfigError(
            f"{src}: the case needs about {_gb(need)} of memory ({est['cells']} cells, up "
            f"to {est['particles']} particles, {fp}) and {_gb(avail)} is available; "
            "allowed: a coarser grid.dx, grid.dy, fewer particles.per_cell or a smaller "
            "domain (or --force to try anyway)")
