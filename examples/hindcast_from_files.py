"""A hindcast from files: the shipped Bohai case (Liaodong Bay from 2004-01-22 13:40
UTC+8, ice and tides from its own files) driven by a gridded 10 m wind file in ERA5's
layout instead of its platform wind record.

    python examples/hindcast_from_files.py [--hours 6] [--out runs/hindcast]

Start from here with your own download: point ``wind.file`` at an ERA5 (or any CF) file
of ``u10``/``v10`` on (time, latitude, longitude); the reader takes its units, calendar,
descending latitudes and packing as they come (docs/forcing.md).  The wind file written
below is made up -- a northerly of 8 m/s turning to the north-east over the day,
stronger offshore -- on ERA5's 0.25 degree grid, hourly, in hours since 1900-01-01.
"""
from __future__ import annotations

import argparse
import datetime as dt
from pathlib import Path

import numpy as np
import xarray as xr

import taichi_ice
from taichi_ice import cases_data

START = dt.datetime(2004, 1, 22, 5, 40)          # the case's time.start in UTC


def era5_like_wind(path: Path, hours: float) -> Path:
    """``u10``/``v10`` in m s-1 on ERA5's layout, one record an hour from an hour before
    the start to an hour after the end."""
    lat = np.arange(41.5, 36.49, -0.25)            # ERA5: latitude from north to south
    lon = np.arange(117.0, 126.01, 0.25)
    base = START.replace(minute=0) - dt.timedelta(hours=1)
    n = int(np.ceil(hours)) + 3
    t_hours = np.array([(base + dt.timedelta(hours=k) - dt.datetime(1900, 1, 1))
                        / dt.timedelta(hours=1) for k in range(n)])
    turn = np.radians(45.0) * np.arange(n)[:, None, None] / 24.0     # N to NE in a day
    speed = 8.0 + 0.5 * (lon[None, None, :] - 117.0) + 0.0 * lat[None, :, None]
    u10 = (-speed * np.sin(turn)).astype("float32")      # blowing from the north,
    v10 = (-speed * np.cos(turn)).astype("float32")      # turning to the north-east
    ds = xr.Dataset(
        {"u10": (("time", "latitude", "longitude"), u10,
                 {"units": "m s**-1", "long_name": "10 metre U wind component"}),
         "v10": (("time", "latitude", "longitude"), v10,
                 {"units": "m s**-1", "long_name": "10 metre V wind component"})},
        coords={"time": ("time", t_hours, {"units": "hours since 1900-01-01 00:00:00.0",
                                           "calendar": "gregorian"}),
                "latitude": ("latitude", lat, {"units": "degrees_north"}),
                "longitude": ("longitude", lon, {"units": "degrees_east"})})
    ds.to_netcdf(path)
    return path


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hours", type=float, default=6.0, help="simulated hours")
    ap.add_argument("--out", default="runs/hindcast", help="folder for the case and run")
    ap.add_argument("--coarse", action="store_true",
                    help="0.2 degree cells, 2 x 2 particles a cell, no tidal spin-up (a "
                         "quick look; the tests use it)")
    args = ap.parse_args(argv)
    work = Path(args.out)
    case = work / "bohai.toml"
    if not case.exists():                  # the shipped case and its input files, to edit
        cases_data.copy("bohai", work)
    wind = era5_like_wind(work / "era5_wind.nc", args.hours)
    overrides = {"wind.file": str(wind.resolve()), "time.duration": args.hours * 3600.0,
                 "output.interval": 3600.0, "output.pictures": False}
    if args.coarse:
        overrides.update({"grid.dlon": 0.2, "grid.dlat": 0.2, "particles.per_cell": 2,
                          "tide.spinup": 0.0, "tide.ramp": 3600.0})
    res = taichi_ice.run(case, overrides, out=work / "run", progress=True)
    with res:
        jz = res.series["JZ20-2"]
        print(f"{res.fields.sizes['time']} records to {res.fields.time.values[-1]}; at "
              f"JZ20-2 the ice drifts at u = {float(jz['u_ice'][1:].mean()):+.3f}, "
              f"v = {float(jz['v_ice'][1:].mean()):+.3f} m/s on average (a northerly: "
              "southward) -> " + str(work / "run"))

if __name__ == "__main__":
    main()
