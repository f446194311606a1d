"""Analytic references: the steady ridge of Eq. (21) and free drift.

Used by the tests, the validation figure and anyone checking a run by hand.
"""
from __future__ import annotations

import math

import numpy as np


def ridge_coefficient(cfg: dict) -> float:
    """``c`` in ``t(x)^2 = t0^2 + c x`` (Eq. 21, m): twice the drag on resting ice over
    the passive Mohr-Coulomb coefficient times ``(1 - rho_i/rho_w) rho_i g``.

    The drags are those on ice at rest: wind ``rho_a C_a V_a^2`` and water
    ``rho_w C_w V_w^2``, each projected on the x-axis (the ridge builds against the
    x-wall the wind blows toward)."""
    ph = cfg["physics"]
    phi = math.radians(ph["friction_angle"])
    kp = math.tan(math.pi / 4 + phi / 2) ** 2
    wa = cfg["wind"]["speed"]
    ax = -math.sin(math.radians(cfg["wind"]["direction"]))       # x-component, toward
    wc = cfg["current"]["speed"]
    cx = math.sin(math.radians(cfg["current"]["direction"]))
    tau = (ph["rho_air"] * ph["drag_air"] * wa * wa * ax
           + ph["rho_water"] * ph["drag_water"] * wc * wc * cx)
    return 2.0 * tau / (kp * (1.0 - ph["rho_ice"] / ph["rho_water"]) * ph["rho_ice"]
                        * ph["gravity"])


def ridge_length(c: float, t0: float, length: float) -> float:
    """Length of the steady ridge that holds the basin's ice volume ``t0 * length``:
    ``(2 / 3c) ((t0^2 + c L_r)^(3/2) - t0^3) = t0 * length``; the whole basin if the ridge
    never reaches t0 * length of volume within it."""
    if c <= 0.0:
        return length
    lr = ((1.5 * c * t0 * length + t0 ** 3) ** (2.0 / 3.0) - t0 * t0) / c
    return min(lr, length)


def ridge_profile(cfg: dict, x: np.ndarray) -> tuple[np.ndarray, float]:
    """Eq. (21) width-averaged mean thickness at positions ``x`` (m) of the ridging case
    and the analytic ice-edge position.  The ridge is against the east wall (x = L) for
    a positive x-drag; zero upwind of the edge (open water)."""
    t0 = cfg["ice"]["thickness"] * cfg["ice"]["concentration"]
    length = cfg["domain"]["length_x"]
    c = ridge_coefficient(cfg)
    flip = c < 0
    c = abs(c)
    lr = ridge_length(c, t0, length)
    xs = length - np.asarray(x, float) if flip else np.asarray(x, float)
    edge = length - lr
    dist = xs - edge
    prof = np.where(dist >= 0.0, np.sqrt(t0 * t0 + c * np.clip(dist, 0.0, None)), 0.0)
    return prof, (length - edge if flip else edge)


def free_drift(cfg: dict) -> tuple[float, float]:
    """Steady free-drift velocity (u, v) of ice with no internal stress under uniform wind
    and current, with Coriolis: ``M f k x V = tau_a(V) + tau_w(V)`` (Eq. 1 with F = 0),
    solved by Newton's method on the two components."""
    from ..forcing.sources import current_vector, wind_vector
    ph = cfg["physics"]
    mass = ph["rho_ice"] * cfg["ice"]["thickness"] * cfg["ice"]["concentration"]
    wa = np.array(wind_vector(cfg["wind"]["speed"], cfg["wind"]["direction"]))
    wc = np.array(current_vector(cfg["current"]["speed"], cfg["current"]["direction"]))
    ka, kw, f = ph["rho_air"] * ph["drag_air"], ph["rho_water"] * ph["drag_water"], ph["coriolis"]

    def residual(vel):
        ra, rw = wa - vel, wc - vel
        cor = mass * f * np.array([vel[1], -vel[0]])
        return ka * np.hypot(*ra) * ra + kw * np.hypot(*rw) * rw + cor

    vel = wc + math.sqrt(ka / max(kw, 1e-30)) * (wa - wc)
    for _ in range(100):
        r = residual(vel)
        jac = np.empty((2, 2))
        eps = 1e-7
        for k in range(2):
            dv = np.zeros(2)
            dv[k] = eps
            jac[:, k] = (residual(vel + dv) - residual(vel - dv)) / (2 * eps)
        step = np.linalg.solve(jac, -r)
        vel = vel + step
        if np.max(np.abs(step)) < 1e-13:
            break
    return float(vel[0]), float(vel[1])
