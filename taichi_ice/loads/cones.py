"""Level ice failing in bending against a sloping (conical) structure: the methods of
Croasdale & Cammaert (1994) and of Ralston (1977), and the breaking period.

Sources (the standards' own text could not be read here; the equations are those that the
references below reproduce, and tests/loads/ checks them by hand and against IceFloe's
published test log):

* Croasdale, K. R. and Cammaert, A. B. (1994), *An improved method for the calculation of
  ice loads on sloping structures in first-year ice*, Hydrotechnical Construction 28(3),
  174--179; the method of ISO 19906:2010 A.8.2.4.4.2, as IceFloe's ``IceFlexISO``
  reproduces it (DNV KEMA Renewables 2014, OpenFAST ``modules-ext/icefloe``).  With the
  cone angle alpha (from the horizontal), ice--structure friction mu, ice--ice friction
  mu_i, rubble angle theta, rubble friction angle phi, rubble porosity e, cohesion c,
  ride-up (rubble) height h_r and waterline diameter w::

      xi  = (sin a + mu cos a) / (cos a - mu sin a)
      L_c = (E h^3 / (12 rho_w g (1 - nu^2)))^(1/4)     characteristic length
      l   = w + pi^2 L_c / 4                             circumferential crack length
      H_B = 0.68 xi sigma_f (rho_w g h^5 / E)^(1/4) l                breaking
      H_P = w h_r^2 mu_i rho_i g (1 - e) (1 - tan t / tan a)^2 / (2 tan t)   rubble pile
      H_R = w P / (cos a - mu sin a)                                 ride-up
            P = 1/2 mu_i (mu_i + mu) rho_i g (1-e) h_r^2 sin a (cot t - cot a)(1 - tan t/tan a)
              + 1/2 (mu_i + mu) rho_i g (1-e) h_r^2 cos a cot a (1 - tan t/tan a)
              + h_r h rho_i g (sin a + mu cos a) / sin a
      H_L = w h_r xi (1 - tan t/tan a) [1/2 h_r rho_i g (1-e)
            (cot t - cot a + tan phi (1 - tan t/tan a)) + c]          lifting the rubble
      H_T = 1.5 w h^2 rho_i g cos a / (sin a - mu cos a)              turning the blocks
      F   = (H_B + H_P + H_R + H_L + H_T) / (1 - H_B / (sigma_f l h))

* Ralston, T. D. (1977), *Ice force design considerations for conical offshore
  structures*, POAC 1977, St. John's, vol. 2, 741--752; in the closed form of IEC
  61400-3:2009 Annex E (as IceFloe's ``IceFlexIEC`` reproduces it), with the complete
  elliptic integrals K, E of parameter m = sin^2 alpha computed exactly here (IceFloe uses
  the polynomial approximations of Abramowitz & Stegun 17.3.34, 17.3.36)::

      Y = 2.711 (Tresca),  G = rho_i g w^2 / (4 sigma_f h),  x = 1 + (3 G + Y/2)^(-1/2)
      g = (sin a + a / cos a) / (pi/2 sin^2 a + 2 mu a cos a)
      H_B = sigma_f h^2 / 3 * tan a / (1 - g mu) * [G (x-1)(x+2) + (1 + Y x ln x) / (x-1)]
      W   = rho_i g h_r (w^2 - w_T^2) / (4 cos a)
      f   = mu K cos a + sin a
      H_R = W [tan a + mu (E - f g cos a)] / (1 - g mu)
      F   = H_B + H_R

  with h_r the ride-up thickness and w_T the cone's top diameter.
* The breaking period ``T = c_b h / v``: the ice breaks in pieces c_b ice thicknesses
  long (c_b about 4 to 7, IEC 61400-3 Annex E; IceFloe's ``coeffBreakLength``, 3 to 10).

All functions take keyword arguments only, SI units and angles in degrees, and broadcast
over numpy arrays.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def _arr(x: ArrayLike) -> np.ndarray:
    return np.asarray(x, dtype=float)


def ellipk(m: ArrayLike, tol: float = 1e-15) -> np.ndarray:
    """Complete elliptic integral of the first kind K(m) = int_0^(pi/2) (1 - m sin^2 t)^(-1/2)
    dt, parameter m < 1, by the arithmetic-geometric mean: K = pi / (2 AGM(1, sqrt(1-m)))."""
    m = _arr(m)
    a, b = np.ones_like(m), np.sqrt(1.0 - m)
    for _ in range(60):
        a, b = 0.5 * (a + b), np.sqrt(a * b)
        if np.all(np.abs(a - b) <= tol * a):
            break
    return np.pi / (2.0 * a)


def ellipe(m: ArrayLike, tol: float = 1e-15) -> np.ndarray:
    """Complete elliptic integral of the second kind E(m) = int_0^(pi/2) (1 - m sin^2 t)^(1/2)
    dt, parameter m <= 1, by the AGM with Legendre's sum:
    E = K (1 - sum_n 2^(n-1) c_n^2), c_0^2 = m, c_(n+1) = (a_n - b_n) / 2."""
    m = _arr(m)
    a, b = np.ones_like(m), np.sqrt(1.0 - m)
    total, power = 0.5 * m, 0.5
    for _ in range(60):
        c = 0.5 * (a - b)
        a, b = 0.5 * (a + b), np.sqrt(a * b)
        power *= 2.0
        total = total + power * c * c
        if np.all(np.abs(c) <= tol * a):
            break
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(m == 1.0, 1.0, np.pi / (2.0 * a) * (1.0 - total))


def _angle(name: str, deg: ArrayLike, lo: float = 0.0, hi: float = 90.0) -> np.ndarray:
    a = _arr(deg)
    if np.any(a <= lo) or np.any(a >= hi):
        raise ValueError(f"{name} must lie in ({lo:g}, {hi:g}) degrees")
    return np.radians(a)


def cone_croasdale(*, h: ArrayLike, diameter: ArrayLike, angle: ArrayLike,
                   friction: ArrayLike, flexural_strength: ArrayLike, rideup: ArrayLike,
                   porosity: ArrayLike, rubble_angle: ArrayLike,
                   rubble_friction_angle: ArrayLike, ice_friction: ArrayLike,
                   youngs_modulus: ArrayLike, poisson: ArrayLike, rho_water: ArrayLike,
                   rho_ice: ArrayLike, cohesion: ArrayLike = 0.0,
                   gravity: ArrayLike = 9.81) -> dict[str, np.ndarray]:
    """Level-ice load on an upward-breaking cone, Croasdale & Cammaert (1994), ISO
    19906:2010 A.8.2.4.4.2 (module docstring for the equations).

    Parameters
    ----------
    h : ice thickness (m).  diameter : waterline diameter w (m).
    angle : cone angle alpha from the horizontal (degree).
    friction : ice--structure friction coefficient mu.
    flexural_strength : sigma_f (Pa).  rideup : ride-up (rubble) height h_r (m).
    porosity : rubble porosity e.  rubble_angle : theta (degree), below ``angle``.
    rubble_friction_angle : phi (degree).  ice_friction : ice--ice friction mu_i.
    youngs_modulus : E (Pa).  poisson : nu.  rho_water, rho_ice : densities (kg/m3).
    cohesion : rubble cohesion c (Pa).  gravity : g (m/s2).

    Returns
    -------
    dict of arrays (N): ``H_B``, ``H_P``, ``H_R``, ``H_L``, ``H_T`` and ``total``.
    """
    a = _angle("angle", angle)
    t = _angle("rubble_angle", rubble_angle)
    phi = _angle("rubble_friction_angle", rubble_friction_angle)
    h, w, mu, sf = _arr(h), _arr(diameter), _arr(friction), _arr(flexural_strength)
    hr, e, mui, c = _arr(rideup), _arr(porosity), _arr(ice_friction), _arr(cohesion)
    E, nu, rw, ri, g = (_arr(v) for v in (youngs_modulus, poisson, rho_water, rho_ice,
                                          gravity))
    sa, ca = np.sin(a), np.cos(a)
    if np.any(ca - mu * sa <= 0) or np.any(sa - mu * ca <= 0):
        raise ValueError("cone_croasdale: the friction is too high for the cone angle "
                         "(needs mu < tan(angle) < 1/mu)")
    if np.any(t >= a):
        raise ValueError("cone_croasdale: rubble_angle must be below the cone angle")
    xi = (sa + mu * ca) / (ca - mu * sa)
    char_length = (E * h ** 3 / (12.0 * rw * g * (1.0 - nu ** 2))) ** 0.25
    crack = w + np.pi ** 2 * char_length / 4.0
    ratio = 1.0 - np.tan(t) / np.tan(a)                       # 1 - tan(theta)/tan(alpha)
    cot_diff = 1.0 / np.tan(t) - 1.0 / np.tan(a)
    weight = ri * g * (1.0 - e)                               # rubble weight per volume
    h_b = 0.68 * xi * sf * (rw * g * h ** 5 / E) ** 0.25 * crack
    h_p = w * hr ** 2 * mui * weight * ratio ** 2 / (2.0 * np.tan(t))
    p = (0.5 * mui * (mui + mu) * weight * hr ** 2 * sa * cot_diff * ratio
         + 0.5 * (mui + mu) * weight * hr ** 2 * ca / np.tan(a) * ratio
         + hr * h * ri * g * (sa + mu * ca) / sa)
    h_r = w * p / (ca - mu * sa)
    h_l = w * hr * xi * ratio * (0.5 * hr * weight * (cot_diff + np.tan(phi) * ratio) + c)
    h_t = 1.5 * w * h ** 2 * ri * g * ca / (sa - mu * ca)
    with np.errstate(divide="ignore", invalid="ignore"):
        total = (h_b + h_p + h_r + h_l + h_t) / (1.0 - h_b / (sf * crack * h))
    return {"H_B": h_b, "H_P": h_p, "H_R": h_r, "H_L": h_l, "H_T": h_t, "total": total}


def ralston_g(*, angle: ArrayLike, friction: ArrayLike) -> np.ndarray:
    """Ralston's g(alpha, mu) = (sin a + a / cos a) / (pi/2 sin^2 a + 2 mu a cos a)."""
    a, mu = _angle("angle", angle), _arr(friction)
    return (np.sin(a) + a / np.cos(a)) / (0.5 * np.pi * np.sin(a) ** 2
                                          + 2.0 * mu * a * np.cos(a))


def cone_ralston(*, h: ArrayLike, diameter: ArrayLike, top_diameter: ArrayLike,
                 angle: ArrayLike, friction: ArrayLike, flexural_strength: ArrayLike,
                 rideup: ArrayLike, rho_ice: ArrayLike,
                 gravity: ArrayLike = 9.81) -> dict[str, np.ndarray]:
    """Level-ice load on an upward-breaking cone, Ralston (1977) in the form of IEC
    61400-3:2009 Annex E (module docstring for the equations).

    Parameters
    ----------
    h : ice thickness (m), > 0.  diameter : waterline diameter w (m).
    top_diameter : the cone's top diameter w_T (m), below ``diameter``.
    angle : cone angle from the horizontal (degree).  friction : ice--structure mu.
    flexural_strength : sigma_f (Pa).  rideup : ride-up ice thickness h_r (m).
    rho_ice : ice density (kg/m3).  gravity : g (m/s2).

    Returns
    -------
    dict of arrays (N): ``H_B``, ``H_R`` and ``total`` = H_B + H_R.
    """
    a = _angle("angle", angle)
    h, w, wt, mu = _arr(h), _arr(diameter), _arr(top_diameter), _arr(friction)
    sf, hr, ri, g = _arr(flexural_strength), _arr(rideup), _arr(rho_ice), _arr(gravity)
    gr = ralston_g(angle=angle, friction=friction)
    denom = 1.0 - gr * mu
    if np.any(denom <= 0):
        raise ValueError("cone_ralston: 1 - g mu <= 0: the friction is too high for the "
                         "cone angle")
    y = 2.711
    big_g = ri * g * w ** 2 / (4.0 * sf * h)
    x = 1.0 + 1.0 / np.sqrt(3.0 * big_g + 0.5 * y)
    h_b = (sf * h ** 2 / 3.0 * np.tan(a) / denom
           * (big_g * (x - 1.0) * (x + 2.0) + (1.0 + y * x * np.log(x)) / (x - 1.0)))
    m = np.sin(a) ** 2
    weight = ri * g * hr * (w ** 2 - wt ** 2) / (4.0 * np.cos(a))
    f = mu * ellipk(m) * np.cos(a) + np.sin(a)
    h_r = weight * (np.tan(a) + mu * (ellipe(m) - f * gr * np.cos(a))) / denom
    return {"H_B": h_b, "H_R": h_r, "total": h_b + h_r}


def breaking_period(*, h: ArrayLike, v: ArrayLike, c_b: ArrayLike = 5.0) -> np.ndarray:
    """Breaking period T = c_b h / v (s) of ice of thickness ``h`` (m) moving at ``v``
    (m/s) against a cone, the broken pieces ``c_b`` ice thicknesses long; inf at rest."""
    h, v, c_b = _arr(h), _arr(v), _arr(c_b)
    with np.errstate(divide="ignore"):
        return np.where(v > 0, c_b * h / np.where(v > 0, v, 1.0), np.inf)
