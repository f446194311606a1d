"""Particle pictures by area (superseded for the run's pictures by :mod:`taichi_ice.viz.sph`, whose
Gaussian kernels leave no stripes in compressed ice; kept for its area-exact raster).

A :class:`Splatter` owns a ``width x height`` pixel raster over the domain
``[0, length_x] x [0, length_y]`` (metres).  :meth:`Splatter.add` uploads particles in
chunks of at most ``chunk`` (one reused Taichi field of ``6 x chunk`` floats plus a numpy
staging buffer of the same size, so 1e8 particles cost no more device memory than 4e6)
and a Taichi kernel adds into three pixel sums with atomics:

* ``A = sum a_k``, the particle area ``a_k = mass_k / density_k`` (M is the areal mass
  density of Eq. 17, so ``a_k`` is the piece of the domain the particle stands for);
* ``sum a_k N_k h_k`` (mean thickness) and ``sum a_k N_k`` (concentration).

Footprint: a particle is a square of side ``sqrt(a_k)``.  Where that is at most one pixel
(many particles per pixel: the usual case at scale) its whole area goes to the single pixel
holding it (nearest, one atomic).  Where it is larger (few particles, big image) its area
is spread over the pixels the square overlaps, weighted by the overlap (the square is
clipped to the domain and renormalised), so a lattice of particles fills its patch without
holes and the area sum stays exact.  The summed footprints are about the covered pixel
count, so the work stays bounded; the side cap ``MAX_FOOTPRINT`` = 32 px only guards
against absurd areas (at 8 px a 1000 px picture of a 100 x 100 lattice had holes).
Squares assume isotropic spacing: particles squeezed along one axis (a ridge) leave thin
partly covered stripes while they are sparser than pixels; a smaller picture avoids them.
Particles outside the domain, with a non-finite position, or with ``mass <= 0`` or
``density <= 0`` are left out.

:meth:`Splatter.rgb` then normalises per pixel (area-weighted mean value; coverage
``A / pixel area`` clipped to 1), looks the value up in a 256-entry viridis table, blends
with open-water grey by ``1 - coverage``, paints land cells of an optional model land mask
``(nx, ny)`` (1 = land) and returns ``(height, width, 3)`` uint8 with row 0 the north
(max y) edge.  Works with Taichi's default float f32 or f64 (whatever ``ti.init`` chose).
"""
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.image as mpimg  # noqa: E402
import numpy as np  # noqa: E402
import taichi as ti  # noqa: E402
from taichi.lang import impl, util  # noqa: E402

FIELDS = ("x", "y", "mass", "density", "ice_thickness", "concentration")
QUANTITIES = {"thickness": (0, "mean ice thickness N h_i (m)"),
              "concentration": (1, "ice concentration N")}
from .style import LAND, WATER  # noqa: E402  (one palette)
MAX_FOOTPRINT = 32.0                # px, the largest footprint side of one particle
CHUNK = 1 << 22


def image_size(length_x: float, length_y: float, long_side: int = 1000) -> tuple[int, int]:
    """(width, height) in pixels: ``long_side`` on the longer axis, the domain's aspect."""
    if length_x >= length_y:
        return int(long_side), max(1, int(round(long_side * length_y / length_x)))
    return max(1, int(round(long_side * length_x / length_y))), int(long_side)


@ti.data_oriented
class Splatter:
    """Pixel raster of one domain; ``add`` particles (repeatedly), then ``rgb``."""

    def __init__(self, length_x: float, length_y: float, width: int | None = None,
                 height: int | None = None, long_side: int = 1000, land_mask=None,
                 chunk: int = CHUNK):
        if width is None or height is None:
            width, height = image_size(length_x, length_y, long_side)
        self.length_x, self.length_y = float(length_x), float(length_y)
        self.width, self.height, self.chunk = int(width), int(height), int(chunk)
        self.px, self.py = self.length_x / self.width, self.length_y / self.height
        self.dtype = util.to_numpy_type(impl.get_runtime().default_fp)
        self.acc = ti.field(float, (self.width, self.height, 3))   # A, sum aNh, sum aN
        self.rgb_f = ti.field(float, (self.height, self.width, 3))
        self.lut = ti.field(float, (258, 3))                        # viridis, water, land
        self.vmax = ti.field(float, ())
        table = matplotlib.colormaps["viridis"](np.linspace(0.0, 1.0, 256))[:, :3]
        self.lut.from_numpy(np.vstack([table, WATER, LAND]).astype(self.dtype))
        self._buf = self._stage = None
        land = np.zeros((1, 1)) if land_mask is None else np.asarray(land_mask)
        if land.ndim != 2:
            raise ValueError(f"land_mask: shape {land.shape}; expected (nx, ny)")
        self.has_land = int(land_mask is not None)
        self.land = ti.field(ti.i32, land.shape)
        self.land.from_numpy((land > 0.5).astype(np.int32))
        self.clear()

    def clear(self) -> None:
        self.acc.fill(0)

    def add(self, x, y, mass, density, ice_thickness, concentration) -> None:
        """Accumulate particles (1-d numpy arrays of one length, any float dtype)."""
        cols = [np.asarray(a).reshape(-1) for a in (x, y, mass, density, ice_thickness,
                                                    concentration)]
        n = cols[0].size
        if any(c.size != n for c in cols):
            raise ValueError("particle arrays differ in length: "
                             + ", ".join(f"{k} {c.size}" for k, c in zip(FIELDS, cols)))
        if n == 0:
            return
        if self._buf is None or self._buf.shape[1] < min(n, self.chunk):
            size = min(n, self.chunk)       # grows at most to ``chunk``, then reused
            self._buf = ti.field(float, (6, size))
            self._stage = np.zeros((6, size), self.dtype)
        size = self._buf.shape[1]
        for s in range(0, n, size):
            m = min(size, n - s)
            for c, col in enumerate(cols):
                self._stage[c, :m] = col[s:s + m]
            self._buf.from_numpy(self._stage)
            self._accumulate(self._buf, m)

    @ti.kernel
    def _accumulate(self, buf: ti.template(), m: ti.i32):    # buf: a template, it may grow
        W, H, px, py = self.width, self.height, self.px, self.py
        for k in range(m):
            x, y, mass, dens = buf[0, k], buf[1, k], buf[2, k], buf[3, k]
            if (x >= 0 and x <= self.length_x and y >= 0 and y <= self.length_y
                    and mass > 0 and dens > 0):
                a = mass / dens
                vh, vc = a * buf[5, k] * buf[4, k], a * buf[5, k]
                side = ti.sqrt(a)
                wx, wy = ti.min(side / px, MAX_FOOTPRINT), ti.min(side / py, MAX_FOOTPRINT)
                cx, cy = x / px, y / py
                if wx <= 1 and wy <= 1:                       # nearest pixel
                    i, j = ti.min(ti.cast(cx, ti.i32), W - 1), ti.min(ti.cast(cy, ti.i32), H - 1)
                    self.acc[i, j, 0] += a
                    self.acc[i, j, 1] += vh
                    self.acc[i, j, 2] += vc
                else:                                         # overlap-weighted square
                    x0, x1 = ti.max(cx - 0.5 * wx, 0.0), ti.min(cx + 0.5 * wx, W * 1.0)
                    y0, y1 = ti.max(cy - 0.5 * wy, 0.0), ti.min(cy + 0.5 * wy, H * 1.0)
                    tot = (x1 - x0) * (y1 - y0)
                    if tot > 0:
                        i0, j0 = ti.cast(ti.floor(x0), ti.i32), ti.cast(ti.floor(y0), ti.i32)
                        i1 = ti.min(ti.cast(ti.ceil(x1), ti.i32), W)
                        j1 = ti.min(ti.cast(ti.ceil(y1), ti.i32), H)
                        for i in range(i0, i1):
                            ox = ti.min(x1, i + 1.0) - ti.max(x0, i * 1.0)
                            for j in range(j0, j1):
                                oy = ti.min(y1, j + 1.0) - ti.max(y0, j * 1.0)
                                f = ox * oy / tot
                                if f > 0:
                                    self.acc[i, j, 0] += f * a
                                    self.acc[i, j, 1] += f * vh
                                    self.acc[i, j, 2] += f * vc

    @ti.kernel
    def _max_mean(self, q: ti.i32):
        self.vmax[None] = 0.0
        for i, j in ti.ndrange(self.width, self.height):
            if self.acc[i, j, 0] > 0:
                ti.atomic_max(self.vmax[None], self.acc[i, j, q + 1] / self.acc[i, j, 0])

    @ti.kernel
    def _colour(self, q: ti.i32, vmin: float, vmax: float):
        H, pa = self.height, self.px * self.py
        cell_x = self.length_x / self.land.shape[0]
        cell_y = self.length_y / self.land.shape[1]
        for i, j in ti.ndrange(self.width, H):
            a = self.acc[i, j, 0]
            cov = ti.min(a / pa, 1.0)
            row = 256
            if a > 0:
                t = ti.min(ti.max((self.acc[i, j, q + 1] / a - vmin) / (vmax - vmin), 0.0), 1.0)
                row = ti.min(ti.cast(t * 256, ti.i32), 255)
            else:
                cov = 0.0
            if self.has_land:
                ci = ti.min(ti.cast((i + 0.5) * self.px / cell_x, ti.i32), self.land.shape[0] - 1)
                cj = ti.min(ti.cast((j + 0.5) * self.py / cell_y, ti.i32), self.land.shape[1] - 1)
                if self.land[ci, cj] == 1:
                    row, cov = 257, 1.0
            for c in ti.static(range(3)):
                self.rgb_f[H - 1 - j, i, c] = cov * self.lut[row, c] + (1 - cov) * self.lut[256, c]

    def area(self) -> np.ndarray:
        """Summed particle area per pixel (m2), ``(width, height)``, index [i, j] from the
        south-west corner."""
        return self.acc.to_numpy()[:, :, 0]

    def rgb(self, quantity: str = "thickness", vmin: float | None = None,
            vmax: float | None = None) -> tuple[np.ndarray, float, float]:
        """``(height, width, 3)`` uint8 picture (row 0 north) and the colour range used.
        Default range: [0, 1] for concentration, [0, largest pixel mean] for thickness."""
        if quantity not in QUANTITIES:
            raise ValueError(f"quantity '{quantity}'; allowed: {', '.join(QUANTITIES)}")
        q = QUANTITIES[quantity][0]
        vmin = 0.0 if vmin is None else float(vmin)
        if vmax is None:
            if quantity == "concentration":
                vmax = 1.0
            else:
                self._max_mean(q)
                vmax = float(self.vmax[None])
        vmax = max(float(vmax), vmin + 1e-6)
        self._colour(q, vmin, vmax)
        rgb = np.rint(self.rgb_f.to_numpy() * 255.0)
        return np.clip(rgb, 0, 255).astype(np.uint8), vmin, vmax


_cache: dict = {}


def splatter(length_x: float, length_y: float, width: int | None = None,
             height: int | None = None, long_side: int = 1000, land_mask=None) -> Splatter:
    """A cleared :class:`Splatter`, reused across calls with the same geometry (its fields
    and compiled kernels) as long as Taichi was not reset in between."""
    rt = impl.get_runtime()
    if _cache.get("runtime") is not rt:
        _cache.clear()
        _cache["runtime"] = rt
    land = None if land_mask is None else (np.asarray(land_mask) > 0.5)
    key = (float(length_x), float(length_y), width, height, long_side,
           None if land is None else (land.shape, land.tobytes()))
    if key not in _cache:
        _cache[key] = Splatter(length_x, length_y, width, height, long_side, land)
    sp = _cache[key]
    sp.clear()
    return sp


def save_png(rgb: np.ndarray, path, vmin: float, vmax: float, label: str) -> Path:
    """The picture at exactly its pixel size (Agg); value range in the PNG text chunks."""
    mpimg.imsave(path, rgb, format="png", metadata={
        "Description": f"{label}; viridis from {vmin:g} to {vmax:g}; grey: open water",
        "Software": "taichi_ice.viz.splat"})
    return Path(path)


def save_figure(rgb: np.ndarray, path, length_x: float, length_y: float, vmin: float,
                vmax: float, label: str, title: str = "") -> Path:
    """The coloured picture (imshow of an RGB array: cheap) on axes in km with a colour
    bar; all the per-particle work stayed in :meth:`Splatter.rgb`."""
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.4, 5.4), dpi=100)
    ax.imshow(rgb, extent=(0, length_x / 1000, 0, length_y / 1000), origin="upper",
              interpolation="antialiased")
    sm = matplotlib.cm.ScalarMappable(matplotlib.colors.Normalize(vmin, vmax), "viridis")
    fig.colorbar(sm, ax=ax, label=label + "; grey: open water")
    ax.set_xlabel("x (km)")
    ax.set_ylabel("y (km)")
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)
