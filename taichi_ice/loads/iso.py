"""Ice on vertical structures: the global crushing load of ISO 19906 and the frequency
lock-in indicator from Määttänen's strength -- stress-rate curve.

Sources (the standard's own text could not be read here; the formulas are those that the
references below reproduce, and their numbers are checked in ``tests/loads/``):

* ISO 19906:2010, *Arctic offshore structures*, A.8.2.4.3.3, global ice pressure from
  crushing of level ice on a vertical structure, as reproduced in IceFloe's
  ``crushingISO`` (DNV KEMA Renewables, 2014; OpenFAST ``modules-ext/icefloe``)::

      F = p_G h w,   p_G = C_R (h / h1)^n (w / h)^m,
      h1 = 1 m,  m = -0.16,  n = -0.5 + h / 5  (h < 1 m),  n = -0.3  (h >= 1 m).

  The exponent n is continuous at h = 1 m (-0.5 + 1/5 = -0.3).
* ISO 19906:2019 (2nd edition) adds an aspect-ratio term to the pressure,
  ``p_G = C_R [(h/h1)^n (w/h)^m + f_AR]``, ``f_AR = exp(-w / (3 h)) sqrt(1 + 5 h / w)``,
  as the edition is commonly cited; off by default (``aspect_ratio=True`` adds it).
* Määttänen, M. (1998), *Numerical model for ice-induced vibration load lock-in and
  synchronization*, Proc. 14th IAHR Int. Symp. on Ice, Potsdam NY, vol. 2, 923--930: the
  crushing strength against the stress rate (MPa and MPa/s),
  ``sigma(r) = 2.00 + 7.80 r - 18.57 r^2 + 13.00 r^3 - 2.91 r^4``, with the stress rate
  from the ice speed ``r = 8 C_R v / (pi w_e)`` (w_e = min(w, 2 h)), as IceFloe's
  ``coupledCrushing`` implements it.  Where the strength falls with the rate (between the
  curve's maximum at r = 0.29146 MPa/s and its minimum at r = 1.32872 MPa/s) the ice load
  falls as the relative speed rises: a negative damping that feeds the structure's own
  oscillation, which then sets the load's frequency -- frequency lock-in.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

# Määttänen (1998): strength (MPa) against stress rate (MPa/s), highest power last
MAATTANEN_COEFFS = (2.00, 7.80, -18.57, 13.00, -2.91)


def _arr(x: ArrayLike) -> np.ndarray:
    return np.asarray(x, dtype=float)


def crushing_exponent(h: ArrayLike) -> np.ndarray:
    """ISO 19906:2010 A.8.2.4.3.3: n = -0.5 + h/5 for h < 1 m, -0.3 from 1 m (h in m)."""
    h = _arr(h)
    return np.where(h < 1.0, -0.5 + h / 5.0, -0.3)


def crushing_iso(*, h: ArrayLike, w: ArrayLike, c_r: ArrayLike,
                 aspect_ratio: bool = False) -> dict[str, np.ndarray]:
    """Global crushing load of level ice on a vertical structure, ISO 19906:2010
    A.8.2.4.3.3 (module docstring).

    Parameters
    ----------
    h : ice thickness (m), > 0 (0 gives a load of 0).
    w : structure width at the waterline (m), > 0.
    c_r : ice strength coefficient C_R (Pa).
    aspect_ratio : add ISO 19906:2019's aspect-ratio term f_AR to the pressure.

    Returns
    -------
    dict of arrays: ``total`` (N), ``pressure`` p_G (Pa), ``exponent`` n.
    """
    h, w, c_r = _arr(h), _arr(w), _arr(c_r)
    if np.any(w <= 0) or np.any(h < 0):
        raise ValueError("crushing_iso: needs w > 0 and h >= 0")
    ice = h > 0
    hs = np.where(ice, h, 1.0)
    n = crushing_exponent(hs)
    shape = (hs / 1.0) ** n * (w / hs) ** -0.16
    if aspect_ratio:
        shape = shape + np.exp(-w / (3.0 * hs)) * np.sqrt(1.0 + 5.0 * hs / w)
    p = np.where(ice, c_r * shape, 0.0)
    return {"total": p * h * w, "pressure": p, "exponent": n}


def maattanen_strength(rate: ArrayLike) -> np.ndarray:
    """Määttänen's (1998) crushing strength (MPa) at the stress rate ``rate`` (MPa/s)."""
    r = _arr(rate)
    out = np.zeros_like(r)
    for c in reversed(MAATTANEN_COEFFS):
        out = out * r + c
    return out


def _curve_extrema() -> tuple:
    """The stress rates (MPa/s) of the curve's local maximum and minimum: the real roots
    of its derivative 7.80 - 37.14 r + 39.00 r^2 - 11.64 r^3 in (0, 2)."""
    d = np.polynomial.polynomial.polyder(MAATTANEN_COEFFS)
    roots = np.polynomial.polynomial.polyroots(d)
    real = np.sort(roots[np.abs(roots.imag) < 1e-12].real)
    real = real[(real > 0) & (real < 2)]
    return float(real[0]), float(real[1])


RATE_AT_MAX, RATE_AT_MIN = _curve_extrema()      # 0.29146, 1.32872 MPa/s


def stress_rate(*, v: ArrayLike, h: ArrayLike, w: ArrayLike, c_r: ArrayLike) -> np.ndarray:
    """Stress rate (MPa/s) of ice moving at ``v`` (m/s) into a vertical structure of width
    ``w`` (m), thickness ``h`` (m), strength coefficient ``c_r`` (Pa):
    ``8 C_R v / (pi w_e)``, w_e = min(w, 2 h) (IceFloe's scaling of Määttänen 1998)."""
    v, h, w, c_r = _arr(v), _arr(h), _arr(w), _arr(c_r)
    we = np.minimum(w, 2.0 * h)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(we > 0, 8.0 * (c_r * 1e-6) * v / (np.pi * we), np.inf)


def lockin_maattanen(*, v: ArrayLike, h: ArrayLike, w: ArrayLike, c_r: ArrayLike,
                     natural_frequency: ArrayLike | None = None) -> dict[str, np.ndarray]:
    """Frequency lock-in indicator of a vertical structure (module docstring).

    The ice speed ``v`` (m/s, relative to the structure) gives the stress rate; where it
    lies on the falling branch of Määttänen's curve the ice load is negatively damped and
    can lock on to the structure's natural frequency ``natural_frequency`` (Hz).  Without
    a natural frequency, ``lockin`` is -1 (not assessed).

    Returns
    -------
    dict of arrays: ``stress_rate`` (MPa/s); ``negative_damping`` (bool); ``v_low``,
    ``v_high`` (m/s): the ice speeds of the falling branch for this h, w, C_R; ``lockin``:
    1 lock-in possible, 0 not, -1 not assessed; ``frequency`` (Hz): the load's frequency
    under lock-in (the natural frequency), NaN otherwise.
    """
    rate = stress_rate(v=v, h=h, w=w, c_r=c_r)
    unit = stress_rate(v=1.0, h=h, w=w, c_r=c_r)           # MPa/s per m/s
    with np.errstate(divide="ignore", invalid="ignore"):
        v_low, v_high = RATE_AT_MAX / unit, RATE_AT_MIN / unit
    neg = (rate > RATE_AT_MAX) & (rate < RATE_AT_MIN)
    if natural_frequency is None:
        lock = np.full(np.shape(neg), -1, dtype=np.int8)
        freq = np.full(np.shape(neg), np.nan)
    else:
        fn = _arr(natural_frequency)
        lock = neg.astype(np.int8)
        freq = np.where(neg, fn, np.nan)
    return {"stress_rate": rate, "negative_damping": neg, "v_low": v_low, "v_high": v_high,
            "lockin": lock, "frequency": freq}
