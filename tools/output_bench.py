"""The output benchmark of ``tools/bench.py --output``: the writers of fields.nc alone.

Each configuration runs in a fresh process (its peak RSS is its own): a stand-in of the
model with the attributes the writers read (a basin of ``cells`` x ``cells`` cells of
2.5 km, a fifth of it land), and ten fields that change from record to record with the
texture of real ones -- smooth, with open water and compact ice where the concentration is
exactly 0 or 1, and round-off noise in every float.  It times
``FieldSeries.append`` for every record (the record file: layout, compression, write,
rename), then ``finish`` (the combine into fields.nc), and reports the wall time per record
(median, first and last tenth), the bytes per record and the peak RSS.
"""
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from types import SimpleNamespace

import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")


def standin(cells: int, dx: float = 2500.0):
    from taichi_ice.config import load_case
    cfg = load_case({"case": {"name": "output_bench"},
                     "domain": {"length_x": cells * dx, "length_y": cells * dx},
                     "grid": {"dx": dx, "dy": dx}, "output": {"pictures": False}})
    x = (np.arange(cells) + 0.5) * dx
    X, Y = np.meshgrid(x, x, indexing="ij")
    land = (np.hypot(X - 0.2 * x[-1], Y - 0.8 * x[-1]) < 0.25 * x[-1]).astype(np.int32)
    grid = SimpleNamespace(x_centres=lambda: x, y_centres=lambda: x, x_origin=0.0,
                           y_origin=0.0)
    return SimpleNamespace(cfg=cfg, grid=grid, ice_enabled=True, tide=None, start=None,
                           geography=None, land_mask=land, solver=None)


def fields(model, k: int, rng) -> dict:
    """Record ``k``'s ten fields, (ny, nx) each."""
    from taichi_ice.output import ICE_FIELDS, SINGLE
    n = len(model.grid.x_centres())
    s = np.linspace(0.0, 6.0, n)
    phase = 0.05 * k
    wave = np.sin(s[None, :] + phase) * np.cos(0.7 * s[:, None] - phase)
    water = model.land_mask.T == 0
    conc = np.clip(0.5 + 0.8 * wave, 0.0, 1.0) * water
    out = {}
    for i, name in enumerate(ICE_FIELDS):
        f = (1.0 + 0.3 * i + wave) * conc
        f = f * (1.0 + 1e-9 * rng.standard_normal(f.shape))     # round-off texture
        out[name] = f.astype("f4" if name in SINGLE else "f8")
    out["concentration"] = conc
    return out


def one(cells: int, records: int, complevel: int) -> dict:
    """Time one configuration in this process (a JSON-able dict)."""
    from taichi_ice import output
    from taichi_ice.output import FieldSeries
    output.COMPLEVEL = complevel
    model = standin(cells)
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory(prefix="taichi_ice_bench_", dir=os.environ.get(
            "TAICHI_ICE_BENCH_DIR")) as d:
        fs = FieldSeries(model, d, {"title": "output benchmark"})
        times = []
        for k in range(records):
            snap = fields(model, k, rng)
            t0 = time.perf_counter()
            fs.append(float(k) * 3600.0, snap)
            times.append(time.perf_counter() - t0)
            del snap
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
        size = sum(p.stat().st_size for p in os.scandir(os.path.join(d, "records")))
        t0 = time.perf_counter()
        path = fs.finish()
        combine = time.perf_counter() - t0
        total = os.path.getsize(path)
    tenth = max(1, records // 10)
    raw = sum(a.nbytes for a in fields(model, 0, rng).values())
    return {"cells": cells, "records": records, "complevel": complevel,
            "median_s": statistics.median(times),
            "first_tenth_s": statistics.median(times[:tenth]),
            "last_tenth_s": statistics.median(times[-tenth:]),
            "record_MB": size / records / 1e6, "raw_record_MB": raw / 1e6,
            "combine_s_per_record": combine / records, "fields_nc_MB": total / 1e6,
            "peak_rss_MB": rss}


def table(configs, budget: float | None = None) -> list[dict]:
    """Each (cells, records, complevel) in its own process; prints a markdown row as soon
    as it is done."""
    print("| cells | records | zlib level | s per record (median) | first 10 % | last 10 % "
          "| last / first | MB per record (raw) | combine s per record | peak RSS MB |",
          flush=True)
    print("|" + "---|" * 10, flush=True)
    rows = []
    end = time.monotonic() + budget if budget else None
    for cells, records, level in configs:
        left = None if end is None else end - time.monotonic()
        if left is not None and left < 1:
            print(f"| {cells}² | {records} | {level} | not run: budget spent |", flush=True)
            continue
        cmd = [sys.executable, os.path.abspath(__file__), str(cells), str(records), str(level)]
        env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
        try:
            r = subprocess.run(cmd, capture_output=True, text=True, timeout=left, env=env)
        except subprocess.TimeoutExpired:
            print(f"| {cells}² | {records} | {level} | stopped at the budget |", flush=True)
            continue
        if r.returncode:
            print(f"| {cells}² | {records} | {level} | failed: "
                  f"{r.stderr.strip().splitlines()[-1:]} |", flush=True)
            continue
        row = json.loads(r.stdout.strip().splitlines()[-1])
        rows.append(row)
        print(f"| {cells}² | {records} | {level} | {row['median_s']:.4g} | "
              f"{row['first_tenth_s']:.4g} | {row['last_tenth_s']:.4g} | "
              f"{row['last_tenth_s'] / row['first_tenth_s']:.2f} | {row['record_MB']:.3g} "
              f"({row['raw_record_MB']:.3g}) | {row['combine_s_per_record']:.3g} | "
              f"{row['peak_rss_MB']:.0f} |", flush=True)
    return rows


DEFAULT = ([(256, n, 1) for n in (10, 100, 1000)]
           + [(c, 10, 1) for c in (512, 1024, 2560)]
           + [(1024, 10, level) for level in (0, 4, 9)])


if __name__ == "__main__":
    print(json.dumps(one(int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]))))
