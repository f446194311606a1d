"""Diagnosis: why the grid N of the fast cells next to the shoal basin's flaw lead falls.

Runs the landfast shoal basin of validate_landfast.py and prints, every ``--every`` hours,
for the particles seeded in cell columns 4..7 (x = 4-8 km): their x-displacement, own N,
density / density0, l / l0, h_i / h0; the grid N of the column (row mean) and a numpy
rebuild of it from the particles (sum of w m / (rho h_i) / area), split into the part from
the particles' moves and the part from their h_i (the ridging cap), and the moves' part by
the particles' seeding column; the faces' U and T_b; and the share of each face in the
G2P velocity of the particles of columns 5 and 6.  Grid N depends on the particles'
positions and h_i only (P2G adds ``(m / M) N = m / (rho_i h_i)``), not on their SPH density.

    python tools/sph_edge_diag.py                       # 14 m/s, 36 h
    python tools/sph_edge_diag.py --ice-east 7000       # no ice east of 7 km at the start
    python tools/sph_edge_diag.py --still-water         # G2P sees no open-water velocity
    python tools/sph_edge_diag.py --wind 0 --flat 10 --cols 14,15 --rows 12,16 \
        --set physics.dynamics=prescribed --set prescribed.kind=uniform \
        --set prescribed.speed=0                        # a floe at rest: the SPH edge
"""
import argparse
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import validate_landfast as vl  # noqa: E402

RHO = 910.0     # physics.rho_ice default (set from the case in main)


def wx_cells(x, nx, dx=1000.0, l=1000.0, R=2):
    """Row weights (n, nx) of P2G's normalised, wall-folded 1-D Gaussian."""
    base = np.floor(x / dx).astype(int)
    W = np.zeros((len(x), nx))
    a = np.arange(-R, R + 1)
    cells = base[:, None] + a[None, :]
    w = np.exp(-(((cells + 0.5) * dx - x[:, None]) / l) ** 2)
    w /= w.sum(1, keepdims=True)
    cells = np.where(cells < 0, -cells - 1, cells)
    cells = np.where(cells >= nx, 2 * nx - 1 - cells, cells)
    for k in range(2 * R + 1):
        np.add.at(W, (np.arange(len(x)), cells[:, k]), w[:, k])
    return W


def face_weights(x, dx=1000.0, l=1000.0, R=2):
    """(faces (n, 2R+1), weights) of G2P's normalised Gaussian on the x-faces (no walls)."""
    base = np.floor(x / dx + 0.5).astype(int)
    faces = base[:, None] + np.arange(-R, R + 1)[None, :]
    w = np.exp(-((faces * dx - x[:, None]) / l) ** 2)
    return faces, w / w.sum(1, keepdims=True)


def grid_n(x, area, nx, ly):
    return (wx_cells(x, nx) * area[:, None]).sum(0) / (1000.0 * ly)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--wind", type=float, default=14.0)
    ap.add_argument("--hours", type=float, default=36.0)
    ap.add_argument("--every", type=float, default=3.0)
    ap.add_argument("--ice-east", type=float, default=vl.X_ICE, help="ice west of this x (m)")
    ap.add_argument("--flat", type=float, default=0.0,
                    help="if > 0: uniform depth (m) and no seabed stress")
    ap.add_argument("--cols", default="3,4,5,6,7")
    ap.add_argument("--rows", default="", help="lo,hi (km): N per lattice column")
    ap.add_argument("--set", action="append", default=[], help="section.key=value (float)")
    ap.add_argument("--still-water", action="store_true",
                    help="zero U on open-water faces after each solve (before G2P)")
    ap.add_argument("--focus", type=int, default=5)
    a = ap.parse_args()
    vl.X_ICE = a.ice_east
    out = Path(tempfile.mkdtemp())
    if a.flat:
        depth = lambda x: np.full_like(x, a.flat)  # noqa: E731
    else:
        depth = lambda x: np.where(x < vl.XG, vl.H_SHOAL, vl.H_DEEP)  # noqa: E731
    cfg = vl._shoal_case(out, a.wind, depth, a.hours)
    if a.flat:
        cfg["physics"]["seabed_stress"] = False
    for kv in a.set:
        k, v = kv.split("=")
        sec, key = k.split(".")
        cfg[sec][key] = v if v.isalpha() else float(v)
    global RHO
    RHO = cfg["physics"]["rho_ice"]
    cols = [int(c) for c in a.cols.split(",")]
    nx = round(vl.LX / vl.DX)
    state = {}

    def snap(m):
        p = m.particles.to_numpy(m.particles.NAMES + ("density0", "smoothing_length0"))
        t = m.time / 3600.0
        if "x0" not in state:
            state.update(x0=p["x"].copy(), area0=p["mass"] / (RHO * p["ice_thickness"]))
        x0, area0 = state["x0"], state["area0"]
        area = p["mass"] / (RHO * p["ice_thickness"])
        gN = m.grid.concentration.to_numpy().mean(1)
        u = m.grid.u.to_numpy()
        rebuilt = grid_n(p["x"], area, nx, vl.LY)
        moved = grid_n(p["x"], area0, nx, vl.LY)
        start = grid_n(x0, area0, nx, vl.LY)
        print(f"t = {t:5.1f} h  extent {vl._extent(m):.0f} km  "
              f"max|u| faces 5..8: " + " ".join(f"{np.abs(u[i]).max():.1e}" for i in (5, 6, 7, 8)))
        for c in cols:
            g = (x0 >= c * 1000.0) & (x0 < (c + 1) * 1000.0)
            if not g.any():
                continue
            d = p["x"][g] - x0[g]
            print(f"  col {c}: dx mean {d.mean():8.2f} m  max {np.abs(d).max():8.2f}  "
                  f"N mean {p['concentration'][g].mean():.4f} min {p['concentration'][g].min():.4f}  "
                  f"M/M0 {np.mean(p['density'][g] / p['density0'][g]):.4f}  "
                  f"l/l0 {np.mean(p['smoothing_length'][g] / p['smoothing_length0'][g]):.3f}  "
                  f"h/h0 {np.mean(area0[g] / area[g]):.4f} | grid N {gN[c]:.4f} "
                  f"rebuilt {rebuilt[c]:.4f} (start {start[c]:.4f}; moves {moved[c] - start[c]:+.4f}, "
                  f"h_i {rebuilt[c] - moved[c]:+.4f})")
        tb = m.grid.seabed_u.to_numpy()[:, 0] if hasattr(m.grid, "seabed_u") else None
        ur = u.mean(1)
        print("  row-mean u at faces 4..10: " + " ".join(f"{ur[i]:+.1e}" for i in range(4, 11)))
        if tb is not None:
            print("  T_b at faces 4..9 (N/m2): " + " ".join(f"{tb[i]:.3f}" for i in range(4, 10))
                  + f"   grid h (m) cells 4..7: " + " ".join(
                      f"{v:.4f}" for v in m.grid.thickness.to_numpy().mean(1)[4:8]))
        for c in (5, 6):
            g = (x0 >= c * 1000.0) & (x0 < (c + 1) * 1000.0)
            f, w = face_weights(p["x"][g])
            contrib = {}
            for i in range(3, 12):
                contrib[i] = float(np.mean(np.sum(np.where(f == i, w, 0.0), 1) * ur[i]))
            print(f"  col {c} particles: mean u {p['u'][g].mean():+.2e}; G2P share by face: "
                  + " ".join(f"{i}:{v:+.1e}" for i, v in contrib.items() if v != 0.0))
        if a.rows:
            lo, hi = (float(v) * 1000.0 for v in a.rows.split(","))
            for xr in np.unique(x0[(x0 >= lo) & (x0 < hi)]):
                g = x0 == xr
                print(f"  lattice column x0 = {xr / 1000:6.2f} km: N {p['concentration'][g].mean():.4f} "
                      f"M/M0 {np.mean(p['density'][g] / p['density0'][g]):.4f} "
                      f"l/l0 {np.mean(p['smoothing_length'][g] / p['smoothing_length0'][g]):.3f} "
                      f"dx {np.mean(p['x'][g] - xr):+.3f} m")
            print("  grid N cells: " + " ".join(f"{i}:{gN[i]:.4f}" for i in range(int(lo // 1000), int(hi // 1000) + 2)))
        c = a.focus
        parts = []
        for o in range(c - 3, c + 5):
            g = (x0 >= o * 1000.0) & (x0 < (o + 1) * 1000.0)
            dm = grid_n(p["x"][g], area0[g], nx, vl.LY)[c] - grid_n(x0[g], area0[g], nx, vl.LY)[c]
            parts.append(f"{o}:{dm:+.4f}")
        print(f"  cell {c} grid-N change from moves, by origin column: " + " ".join(parts))
        sys.stdout.flush()

    from taichi_ice import backend
    from taichi_ice.core.model import Model
    backend.init("cpu", "f64", threads=1)
    backend.restart()
    m = Model(cfg)
    if a.still_water:
        # counterfactual: G2P sees no velocity on faces of open water (both cells N < 0.05)
        solve = m.solver.solve

        def solve_then_still(dt, first):
            res = solve(dt, first)
            u, n = m.grid.u.to_numpy(), m.grid.concentration.to_numpy()
            nf = np.zeros_like(u)
            nf[1:-1] = np.maximum(n[1:], n[:-1])
            u[nf < 0.05] = 0.0
            m.grid.u.from_numpy(u)
            return res
        m.solver.solve = solve_then_still
    snap(m)
    every = round(a.every * 3600.0 / cfg["time"]["dt"])
    for k in range(round(cfg["time"]["duration"] / cfg["time"]["dt"])):
        m.step()
        if (k + 1) % every == 0:
            snap(m)


if __name__ == "__main__":
    main()
