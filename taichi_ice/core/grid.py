"""The staggered Arakawa C-grid of the momentum equation (Fig. 1 of the paper).

Cell centres ``(i + 1/2) dx, (j + 1/2) dy`` hold ice mass M, concentration N, mean
thickness h, ice thickness h_i, strength P and the viscosities; x-faces ``i dx`` hold U,
the wind and current x-components; y-faces ``j dy`` hold V and the y-components.  Fields
are indexed ``[i, j]`` with i along x.  The basin is closed: the boundary faces are walls,
and a face next to a land cell (``mask == 0``) is a wall too.
"""
from __future__ import annotations

import numpy as np
import taichi as ti

from . import pool

# Taichi's CPU runtime (1.7.4) runs a parallel range of up to 512 iterations on one
# thread whatever its block_dim (measured: per-thread CPU times of a 32-iteration loop),
# so a loop over a few hundred grid lines used one core.  Such loops run over
# lines * LINE_GRAIN iterations instead, one line every LINE_GRAIN-th (the rest do
# nothing): the runtime then hands the lines out to its threads (Grid.spread).
LINE_GRAIN = 512
SERIAL_CELLS = 16384   # grids up to 128 x 128 run their grid loops serially on the CPU
# Memory of the fields below, per cell (a face or corner counted as a cell): 12 at the
# centres, 1 at the corners, 8 at the faces, 12 of line-solver scratch; the 3 masks.
FLOATS_PER_CELL = 33
INTS_PER_CELL = 3


@ti.data_oriented
class Grid(pool.Keyed):
    """C-grid geometry and state.

    Parameters
    ----------
    nx, ny : number of cells in x and y.
    dx, dy : cell size (m).
    """

    def __init__(self, nx: int, ny: int, dx: float, dy: float, lines: str = "auto"):
        self.nx, self.ny = int(nx), int(ny)
        self.dx, self.dy = float(dx), float(dy)
        self.length_x, self.length_y = self.nx * self.dx, self.ny * self.dy
        # A parallel loop costs ~15 us to dispatch on the CPU backend: grid loops of small
        # grids run serially there (compile-time choice; never on GPU backends).
        from .. import backend
        self.gpu = backend.current().get("arch") != "cpu"
        self.serial = not self.gpu and self.nx * self.ny <= SERIAL_CELLS
        self.spread = 1 if self.gpu or self.serial else LINE_GRAIN
        # line sweeps (kernels/momentum.py): "blocks" of x-lines per thread with y-line
        # scratch [column, face] (a CPU thread walks its line's memory), or "coalesced":
        # one thread per line and y-line scratch [face, column], so that neighbouring
        # lines (GPU threads) touch neighbouring memory (solver.lines)
        self.coalesced = (lines == "coalesced") or (lines == "auto" and self.gpu)
        cells, ufaces, vfaces = (nx, ny), (nx + 1, ny), (nx, ny + 1)
        with pool.batch():             # zeroed together (reused fields too)
            self.mask = pool.field(ti.i32, cells)              # 1 water, 0 land
            self.umask = pool.field(ti.i32, ufaces)            # 1 where U is free
            self.vmask = pool.field(ti.i32, vfaces)
            # cell centres
            self.mass = pool.field(float, cells)               # M = rho_i h (kg/m2)
            self.concentration = pool.field(float, cells)      # N (1)
            self.thickness = pool.field(float, cells)          # h = N h_i (m)
            self.ice_thickness = pool.field(float, cells)      # h_i (m)
            self.strength_raw = pool.field(float, cells)       # P2G'd strength resultant (N/m)
            self.pressure = pool.field(float, cells)           # P of Eq. 2 as a resultant (N/m)
            self.zeta = pool.field(float, cells)               # bulk viscosity x h (kg/s)
            self.eta = pool.field(float, cells)                # shear viscosity x h (kg/s)
            self.divergence = pool.field(float, cells)         # eps_11 + eps_22 (1/s)
            self.out_divergence = pool.field(float, cells)     # deformation rates for the
            self.out_shear = pool.field(float, cells)          # output (1/s)
            self.ssh = pool.field(float, cells)                # sea-surface height zeta_s (m)
            self.eta_corner = pool.field(float, (nx + 1, ny + 1))
            # velocity points
            self.u = pool.field(float, ufaces)
            self.v = pool.field(float, vfaces)
            self.u_old = pool.field(float, ufaces)
            self.v_old = pool.field(float, vfaces)
            self.wind_u = pool.field(float, ufaces)
            self.wind_v = pool.field(float, vfaces)
            self.current_u = pool.field(float, ufaces)
            self.current_v = pool.field(float, vfaces)
            # scratch of the batched line solver: x-lines indexed [face i, row j] (rows
            # contiguous), y-lines [column i, face j], or [face j, column i] when coalesced
            self.xa, self.xb, self.xc, self.xd, self.xcp, self.xdp = (
                pool.field(float, (nx + 1, ny)) for _ in range(6))
            yshape = (ny + 1, nx) if self.coalesced else (nx, ny + 1)
            self.ya, self.yb, self.yc, self.yd, self.ycp, self.ydp = (
                pool.field(float, yshape) for _ in range(6))
            # the momentum residual's line sums (kernels/momentum.residual_stage)
            self.res_x, self.res_nx = pool.field(float, ny), pool.field(ti.i32, ny)
            self.res_y, self.res_ny = pool.field(float, nx), pool.field(ti.i32, nx)
            self.res_xu, self.res_yu = pool.field(float, ny), pool.field(float, nx)
            self.residual_out = pool.field(float, 6)
            # metric of a longitude-latitude grid (set_metric): x-lengths are dx * mx at cell
            # rows (mx_c) and y-face rows (mx_v); Coriolis by row.  A plane keeps mx = 1.
            self.metric = False
            self.mx_c, self.f_c = pool.field(float, ny), pool.field(float, ny)
            self.mx_v, self.f_v = pool.field(float, ny + 1), pool.field(float, ny + 1)
            self.lat_min_rad, self.cos_lat0, self.radius = 0.0, 1.0, 1.0
        self.mx_c.fill(1.0)
        self.mx_v.fill(1.0)
        self.set_mask(np.ones((nx, ny), dtype=np.int32))

    def set_metric(self, geo, radius: float) -> None:
        """Make the grid a longitude-latitude grid (``geo``: a
        :class:`taichi_ice.domain.lonlat.LonLatGeography`, which holds the true row lengths ``dxc``,
        ``dxv`` and Coriolis ``fc``, ``fv``): x is longitude scaled to metres along
        ``geo.lat0``, y metres along the meridian from ``geo.lat_min``, so the physical
        x-length of a row is ``dx cos(lat) / cos(lat0)``."""
        self.metric = True
        self.lat_min_rad, self.radius = float(np.radians(geo.lat_min)), float(radius)
        self.cos_lat0 = float(np.cos(np.radians(geo.lat0)))
        self.mx_c.from_numpy(np.asarray(geo.dxc) / self.dx)
        self.mx_v.from_numpy(np.asarray(geo.dxv) / self.dx)
        self.f_c.from_numpy(np.asarray(geo.fc, dtype=float))
        self.f_v.from_numpy(np.asarray(geo.fv, dtype=float))

    def enable_seabed(self, depth: np.ndarray) -> None:
        """Add the fields of the seabed stress (kernels/seabed.py): the cells' water depth
        ``depth`` (m, (nx, ny)) and the faces' stress factors T_b (N/m2).  Only a case with
        ``physics.seabed_stress`` has them."""
        with pool.batch():
            self.depth = pool.field(float, (self.nx, self.ny))
            self.seabed_u = pool.field(float, (self.nx + 1, self.ny))
            self.seabed_v = pool.field(float, (self.nx, self.ny + 1))
        self.depth.from_numpy(np.asarray(depth, dtype=np.float64))

    def set_mask(self, mask: np.ndarray) -> None:
        """Set the land mask (1 water, 0 land; shape (nx, ny)) and derive the face masks."""
        mask = (np.asarray(mask) != 0).astype(np.int32)
        um = np.zeros((self.nx + 1, self.ny), np.int32)
        um[1:-1] = mask[1:] & mask[:-1]
        vm = np.zeros((self.nx, self.ny + 1), np.int32)
        vm[:, 1:-1] = mask[:, 1:] & mask[:, :-1]
        self.mask.from_numpy(mask)
        self.umask.from_numpy(um)
        self.vmask.from_numpy(vm)

    def x_centres(self) -> np.ndarray:
        return (np.arange(self.nx) + 0.5) * self.dx

    def y_centres(self) -> np.ndarray:
        return (np.arange(self.ny) + 0.5) * self.dy

    def cell_velocity(self) -> tuple[np.ndarray, np.ndarray]:
        """U and V averaged to cell centres, shape (nx, ny) each."""
        u, v = self.u.to_numpy(), self.v.to_numpy()
        return 0.5 * (u[1:] + u[:-1]), 0.5 * (v[:, 1:] + v[:, :-1])
