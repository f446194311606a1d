"""SPH pictures of particle fields: each particle spread with its own Gaussian kernel.

The model knows its ice only through the SPH interpolant of Eq. (6)-(7),
``f(r) = sum_k a_k f_k W(r - r_k, l_k)`` with ``a_k = m_k / M_k`` the area particle k
stands for and ``W(r, l) = exp(-|r|^2 / l^2) / (pi l^2)``.  A picture drawn any other way
(a disc or a square per particle) shows the sampling, not the ice: particles compressed
along x and spread along y in a ridge leave stripes of background between their rows,
though the SPH density there is continuous.  So each pixel centre r gets

* the coverage ``C(r) = sum_k a_k W(r - r_k, l_k)`` -- 1 inside a sheet of ice whatever
  the particles' arrangement (as long as l is about the particle spacing, which Eq. (18)
  keeps), 1/2 on the sheet's edge, 0 in open water; the edge is ``0.5 erfc(d / l)`` at a
  distance d from it, so its width is set by the smoothing length, not the pixel grid;
* with the particles' mirror images across the domain's walls added, as in the model's
  density sum (Eq. 17 near a wall), so ice against a wall is covered up to it;
* and for each field f the normalised (Shepard) interpolant
  ``sum_k a_k f_k W / sum_k a_k W``, so that a uniform sheet renders exactly uniform.

The picture blends the field's colour with open water by ``min(C / FULL_COVER, 1)``:
on a lattice compressed 3:1 with l down to l0 / sqrt(3) the sum ripples by 7 % between
the particle rows, which a blend by C itself would show as faint stripes of open water.  Where a
kernel is narrower than a pixel it would be sampled between pixel centres: the kernel is
widened to ``l_eff^2 = l^2 + (px^2 + py^2) / 12`` (its convolution with the pixel box, to
second order), which keeps ``sum over pixels of a W = a`` at any resolution.  Kernels are
cut at ``CUTOFF`` l_eff (exp(-9): 1.2e-4 of the peak).  The work is about
``(2 CUTOFF l / px)^2`` pixels a particle; with l near the particle spacing, as Eq. (18)
keeps it, that is ~40 times the covered pixels whatever the particle count.

:class:`SPHRaster` does the sums in a Taichi kernel on whatever backend the caller
initialised (cpu, cuda, vulkan, metal), in chunks of particles so that 1e8 particles cost
no more device memory than ``chunk``; :func:`sph_sums_numpy` is the same sum in numpy (no
Taichi), for small runs and as the tests' reference.  Arrays are ``(height, width)``
with row 0 the north (max y) edge, as an image.
"""

import math

import numpy as np

CUTOFF = 3.0            # kernel radius in smoothing lengths (as the model's SPH sums)
MAX_RADIUS = 2048       # px: the largest kernel radius drawn (guards absurd lengths only:
                        # a cap below 3 l would cut the kernels and leave stripes)
CHUNK = 1 << 21
FULL_COVER = 0.9        # coverage drawn as fully ice-covered


def effective_length(l, px: float, py: float):
    """The kernel width drawn: the smoothing length widened by the pixel box (see the
    module notes)."""
    return np.sqrt(np.asarray(l, float) ** 2 + (px * px + py * py) / 12.0)


def _valid(x, y, area, l, length_x, length_y):
    return (np.isfinite(x) & np.isfinite(y) & np.isfinite(area) & np.isfinite(l)
            & (area > 0) & (l > 0) & (x >= 0) & (x <= length_x) & (y >= 0)
            & (y <= length_y))


def sph_sums_numpy(x, y, area, l, fields: dict, length_x: float, length_y: float,
                   width: int, height: int, walls: bool = True) -> dict:
    """``{"coverage": C, name: Shepard mean of each field}``, each ``(height, width)``
    (row 0 north; NaN where C is 0), summed in numpy: a loop over the stencil's pixel
    offsets, vectorised over the particles.  For small runs and the tests."""
    x, y, area, l = (np.asarray(a, float).reshape(-1) for a in (x, y, area, l))
    vals = {k: np.asarray(v, float).reshape(-1) for k, v in fields.items()}
    ok = _valid(x, y, area, l, length_x, length_y)
    for v in vals.values():
        ok &= np.isfinite(v)
    x, y, area, l = x[ok], y[ok], area[ok], l[ok]
    vals = {k: v[ok] for k, v in vals.items()}
    px, py = length_x / width, length_y / height
    le = effective_length(l, px, py)
    rx = np.minimum(np.ceil(CUTOFF * le / px), MAX_RADIUS).astype(np.int64)
    ry = np.minimum(np.ceil(CUTOFF * le / py), MAX_RADIUS).astype(np.int64)
    npix = width * height
    cov = np.zeros(npix)
    acc = {k: np.zeros(npix) for k in vals}
    amp = area / (math.pi * le * le)
    inv = 1.0 / (le * le)
    rc = CUTOFF * le
    x0, y0 = x, y
    for mirror in range(9 if walls else 1):
        x, okx = _reflect(x0, length_x, rc, mirror % 3)
        y, oky = _reflect(y0, length_y, rc, mirror // 3)
        ok = okx & oky
        ci = np.minimum(np.floor(x / px), width - 1).astype(np.int64)
        cj = np.minimum(np.floor(y / py), height - 1).astype(np.int64)
        _stencil_sums(x, y, ci, cj, rx, ry, ok, amp, inv, le, vals, px, py, width, height,
                      cov, acc)
    return _finish(cov, acc, width, height)


def _reflect(x, length, rc, which):
    """The particle (which 0) or its mirror image across the wall at 0 (1) or at
    ``length`` (2), and whether that image is within ``rc`` of the domain (as the
    model's density sum, :func:`taichi_ice.core.kernels.sph.reflection`)."""
    if which == 0:
        return x, np.ones(x.shape, bool)
    if which == 1:
        return -x, x < rc
    return 2.0 * length - x, x > length - rc


def _stencil_sums(x, y, ci, cj, rx, ry, ok, amp, inv, le, vals, px, py, width, height,
                  cov, acc):
    for di in range(-int(rx.max(initial=0)), int(rx.max(initial=0)) + 1):
        for dj in range(-int(ry.max(initial=0)), int(ry.max(initial=0)) + 1):
            i, j = ci + di, cj + dj
            sel = (ok & (np.abs(di) <= rx) & (np.abs(dj) <= ry) & (i >= 0) & (i < width)
                   & (j >= 0) & (j < height))
            if not sel.any():
                continue
            r2 = ((i[sel] + 0.5) * px - x[sel]) ** 2 + ((j[sel] + 0.5) * py - y[sel]) ** 2
            w = amp[sel] * np.exp(-r2 * inv[sel])
            w[r2 > (CUTOFF * le[sel]) ** 2] = 0.0
            flat = j[sel] * width + i[sel]
            np.add.at(cov, flat, w)
            for k, v in vals.items():
                np.add.at(acc[k], flat, w * v[sel])


def _finish(cov, acc, width, height) -> dict:
    cov = cov.reshape(height, width)
    out = {"coverage": cov[::-1].copy()}
    with np.errstate(invalid="ignore", divide="ignore"):
        for k, a in acc.items():
            out[k] = np.where(cov > 0, a.reshape(height, width) / np.where(cov > 0, cov, 1),
                              np.nan)[::-1].copy()
    return out


class SPHRaster:
    """The SPH sums of a ``width x height`` raster over ``[0, length_x] x [0, length_y]``
    (m) on the Taichi backend the caller initialised; :meth:`add` particles (repeatedly,
    any number: they go up in chunks), then :meth:`result`.

    Parameters
    ----------
    length_x, length_y : the domain (m).
    width, height : pixels.
    fields : names of the particle fields to interpolate (each a keyword of :meth:`add`).
    chunk : particles uploaded at a time.
    walls : mirror the kernels across the domain's edges, as the model's density sum does
        (its edges are walls), so ice reaching a wall renders fully covered up to it.
    """

    def __init__(self, length_x: float, length_y: float, width: int, height: int,
                 fields=("thickness",), chunk: int = CHUNK, walls: bool = True):
        import taichi as ti
        from taichi.lang import impl, util
        self.length_x, self.length_y = float(length_x), float(length_y)
        self.width, self.height = int(width), int(height)
        self.fields = tuple(fields)
        self.chunk = int(chunk)
        self.walls = bool(walls)
        self.dtype = util.to_numpy_type(impl.get_runtime().default_fp)
        self.nf = len(self.fields)
        self.acc = ti.field(float, (self.width, self.height, 1 + self.nf))
        self._buf = self._stage = None
        self._kernel = _make_kernel()
        self.acc.fill(0)

    def clear(self) -> None:
        self.acc.fill(0)

    def add(self, x, y, area, smoothing_length, **values) -> None:
        """Particles: positions (m, from the domain's south-west corner), areas ``m / M``
        (m2), smoothing lengths (m) and one array per field; non-finite values, areas or
        lengths <= 0 and positions outside the domain are left out."""
        import taichi as ti
        if set(values) != set(self.fields):
            raise ValueError(f"fields {sorted(values)}; expected {sorted(self.fields)}")
        cols = [np.asarray(a, float).reshape(-1) for a in (x, y, area, smoothing_length)]
        cols += [np.asarray(values[k], float).reshape(-1) for k in self.fields]
        n = cols[0].size
        if any(c.size != n for c in cols):
            raise ValueError("particle arrays differ in length: "
                             + ", ".join(str(c.size) for c in cols))
        ok = _valid(*cols[:4], self.length_x, self.length_y)
        for c in cols[4:]:
            ok &= np.isfinite(c)
        if not ok.all():
            cols = [c[ok] for c in cols]
            n = cols[0].size
        if n == 0:
            return
        if self._buf is None or self._buf.shape[1] < min(n, self.chunk):
            size = min(n, self.chunk)
            self._buf = ti.field(float, (4 + self.nf, size))
            self._stage = np.zeros((4 + self.nf, size), self.dtype)
        size = self._buf.shape[1]
        for s in range(0, n, size):
            m = min(size, n - s)
            for c, col in enumerate(cols):
                self._stage[c, :m] = col[s:s + m]
            self._buf.from_numpy(self._stage)
            self._kernel(self._buf, self.acc, m, self.length_x / self.width,
                         self.length_y / self.height, self.length_x, self.length_y,
                         9 if self.walls else 1)

    def result(self) -> dict:
        """``{"coverage": C, field: Shepard mean}``, ``(height, width)``, row 0 north."""
        a = self.acc.to_numpy().astype(float)
        cov = a[:, :, 0].T.reshape(-1)
        acc = {k: a[:, :, 1 + q].T.reshape(-1) for q, k in enumerate(self.fields)}
        return _finish(cov, acc, self.width, self.height)


_kernels: dict = {}


def _make_kernel():
    """The splat kernel (built once per Taichi runtime; the fields are templates)."""
    import taichi as ti
    from taichi.lang import impl
    rt = impl.get_runtime()
    if _kernels.get("runtime") is rt:
        return _kernels["kernel"]

    @ti.func
    def _image(x, length, rc, which):
        xq, ok = x, True
        if which == 1:
            xq, ok = -x, x < rc
        elif which == 2:
            xq, ok = 2.0 * length - x, x > length - rc
        return xq, ok

    @ti.kernel
    def splat(buf: ti.template(), acc: ti.template(), m: ti.i32, px: float, py: float,
              lx: float, ly: float, mirrors: ti.i32):
        W, H = acc.shape[0], acc.shape[1]
        nf = ti.static(acc.shape[2] - 1)
        for k in range(m):
            x0, y0, a, l = buf[0, k], buf[1, k], buf[2, k], buf[3, k]
            le2 = l * l + (px * px + py * py) / 12.0          # l_eff^2 (module notes)
            le = ti.sqrt(le2)
            amp = a / (3.141592653589793 * le2)
            rc = CUTOFF * le
            rx = ti.min(ti.cast(ti.ceil(rc / px), ti.i32), MAX_RADIUS)
            ry = ti.min(ti.cast(ti.ceil(rc / py), ti.i32), MAX_RADIUS)
            for r in range(mirrors):          # the particle and its images across walls
                x, okx = _image(x0, lx, rc, r % 3)
                y, oky = _image(y0, ly, rc, r // 3)
                if okx and oky:
                    ci = ti.min(ti.cast(ti.floor(x / px), ti.i32), W - 1)
                    cj = ti.min(ti.cast(ti.floor(y / py), ti.i32), H - 1)
                    for i in range(ti.max(ci - rx, 0), ti.min(ci + rx + 1, W)):
                        dx = (i + 0.5) * px - x
                        for j in range(ti.max(cj - ry, 0), ti.min(cj + ry + 1, H)):
                            dy = (j + 0.5) * py - y
                            r2 = dx * dx + dy * dy
                            if r2 <= rc * rc:
                                w = amp * ti.exp(-r2 / le2)
                                acc[i, j, 0] += w
                                for q in ti.static(range(nf)):
                                    acc[i, j, q + 1] += w * buf[4 + q, k]

    _kernels.clear()
    _kernels.update(runtime=rt, kernel=splat)
    return splat


def particle_sums(particles: dict, length_x: float, length_y: float, width: int,
                  height: int, fields: dict, origin=(0.0, 0.0), use_taichi: bool = True,
                  chunk: int = CHUNK) -> dict:
    """The SPH picture arrays of a particle dataset (a dict of numpy arrays with ``x``,
    ``y``, ``mass``, ``density`` and ``smoothing_length``; without a smoothing length, the
    particle spacing ``sqrt(a)``).  ``fields``: name -> per-particle values.
    ``use_taichi``: the Taichi kernel on the initialised backend, else numpy."""
    x = np.asarray(particles["x"], float) - origin[0]
    y = np.asarray(particles["y"], float) - origin[1]
    mass = np.asarray(particles["mass"], float)
    dens = np.asarray(particles["density"], float)
    with np.errstate(invalid="ignore", divide="ignore"):
        area = np.where(dens > 0, mass / np.where(dens > 0, dens, 1.0), 0.0)
    if "smoothing_length" in particles:
        l = np.asarray(particles["smoothing_length"], float)
    else:
        l = np.sqrt(np.maximum(area, 0.0))
    if not use_taichi:
        return sph_sums_numpy(x, y, area, l, fields, length_x, length_y, width, height)
    r = SPHRaster(length_x, length_y, width, height, tuple(fields), chunk=chunk)
    r.add(x, y, area, l, **fields)
    return r.result()
