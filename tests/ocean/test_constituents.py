"""Tests of taichi_ice.ocean.constituents against references outside the module:

* speeds against the time derivative of the arguments (finite differences);
* spring tides at dated new and full moons (eclipses, so the dates are exact);
* the mean sun at Greenwich at 12:00 UT; the sun at the March equinox; the moon's
  node at the vernal equinox at the 2006 major lunar standstill;
* the equilibrium tide computed from the positions of moon and sun, whose
  Greenwich phase lags must be zero;
* the approximate nodal series against Schureman's (1958) closed-form expressions,
  written out here from the spherical triangle of equator, ecliptic and lunar
  orbit, and their published 18.61-year ranges;
* prediction -> harmonic analysis round trips, exact and with noise.
"""
import datetime as dt
import warnings

import numpy as np
import pytest

from taichi_ice.ocean import constituents as tc

UTC = dt.timezone.utc
NAMES = list(tc.CONSTITUENTS)


def wrap(x):
    """Angle difference in degrees, to (-180, 180]."""
    return -np.mod(-np.asarray(x) + 180.0, 360.0) + 180.0


# -- speeds -----------------------------------------------------------------------

@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("day", ["1990-07-01", "2024-01-15"])
def test_speed_is_time_derivative_of_argument(name, day):
    # hourly samples over one day: each step moves V by < 31 deg, so unwrapping is
    # unambiguous, and the slope over the day is the speed (deg / h)
    times = np.datetime64(day + "T00:00", "s") + np.arange(25) * np.timedelta64(3600, "s")
    v = np.unwrap(tc.equilibrium_argument(name, times), period=360.0)
    slope = (v[-1] - v[0]) / 24.0
    assert abs(slope - tc.CONSTITUENTS[name].speed) < 2e-6
    assert np.allclose(np.diff(v), tc.CONSTITUENTS[name].speed, atol=2e-6)


def test_known_periods():
    # textbook periods in mean solar hours (e.g. Pugh 1987, Ch. 4)
    periods = {"M2": 12.4206, "S2": 12.0000, "N2": 12.6583, "K2": 11.9672,
               "K1": 23.9345, "O1": 25.8193, "P1": 24.0659, "Q1": 26.8684}
    for name, per in periods.items():
        assert tc.CONSTITUENTS[name].period_hours == pytest.approx(per, abs=1e-4)


# -- astronomical arguments -------------------------------------------------------

def test_mean_sun_transits_greenwich_at_noon():
    for day in ["1995-03-04", "2000-01-01", "2031-11-30"]:
        noon = dt.datetime.fromisoformat(day + "T12:00:00+00:00")
        assert abs(wrap(tc.equilibrium_argument("S2", noon))) < 1e-9
        assert abs(wrap(tc.astronomical_arguments(noon)["T"])) < 1e-9
        midnight = noon - dt.timedelta(hours=12)
        assert abs(wrap(tc.astronomical_arguments(midnight)["T"] - 180.0)) < 1e-9
        six = noon - dt.timedelta(hours=6)                 # T = -90: S2 = 180
        assert abs(wrap(tc.equilibrium_argument("S2", six) - 180.0)) < 1e-9


def test_timezones_and_types_agree():
    a = tc.astronomical_arguments(dt.datetime(2010, 5, 1, 8, 30, tzinfo=UTC))
    tz = dt.timezone(dt.timedelta(hours=8))                  # China standard time
    b = tc.astronomical_arguments(dt.datetime(2010, 5, 1, 16, 30, tzinfo=tz))
    c = tc.astronomical_arguments(np.datetime64("2010-05-01T08:30"))
    for k in a:
        assert b[k] == pytest.approx(a[k], abs=1e-9)
        assert c[k] == pytest.approx(a[k], abs=1e-9)
    with pytest.raises(ValueError):
        tc.astronomical_arguments(dt.datetime(2010, 5, 1, 8, 30))    # naive


# Dates of syzygies at eclipses (NASA eclipse catalogue / almanacs), UT.
NEW_MOONS = [dt.datetime(2000, 1, 6, 18, 14, tzinfo=UTC),
             dt.datetime(2004, 1, 21, 21, 5, tzinfo=UTC),
             dt.datetime(2017, 8, 21, 18, 30, tzinfo=UTC)]    # total solar eclipse
FULL_MOONS = [dt.datetime(2000, 1, 21, 4, 40, tzinfo=UTC),    # total lunar eclipse
              dt.datetime(2018, 7, 27, 20, 20, tzinfo=UTC)]   # total lunar eclipse


def test_syzygies_give_spring_tides():
    # true minus mean longitude: moon up to ~8.5 deg (equation of centre 6.3,
    # evection 1.3, variation 0.7), sun up to 1.9 deg: bound |s - h| by 10 deg
    for when in NEW_MOONS:
        a = tc.astronomical_arguments(when)
        assert abs(wrap(a["s"] - a["h"])) < 10.0
        assert abs(wrap(tc.equilibrium_argument("M2", when)
                        - tc.equilibrium_argument("S2", when))) < 20.0
    for when in FULL_MOONS:
        a = tc.astronomical_arguments(when)
        assert abs(wrap(a["s"] - a["h"] - 180.0)) < 10.0
        assert abs(wrap(tc.equilibrium_argument("M2", when)
                        - tc.equilibrium_argument("S2", when))) < 20.0
    # and a week later (quarter moon) M2 and S2 are in quadrature: neap tide
    for when in NEW_MOONS:
        later = when + dt.timedelta(days=7.38)
        d = wrap(tc.equilibrium_argument("M2", later) - tc.equilibrium_argument("S2", later))
        assert abs(abs(d) - 180.0) < 20.0


def test_sun_at_march_equinox_and_node_at_major_standstill():
    # equinox 2000-03-20 07:35 UT: true longitude 0; mean within 2 deg
    h = tc.astronomical_arguments(np.datetime64("2000-03-20T07:35"))["h"]
    assert abs(wrap(h)) < 2.0
    # the node was at the vernal equinox (major lunar standstill) in mid 2006, and
    # regresses with a period of 18.61 years
    n = tc.astronomical_arguments(np.datetime64("2006-06-20"))["N"]
    assert abs(wrap(n)) < 10.0
    n0, n1 = (tc.astronomical_arguments(np.datetime64(d))["N"] for d in ("2006-06-20", "2006-12-20"))
    assert wrap(n1 - n0) == pytest.approx(-360.0 / 18.613 / 2, abs=0.2)


def test_argument_relations():
    # Schureman's compound relations: K1 + O1 = M2, K1 + P1 = S2
    when = np.datetime64("2012-09-09T03:17")
    v = {k: tc.equilibrium_argument(k, when) for k in NAMES}
    assert abs(wrap(v["K1"] + v["O1"] - v["M2"])) < 1e-9
    assert abs(wrap(v["K1"] + v["P1"] - v["S2"])) < 1e-9


# -- nodal factors ----------------------------------------------------------------

def schureman_nodal(n_deg):
    """Schureman (1958) f and u (deg) from the inclination I of the lunar orbit to
    the equator and the arcs nu, xi of the triangle equinox-node-intersection."""
    n = np.deg2rad(np.asarray(n_deg, dtype=float))
    w, i = np.deg2rad(23.452), np.deg2rad(5.145)     # obliquity; orbit on ecliptic
    big_i = np.arccos(np.cos(w) * np.cos(i) - np.sin(w) * np.sin(i) * np.cos(n))
    n = np.angle(np.exp(1j * n))
    half = np.tan(n / 2)
    # Napier's analogies: (N - xi + nu)/2 and (N - xi - nu)/2
    p = np.arctan(np.cos((w - i) / 2) / np.cos((w + i) / 2) * half)
    q = np.arctan(np.sin((w - i) / 2) / np.sin((w + i) / 2) * half)
    nu, xi = p - q, n - p - q
    s2i, si = np.sin(2 * big_i), np.sin(big_i)
    nu1 = np.arctan2(s2i * np.sin(nu), s2i * np.cos(nu) + 0.3347)
    nu2x2 = np.arctan2(si**2 * np.sin(2 * nu), si**2 * np.cos(2 * nu) + 0.0727)
    d = np.rad2deg
    return {
        "M2": (np.cos(big_i / 2) ** 4 / 0.9154, d(2 * xi - 2 * nu)),
        "O1": (si * np.cos(big_i / 2) ** 2 / 0.3800, d(2 * xi - nu)),
        "K1": (np.sqrt(0.8965 * s2i**2 + 0.6001 * s2i * np.cos(nu) + 0.1006), d(-nu1)),
        "K2": (np.sqrt(19.0444 * si**4 + 2.7702 * si**2 * np.cos(2 * nu) + 0.0981), d(-nu2x2)),
    }


def nodal_cycle():
    return np.datetime64("2000-01-01") + np.arange(0, 6800, 5) * np.timedelta64(1, "D")


def test_nodal_factors_match_schureman():
    times = nodal_cycle()
    exact = schureman_nodal(tc.astronomical_arguments(times)["N"])
    tol = {"M2": (5e-4, 0.05), "O1": (1e-3, 0.1), "K1": (1e-3, 0.05), "K2": (3e-3, 0.2)}
    for name, ref in [("M2", "M2"), ("N2", "M2"), ("O1", "O1"), ("Q1", "O1"),
                      ("K1", "K1"), ("K2", "K2")]:
        f, u = tc.nodal_factors(name, times)
        assert np.max(np.abs(f - exact[ref][0])) < tol[ref][0], name
        assert np.max(np.abs(wrap(u - exact[ref][1]))) < tol[ref][1], name
    for name in ("S2", "P1"):
        f, u = tc.nodal_factors(name, times)
        assert np.all(f == 1.0) and np.all(u == 0.0)


def test_nodal_ranges_over_a_cycle():
    # published ranges (Pugh 1987, Table 4.3): M2 0.963-1.037, K1 0.882-1.113,
    # O1 0.806-1.183; the cycle must also reach them
    times = nodal_cycle()
    ranges = {"M2": (0.962, 1.038, 0.965, 1.035), "K1": (0.88, 1.12, 0.885, 1.11),
              "O1": (0.80, 1.19, 0.81, 1.18)}
    for name, (lo, hi, reach_lo, reach_hi) in ranges.items():
        f, _ = tc.nodal_factors(name, times)
        assert lo <= f.min() < reach_lo and reach_hi < f.max() <= hi, name
    # M2 is smallest when the node is at the equinox (largest lunar declinations)
    f, _ = tc.nodal_factors("M2", np.datetime64("2006-06-20"))
    assert f < 0.965


def equilibrium_species(times):
    """Diurnal and semidiurnal parts of the degree-2 equilibrium tide at Greenwich,
    sum over moon and sun of w sin(2 delta) cos(H) and w cos(delta)^2 cos(2 H),
    from the mean elements: the moon on a circular orbit inclined 5.145 deg to the
    ecliptic with ascending node N, the sun on the ecliptic at h, w = 1 (moon) and
    0.46 (sun: mass ratio times the cube of the distance ratio)."""
    a = tc.astronomical_arguments(times)
    eps, inc = np.deg2rad(23.44), np.deg2rad(5.145)
    sidereal = np.deg2rad(a["T"] + a["h"])         # hour angle of the equinox
    diurnal = semidiurnal = 0.0
    for lon, lat, w in [(a["s"], np.arcsin(np.sin(inc) * np.sin(np.deg2rad(a["s"] - a["N"]))), 1.0),
                        (a["h"], 0.0, 0.46)]:
        lon = np.deg2rad(lon)
        dec = np.arcsin(np.sin(lat) * np.cos(eps) + np.cos(lat) * np.sin(eps) * np.sin(lon))
        ra = np.arctan2(np.sin(lon) * np.cos(eps) - np.tan(lat) * np.sin(eps), np.cos(lon))
        hour = sidereal - ra
        diurnal = diurnal + w * np.sin(2 * dec) * np.cos(hour)
        semidiurnal = semidiurnal + w * np.cos(dec) ** 2 * np.cos(2 * hour)
    return diurnal, semidiurnal


@pytest.mark.parametrize("start", [dt.datetime(2001, 4, 1, tzinfo=UTC),     # N ~ 90 mid-record
                                   dt.datetime(2010, 7, 1, tzinfo=UTC)])    # N ~ 270
def test_equilibrium_tide_has_zero_phase_lag(start):
    # The equilibrium tide (north of the equator) must come out with g = 0 for every
    # constituent: this checks the diurnal phase offsets and the sign of u (wrong u
    # signs would give 2u ~ 17 deg for K1 at these node longitudes).  Amplitude
    # ratios: Doodson's equilibrium amplitudes (K1/O1 1.408, P1/O1 0.466,
    # S2/M2 0.466, K2/M2 0.127), within the circular-orbit model's few per cent.
    t = np.arange(0.0, 370 * 86400.0, 3600.0)
    times = np.datetime64(start.replace(tzinfo=None), "s") + t.astype("timedelta64[s]")
    diurnal, semidiurnal = equilibrium_species(times)
    mid = start + dt.timedelta(days=185)
    a, g, _ = tc.harmonic_fit(t, diurnal, ["K1", "O1", "P1"], start, nodal_time=mid)
    assert np.max(np.abs(wrap(g))) < 1.0
    assert a[0] / a[1] == pytest.approx(1.408, rel=0.04)
    assert a[2] / a[1] == pytest.approx(0.466, rel=0.04)
    a, g, _ = tc.harmonic_fit(t, semidiurnal, ["M2", "S2", "K2"], start, nodal_time=mid)
    assert np.max(np.abs(wrap(g))) < 1.0
    assert a[1] / a[0] == pytest.approx(0.466, rel=0.04)
    assert a[2] / a[0] == pytest.approx(0.127, rel=0.04)


# -- prediction and analysis ------------------------------------------------------

START = dt.datetime(2021, 3, 1, tzinfo=UTC)
T15 = np.arange(0.0, 15 * 86400.0, 3600.0)


def test_elevation_against_direct_sum():
    # reference: V from the astronomical arguments at each instant, f and u at start
    names = ["M2", "K1", "O1", "N2"]
    amp = np.array([1.0, 0.3, 0.25, 0.2])
    g = np.array([56.0, 300.0, 250.0, 30.0])
    times = np.datetime64("2021-03-01T00:00", "s") + T15.astype("timedelta64[s]")
    ref = np.zeros(T15.size)
    for k, name in enumerate(names):
        f, u = tc.nodal_factors(name, START)
        v = tc.equilibrium_argument(name, times)
        ref += f * amp[k] * np.cos(np.deg2rad(v + u - g[k]))
    eta = tc.elevation(names, amp, g, T15, START)
    assert eta.shape == T15.shape
    assert np.max(np.abs(eta - ref)) < 1e-5
    # datetime64 start is the same instant
    eta64 = tc.elevation(names, amp, g, T15, np.datetime64("2021-03-01T00:00"))
    assert np.allclose(eta64, eta, atol=1e-12)


def test_elevation_shapes():
    rng = np.random.default_rng(1)
    amp = rng.uniform(0.1, 1.0, (5, 3))
    g = rng.uniform(0, 360, (5, 3))
    names = ["M2", "S2", "K1"]
    one = tc.elevation(names, amp, g, 7200.0, START)
    assert one.shape == (5,)
    many = tc.elevation(names, amp, g, T15[:10], START)
    assert many.shape == (5, 10)
    assert np.allclose(many[:, 2], one, atol=1e-12)
    single = tc.elevation(names, amp[0], g[0], 7200.0, START)
    assert isinstance(single, float) and single == pytest.approx(one[0], abs=1e-12)


def test_round_trip_exact_all_constituents():
    rng = np.random.default_rng(0)
    amp = rng.uniform(0.05, 1.2, (3, len(NAMES)))
    g = rng.uniform(5.0, 355.0, (3, len(NAMES)))
    series = tc.elevation(NAMES, amp, g, T15, START) + np.array([[0.1], [-0.2], [0.0]])
    # 15 days cannot separate S2/K2, K1/P1, M2/N2, O1/Q1 in real data: it warns
    with pytest.warns(RuntimeWarning, match="Rayleigh"):
        a, gg, mean = tc.harmonic_fit(T15, series, NAMES, START)
    assert a.shape == amp.shape and gg.shape == g.shape and mean.shape == (3,)
    assert np.max(np.abs(a - amp)) < 1e-9
    assert np.max(np.abs(wrap(gg - g))) < 1e-9
    assert np.allclose(mean, [0.1, -0.2, 0.0], atol=1e-9)
    assert np.all((gg >= 0) & (gg < 360))


def test_round_trip_with_noise():
    names = ["M2", "S2", "K1", "O1"]
    amp = np.array([0.97, 0.26, 0.30, 0.25])
    g = np.array([55.9, 110.0, 300.0, 250.0])
    rng = np.random.default_rng(42)
    clean = tc.elevation(names, amp, g, T15, START)
    noisy = clean + rng.normal(0.0, 0.05, (4, T15.size))        # 4 noisy copies
    with warnings.catch_warnings():
        warnings.simplefilter("error")             # 15 days resolve these four
        a, gg, mean = tc.harmonic_fit(T15, noisy, names, START)
    # standard error of a, b is ~ 0.05 * sqrt(2 / 360) = 0.004 m
    assert np.max(np.abs(a - amp)) < 0.02
    assert np.max(np.abs(wrap(gg - g)) * amp) < 0.02 * 57.3     # ~ 0.02 m along the phase
    assert np.max(np.abs(wrap(gg - g))) < 5.0
    assert np.max(np.abs(mean)) < 0.01


def test_round_trip_gaps_and_nodal_time():
    names = ["M2", "S2", "K1", "O1"]
    amp = np.array([[0.97, 0.26, 0.30, 0.25], [0.5, 0.1, 0.4, 0.3]])
    g = np.array([[55.9, 110.0, 300.0, 250.0], [10.0, 20.0, 30.0, 40.0]])
    mid = START + dt.timedelta(days=7.5)
    series = tc.elevation(names, amp, g, T15, START, nodal_time=mid)
    series[1, 50:80] = np.nan
    a, gg, _ = tc.harmonic_fit(T15, series, names, START, nodal_time=mid)
    assert np.max(np.abs(a - amp)) < 1e-9
    assert np.max(np.abs(wrap(gg - g))) < 1e-9
    # f, u at start instead of mid-record: a small, not zero, difference
    a2, gg2, _ = tc.harmonic_fit(T15, series, names, START)
    assert 0 < np.max(np.abs(a2 - amp)) < 5e-3
    assert np.max(np.abs(wrap(gg2 - g))) < 0.5

