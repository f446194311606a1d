"""Analytic ingredients of the benchmark cases: initial ice shapes (``ice.pattern``), the
box wind and ocean gyre of Hunke (2001) (``wind.kind = "hunke2001"``, ``current.kind =
"gyre"``) and prescribed ice velocities (``physics.dynamics = "prescribed"``).

Positions are metres of the kernels' plane from the domain's south-west corner.  The
shapes are evaluated where the ice is represented: at each particle (so the particles
start with the exact shape, up to their spacing), or averaged over a cell
(:func:`cell_fraction`) for the Eulerian grid.
"""

import math

import numpy as np
import taichi as ti

HUNKE_PERIOD = 4 * 86400.0    # s, the period of the Hunke (2001) wind


def _centre(cfg: dict) -> tuple[float, float]:
    ice, d = cfg["ice"], cfg["domain"]
    cx = ice["centre_x"] if ice["centre_x"] is not None else 0.5 * d["length_x"]
    cy = ice["centre_y"] if ice["centre_y"] is not None else 0.5 * d["length_y"]
    return cx, cy


def pattern_value(cfg: dict, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The fraction of ``ice.concentration`` at the points (x, y): 1 inside the shape and 0
    outside, or x / length_x for ``ramp_x``."""
    kind = cfg["ice"]["pattern"]
    x, y = np.asarray(x, float), np.asarray(y, float)
    if kind == "uniform":
        return np.ones(np.broadcast(x, y).shape)
    if kind == "ramp_x":
        return np.clip(x / cfg["domain"]["length_x"], 0.0, 1.0) + 0.0 * y
    cx, cy = _centre(cfg)
    size = cfg["ice"]["size"]
    if kind == "square":
        inside = (np.abs(x - cx) <= 0.5 * size) & (np.abs(y - cy) <= 0.5 * size)
    else:                                       # Zalesak's slotted cylinder
        r = 0.5 * size
        slot = (np.abs(x - cx) <= size / 12.0) & (y >= cy - r) & (y <= cy - r + 5.0 * size / 6.0)
        inside = ((x - cx) ** 2 + (y - cy) ** 2 <= r * r) & ~slot
    return inside.astype(float)


def cell_fraction(cfg: dict, nx: int, ny: int, dx: float, dy: float, sub: int = 8) -> np.ndarray:
    """:func:`pattern_value` averaged over each cell on ``sub x sub`` points, (nx, ny)."""
    offs = (np.arange(sub) + 0.5) / sub
    xs = ((np.arange(nx)[:, None] + offs[None, :]) * dx).ravel()
    ys = ((np.arange(ny)[:, None] + offs[None, :]) * dy).ravel()
    val = pattern_value(cfg, xs[:, None], ys[None, :])
    return val.reshape(nx, sub, ny, sub).mean(axis=(1, 3))


def gyre_current(cfg: dict, g) -> tuple[np.ndarray, np.ndarray]:
    """Hunke (2001) ocean: u = s (2y/Ly - 1), v = -s (2x/Lx - 1) on the C-grid faces."""
    s = cfg["current"]["speed"]
    xc, yc = g.x_centres(), g.y_centres()
    u = np.broadcast_to(s * (2.0 * yc / g.length_y - 1.0), (g.nx + 1, g.ny))
    v = np.broadcast_to((-s * (2.0 * xc / g.length_x - 1.0))[:, None], (g.nx, g.ny + 1))
    return np.ascontiguousarray(u), np.ascontiguousarray(v)


@ti.kernel
def hunke_wind(g: ti.template(), t: float):
    """Hunke (2001), Eq. of the box test: with s = sin(2 pi t / 4 days) - 3,
    u_a = 5 + s sin(2 pi x/Lx) sin(pi y/Ly), v_a = 5 + s sin(pi x/Lx) sin(2 pi y/Ly) (m/s)."""
    s = ti.sin(2.0 * math.pi * t / HUNKE_PERIOD) - 3.0
    for i, j in g.wind_u:
        x, y = i * g.dx / g.length_x, (j + 0.5) * g.dy / g.length_y
        g.wind_u[i, j] = 5.0 + s * ti.sin(2.0 * math.pi * x) * ti.sin(math.pi * y)
    for i, j in g.wind_v:
        x, y = (i + 0.5) * g.dx / g.length_x, j * g.dy / g.length_y
        g.wind_v[i, j] = 5.0 + s * ti.sin(math.pi * x) * ti.sin(2.0 * math.pi * y)


def prescribed_velocity(cfg: dict, g) -> tuple[np.ndarray, np.ndarray]:
    """U on the x-faces and V on the y-faces of ``physics.dynamics = "prescribed"``; zero on
    walls and coasts.  Rotation: solid body about the domain centre with angular velocity
    2 pi / prescribed.period."""
    pr = cfg["prescribed"]
    xc, yc = g.x_centres(), g.y_centres()
    if pr["kind"] == "uniform":
        rad = math.radians(pr["direction"])
        u = np.full((g.nx + 1, g.ny), pr["speed"] * math.sin(rad))
        v = np.full((g.nx, g.ny + 1), pr["speed"] * math.cos(rad))
    else:
        omega = 2.0 * math.pi / pr["period"]
        if pr["sense"] == "clockwise":
            omega = -omega
        u = np.broadcast_to(-omega * (yc - 0.5 * g.length_y), (g.nx + 1, g.ny)).copy()
        v = np.broadcast_to((omega * (xc - 0.5 * g.length_x))[:, None], (g.nx, g.ny + 1)).copy()
    return u * g.umask.to_numpy(), v * g.vmask.to_numpy()
