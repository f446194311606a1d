"""A parameter sweep on Dask, with the ice load on a structure: how the peak load on a
conical platform leg depends on the wind speed and on the ice's flexural strength.

    python examples/sweep_on_dask.py [--hours 1] [--workers 2] [--out runs/sweep]
    python examples/sweep_on_dask.py --scheduler tcp://10.0.0.5:8786     # a cluster

Each member is one run of the same small case with one combination of the swept values
(a full factorial, the last list varying fastest); the members run on a LocalCluster of
``--workers`` processes, or on a running ``dask.distributed`` scheduler.  The ensemble
directory holds every member's run, ``ensemble.zarr`` (all members on a ``member``
axis, the swept values as coordinates) and ``statistics.nc``, whose ``load_force_peak``
is each member's largest ice force on the structure (docs/ensembles.md, docs/loads.md).
The same from the command line: ``taichi-ice ensemble OUT/sweep.toml --workers 2``.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import xarray as xr

from taichi_ice.driver.ensemble import load_ensemble, run_ensemble

CASE = """\
[case]
name = "sweep"
description = "ice against a conical leg in a 16 km basin, wind from the west"

[domain]
length_x = 16000.0
length_y = 8000.0

[grid]
dx = 2000.0

[time]
dt = 60.0
duration = {duration}

[output]
interval = 600.0
pictures = false
loads_interval = 60.0

[ice]
thickness = 0.3
concentration = 0.9

[wind]
speed = 15.0
direction = 270.0

[[structure]]
name = "leg"
kind = "cone"
x = 12000.0
y = 4000.0
diameter = 8.0

[ensemble]
percentiles = [10, 50, 90]

[ensemble.perturb]
"wind.speed" = [10.0, 20.0]
"structure.leg.flexural_strength" = [0.5e6, 0.7e6]
"""


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hours", type=float, default=1.0, help="simulated hours per member")
    ap.add_argument("--workers", type=int, default=2, help="LocalCluster processes")
    ap.add_argument("--scheduler", help="a running dask.distributed scheduler's address")
    ap.add_argument("--out", default="runs/sweep", help="folder of the case and ensemble")
    args = ap.parse_args(argv)
    work = Path(args.out)
    work.mkdir(parents=True, exist_ok=True)
    case = work / "sweep.toml"
    case.write_text(CASE.format(duration=args.hours * 3600.0))
    res = run_ensemble(load_ensemble(case), work / "ensemble", scheduler=args.scheduler,
                       workers=None if args.scheduler else args.workers, dashboard=None)
    if res.failed:
        raise SystemExit(f"{len(res.failed)} members failed: {res.failed}")
    with xr.open_dataset(res.statistics) as st:
        peak = st["load_force_peak"].sel(structure="leg").load()
    with xr.open_zarr(res.store) as ens:
        speed = ens["wind_speed"].values
        strength = ens["structure_leg_flexural_strength"].values
    for i in range(peak.sizes["member"]):
        print(f"member {i}: wind {speed[i]:4.1f} m/s, flexural strength "
              f"{strength[i] / 1e6:.1f} MPa -> peak ice force {float(peak[i]) / 1e3:7.2f} kN")


if __name__ == "__main__":
    main()
