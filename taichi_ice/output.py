"""Output variables, described once, and the writers of a run directory.

:data:`FIELD_VARS` and :data:`PARTICLE_VARS` give each variable's unit, long name and CF
standard name; the NetCDF writers, the in-memory dataset of :func:`taichi_ice.run` and the
pictures all read them from here.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import xarray as xr

# name: (units, long_name, CF standard_name or "")
FIELD_VARS = {
    "thickness": ("m", "mean sea-ice thickness N h_i (ice volume per unit area)",
                  "sea_ice_thickness"),
    "ice_thickness": ("m", "thickness of the ice-covered part h_i", ""),
    "concentration": ("1", "sea-ice concentration N", "sea_ice_area_fraction"),
    "u": ("m s-1", "sea-ice velocity, x-component, at cell centres", "sea_ice_x_velocity"),
    "v": ("m s-1", "sea-ice velocity, y-component, at cell centres", "sea_ice_y_velocity"),
    "mass": ("kg m-2", "sea-ice mass per unit area M", "sea_ice_amount"),
    "strength": ("N m-1", "ice strength P of Eq. (2) as a stress resultant", ""),
}

PARTICLE_VARS = {
    "x": ("m", "particle x position", "projection_x_coordinate"),
    "y": ("m", "particle y position", "projection_y_coordinate"),
    "u": ("m s-1", "particle velocity, x-component", "sea_ice_x_velocity"),
    "v": ("m s-1", "particle velocity, y-component", "sea_ice_y_velocity"),
    "mass": ("kg", "particle mass", ""),
    "ice_thickness": ("m", "particle ice thickness h_i", ""),
    "concentration": ("1", "particle concentration N", "sea_ice_area_fraction"),
    "smoothing_length": ("m", "SPH smoothing length l (Eq. 18)", ""),
    "density": ("kg m-2", "SPH areal mass density M (Eq. 17)", "sea_ice_amount"),
}


def _attrs(entry: tuple) -> dict:
    units, long_name, std = entry
    out = {"units": units, "long_name": long_name}
    if std:
        out["standard_name"] = std
    return out


def grid_snapshot(model) -> dict[str, np.ndarray]:
    """The model's cell-centre fields, each (ny, nx) -- y first, as plotted and as
    NetCDF readers expect."""
    g = model.grid
    u, v = g.cell_velocity()
    raw = {
        "thickness": g.thickness.to_numpy(),
        "ice_thickness": g.ice_thickness.to_numpy(),
        "concentration": g.concentration.to_numpy(),
        "u": u, "v": v,
        "mass": g.mass.to_numpy(),
        "strength": g.pressure.to_numpy(),
    }
    return {k: np.ascontiguousarray(a.T) for k, a in raw.items()}


class FieldSeries:
    """Field snapshots on (time, y, x): kept in memory, and appended to ``path`` when given
    (NetCDF4, flushed after every record so an interrupted run keeps what it wrote)."""

    def __init__(self, model, path: Path | None, attrs: dict):
        g = model.grid
        self.x, self.y = g.x_centres(), g.y_centres()
        self.attrs = attrs
        self.times: list[float] = []
        self.records: dict[str, list[np.ndarray]] = {k: [] for k in FIELD_VARS}
        self.path = Path(path) if path is not None else None
        self._nc = None
        if self.path is not None:
            import netCDF4
            nc = self._nc = netCDF4.Dataset(self.path, "w", format="NETCDF4")
            nc.setncatts(attrs)
            nc.createDimension("time", None)
            nc.createDimension("y", len(self.y))
            nc.createDimension("x", len(self.x))
            for name, vals, std, axis in (("x", self.x, "projection_x_coordinate", "X"),
                                          ("y", self.y, "projection_y_coordinate", "Y")):
                var = nc.createVariable(name, "f8", (name,))
                var.setncatts({"units": "m", "long_name": f"{name} of cell centres",
                               "standard_name": std, "axis": axis})
                var[:] = vals
            t = nc.createVariable("time", "f8", ("time",))
            t.setncatts({"units": "s", "long_name": "time since the start of the run",
                         "axis": "T"})
            for name, entry in FIELD_VARS.items():
                var = nc.createVariable(name, "f4" if name == "strength" else "f8",
                                        ("time", "y", "x"), zlib=True, complevel=1)
                var.setncatts(_attrs(entry))

    def append(self, time: float, snap: dict[str, np.ndarray]) -> None:
        self.times.append(float(time))
        for k in FIELD_VARS:
            self.records[k].append(snap[k])
        if self._nc is not None:
            n = len(self.times) - 1
            self._nc["time"][n] = time
            for k in FIELD_VARS:
                self._nc[k][n] = snap[k]
            self._nc.sync()

    def close(self) -> None:
        if self._nc is not None:
            self._nc.close()
            self._nc = None

    def dataset(self) -> xr.Dataset:
        ds = xr.Dataset(
            {k: (("time", "y", "x"), np.stack(v), _attrs(FIELD_VARS[k]))
             for k, v in self.records.items()},
            coords={"time": ("time", np.array(self.times),
                             {"units": "s", "long_name": "time since the start of the run"}),
                    "y": ("y", self.y, {"units": "m", "long_name": "y of cell centres"}),
                    "x": ("x", self.x, {"units": "m", "long_name": "x of cell centres"})},
            attrs=self.attrs)
        return ds


def particles_dataset(model, attrs: dict) -> xr.Dataset:
    data = model.particles.to_numpy()
    return xr.Dataset({k: (("particle",), data[k], _attrs(e)) for k, e in PARTICLE_VARS.items()},
                      attrs={**attrs, "time": model.time, "time_units": "s"})


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write a file through a temporary name and rename, so it is whole or absent."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def write_particles(path: Path, ds: xr.Dataset) -> None:
    tmp = path.with_name(path.name + ".tmp")
    ds.to_netcdf(tmp, format="NETCDF4")
    os.replace(tmp, path)


def write_summary(path: Path, summary: dict) -> None:
    atomic_write_bytes(path, (json.dumps(summary, indent=2) + "\n").encode())
