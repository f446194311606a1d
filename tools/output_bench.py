"""The output benchmark of ``tools/bench.py --output``: the writers of fields.nc alone.

Each configuration runs in a fresh process (its peak RSS is its own): a stand-in of the
model with the attributes the writers read (a basin of ``cells`` x ``cells`` cells of
2.5 km, a fifth of it land), and ten fields that change from record to record with the
texture of real ones -- smooth, with open water and compact ice where the concentration is
exactly 0 or 1, and round-off noise in every float.  It times
``FieldSeries.append`` for every record (the record file: layout, compression, write,
rename), then ``finish`` (the combine into fields.nc), and reports the wall time per record
(median, first and last tenth), the bytes per record and the peak RSS.

    python tools/output_bench.py --levels RUN/fields.nc   # zlib levels on a run's fields
    python tools/output_bench.py --overlap CELLS STEPS   # inline against background writes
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
    from taichi_ice.output.registry import ICE_FIELDS, SINGLE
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
    from taichi_ice.output import fields as output
    from taichi_ice.output.fields import FieldSeries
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
    from taichi_ice.output.registry import ICE_FIELDS, SINGLE
    raw = sum(cells * cells * (4 if k in SINGLE else 8) for k in ICE_FIELDS)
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


def levels(path: str, repeat: int = 3) -> list[dict]:
    """Re-write the last record of a run's fields.nc, tiled to about 1000 x 1000 cells, at
    each zlib level: the best of ``repeat`` write times and the file size (real fields
    compress far better than the stand-in's round-off-noise texture)."""
    import netCDF4
    import xarray as xr

    from taichi_ice.output.fields import tile
    with xr.open_dataset(path, decode_times=False) as ds:
        names = [k for k in ds.data_vars if ds[k].ndim == 3 and ds[k].dims[0] == "time"]
        last = {k: ds[k].isel(time=-1).values for k in names}
    reps = max(1, round(1000 / max(a.shape[0] for a in last.values())))
    rec = {k: np.tile(a, (reps, reps)) for k, a in last.items()}
    shape = next(iter(rec.values())).shape
    raw = sum(a.nbytes for a in rec.values())
    rows = []
    with tempfile.TemporaryDirectory(prefix="taichi_ice_levels_") as d:
        for level in (0, 1, 2, 4, 6, 9):
            best = float("inf")
            for _ in range(repeat):
                p = os.path.join(d, f"level{level}.nc")
                t0 = time.perf_counter()
                with netCDF4.Dataset(p, "w") as nc:
                    nc.createDimension("time", None)
                    nc.createDimension("y", shape[0])
                    nc.createDimension("x", shape[1])
                    for k, a in rec.items():
                        v = nc.createVariable(k, a.dtype, ("time", "y", "x"), zlib=level > 0,
                                              complevel=level, shuffle=True,
                                              chunksizes=(1, tile(shape[0]), tile(shape[1])))
                        v[0] = a
                best = min(best, time.perf_counter() - t0)
            size = os.path.getsize(p)
            rows.append({"level": level, "seconds": best, "MB": size / 1e6,
                         "ratio": raw / size, "MB_per_s": raw / 1e6 / best})
    print(f"{len(rec)} fields of {path}, tiled to {shape[0]} x {shape[1]} cells "
          f"({raw / 1e6:.1f} MB raw)")
    print("| zlib level | s per record | MB per record | compression | raw MB/s |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['level']} | {r['seconds']:.3f} | {r['MB']:.1f} | {r['ratio']:.2f}x | "
              f"{r['MB_per_s']:.0f} |")
    return rows


def overlap(cells: int, steps: int, arch: str = "cpu") -> dict:
    """A real model (a basin of ``cells``^2 cells of 1 km, 2 x 2 particles per cell) run
    for ``steps`` steps with a fields record after every step and tracks every step, with
    the writes inline and on the background thread, side by side in this process (after
    one untimed run that compiles the kernels): wall time per step and the time the steps
    were held by writes."""
    from taichi_ice import backend
    from taichi_ice.config import load_case
    from taichi_ice.driver.simulation import Simulation
    backend.init(arch)
    dt = 60.0

    def case(steps, background):
        return load_case({"case": {"name": "overlap"},
                          "domain": {"length_x": cells * 1000.0, "length_y": cells * 1000.0},
                          "grid": {"dx": 1000.0}, "particles": {"per_cell": 2},
                          "time": {"dt": dt, "duration": steps * dt},
                          "ice": {"thickness": 0.5}, "wind": {"speed": 10.0,
                                                              "direction": 240.0},
                          "physics": {"coriolis": 1.46e-4},
                          "output": {"interval": dt, "particle_interval": dt,
                                     "pictures": False, "background": background}})
    out = {"cells": cells, "steps": steps, "particles": 4 * cells * cells}
    with tempfile.TemporaryDirectory(prefix="taichi_ice_overlap_", dir=os.environ.get(
            "TAICHI_ICE_BENCH_DIR")) as d:
        Simulation(case(2, False), os.path.join(d, "warm")).run().close()
        for mode in ("inline", "background", "inline", "background"):
            sim = Simulation(case(steps, mode == "background"), os.path.join(d, mode))
            t0 = time.perf_counter()
            sim.run().close()
            wall = time.perf_counter() - t0
            s = sim.summary
            out.setdefault(mode, []).append({"wall_s": wall, "step_s": wall / steps,
                                             "held_s": s["output_wait_seconds"]})
    return out


DEFAULT = ([(256, n, 1) for n in (10, 100, 1000)]
           + [(c, 10, 1) for c in (512, 1024, 2560)]
           + [(1024, 10, level) for level in (0, 4, 9)])


if __name__ == "__main__":
    if sys.argv[1] == "--levels":
        levels(sys.argv[2])
    elif sys.argv[1] == "--overlap":
        print(json.dumps(overlap(int(sys.argv[2]), int(sys.argv[3])), indent=1))
    else:
        print(json.dumps(one(int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]))))
