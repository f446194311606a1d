"""A run from in-memory xarray Datasets: the wind and the initial ice made in Python (or
read, cut and fixed with xarray from whatever source) go straight to
``taichi_ice.run(..., inputs=...)``, without writing files yourself.

    python examples/run_from_datasets.py [--hours 2] [--out runs/datasets]

Each Dataset is read exactly as a NetCDF file of the same content would be (the package
writes it to ``OUT/inputs/``, where a resumed run finds it again; with ``out=None`` to a
temporary folder): the same variable names, units and checks as ``wind.file``,
``current.file``, ``ice.file`` and ``ocean.bathymetry`` (docs/forcing.md).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import xarray as xr

import taichi_ice

CASE = {                                    # a 40 km x 30 km basin of 2 km cells
    "case": {"name": "datasets"},
    "domain": {"length_x": 40e3, "length_y": 30e3},
    "grid": {"dx": 2000.0},
    "particles": {"per_cell": 2},
    "time": {"dt": 120.0},
    "output": {"interval": 1800.0, "pictures": False, "series": "centre@20000,15000"},
}


def wind(hours: float) -> xr.Dataset:
    """A westerly freshening from 8 to 14 m/s, stronger in the east, every 30 min."""
    x, y = np.linspace(0.0, 40e3, 9), np.linspace(0.0, 30e3, 7)
    t = np.arange(0.0, hours * 3600.0 + 1801.0, 1800.0)
    T, _, X = np.meshgrid(t, y, x, indexing="ij")
    u = 8.0 + 6.0 * T / max(t[-1], 1.0) + 2.0 * X / 40e3
    return xr.Dataset({"u": (("time", "y", "x"), u, {"units": "m s-1"}),
                       "v": (("time", "y", "x"), np.zeros_like(u), {"units": "m s-1"})},
                      coords={"time": ("time", t, {"units": "seconds"}),
                              "x": ("x", x, {"units": "m"}), "y": ("y", y, {"units": "m"})})


def ice() -> xr.Dataset:
    """Thicker ice in the west (50 cm to 20 cm), 90 % cover, in the units of a model
    file (cm and %).  SIMIP's ``sithick`` is the thickness of the ice-covered part (its
    cell mean is 0.9 times it); a cell-mean thickness would be ``sivol``, or any name with
    ``cell_methods = "area: mean"`` (docs/forcing.md, initial ice by meaning)."""
    x, y = np.linspace(0.0, 40e3, 9), np.linspace(0.0, 30e3, 7)
    Y, X = np.meshgrid(y, x, indexing="ij")
    return xr.Dataset({"sithick": (("y", "x"), 50.0 - 30.0 * X / 40e3, {"units": "cm"}),
                       "siconc": (("y", "x"), np.full_like(X, 90.0), {"units": "%"})},
                      coords={"x": ("x", x, {"units": "m"}), "y": ("y", y, {"units": "m"})})


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hours", type=float, default=2.0, help="simulated hours")
    ap.add_argument("--out", default="runs/datasets", help="run directory ('none': keep "
                                                          "the output in memory)")
    args = ap.parse_args(argv)
    out = None if args.out.lower() == "none" else Path(args.out)
    res = taichi_ice.run(CASE, {"time.duration": args.hours * 3600.0}, out=out,
                         inputs={"wind.file": wind(args.hours), "ice.file": ice()})
    with res:
        f = res.fields
        area = CASE["grid"]["dx"] ** 2
        volume = f["thickness"].sum(("x", "y")) * area            # m3 of ice
        c = res.series["centre"]
        print(f"ice volume {float(volume[0]) / 1e6:.4g} -> {float(volume[-1]) / 1e6:.4g} "
              f"million m3 (conserved); at the centre the ice drifts east at "
              f"{float(c['u_ice'][-1]):.3f} m/s" + (f" -> {out}" if out else ""))


if __name__ == "__main__":
    main()
