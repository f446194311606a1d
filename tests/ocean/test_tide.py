"""The 2-D shallow-water tide model against analytic solutions and conservation laws."""
import math

import numpy as np
import pytest

from taichi_ice.ocean.tide import (Metric, Tide, channel_amplitude, fit_amplitude,
                             interpolate_constants, open_edge_cells, single_constituent)

H, T, A0, G = 10.0, 44714.16, 0.5, 9.81
K = 2 * math.pi / T / math.sqrt(G * H)


def channel_run(kl, steps_per_period=50, ramp_periods=10, fit_periods=20, dx=2000.0):
    """Fitted amplitude along a channel forced at its west cell, closed at x = L."""
    nx, ny = int(round(kl / K / dx + 0.5)), 4
    depth = np.full((nx, ny), H)
    op = open_edge_cells(depth > 0, "west")
    tide = Tide(depth, op, Metric.plane(ny, dx, dx, 0.0), single_constituent(op.sum(), A0, T),
                dt=T / steps_per_period, ramp=ramp_periods * T)
    ts, es = [], []
    for n in range(steps_per_period * (ramp_periods + fit_periods)):
        tide.step()
        if n >= steps_per_period * ramp_periods and n % 2:        # 25 samples a period
            ts.append(tide.time)
            es.append(tide.eta.to_numpy()[:, 1].copy())
    amp, _ = fit_amplitude(np.array(ts), np.array(es).T, T)
    x = (np.arange(nx) + 0.5) * dx
    return amp, channel_amplitude(x, nx * dx, 0.5 * dx, H, T, A0), tide


@pytest.mark.parametrize("kl", [0.5, 1.0, 1.3, 2.0])
def test_closed_channel_amplitude_matches_analytic(cpu_arch, kl):
    """Linear, frictionless: a(x) = a0 |cos k(L-x) / cos k(L-x0)|, within 3 % of the peak
    everywhere along the channel (measured: under 1 %)."""
    amp, ref, tide = channel_run(kl)
    assert abs(K * (tide.nx - 0.5) * 2000.0 - kl) < 0.03
    err = np.max(np.abs(amp - ref)) / ref.max()
    assert err < 0.03, (kl, err)
    assert abs(amp[-1] / ref[-1] - 1.0) < 0.03          # the closed end: a0 / |cos kL|
    # the solution stays one-dimensional across the channel
    assert np.ptp(tide.eta.to_numpy(), axis=1).max() < 1e-9


def test_friction_damps_the_channel(cpu_arch):
    """With bottom drag the closed-end amplification falls below the frictionless one."""
    nx, ny, dx = 71, 4, 2000.0
    depth = np.full((nx, ny), H)
    op = open_edge_cells(depth > 0, "west")
    amps = []
    for r in (0.0, 0.0025):
        tide = Tide(depth, op, Metric.plane(ny, dx, dx, 0.0), single_constituent(op.sum(), A0, T),
                    dt=T / 50, ramp=3 * T, friction=r)
        ts, es = [], []
        for n in range(50 * 8):
            tide.step()
            if n >= 50 * 5:
                ts.append(tide.time)
                es.append(tide.eta.to_numpy()[-1, 1])
        amps.append(fit_amplitude(np.array(ts), np.array(es), T)[0])
    assert amps[1] < 0.9 * amps[0]


def _closed_basin(metric, ny, nx=24, friction=0.0025, advection=True):
    depth = np.full((nx, ny), 30.0)
    depth[:3, :5] = 0.0                                   # a block of land
    depth[10:12, 10:14] = 0.0
    tide = Tide(depth, np.zeros_like(depth, bool), metric, single_constituent(0, 0.0, T),
                dt=600.0, friction=friction, advection=advection)
    X, Y = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    eta0 = 0.8 * np.exp(-((X - 15) ** 2 + (Y - 6) ** 2) / 8.0) * (depth > 0)
    tide.eta.from_numpy(eta0)
    return tide, depth


def test_volume_is_conserved_on_a_sphere(cpu_arch):
    """Finite-volume continuity with row-dependent dx (a 0.1-degree grid at 38-40 N),
    Coriolis from latitude, friction and advection: the volume sum(eta * area) of a
    closed basin stays constant to round-off while the bump spreads."""
    ny = 20
    lat_c = np.radians(38.0 + (np.arange(ny) + 0.5) * 0.1)
    lat_v = np.radians(38.0 + np.arange(ny + 1) * 0.1)
    dl = 6371000.0 * math.radians(0.1)
    metric = Metric(dl * np.cos(lat_c), dl * np.cos(lat_v), dl, 1.458e-4 * np.sin(lat_c),
                    1.458e-4 * np.sin(lat_v))
    tide, depth = _closed_basin(metric, ny)
    v0 = tide.volume(metric.dxc, metric.dy)
    peak0 = float(tide.eta.to_numpy().max())
    for _ in range(200):
        tide.step()
    eta = tide.eta.to_numpy()
    assert np.isfinite(eta).all()
    assert abs(tide.volume(metric.dxc, metric.dy) - v0) < 1e-10 * abs(v0)
    assert eta.max() < 0.5 * peak0                         # it did spread
    assert np.all(eta[depth == 0] == 0.0)                  # land stays dry


def test_gravity_wave_speed(cpu_arch):
    """A long-wave front from a step in a flat channel travels at sqrt(g H)."""
    nx, ny, dx = 400, 4, 1000.0
    depth = np.full((nx, ny), H)
    tide = Tide(depth, np.zeros_like(depth, bool), Metric.plane(ny, dx, dx, 0.0),
                single_constituent(0, 0.0, T), dt=20.0)
    eta0 = np.zeros((nx, ny))
    eta0[:50] = 0.01                                       # small: linear
    tide.eta.from_numpy(eta0)
    steps = 600                                            # 12000 s
    for _ in range(steps):
        tide.step()
    eta = tide.eta.to_numpy()[:, 1]
    x = (np.arange(nx) + 0.5) * dx
    # the step splits into two half-height waves; the right-going front is where the
    # plateau of 0.005 m falls through 0.0025 m
    front = x[np.nonzero(eta > 0.0025)[0].max()]
    expect = 50 * dx + math.sqrt(G * H) * steps * 20.0
    assert abs(front - expect) < 3 * dx, (front, expect)


def test_constants_interpolate_as_complex_amplitudes():
    """Phases 350 and 10 degrees average to 0, not 180; the nearest point dominates."""
    lon = np.array([120.0, 120.5])
    lat = np.array([38.0, 38.0])
    amp = np.array([[1.0], [1.0]])
    ph = np.array([[350.0], [10.0]])
    a, g = interpolate_constants(lon, lat, amp, ph, np.array([120.25]), np.array([38.0]), "t")
    assert abs(a[0, 0] - math.cos(math.radians(10))) < 1e-9
    assert min(g[0, 0], 360 - g[0, 0]) < 1e-9
    a, g = interpolate_constants(lon, lat, amp, ph, np.array([120.0]), np.array([38.0]), "t")
    assert abs(g[0, 0] - 350.0) < 1e-3


def test_tide_runs_on_every_backend(arch):
    """The channel on each backend against the cpu f64 reference of the same set-up."""
    from taichi_ice import backend
    nx, ny, dx = 36, 4, 2000.0
    depth = np.full((nx, ny), H)
    op = open_edge_cells(depth > 0, "west")
    metric = Metric.plane(ny, dx, dx, 1e-4)
    tide = Tide(depth, op, metric, single_constituent(op.sum(), A0, T), dt=T / 50,
                ramp=T, friction=0.0025, advection=True)
    for _ in range(100):
        tide.step()
    eta = tide.eta.to_numpy()
    assert np.isfinite(eta).all()
    # reference: the same physics in f64 numpy is the cpu backend itself; compare the
    # closed-end value with the cpu run stored on first use
    ref = _CPU_REF.setdefault("eta", eta if backend.current()["arch"] == "cpu" else None)
    if ref is not None:
        assert np.max(np.abs(eta - ref)) < 2e-4 * np.max(np.abs(ref))


_CPU_REF: dict = {}
