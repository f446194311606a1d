"""Peak memory of a gridded wind read for a run: 1 day against 30 days of hourly ERA5.

Writes an ERA5-layout file (``valid_time``, ``latitude`` 90 .. 40 descending, ``longitude``
0 .. 359.75, hourly, int16 packed with scale_factor/add_offset and compressed, as the CDS
delivers an Arctic area request) of N days, then in a fresh child process per N opens it
with :func:`taichi_ice.forcing.gridded.read_vector_netcdf` for the Arctic's EPSG:3413 faces
(the 25 km grid of cases/arctic.toml: 256 x 256 cells), prepares both components and steps
through the run hour by hour asking for the wind at every half hour, as the model does.
It prints the child's peak RSS (VmHWM) and wall time per N.  The reader holds the
rows the faces use and two records; the records are checked once at the start in blocks
of bounded size, so the peak should not grow with the file's length.

    python tools/forcing_rss.py                   # 1 and 30 days at 0.25 deg, 25 km
    python tools/forcing_rss.py --days 1 30 365 --step 0.5 --dx 50000
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def write_era5(path: Path, days: int, step: float) -> None:
    """An hourly ERA5-layout Arctic file: a wind turning slowly with time and longitude."""
    import netCDF4
    lat = np.arange(90.0, 40.0 - 1e-9, -step)
    lon = np.arange(0.0, 360.0 - 1e-9, step)
    LAT, LON = np.meshgrid(np.radians(lat), np.radians(lon), indexing="ij")
    with netCDF4.Dataset(path, "w") as ds:
        ds.createDimension("valid_time", None)
        ds.createDimension("latitude", lat.size)
        ds.createDimension("longitude", lon.size)
        t = ds.createVariable("valid_time", "i8", ("valid_time",))
        t.units, t.calendar, t.standard_name = ("seconds since 1970-01-01",
                                                "proleptic_gregorian", "time")
        for name, values, units in (("latitude", lat, "degrees_north"),
                                    ("longitude", lon, "degrees_east")):
            v = ds.createVariable(name, "f8", (name,))
            v.units, v[:] = units, values
        comps = {}
        for name, long in (("u10", "10 metre U wind component"),
                           ("v10", "10 metre V wind component")):
            v = ds.createVariable(name, "i2", ("valid_time", "latitude", "longitude"),
                                  zlib=True, complevel=1, fill_value=np.int16(-32767),
                                  chunksizes=(1, lat.size, lon.size))
            v.scale_factor, v.add_offset = 30.0 / 32000.0, 0.0
            v.units, v.long_name = "m s**-1", long
            comps[name] = v
        start = 1_104_537_600                     # 2005-01-01T00:00:00Z
        for k in range(24 * days + 1):
            phase = 2 * np.pi * k / 240.0
            t[k] = start + 3600 * k
            comps["u10"][k] = 10.0 * np.cos(LON + phase) * np.cos(LAT)
            comps["v10"][k] = 10.0 * np.sin(LON - phase) * np.cos(LAT)


def arctic_faces(dx: float):
    """EPSG:3413 positions (m) of the x- and y-faces of cases/arctic.toml at ``dx``."""
    x0 = y0 = -3.2e6
    n = round(6.4e6 / dx)
    xf, yc = x0 + np.arange(n + 1) * dx, y0 + (np.arange(n) + 0.5) * dx
    xc, yf = x0 + (np.arange(n) + 0.5) * dx, y0 + np.arange(n + 1) * dx
    return np.meshgrid(xf, yc, indexing="ij"), np.meshgrid(xc, yf, indexing="ij")


def peak_rss_mib() -> float:
    """This process's peak RSS: Linux's VmHWM (``ru_maxrss`` keeps the parent's peak
    across fork and exec, so a child started by a big process would report that)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0     # kB on Linux


def child(path: str, days: int, dx: float) -> dict:
    """Open, prepare and step through the file: peak RSS (MiB) and wall time (s)."""
    from datetime import datetime, timezone
    from taichi_ice.forcing.gridded import read_vector_netcdf
    t0 = time.perf_counter()
    duration = 86400.0 * days
    f = read_vector_netcdf(path, "wind.file", "wind",
                           datetime(2005, 1, 1, tzinfo=timezone.utc), duration, "xy",
                           crs="EPSG:3413", fill_distance=2.0, cell=dx)
    (ux, uy), (vx, vy) = arctic_faces(dx)
    f.prepare("u", ux, uy, "u")
    f.prepare("v", vx, vy, "v")
    t1 = time.perf_counter()
    total = 0.0
    for t in np.arange(900.0, duration, 1800.0):
        total += float(f.at(t, "u")[0, 0] + f.at(t, "v")[0, 0])
    t2 = time.perf_counter()
    rss = peak_rss_mib()
    return {"days": days, "records": len(f.times), "window_nodes": f._window.size,
            "rss_mib": round(rss, 1), "open_s": round(t1 - t0, 2),
            "steps_s": round(t2 - t1, 2), "check": total}


def measure(days_list, step: float, dx: float, folder: Path) -> list[dict]:
    out = []
    for days in days_list:
        path = folder / f"era5_{days}d.nc"
        write_era5(path, days, step)
        r = subprocess.run([sys.executable, __file__, "--child", str(path), str(days),
                            str(dx)], capture_output=True, text=True, check=True)
        res = json.loads(r.stdout.strip().splitlines()[-1])
        res["file_mib"] = round(path.stat().st_size / 2 ** 20, 1)
        path.unlink()
        out.append(res)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--days", type=int, nargs="+", default=[1, 30])
    ap.add_argument("--step", type=float, default=0.25, help="grid step of the file, deg")
    ap.add_argument("--dx", type=float, default=25000.0, help="model cell, m")
    ap.add_argument("--child", nargs=3, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        print(json.dumps(child(a.child[0], int(a.child[1]), float(a.child[2]))))
        return 0
    with tempfile.TemporaryDirectory(prefix="forcing_rss_") as tmp:
        for res in measure(a.days, a.step, a.dx, Path(tmp)):
            print(f"{res['days']:4d} days: {res['records']:5d} records "
                  f"({res['file_mib']} MiB on disk), window {res['window_nodes']} nodes: "
                  f"peak RSS {res['rss_mib']} MiB, open+check {res['open_s']} s, "
                  f"{res['steps_s']} s for the run's {48 * res['days']} steps")
    return 0


if __name__ == "__main__":
    sys.exit(main())
