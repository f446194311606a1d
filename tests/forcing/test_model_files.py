"""Forcing and initial ice from files drive the model exactly as the equivalent case keys."""
import numpy as np
import pytest
import xarray as xr

from conftest import FIXED_SOLVE_TABLE
from taichi_ice.config import load_case
from taichi_ice.core.model import Model

BASE = {"domain": {"length_x": 20000.0, "length_y": 16000.0},
        "grid": {"dx": 2000.0}, "particles": {"per_cell": 2},
        "time": {"dt": 60.0, "duration": 600.0},
        "physics": {"coriolis": 1.4e-4}, "solver": FIXED_SOLVE_TABLE}


def _case(**sections):
    cfg = {k: dict(v) for k, v in BASE.items()}
    for k, v in sections.items():
        cfg.setdefault(k, {}).update(v)
    return load_case(cfg)


def _vector_file(path, u, v, kind, times=None):
    x = np.linspace(-1000.0, 21000.0, 12)
    y = np.linspace(-1000.0, 17000.0, 10)
    names = ("u", "v") if kind == "wind" else ("uo", "vo")
    if times is None:
        data = {n: (("y", "x"), np.full((10, 12), val), {"units": "m s-1"})
                for n, val in zip(names, (u, v))}
        coords = {}
    else:
        data = {n: (("time", "y", "x"), np.stack([np.full((10, 12), f(t)) for t in times]),
                    {"units": "m s-1"}) for n, f in zip(names, (u, v))}
        coords = {"time": ("time", np.asarray(times, float), {"units": "s"})}
    coords.update(x=("x", x, {"units": "m"}), y=("y", y, {"units": "m"}))
    xr.Dataset(data, coords=coords).to_netcdf(path)


def _state(m, steps=10):
    for _ in range(steps):
        m.step()
    return m.grid.thickness.to_numpy(), m.grid.u.to_numpy(), m.particles.to_numpy()["x"]


def test_files_reproduce_the_uniform_keys(cpu_arch, tmp_path):
    """Wind and current as NetCDF, ice as NetCDF, wind as CSV: the same run, bit for bit,
    as wind.speed / current.speed / ice.thickness."""
    _vector_file(tmp_path / "wind.nc", 10.0, -4.0, "wind")
    _vector_file(tmp_path / "cur.nc", 0.1, 0.05, "current")
    X, Y = np.meshgrid(np.linspace(-500, 20500, 8), np.linspace(-500, 16500, 7))
    # the thickness of the ice-covered part, as ice.thickness is (CF: mean where sea_ice)
    xr.Dataset({"thickness": (("y", "x"), np.full(X.shape, 30.0),
                              {"units": "cm", "standard_name": "sea_ice_thickness",
                               "cell_methods": "area: mean where sea_ice"}),
                "concentration": (("y", "x"), np.full(X.shape, 80.0), {"units": "%"})},
               coords={"x": ("x", X[0], {"units": "m"}), "y": ("y", Y[:, 0], {"units": "m"})}
               ).to_netcdf(tmp_path / "ice.nc")
    # 10 m/s toward +x and 4 m/s toward -y is a wind from 291.8 degrees
    speed, direction = float(np.hypot(10, 4)), float(np.degrees(np.arctan2(-10.0, 4.0)) % 360)
    (tmp_path / "wind.csv").write_text(
        f"time,speed [m/s],direction [degree]\n0,{speed!r},{direction!r}\n"
        f"600,{speed!r},{direction!r}\n")
    cur_speed = float(np.hypot(0.1, 0.05))
    cur_dir = float(np.degrees(np.arctan2(0.1, 0.05)))
    keys = _case(wind={"speed": speed, "direction": direction},
                 current={"speed": cur_speed, "direction": cur_dir},
                 ice={"thickness": 0.3, "concentration": 0.8})
    files = _case(wind={"file": str(tmp_path / "wind.nc")},
                  current={"file": str(tmp_path / "cur.nc")},
                  ice={"file": str(tmp_path / "ice.nc")})
    csv = _case(wind={"file": str(tmp_path / "wind.csv")},
                current={"file": str(tmp_path / "cur.nc")},
                ice={"file": str(tmp_path / "ice.nc")})
    ref = _state(Model(keys))
    for cfg in (files, csv):
        got = _state(Model(cfg))
        for a, b in zip(ref, got):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)


def test_gridded_wind_is_interpolated_in_time(cpu_arch, tmp_path):
    """A wind rising linearly in time: the model sees its value at the middle of each step."""
    x = np.linspace(-1000.0, 21000.0, 12)
    y = np.linspace(-1000.0, 17000.0, 10)
    t = np.array([0.0, 1200.0])
    u = np.stack([np.full((10, 12), 2.0), np.full((10, 12), 14.0)])
    xr.Dataset({"u": (("time", "y", "x"), u, {"units": "m s-1"}),
                "v": (("time", "y", "x"), np.zeros_like(u), {"units": "m s-1"})},
               coords={"time": ("time", t, {"units": "seconds"}), "x": ("x", x, {"units": "m"}),
                       "y": ("y", y, {"units": "m"})}).to_netcdf(tmp_path / "wind.nc")
    m = Model(_case(wind={"file": str(tmp_path / "wind.nc")}))
    for k in range(3):
        m.update_forcing()
        mid = m.time + 0.5 * m.dt
        np.testing.assert_allclose(m.grid.wind_u.to_numpy(), 2.0 + 12.0 * mid / 1200.0,
                                   rtol=1e-12)
        m.time += m.dt


@pytest.mark.parametrize("change, words", [
    ({"wind": {"file": "nope.nc"}}, "wind.file"),
    ({"domain": {"kind": "arctic", "length_x": 1e6, "length_y": 1e6}, "grid": {"dx": 1e5},
      "wind": {"kind": "arctic", "file": __file__}}, "wind.file"),
])
def test_file_keys_are_checked(change, words):
    from taichi_ice.config import ConfigError
    with pytest.raises(ConfigError, match=words.replace(".", r"\.")):
        _case(**change)


def test_udunits_and_noleap_files_give_the_same_run(cpu_arch, tmp_path):
    """Wind in km/h and current in cm s-1 on x, y in km, with times in milliseconds since a
    date of the noleap calendar: the same fields.nc, value for value, as the same data in
    m s-1, metres and seconds.  The run starts on 2004-03-01, after the Feb 29 noleap
    lacks: the file's records are on the run's clock by their dates, not elapsed time."""
    import taichi_ice
    x = np.arange(-1000.0, 21001.0, 2000.0)
    y = np.arange(-1000.0, 17001.0, 2000.0)
    # s from 2004-03-01 00:00 UTC; a record at -120 s would be noleap's Feb 28 23:58, on
    # the run's clock a day and two minutes before the start
    t = np.array([0.0, 180.0, 420.0])
    K, J, I = np.meshgrid(np.arange(t.size), np.arange(y.size), np.arange(x.size),
                          indexing="ij")
    # speeds whose km/h and cm s-1 values convert back to these doubles exactly
    wind_kmh = {"u": 18.0 * (1 + (I + J + K) % 3), "v": -18.0 * ((I * J + K) % 2)}
    current_cms = {"uo": 1.0 * (I + 2 * K), "vo": -2.0 * J + 3.0 * K}

    def write(path, data, units, km):
        """``data`` in ``units`` on x, y in km with noleap times in ms (km), or on x, y
        in metres with times in s since the run start."""
        scale, xy_units = (1e-3, "km") if km else (1.0, "m")
        time = ("time", (86400.0 + t) * 1e3, {"units": "milliseconds since 2004-02-28 00:00:00",
                                              "calendar": "noleap"}) if km else \
            ("time", t, {"units": "s"})
        xr.Dataset({n: (("time", "y", "x"), v, {"units": units}) for n, v in data.items()},
                   coords={"time": time, "x": ("x", x * scale, {"units": xy_units}),
                           "y": ("y", y * scale, {"units": xy_units})}).to_netcdf(path)

    write(tmp_path / "wind_ms.nc", {n: v / 3.6 for n, v in wind_kmh.items()}, "m s-1", False)
    write(tmp_path / "cur_ms.nc", {n: v / 100.0 for n, v in current_cms.items()}, "m s-1",
          False)
    write(tmp_path / "wind_kmh.nc", wind_kmh, "km/h", True)
    write(tmp_path / "cur_cms.nc", current_cms, "cm s-1", True)
    case = {**BASE, "time": {"dt": 60.0, "duration": 240.0,
                             "start": "2004-03-01T08:00:00+08:00"},
            "output": {"interval": 120.0, "pictures": False}}
    for name, wind, cur in (("ms", "wind_ms.nc", "cur_ms.nc"),
                            ("other", "wind_kmh.nc", "cur_cms.nc")):
        taichi_ice.run({**case, "wind": {"file": str(tmp_path / wind)},
                        "current": {"file": str(tmp_path / cur)}}, arch="cpu",
                       out=tmp_path / name)
    with xr.open_dataset(tmp_path / "ms" / "fields.nc") as ref, \
            xr.open_dataset(tmp_path / "other" / "fields.nc") as got:
        assert ref.sizes["time"] == 3
        xr.testing.assert_equal(ref.drop_attrs(), got.drop_attrs())
        u = ref["u"].isel(time=-1).values
        assert np.nanstd(u[u != 0]) > 1e-4          # the forcing is not uniform: it shows
