"""Peak RSS of ``taichi-ice render RUN --movie`` against the number of records (a
maintainer's tool; issue 35: the movie reads the records one at a time).

    python tools/movie_rss.py [--records 10,100] [--cells 128]

For each record count it writes a synthetic basin run directory (a fields.nc of ice moving
east on ``--cells`` squared cells, NaN velocities in open water), runs the render command
in a fresh process and prints the process' peak RSS (``wait4``'s ``ru_maxrss``), the wall
time and the movie's size.  Flat memory: the peak at 100 records within a few MiB of the
peak at 10.
"""
import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def make_run(run_dir: Path, records: int, n: int) -> None:
    import xarray as xr
    from taichi_ice.config import load_case, to_toml
    cfg = load_case(ROOT / "cases" / "ridging.toml", check_files=False)
    lx = cfg["domain"]["length_x"]
    x = (np.arange(n) + 0.5) * lx / n
    X, _ = np.meshgrid(x, x)
    dims = ("time", "y", "x")
    edge = lx * 0.5 * np.arange(records)[:, None, None] / max(records - 1, 1)
    ice = X[None] >= edge
    th = np.where(ice, 0.2 * (0.5 + X / lx)[None] * lx / (lx - edge), 0.0)
    u = np.where(ice, 0.05, np.nan)
    ds = xr.Dataset({"thickness": (dims, th), "concentration": (dims, ice * 1.0),
                     "u": (dims, u), "v": (dims, np.zeros_like(u))},
                    coords={"time": ("time", 3600.0 * np.arange(records), {"units": "s"}),
                            "x": x, "y": x}, attrs={"configuration": to_toml(cfg)})
    run_dir.mkdir(parents=True)
    ds.to_netcdf(run_dir / "fields.nc")


def measure(run_dir: Path, extra: list) -> tuple[float, float]:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "taichi_ice", "render", str(run_dir),
                             "--movie", "--quiet", *extra], env=env,
                            stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"render failed in {run_dir}")
    return usage.ru_maxrss / 1024.0, time.perf_counter() - t0     # MiB (Linux: KiB)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--records", default="10,100")
    ap.add_argument("--cells", type=int, default=128)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for n in (int(v) for v in args.records.split(",")):
            run = Path(tmp) / f"run{n}"
            make_run(run, n, args.cells)
            rss, wall = measure(run, [])
            movie = next(run.glob("movie_thickness.*"))
            print(f"{n:5d} records ({args.cells}^2 cells): peak RSS {rss:7.1f} MiB, "
                  f"{wall:6.1f} s, {movie.name} {movie.stat().st_size / 1e6:.2f} MB")


if __name__ == "__main__":
    main()
