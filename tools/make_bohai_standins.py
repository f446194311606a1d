"""Write the STAND-IN wind series and initial-ice file of ``cases/bohai.toml``.

The paper drove its Liaodong Bay run with the wind measured at the JZ20-2 platform and
started it from NOAA satellite images of 2004-01-22; neither is public.  These files stand
in for them, built from the documented assumptions below, and are read through the same
readers (``wind.file``, ``ice.file``) that a forecaster's real records and ice charts
would go through.  Replace them with real data for a forecast.

Wind (``wind_jz20-2_standin.csv``): hourly, 2004-01-22 13:00 to 2004-01-25 14:00 Beijing
time (UTC+8).  A winter-monsoon northerly, the situation the paper describes ("the ice edge
drifts south under northerly wind"): direction 0 deg (from the north) swinging +-25 deg
with a 36 h period, speed 7 m/s with a diurnal +-2 m/s.  Synthetic, not a measurement.

Ice (``ice_standin_20040122.nc``): 0.05 deg grid over the whole Bohai case domain.  Ice in
Liaodong Bay only, north of an edge at 39.6 N (the January floe edge lies 57-74 nautical
miles from the bay head, roughly 39.2-39.9 N); concentration 0.95 in the bay falling to
0.80 over the 0.3 deg next to the edge (the paper: mostly 80-100 %); thickness 10 cm at
the edge rising linearly to 20 cm at 40.9 N (January level ice 10-20 cm), i.e. about 15 cm
at JZ20-2 (40.5 N).  Defined over land too, so that every coastal cell of the model finds
values whatever the coastline's resolution.  Synthetic, not an observation.

    python tools/make_bohai_standins.py [--out cases/bohai]
"""
import argparse
import datetime as dt
import math
from pathlib import Path

import numpy as np
import xarray as xr

EDGE_LAT, HEAD_LAT = 39.6, 40.9
H_EDGE, H_HEAD = 0.10, 0.20
C_BAY, C_EDGE, MARGIN = 0.95, 0.80, 0.3


def wind_rows():
    t0 = dt.datetime(2004, 1, 22, 13, 0)
    for k in range(75):
        hours = k - 0.0
        speed = 7.0 + 2.0 * math.sin(2 * math.pi * hours / 24.0)
        direction = (25.0 * math.sin(2 * math.pi * hours / 36.0)) % 360.0
        yield (t0 + dt.timedelta(hours=k)).strftime("%Y-%m-%dT%H:%M"), speed, direction


def write_wind(path: Path) -> None:
    lines = ["# STAND-IN wind series for the Liaodong Bay case (cases/bohai.toml).",
             "# stand_in: true",
             "# location: JZ20-2 platform, 121.35E 40.5N (121 21' E, 40 30' N)",
             "# time_zone: UTC+08:00 (Beijing time; times below carry no offset and take "
             "the case's time.start offset)",
             "# description: synthetic winter-monsoon northerly, direction 0 +- 25 deg "
             "(36 h period), speed 7 +- 2 m/s (diurnal); NOT a measurement - the JZ20-2 "
             "records are not public",
             "# made_by: tools/make_bohai_standins.py",
             "time,speed [m/s],direction [degree]"]
    lines += [f"{t},{s:.2f},{d:.1f}" for t, s, d in wind_rows()]
    path.write_text("\n".join(lines) + "\n")


def ice_fields(lon, lat):
    LON, LAT = np.meshgrid(lon, lat)                       # (lat, lon)
    liaodong = (LAT >= EDGE_LAT) & (LON > 119.6) & (LON < 122.6)
    frac = np.clip((LAT - EDGE_LAT) / (HEAD_LAT - EDGE_LAT), 0.0, 1.0)
    thick = np.where(liaodong, H_EDGE + (H_HEAD - H_EDGE) * frac, 0.0)
    conc = np.where(liaodong, C_EDGE + (C_BAY - C_EDGE)
                    * np.clip((LAT - EDGE_LAT) / MARGIN, 0.0, 1.0), 0.0)
    return thick, conc


def write_ice(path: Path) -> None:
    lon = np.round(np.arange(117.5, 125.5 + 1e-9, 0.05), 6)
    lat = np.round(np.arange(37.0, 41.0 + 1e-9, 0.05), 6)
    thick, conc = ice_fields(lon, lat)
    ds = xr.Dataset(
        {"thickness": (("lat", "lon"), thick.astype(np.float32),
                       {"units": "m", "standard_name": "sea_ice_thickness",
                        "cell_methods": "area: mean where sea_ice",   # h_i, not N h_i
                        "long_name": "ice thickness h_i (stand-in)"}),
         "concentration": (("lat", "lon"), conc.astype(np.float32),
                           {"units": "1", "standard_name": "sea_ice_area_fraction",
                            "long_name": "ice concentration (stand-in)"})},
        coords={"lon": ("lon", lon, {"units": "degrees_east", "standard_name": "longitude"}),
                "lat": ("lat", lat, {"units": "degrees_north", "standard_name": "latitude"})},
        attrs={"title": "STAND-IN initial sea ice of Liaodong Bay, 2004-01-22 13:40 UTC+8",
               "stand_in": "true",
               "source": "synthetic, tools/make_bohai_standins.py; NOT an observation - the "
                         "NOAA images used by the paper are not public",
               "comment": __doc__.split("\n\n")[3].replace("\n", " "),
               "Conventions": "CF-1.8"})
    ds.to_netcdf(path, encoding={k: {"zlib": True, "_FillValue": np.float32(np.nan)}
                                 for k in ("thickness", "concentration")})


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("cases/bohai"))
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    write_wind(args.out / "wind_jz20-2_standin.csv")
    write_ice(args.out / "ice_standin_20040122.nc")


if __name__ == "__main__":
    main()
