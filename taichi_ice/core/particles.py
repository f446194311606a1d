"""Lagrangian ice particles (struct of arrays) and their initial seeding.

Each particle carries position, velocity, constant mass, ice thickness h_i, concentration
N, smoothing length (initial l0 and current l) and its SPH areal mass density M (Eq. 17);
``m / M`` is the area it stands for.  ``cell``, ``slot`` and ``order`` are the counting-sort
cell list used by the SPH sum and the coloured P2G; ``ident`` is the particle's number at
seeding, which survives the reordering of the arrays into bin order (``Model.reorder``).

Memory: 15 floats (11 of state, 3 bin-ordered copies, 1 scratch) and 4 int32 per
particle: 76 bytes in f32, 136 in f64 (:func:`bytes_per_particle`), plus 8 bytes per bin.
"""
from __future__ import annotations

import math

import numpy as np
import taichi as ti

from . import pool

FLOATS_PER_PARTICLE = 15
INTS_PER_PARTICLE = 4


def bytes_per_particle(fp: str) -> int:
    """Device memory per particle for float precision ``fp`` ('f32' or 'f64')."""
    return FLOATS_PER_PARTICLE * (4 if fp == "f32" else 8) + 4 * INTS_PER_PARTICLE


@ti.data_oriented
class Particles(pool.Keyed):
    """Particle state for ``n`` particles; cell lists on ``bins = (nbx, nby)`` bins of
    ``bin_size = (dx, dy)`` metres."""

    def __init__(self, n: int, bins: tuple[int, int], bin_size: tuple[float, float],
                 deterministic: bool = False):
        self.n = int(n)
        self.deterministic = bool(deterministic)   # bins sorted by index (sph.bin_stage)
        self.midpoint = False                      # drift rule (transfer.drift_stage)
        from .. import backend
        from .grid import SERIAL_CELLS
        # like the grid's small loops: few particles are cheaper serially on the CPU
        self.serial = backend.current().get("arch") == "cpu" and self.n <= SERIAL_CELLS // 4
        self.nbx, self.nby = int(bins[0]), int(bins[1])
        self.bin_dx, self.bin_dy = float(bin_size[0]), float(bin_size[1])
        nbins = self.nbx * self.nby
        with pool.batch():             # zeroed together (reused fields too)
            shape = (self.n,)
            self.x, self.y, self.u, self.v = (pool.field(float, shape) for _ in range(4))
            self.mass = pool.field(float, shape)                  # kg
            self.ice_thickness = pool.field(float, shape)         # h_i (m)
            self.concentration = pool.field(float, shape)         # N (1)
            self.smoothing_length = pool.field(float, shape)      # l (m), Eq. 18
            self.smoothing_length0 = pool.field(float, shape)     # l0 (m)
            self.density = pool.field(float, shape)               # M (kg/m2), Eq. 17
            self.density0 = pool.field(float, shape)              # M at t = 0
            self.cell = pool.field(ti.i32, shape)
            self.slot = pool.field(ti.i32, shape)
            self.order = pool.field(ti.i32, shape)
            self.ident = pool.field(ti.i32, shape)
            self.sorted_x, self.sorted_y, self.sorted_mass = (
                pool.field(float, shape) for _ in range(3))
            self.scratch = pool.field(float, shape)               # reorder buffer
            self.cell_count = pool.field(ti.i32, nbins)
            self.cell_start = pool.field(ti.i32, nbins + 1)
            # two-level prefix sum over the bins: chunks of ~sqrt(nbins) bins
            self.chunk = max(1, int(math.ceil(math.sqrt(nbins))))
            self.nchunks = (nbins + self.chunk - 1) // self.chunk
            self.chunk_total = pool.field(ti.i32, self.nchunks + 1)
        self.ident.from_numpy(np.arange(self.n, dtype=np.int32))

    def put(self, **values) -> None:
        """Set particle fields from arrays or scalars, cast to the fields' precision."""
        for name, value in values.items():
            field = getattr(self, name)
            dtype = np.float64 if field.dtype == ti.f64 else np.float32
            field.from_numpy(np.broadcast_to(np.asarray(value, dtype=dtype), (self.n,)).copy())

    NAMES = ("x", "y", "u", "v", "mass", "ice_thickness", "concentration",
             "smoothing_length", "density")

    def to_numpy(self, names=NAMES) -> dict[str, np.ndarray]:
        """Particle fields in seeding order (``ident``), whatever the memory order."""
        ident = self.ident.to_numpy()
        out = {}
        for k in names:
            a = getattr(self, k).to_numpy()
            b = np.empty_like(a)
            b[ident] = a
            out[k] = b
        return out


def lattice(nx: int, ny: int, dx: float, dy: float, per_cell: int,
            mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Positions of ``per_cell x per_cell`` particles in each water cell, on a regular
    lattice (spacing dx/per_cell, dy/per_cell) offset half a spacing from the cell edges."""
    n = per_cell
    offs = (np.arange(n) + 0.5) / n
    ci, cj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    if mask is not None:
        keep = np.asarray(mask) != 0
        ci, cj = ci[keep], cj[keep]
    ci, cj = ci.ravel(), cj.ravel()
    ox, oy = np.meshgrid(offs, offs, indexing="ij")
    x = ((ci[:, None] + ox.ravel()[None, :]) * dx).ravel()
    y = ((cj[:, None] + oy.ravel()[None, :]) * dy).ravel()
    return x, y
