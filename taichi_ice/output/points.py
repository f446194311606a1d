"""Point time series (``output.series``), e.g. the JZ20-2 platform of the Bohai case.

Ice quantities at a point come from the particles with the Gaussian kernel of Eq. (6),
``f(r) = sum_k (m_k / M_k) f_k W(r - r_k, l)`` with W of Eq. (7) and l the transfer kernel
width: mean thickness N h_i and concentration N directly, the ice velocity as the
ice-area-weighted mean ``sum a_k N_k W u_k / sum a_k N_k W`` (a velocity is not additive,
and the plain sum would fade at the ice edge), h_i as thickness / concentration.  Sea level
and current are bilinear in the tide model's cell-centre fields.  Each point is written to
``series_<name>.nc`` and drawn in ``series_<name>.png``.
"""
import math
from pathlib import Path

import numpy as np
import taichi as ti
import xarray as xr

from ..config import ConfigError, parse_points  # noqa: F401  (parse_points: its home is config)
from ..core.kernels.funcs import x_scale
from ..domain.base import domain_of


@ti.kernel
def _gaussian_sums(g: ti.template(), p: ti.template(), x: float, y: float,
                   out: ti.template()):
    """Eq. (6) sums at (x, y): out = [sum a W N, sum a W N h_i, sum a W N u, sum a W N v]
    with a = m / M the particle's area in the kernels' plane."""
    for q in range(4):
        out[q] = 0.0
    l = g.kernel_width
    s = x_scale(g, y)
    ti.loop_config(serialize=p.deterministic)     # float atomics land in any order
    for k in range(p.n):
        r2 = (p.x[k] - x) ** 2 + (p.y[k] - y) ** 2
        if r2 < 16.0 * l * l and p.mass[k] > 0.0:
            w = p.mass[k] / p.density[k] / s * ti.exp(-r2 / (l * l)) / (3.141592653589793 * l * l)
            wn = w * p.concentration[k]
            out[0] += wn
            out[1] += wn * p.ice_thickness[k]
            out[2] += wn * p.u[k]
            out[3] += wn * p.v[k]

SERIES_VARS = {
    "thickness": ("m", "mean sea-ice thickness N h_i", "sea_ice_thickness"),
    "ice_thickness": ("m", "thickness of the ice-covered part h_i", ""),
    "concentration": ("1", "sea-ice concentration N", "sea_ice_area_fraction"),
    "u_ice": ("m s-1", "sea-ice velocity, x-component (eastward on a lonlat grid)",
              "sea_ice_x_velocity"),
    "v_ice": ("m s-1", "sea-ice velocity, y-component (northward on a lonlat grid)",
              "sea_ice_y_velocity"),
    "ice_speed": ("m s-1", "sea-ice speed", "sea_ice_speed"),
    "ssh": ("m", "sea-surface elevation of the tide model",
            "sea_surface_height_above_mean_sea_level"),
    "u_ocean": ("m s-1", "depth-averaged current, x-component", "sea_water_x_velocity"),
    "v_ocean": ("m s-1", "depth-averaged current, y-component", "sea_water_y_velocity"),
}

class PointSeries:
    """Samples of the model at named points, taken by :meth:`sample`."""

    def __init__(self, model, points: list, key: str = "output.series"):
        """``points``: [(name, a, b)] in the domain's point coordinates; ``key``: the case
        key that gave them, for the messages."""
        self.model = model
        g = model.grid
        self.points = []
        for name, a, b in points:
            x, y = domain_of(model).to_plane(a, b, g)
            x, y = float(x), float(y)
            if not (0.0 <= x <= g.length_x and 0.0 <= y <= g.length_y):
                raise ConfigError(f"key '{key}': point {name} at ({a:g}, {b:g}) is "
                                  "outside the domain; allowed: a point inside it")
            i = min(int(x / g.dx), g.nx - 1)
            j = min(int(y / g.dy), g.ny - 1)
            if model.land_mask[i, j]:
                raise ConfigError(f"key '{key}': point {name} at ({a:g}, {b:g}) is on "
                                  "land in the model grid; allowed: a water cell")
            self.points.append((name, a, b, x, y))
        self.sums = ti.field(float, 4)
        self.times: list = []
        self.data = {p[0]: {k: [] for k in SERIES_VARS} for p in self.points}

    def sample(self) -> None:
        m = self.model
        self.times.append(m.time)
        ocean = None
        if m.tide is not None:
            uo, vo = m.tide.cell_velocity()
            ocean = {"ssh": m.tide.eta.to_numpy(), "u_ocean": uo, "v_ocean": vo}
        for name, _, _, x, y in self.points:
            rec = self.data[name]
            for k, v in self._ice_at(x, y).items():
                rec[k].append(v)
            for k in ("ssh", "u_ocean", "v_ocean"):
                rec[k].append(self._bilinear(ocean[k], x, y) if ocean is not None else np.nan)

    def _ice_at(self, x, y) -> dict:
        nan = {k: np.nan for k in ("thickness", "ice_thickness", "concentration", "u_ice",
                                   "v_ice", "ice_speed")}
        m = self.model
        if m.particles is None:
            if not (m.ice_enabled and m.eulerian):
                return nan
            return self._grid_ice_at(x, y)
        _gaussian_sums(m.grid, m.particles, x, y, self.sums)
        wn, wh, wu, wv = (float(v) for v in self.sums.to_numpy())
        if wn <= 1e-12:
            return {**nan, "thickness": 0.0, "concentration": 0.0}
        u, v = wu / wn, wv / wn
        return {"thickness": wh, "concentration": wn, "ice_thickness": wh / wn,
                "u_ice": u, "v_ice": v, "ice_speed": math.hypot(u, v)}

    def _grid_ice_at(self, x, y) -> dict:
        """Eulerian transport: the grid's h, N and cell-centre velocity, bilinear."""
        g = self.model.grid
        uc, vc = g.cell_velocity()
        h = self._bilinear(g.thickness.to_numpy(), x, y)
        n = self._bilinear(g.concentration.to_numpy(), x, y)
        u, v = self._bilinear(uc, x, y), self._bilinear(vc, x, y)
        return {"thickness": h, "concentration": n,
                "ice_thickness": h / n if n > 1e-12 else np.nan,
                "u_ice": u, "v_ice": v, "ice_speed": math.hypot(u, v)}

    def _bilinear(self, f, x, y) -> float:
        g = self.model.grid
        fx = min(max(x / g.dx - 0.5, 0.0), g.nx - 1.0)
        fy = min(max(y / g.dy - 0.5, 0.0), g.ny - 1.0)
        i0, j0 = min(int(fx), g.nx - 2), min(int(fy), g.ny - 2)
        a, b = fx - i0, fy - j0
        return float((1 - a) * (1 - b) * f[i0, j0] + a * (1 - b) * f[i0 + 1, j0]
                     + (1 - a) * b * f[i0, j0 + 1] + a * b * f[i0 + 1, j0 + 1])

    def datasets(self, attrs: dict, period: bool = True) -> dict:
        """One CF-1.8 ``featureType = "timeSeries"`` dataset per point (a single station:
        scalar ``station_name`` with ``cf_role = "timeseries_id"`` and the point's ``lon``,
        ``lat`` on a lonlat grid, ``x``, ``y`` -- plus ``lon``, ``lat`` and the ``crs``
        grid mapping on the Arctic one -- as coordinates of every variable).  ``period``:
        also the ice velocity's dominant period (:func:`dominant_period`) as an attribute."""
        from .fields import without_coordinates
        from .variables import crs_attrs, position_attrs, time_attrs, var_attrs
        out = {}
        dom = domain_of(self.model)
        grid_mapping = dom.grid_mapping
        pos_attrs = position_attrs(self.model, "station")
        for name, a, b, _, _ in self.points:
            rec = self.data[name]
            data = {k: (("time",), np.asarray(rec[k], float), var_attrs(self.model, entry))
                    for k, entry in SERIES_VARS.items()}
            place = dom.place(a, b)
            coords = {"time": ("time", np.asarray(self.times, float), time_attrs(self.model)),
                      "station_name": ((), name, {"long_name": "station name",
                                                  "cf_role": "timeseries_id"})}
            coords.update({k: ((), float(v), pos_attrs[k]) for k, v in place.items()})
            if grid_mapping:        # located by lon, lat; x, y are station variables
                data.update({k: coords.pop(k) for k in ("x", "y")})
                data[grid_mapping] = ((), np.int32(0), crs_attrs())
            extra = {}
            if period:
                extra["ice_velocity_dominant_period_hours"] = round(
                    dominant_period(self.times, rec["u_ice"], rec["v_ice"]) / 3600.0, 3)
            extra["comment_series"] = __doc__.split("\n\n")[1].replace("\n", " ")
            ds = xr.Dataset(data, coords=coords,
                            attrs={**attrs, "featureType": "timeSeries",
                                   "station_name": name, **extra})
            ds["station_name"].encoding.update(dtype="S1", char_dim_name="name_strlen")
            out[name] = without_coordinates(ds)
        return out

    def write(self, out: Path, attrs: dict) -> list:
        """``series_<name>.nc`` for each point (written whole, through a temporary name)."""
        return write_stations(out, "series", self.datasets(attrs))


def write_stations(out: Path, prefix: str, datasets: dict) -> list:
    """``<prefix>_<name>.nc`` for each station's dataset (written whole, through a
    temporary name): the point series' and the structure loads' files."""
    from .fields import write_netcdf
    paths = []
    for name, ds in datasets.items():
        path = Path(out) / f"{prefix}_{name}.nc"
        write_netcdf(path, ds)
        paths.append(path)
    return paths


def dominant_period(t, u, v, periods=None) -> float:
    """Period (s) of the strongest oscillation of the velocity (u, v): the least-squares
    fit of a rotating or rectilinear sinusoid, mean and trend removed, scanned over
    ``periods`` (default 2 h to two thirds of the record)."""
    t = np.asarray(t, float)
    z = np.asarray(u, float) + 1j * np.asarray(v, float)
    ok = np.isfinite(z)
    t, z = t[ok], z[ok]
    if len(t) < 8:
        return float("nan")
    span = t[-1] - t[0]
    if periods is None:
        periods = np.linspace(2 * 3600.0, max(2 * span / 3, 3 * 3600.0), 800)
    best, best_p = -1.0, float("nan")
    for p in periods:
        w = 2 * math.pi / p
        basis = np.stack([np.ones_like(t), t - t.mean(), np.cos(w * t), np.sin(w * t)], axis=1)
        coef, *_ = np.linalg.lstsq(basis, np.stack([z.real, z.imag], axis=1), rcond=None)
        power = float(np.sum(coef[2:] ** 2))
        if power > best:
            best, best_p = power, float(p)
    return best_p


def resolved_period(t, u, v, min_cycles: float = 3.0) -> float:
    """:func:`dominant_period` where the series spans at least ``min_cycles`` of it, else
    NaN: a period fitted to less than a few cycles of the record is not resolved (12 h of
    series do not tell an 8 h period from a trend)."""
    t = np.asarray(t, float)
    per = dominant_period(t, u, v)
    if not np.isfinite(per) or t.size < 2 or (t[-1] - t[0]) < min_cycles * per:
        return float("nan")
    return per


def hours_from_start(t: np.ndarray) -> np.ndarray:
    """A series' time axis in hours from its first record (dates, or seconds)."""
    if np.issubdtype(t.dtype, np.datetime64):
        return (t - t[0]).astype("timedelta64[s]").astype(float) / 3600.0
    return np.asarray(t, float) / 3600.0
