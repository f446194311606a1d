"""Tidal constants of the Bohai tide model at tide gauges, against published values.

    python tools/tide_gauges.py [--case cases/bohai.toml] [--days 30] [--arch cpu]
                                [--markdown validation/bohai_tides.md]

Runs the case's tide model alone (``ice.enabled = false``) for ``--days`` after its spin-up,
fits M2, S2, K1 and O1 (taichi_ice.ocean.constituents.harmonic_fit, Greenwich phase lags, nodal
corrections at the record's middle) to the sea level of the water cell nearest to each
gauge, and prints a table against the measured constants (TICON-4, from GESLA-4 / UHSLC,
as listed in shared/data/bohai/README.md) and against NAO.99b inside the Bohai Sea, where
no public gauge constants were found.  Used for the README's gauge comparison.
"""
import argparse
import datetime as dt
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

NAMES = ("M2", "S2", "K1", "O1")
# measured constants: amplitude (m), Greenwich phase (degrees) -- TICON-4
GAUGES = {
    "Dalian": (121.658, 38.925, {"M2": (0.970, 55.9), "S2": (0.304, 101.3),
                                 "K1": (0.256, 241.3), "O1": (0.181, 210.2)}),
    "Laohutan": (121.683, 38.867, {"M2": (0.984, 53.3), "S2": (0.313, 99.8),
                                   "K1": (0.253, 240.6), "O1": (0.178, 210.1)}),
}


def nearest_water(geo, lon, lat):
    """Index and distance (km) of the water cell nearest to (lon, lat)."""
    LON, LAT = np.meshgrid(geo.lon, geo.lat, indexing="ij")
    d = np.hypot((LON - lon) * 111.2 * math.cos(math.radians(lat)), (LAT - lat) * 111.2)
    d = np.where(geo.land == 0, d, np.inf)
    i, j = np.unravel_index(np.argmin(d), d.shape)
    return int(i), int(j), float(d[i, j])


def run(case: str, days: float, arch: str, overrides=(), region=(117.5, 122.0, 37.0, 41.0)):
    from taichi_ice import backend
    from taichi_ice.ocean import constituents
    from taichi_ice.config import load_case, start_datetime
    from taichi_ice.core.model import Model
    from taichi_ice.ocean.tide import read_constants
    backend.init(arch)
    cfg = load_case(case, ["ice.enabled=false", f"time.duration={days * 86400.0}",
                           "time.dt=1800.0", "tide.substeps=6", *overrides])
    m = Model(cfg)
    geo = m.geography
    start = start_datetime(cfg)
    t, eta = [], []
    for _ in range(round(cfg["time"]["duration"] / cfg["time"]["dt"])):
        m.step()
        t.append(m.time)
        eta.append(m.tide.eta.to_numpy())
    t, eta = np.array(t), np.stack(eta, axis=-1)                  # (nx, ny, nt)
    middle = start + dt.timedelta(seconds=float(t.mean()))
    amp, pha, _ = constituents.harmonic_fit(t, eta, list(NAMES), start, nodal_time=middle)
    rows = []
    for name, (lon, lat, obs) in GAUGES.items():
        i, j, dist = nearest_water(geo, lon, lat)
        rows.append((name, f"TICON-4 gauge {lon:.3f}E {lat:.3f}N", dist,
                     {c: (amp[i, j, k], pha[i, j, k]) for k, c in enumerate(NAMES)}, obs))
    lon, lat, a, g = read_constants(cfg["tide"]["file"], [c.lower() for c in NAMES])
    for q in range(len(lon)):
        if not (region[0] < lon[q] < region[1] and region[2] < lat[q] < region[3]):
            continue
        i, j, dist = nearest_water(geo, lon[q], lat[q])
        if dist > 10.0:
            continue
        rows.append((f"NAO.99b {lon[q]:.2f}E {lat[q]:.2f}N", "model, not a gauge", dist,
                     {c: (amp[i, j, k], pha[i, j, k]) for k, c in enumerate(NAMES)},
                     {c: (a[q, k], g[q, k]) for k, c in enumerate(NAMES)}))
    return rows, cfg


def table(rows) -> str:
    out = ["| point | reference | cell distance (km) | "
           + " | ".join(f"{c} model / ref (m, deg)" for c in NAMES) + " |",
           "|---|---|---|" + "---|" * len(NAMES)]
    for name, ref, dist, mod, obs in rows:
        cells = []
        for c in NAMES:
            (am, gm), (ao, go) = mod[c], obs[c]
            dg = (gm - go + 180.0) % 360.0 - 180.0
            cells.append(f"{am:.2f} / {ao:.2f}, {gm:.0f} / {go:.0f} ({dg:+.0f})")
        out.append(f"| {name} | {ref} | {dist:.1f} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default=str(ROOT / "cases" / "bohai.toml"))
    ap.add_argument("--days", type=float, default=30.0)
    ap.add_argument("--arch", default="cpu")
    ap.add_argument("--markdown", help="also write the table to this file")
    ap.add_argument("--set", dest="overrides", action="append", default=[],
                    metavar="KEY=VALUE", help="override a case key (as taichi-ice run)")
    ap.add_argument("--region", default="117.5,122.0,37.0,41.0",
                    help="lon_min,lon_max,lat_min,lat_max of the NAO.99b points listed "
                         "(default: the Bohai Sea proper)")
    args = ap.parse_args(argv)
    rows, cfg = run(args.case, args.days, args.arch, args.overrides,
                    [float(v) for v in args.region.split(",")])
    text = (f"Tide model of `{Path(args.case).name}` alone, {args.days:g} days after a "
            f"{cfg['tide']['spinup'] / 86400:g}-day spin-up, 1800 s steps; harmonic fit of "
            "M2, S2, K1, O1 (Greenwich phase lags; in brackets model minus reference).\n\n"
            + table(rows) + "\n")
    print(text)
    if args.markdown:
        Path(args.markdown).parent.mkdir(parents=True, exist_ok=True)
        Path(args.markdown).write_text(text)


if __name__ == "__main__":
    main()
