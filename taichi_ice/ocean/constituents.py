"""Tidal constituents: equilibrium arguments, nodal corrections, prediction and
harmonic analysis for M2, S2, N2, K2, K1, O1, P1 and Q1 (pure numpy).

What it does
------------
* :data:`CONSTITUENTS` lists each constituent's angular speed (degrees per mean
  solar hour) and the integer coefficients of its equilibrium argument on the
  astronomical arguments ``T, s, h, p, N`` plus a constant phase offset, so that

      V(t) = a_T T + a_s s + a_h h + a_p p + a_N N + offset      (degrees).

* :func:`astronomical_arguments` gives ``T, s, h, p, N`` at a UTC instant.
* :func:`nodal_factors` gives the nodal amplitude factor ``f`` and phase
  correction ``u`` (degrees) from the approximate series in ``N``.
* :func:`argument` gives ``V + u`` (mod 360) and ``f``.
* :func:`elevation` predicts the tide from amplitudes and Greenwich phase lags.
* :func:`harmonic_fit` is the inverse of :func:`elevation`: a least-squares fit
  of the mean and the constituents to a series.

Conventions
-----------
``T`` is the Greenwich hour angle of the mean sun, ``T = 15 deg * (UT hours since
00:00) - 180 deg`` (mod 360): 180 deg at 00:00 UT, 0 deg at 12:00 UT, when the mean
sun transits Greenwich.  This is Schureman's ``T``.  The arguments below equal
Doodson's, which use the mean solar time from midnight ``t = T + 180 deg``, after
that shift: for instance Doodson/IHO write O1 as ``tau - s - 90 deg`` with
``tau = t - s + h``, i.e. ``T - 2s + h + 90 deg`` here.

``s``, ``h``, ``p`` are the mean longitudes of the moon, the sun and the lunar
perigee, ``N`` the longitude of the moon's mean ascending node, all referred to the
mean equinox of date, in degrees.  They are the polynomials of Meeus (1998,
*Astronomical Algorithms*, 2nd ed., eqs. 25.2, 47.1, 47.4, 47.7; from the
ELP-2000/82 lunar theory and Simon et al. 1994) in Julian centuries of 36525 days
from J2000.0 (2000-01-01 12:00); ``p`` is the moon's mean longitude minus its mean
anomaly.  The polynomials are in Terrestrial Time; UTC is used for it here, and
the ~1 minute difference moves the moon's mean longitude by ~0.01 deg, below what
matters for tides.

Equilibrium arguments (Schureman 1958, Table 2; IHO TWCWG standard constituent
list for the speeds)::

    M2  2T - 2s + 2h               28.9841042 deg/h
    S2  2T                         30.0000000
    N2  2T - 3s + 2h + p           28.4397295
    K2  2T      + 2h               30.0821373
    K1   T      +  h      - 90     15.0410686
    O1   T - 2s +  h      + 90     13.9430356
    P1   T      -  h      + 90     14.9589314
    Q1   T - 3s +  h + p  + 90     13.3986609

Nodal factors are the approximate series in ``N`` tabulated by Pugh (1987, *Tides,
Surges and Mean Sea-Level*, Table 4.3, after Doodson 1928), which fit Schureman's
(1958) exact expressions to within 0.002 in ``f`` and 0.12 deg in ``u``::

    M2, N2   f = 1.0004 - 0.0373 cos N + 0.0002 cos 2N
             u = -2.14 sin N
    K2       f = 1.0241 + 0.2863 cos N + 0.0083 cos 2N - 0.0015 cos 3N
             u = -17.74 sin N + 0.68 sin 2N - 0.04 sin 3N
    K1       f = 1.0060 + 0.1150 cos N - 0.0088 cos 2N + 0.0006 cos 3N
             u = -8.86 sin N + 0.68 sin 2N - 0.07 sin 3N
    O1, Q1   f = 1.0089 + 0.1871 cos N - 0.0147 cos 2N + 0.0014 cos 3N
             u = 10.80 sin N - 1.34 sin 2N + 0.19 sin 3N
    S2, P1   f = 1, u = 0

The tide is ``eta(t) = sum_k f_k A_k cos(V0_k + u_k + omega_k t - g_k)`` with
amplitude ``A`` (m), Greenwich phase lag ``g`` (degrees, positive = the high water
follows the equilibrium tide's at Greenwich), ``V0`` the equilibrium argument at
the reference time ``start`` and ``t`` the time since ``start``.  This is the
convention of published harmonic constants (Schureman 1958; IHO; Pugh 1987,
Sect. 4.2).  ``f`` and ``u`` are held at one instant, ``start`` unless
``nodal_time`` is given: over two weeks they change by < 0.5 % and < 0.3 deg
(K2, the most modulated of the eight).

References
----------
Doodson, A. T. (1928) The analysis of tidal observations. Phil. Trans. R. Soc.
London A 227, 223-279.
IHO Tide, Water Level and Current Working Group, Standard list of tidal
constituents (2017).
Meeus, J. (1998) Astronomical Algorithms, 2nd ed. Willmann-Bell.
Pugh, D. T. (1987) Tides, Surges and Mean Sea-Level. Wiley. (Also Pugh & Woodworth
2014, Sea-Level Science, Cambridge University Press, Ch. 4.)
Schureman, P. (1958) Manual of Harmonic Analysis and Prediction of Tides. U.S. Coast
and Geodetic Survey Special Publication 98 (revised 1940 edition, reprinted 1958).
"""
from __future__ import annotations

import datetime as _dt
import warnings
from dataclasses import dataclass

import numpy as np

__all__ = [
    "Constituent",
    "CONSTITUENTS",
    "astronomical_arguments",
    "equilibrium_argument",
    "nodal_factors",
    "argument",
    "elevation",
    "harmonic_fit",
]


@dataclass(frozen=True)
class Constituent:
    """One tidal constituent.

    Attributes
    ----------
    name : str
        Standard name (``"M2"``, ...).
    speed : float
        Angular speed in degrees per mean solar hour.
    coefficients : tuple of int
        Coefficients on ``(T, s, h, p, N)`` in the equilibrium argument.
    offset : float
        Constant phase added to the argument, degrees.
    nodal : str
        Which nodal-factor series applies (``"M2"``, ``"K2"``, ``"K1"``, ``"O1"``
        or ``"none"``).
    """

    name: str
    speed: float
    coefficients: tuple
    offset: float
    nodal: str

    @property
    def period_hours(self) -> float:
        """Period in mean solar hours."""
        return 360.0 / self.speed


CONSTITUENTS: dict = {
    c.name: c
    for c in (
        Constituent("M2", 28.9841042, (2, -2, 2, 0, 0), 0.0, "M2"),
        Constituent("S2", 30.0000000, (2, 0, 0, 0, 0), 0.0, "none"),
        Constituent("N2", 28.4397295, (2, -3, 2, 1, 0), 0.0, "M2"),
        Constituent("K2", 30.0821373, (2, 0, 2, 0, 0), 0.0, "K2"),
        Constituent("K1", 15.0410686, (1, 0, 1, 0, 0), -90.0, "K1"),
        Constituent("O1", 13.9430356, (1, -2, 1, 0, 0), 90.0, "O1"),
        Constituent("P1", 14.9589314, (1, 0, -1, 0, 0), 90.0, "none"),
        Constituent("Q1", 13.3986609, (1, -3, 1, 1, 0), 90.0, "O1"),
    )
}
"""The constituents known to this module, by name."""

# Nodal series: f = sum_k a_k cos(kN), u = sum_k b_k sin(kN) (k = 0..3, degrees).
_NODAL_F = {
    "M2": (1.0004, -0.0373, 0.0002, 0.0),
    "K2": (1.0241, 0.2863, 0.0083, -0.0015),
    "K1": (1.0060, 0.1150, -0.0088, 0.0006),
    "O1": (1.0089, 0.1871, -0.0147, 0.0014),
    "none": (1.0, 0.0, 0.0, 0.0),
}
_NODAL_U = {
    "M2": (0.0, -2.14, 0.0, 0.0),
    "K2": (0.0, -17.74, 0.68, -0.04),
    "K1": (0.0, -8.86, 0.68, -0.07),
    "O1": (0.0, 10.80, -1.34, 0.19),
    "none": (0.0, 0.0, 0.0, 0.0),
}

_US_PER_DAY = 86_400_000_000
_EPOCH_MIDNIGHT_UTC = _dt.datetime(2000, 1, 1, tzinfo=_dt.timezone.utc)
_EPOCH_MIDNIGHT_NP = np.datetime64("2000-01-01T00:00:00", "us")


def _constituent(name: str) -> Constituent:
    try:
        return CONSTITUENTS[str(name).upper()]
    except KeyError:
        raise KeyError(f"unknown constituent {name!r}; known: {', '.join(CONSTITUENTS)}") from None


def _names(names) -> list:
    if isinstance(names, str):
        names = [names]
    return [_constituent(n) for n in names]


def _microseconds(when) -> np.ndarray:
    """Integer microseconds since 2000-01-01 00:00 UTC, as an int64 array."""
    if isinstance(when, _dt.datetime):
        if when.tzinfo is None or when.utcoffset() is None:
            raise ValueError("a datetime must be timezone-aware (e.g. tzinfo=datetime.timezone.utc)")
        d = when - _EPOCH_MIDNIGHT_UTC
        return np.asarray((d.days * 86400 + d.seconds) * 1_000_000 + d.microseconds, dtype=np.int64)
    if isinstance(when, _dt.date):
        raise TypeError("give a timezone-aware datetime, not a date")
    arr = np.asarray(when)
    if arr.dtype == object:
        flat = [int(_microseconds(w)) for w in arr.ravel()]
        return np.asarray(flat, dtype=np.int64).reshape(arr.shape)
    if not np.issubdtype(arr.dtype, np.datetime64):
        raise TypeError(f"expected a timezone-aware datetime or numpy datetime64 (UTC), got {arr.dtype}")
    if np.any(np.isnat(arr)):
        raise ValueError("NaT in the times")
    return (arr.astype("datetime64[us]") - _EPOCH_MIDNIGHT_NP).astype(np.int64)


def _out(x):
    x = np.asarray(x, dtype=float)
    return float(x) if x.ndim == 0 else x


def astronomical_arguments(when) -> dict:
    """Astronomical arguments ``T, s, h, p, N`` in degrees, each in [0, 360).

    Parameters
    ----------
    when : datetime.datetime (timezone-aware), numpy.datetime64 or array of them
        The instant(s); ``datetime64`` values are taken as UTC.

    Returns
    -------
    dict
        ``T``: Greenwich hour angle of the mean sun (180 at 00:00 UT, 0 at 12:00);
        ``s``, ``h``, ``p``: mean longitudes of the moon, the sun and the lunar
        perigee; ``N``: longitude of the moon's mean ascending node.  Floats for a
        scalar ``when``, arrays of its shape otherwise.

    Notes
    -----
    Meeus (1998) eqs. 25.2 (sun), 47.1 (moon), 47.4 (moon's mean anomaly, giving
    ``p = s - M'``) and 47.7 (node), with the Julian centuries from J2000.0
    counted in UTC.
    """
    us = _microseconds(when)
    day, rem = np.divmod(us, _US_PER_DAY)
    frac = rem / _US_PER_DAY                                  # fraction of the UTC day
    d = (day - 0.5) + frac                                     # days from J2000.0
    c = d / 36525.0                                            # Julian centuries
    s = (218.3164477 + 481267.88123421 * c - 0.0015786 * c**2
         + c**3 / 538841.0 - c**4 / 65194000.0)
    h = 280.46646 + 36000.76983 * c + 0.0003032 * c**2
    mean_anomaly = (134.9633964 + 477198.8675055 * c + 0.0087414 * c**2
                    + c**3 / 69699.0 - c**4 / 14712000.0)
    n = (125.0445479 - 1934.1362891 * c + 0.0020754 * c**2
         + c**3 / 467441.0 - c**4 / 60616000.0)
    t = 360.0 * frac - 180.0
    out = {"T": t, "s": s, "h": h, "p": s - mean_anomaly, "N": n}
    return {k: _out(np.mod(v, 360.0)) for k, v in out.items()}


def equilibrium_argument(name: str, when):
    """Equilibrium argument ``V`` (degrees, in [0, 360)) of one constituent, without ``u``.

    Parameters
    ----------
    name : str
        Constituent name, e.g. ``"M2"``.
    when : datetime.datetime (timezone-aware), numpy.datetime64 or array of them
        UTC instant(s).

    Returns
    -------
    float or numpy.ndarray
    """
    con = _constituent(name)
    a = astronomical_arguments(when)
    v = con.offset
    for coef, key in zip(con.coefficients, ("T", "s", "h", "p", "N")):
        if coef:
            v = v + coef * np.asarray(a[key])
    return _out(np.mod(v, 360.0))


def nodal_factors(name: str, when):
    """Nodal amplitude factor ``f`` and phase correction ``u`` (degrees).

    Parameters
    ----------
    name : str
        Constituent name.
    when : datetime.datetime (timezone-aware), numpy.datetime64 or array of them
        UTC instant(s) at which ``N`` is evaluated.

    Returns
    -------
    f, u : float or numpy.ndarray
        ``u`` is in (-180, 180].

    Notes
    -----
    The approximate series of Pugh (1987, Table 4.3; after Doodson 1928), see the
    module docstring.  N2 uses M2's factors, Q1 O1's; S2 and P1 have ``f = 1,
    u = 0``.
    """
    con = _constituent(name)
    n = np.deg2rad(np.asarray(astronomical_arguments(when)["N"]))
    a, b = _NODAL_F[con.nodal], _NODAL_U[con.nodal]
    f = a[0] + sum(a[k] * np.cos(k * n) for k in (1, 2, 3))
    u = b[0] + sum(b[k] * np.sin(k * n) for k in (1, 2, 3))
    return _out(f), _out(u)


def argument(name: str, when):
    """Phase ``V + u`` (degrees, in [0, 360)) and nodal factor ``f`` at ``when``.

    Parameters
    ----------
    name : str
        Constituent name.
    when : datetime.datetime (timezone-aware), numpy.datetime64 or array of them
        UTC instant(s).

    Returns
    -------
    phase, f : float or numpy.ndarray
        The constituent at ``when`` is ``f A cos(phase - g)``.
    """
    v = equilibrium_argument(name, when)
    f, u = nodal_factors(name, when)
    return _out(np.mod(np.asarray(v) + u, 360.0)), f


def _scalar_time(when, what: str):
    us = _microseconds(when)
    if us.ndim != 0:
        raise ValueError(f"{what} must be a single instant")
    return when


def _phases_at(cons, start, nodal_time):
    """(V0 + u) at ``start`` with u at ``nodal_time``; f at ``nodal_time``."""
    _scalar_time(start, "start")
    nt = start if nodal_time is None else _scalar_time(nodal_time, "nodal_time")
    phase = np.empty(len(cons))
    f = np.empty(len(cons))
    for i, c in enumerate(cons):
        fi, ui = nodal_factors(c.name, nt)
        phase[i] = equilibrium_argument(c.name, start) + ui
        f[i] = fi
    omega = np.array([c.speed for c in cons])
    return phase, f, omega


def _angles(phase, omega, t):
    """Arguments in radians, shape (nc, nt), for t in seconds (1-D)."""
    deg = phase[:, None] + omega[:, None] * (t[None, :] / 3600.0)
    return np.deg2rad(np.mod(deg, 360.0))


def elevation(names, amplitudes, gphases, t, start, *, nodal_time=None):
    """Tidal elevation ``sum_k f_k A_k cos(V0_k + u_k + omega_k t - g_k)``.

    Parameters
    ----------
    names : str or sequence of str
        Constituent names, length ``nc``.
    amplitudes : array_like, shape (..., nc)
        Amplitudes ``A`` in metres (without nodal factor).
    gphases : array_like, broadcastable to ``amplitudes``
        Greenwich phase lags ``g`` in degrees.
    t : float or array_like
        Seconds since ``start``.
    start : datetime.datetime (timezone-aware) or numpy.datetime64 (UTC)
        Reference instant: ``V0`` is the equilibrium argument there.
    nodal_time : datetime or numpy.datetime64, optional
        Instant at which ``f`` and ``u`` are evaluated; default ``start``.  They are
        held fixed over ``t``.

    Returns
    -------
    numpy.ndarray or float
        Elevation in metres, shape ``amplitudes.shape[:-1] + np.shape(t)``; e.g.
        amplitudes (npoints, nc) and scalar t give (npoints,).
    """
    cons = _names(names)
    amp = np.asarray(amplitudes, dtype=float)
    g = np.asarray(gphases, dtype=float)
    amp, g = np.broadcast_arrays(amp, g)
    if amp.ndim == 0 or amp.shape[-1] != len(cons):
        raise ValueError(f"amplitudes must end in an axis of length {len(cons)} (one per constituent)")
    tt = np.asarray(t, dtype=float)
    phase, f, omega = _phases_at(cons, start, nodal_time)
    ang = _angles(phase, omega, tt.reshape(-1))                # (nc, nt)
    gr = np.deg2rad(g)
    fa = f * amp
    eta = (fa * np.cos(gr)) @ np.cos(ang) + (fa * np.sin(gr)) @ np.sin(ang)
    eta = eta.reshape(amp.shape[:-1] + tt.shape)
    return _out(eta)


def _rayleigh_check(cons, t):
    span_h = (np.max(t) - np.min(t)) / 3600.0
    close = []
    for i in range(len(cons)):
        for j in range(i + 1, len(cons)):
            if abs(cons[i].speed - cons[j].speed) * span_h < 360.0:
                close.append(f"{cons[i].name}/{cons[j].name}")
    if close:
        warnings.warn(
            f"record of {span_h / 24:.1f} days is shorter than the Rayleigh criterion "
            f"for {', '.join(close)}: their fitted constants are poorly determined "
            "if the series has noise or other constituents",
            RuntimeWarning, stacklevel=3)


def harmonic_fit(t, series, names, start, *, nodal_time=None):
    """Least-squares harmonic analysis, the inverse of :func:`elevation`.

    Fits ``mean + sum_k [a_k cos(th_k) + b_k sin(th_k)]`` with
    ``th_k = V0_k + u_k + omega_k t`` to each series, then returns
    ``A_k = hypot(a_k, b_k) / f_k`` and ``g_k = atan2(b_k, a_k)``.

    Parameters
    ----------
    t : array_like, shape (nt,)
        Seconds since ``start``.
    series : array_like, shape (..., nt)
        Elevations (m); the leading axes are independent series (e.g. points).
        NaNs mark missing samples; a series is then fitted on its finite samples
        (all-NaN results where fewer than ``2 nc + 1`` remain).
    names : str or sequence of str
        Constituent names, length ``nc``.
    start : datetime.datetime (timezone-aware) or numpy.datetime64 (UTC)
        Reference instant of ``t``.
    nodal_time : datetime or numpy.datetime64, optional
        Instant for ``f`` and ``u``; default ``start`` (as in :func:`elevation`).
        For records longer than a month the record's midpoint is the better choice.

    Returns
    -------
    amplitudes : numpy.ndarray, shape (..., nc)
        Amplitudes in metres, corrected by ``f``.
    gphases : numpy.ndarray, shape (..., nc)
        Greenwich phase lags in degrees, in [0, 360).
    mean : numpy.ndarray or float, shape (...)
        The fitted mean level.

    Warns
    -----
    RuntimeWarning
        When the record is shorter than the Rayleigh criterion ``360 / |omega_i -
        omega_j|`` hours for some pair (e.g. 14.8 days for M2/S2, 27.6 days for
        M2/N2, 182.6 days for S2/K2 and K1/P1).
    """
    cons = _names(names)
    nc = len(cons)
    tt = np.asarray(t, dtype=float)
    if tt.ndim != 1:
        raise ValueError("t must be one-dimensional")
    y = np.asarray(series, dtype=float)
    if y.ndim == 0 or y.shape[-1] != tt.size:
        raise ValueError(f"series must end in an axis of length {tt.size} (the times)")
    if tt.size < 2 * nc + 1:
        raise ValueError(f"{tt.size} samples cannot determine {2 * nc + 1} unknowns")
    _rayleigh_check(cons, tt)
    phase, f, omega = _phases_at(cons, start, nodal_time)
    ang = _angles(phase, omega, tt)                             # (nc, nt)
    design = np.concatenate([np.ones((1, tt.size)), np.cos(ang), np.sin(ang)]).T
    lead = y.shape[:-1]
    rows = y.reshape(-1, tt.size)
    coef = np.full((rows.shape[0], 2 * nc + 1), np.nan)
    ok = np.all(np.isfinite(rows), axis=1)
    if np.any(ok):
        coef[ok] = np.linalg.lstsq(design, rows[ok].T, rcond=None)[0].T
    for i in np.flatnonzero(~ok):
        m = np.isfinite(rows[i])
        if m.sum() >= 2 * nc + 1:
            coef[i] = np.linalg.lstsq(design[m], rows[i, m], rcond=None)[0]
    a, b = coef[:, 1:nc + 1], coef[:, nc + 1:]
    amp = np.hypot(a, b) / f
    g = np.mod(np.rad2deg(np.arctan2(b, a)), 360.0)
    g = np.where(g >= 360.0, g - 360.0, g)
    return (amp.reshape(lead + (nc,)), g.reshape(lead + (nc,)),
            _out(coef[:, 0].reshape(lead)))
