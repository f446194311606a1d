"""The forcing sources (taichi_ice.forcing.sources): each fills the grid's wind, current and
sea level with what its formula gives, and launches kernels only where the field changes
(a launch counts in the model's launch total, kept in checkpoints)."""
import math

import numpy as np

from taichi_ice.core.grid import Grid
from taichi_ice.forcing import idealized, sources


class Series:
    """A wind series linear in time, as forcing/series.py's, in closed form."""

    def __init__(self, u0, du, v0, dv):
        self.u0, self.du, self.v0, self.dv = u0, du, v0, dv

    def at(self, t):
        return self.u0 + self.du * t, self.v0 + self.dv * t


class Counter:
    def __init__(self):
        self.n = 0

    def __call__(self, kernel, *args):
        kernel(*args)
        self.n += 1


def _grid():
    return Grid(5, 4, 1000.0, 2000.0)


def test_vectors_point_where_the_conventions_say(arch):
    # meteorological: a wind from the north-east blows toward the south-west
    u, v = sources.wind_vector(10.0, 45.0)
    assert math.isclose(u, -10.0 / math.sqrt(2)) and math.isclose(v, -10.0 / math.sqrt(2))
    # oceanographic: a current toward the east
    u, v = sources.current_vector(0.3, 90.0)
    assert math.isclose(u, 0.3) and abs(v) < 1e-15


def test_steady_wind_is_set_once_and_a_perturbation_rides_on_it(arch, fp_tol):
    g, launch = _grid(), Counter()
    # the case keys' vector, scaled
    w = sources.Wind(sources.SteadyWind(3.0, -4.0), 2.0, None, launch)
    w.start(g)
    for t in (0.0, 100.0, 500.0):
        w.fill(g, t)
    assert launch.n == 0
    assert np.all(g.wind_u.to_numpy() == 3.0) and np.all(g.wind_v.to_numpy() == -4.0)
    p = sources.Wind(sources.SteadyWind(3.0, -4.0), 2.0, Series(1.0, 0.01, 0.0, -0.02),
                     launch)
    p.start(g)
    for t in (0.0, 100.0, 500.0):            # never accumulates: base + perturbation(t)
        p.fill(g, t)
        np.testing.assert_allclose(g.wind_u.to_numpy(), 3.0 + 1.0 + 0.01 * t, rtol=fp_tol)
        np.testing.assert_allclose(g.wind_v.to_numpy(), -4.0 - 0.02 * t, rtol=fp_tol)
    assert launch.n == 3


def test_series_wind_is_scaled_and_perturbed_each_step(arch, fp_tol):
    g, launch = _grid(), Counter()
    w = sources.Wind(sources.SeriesWind(Series(5.0, 0.1, -1.0, 0.0)), 0.5,
                     Series(0.0, 0.0, 2.0, 0.001), launch)
    w.start(g)
    w.fill(g, 200.0)
    np.testing.assert_allclose(g.wind_u.to_numpy(), 0.5 * (5.0 + 20.0), rtol=fp_tol)
    np.testing.assert_allclose(g.wind_v.to_numpy(), 0.5 * -1.0 + 2.2, rtol=fp_tol)
    assert launch.n == 1


def test_kernel_wind_is_scaled_in_place_only_when_that_changes_it(arch, fp_tol):
    g, launch = _grid(), Counter()
    t = 0.3 * idealized.HUNKE_PERIOD
    s = math.sin(2 * math.pi * 0.3) - 3.0
    x = np.arange(6)[:, None] * 1000.0 / 5000.0
    y = (np.arange(4)[None, :] + 0.5) * 2000.0 / 8000.0
    hunke_u = 5.0 + s * np.sin(2 * np.pi * x) * np.sin(np.pi * y)
    plain = sources.Wind(sources.FieldWind(sources.KernelWind(idealized.hunke_wind, launch)),
                         1.0, None, launch)
    plain.fill(g, t)
    np.testing.assert_allclose(g.wind_u.to_numpy(), hunke_u, rtol=fp_tol)
    assert launch.n == 1                      # no scale-and-add for the identity
    scaled = sources.Wind(sources.FieldWind(sources.KernelWind(idealized.hunke_wind, launch)),
                          0.25, Series(-1.0, 0.0, 0.0, 0.0), launch)
    scaled.fill(g, t)
    np.testing.assert_allclose(g.wind_u.to_numpy(), 0.25 * hunke_u - 1.0, rtol=fp_tol,
                               atol=fp_tol)
    assert launch.n == 3


def test_current_steady_arrays_and_a_varying_field(arch):
    g = _grid()
    u = np.arange(6 * 4, dtype=float).reshape(6, 4)
    v = -np.arange(5 * 5, dtype=float).reshape(5, 5)
    c = sources.Current((u, v))
    c.start(g)
    c.fill(g, 10.0)
    assert np.array_equal(g.current_u.to_numpy(), u)
    assert np.array_equal(g.current_v.to_numpy(), v)

    class Field:                              # a gridded file's at(t, component)
        def at(self, t, comp):
            return np.full((6, 4) if comp == "u" else (5, 5), t if comp == "u" else -t)

    c = sources.Current((0.1, 0.2), sources.GriddedField(Field(), "current"))
    c.start(g)
    assert np.all(g.current_u.to_numpy() == 0.1) and np.all(g.current_v.to_numpy() == 0.2)
    c.fill(g, 7.0)
    assert np.all(g.current_u.to_numpy() == 7.0) and np.all(g.current_v.to_numpy() == -7.0)
