"""Benchmark of full half-steps on a synthetic ice-covered basin (a maintainer's tool).

    python tools/bench.py --particles 1e6 [--arch cpu] [--fp f64] [--steps 5] --json
    python tools/bench.py --table [--arch cpu]          # sweep N, then the roofline
    python tools/bench.py --roofline --particles 1e6    # each phase against the machine
    python tools/bench.py --particles 1e6 --peers       # + NumPy and Numba baselines
    python tools/bench.py --particles 1e6 --compare-deterministic   # its cost, side by side
    python tools/bench.py --particles 1e6 --compare-p2g --arch vulkan --modes atomic,block
    python tools/bench.py --particles 1e6 --compare-methods   # the momentum solvers' work
    python tools/bench.py --compare-methods --box 8000 --warm 36 --methods picard,jfnk
    python tools/bench.py --output [--configs 256x10x1,2560x10x1]   # the fields writer
    python tools/bench.py --startup [--before ../main]   # time to the first step

The basin is square, ``--per-cell`` squared particles per 1 km cell, compact 0.5 m ice
(Shen strength) under a 10 m/s wind from 240 degrees, with Coriolis.  After ``--warm``
steps (compilation, a moving ice cover), it times ``--steps`` steps as the model runs
them, fused, with its phase timers on (``Model.timers``, each phase synchronised:
``step_phases``; the median step over two is the half-step's time), and then the same
half-step split into one kernel per phase (``Model.stage_calls``), each timed on its own
(``phases``).  ``--table`` runs each N in a fresh process (so each row's peak RSS is its
own).  ``--peers`` runs the transfer phases written plainly in
NumPy and Numba (``tools/baselines.py``) on the same particles, checks they agree with
taichi_ice and prints the time ratios.  ``--p2g`` chooses the P2G scatter strategy;
``--compare-p2g`` times several side by side (``--modes``).
``--roofline`` times each stage of a half-step on its own with a fixed share of the
momentum solve (``Model.stage_calls(solve=False)``: the viscosities and one Picard
iteration of line sweeps) and sets it against this machine's bandwidth and compute,
measured in the same run (``tools/roofline.py``, which states what is counted).
``--startup`` times a 10 x 10 case from a new process to its first step, by phase (import,
``ti.init``, ``Model()``, the first step): cold (an empty kernel cache in a temporary
``TI_OFFLINE_CACHE_FILE_PATH``), warm (a new process on that cache) and in-process (the
2nd and 3rd model of the cold process), for ``--before TREE`` (another checkout of the
package) and this one in the same run, with the targets of issue 37.
``--output`` times the writer of fields.nc against the record count and the grid size
(``tools/output_bench.py``): ``--configs`` CELLSxRECORDSxZLIB_LEVEL, comma-separated.
"""

import argparse
import json
import math
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, ROOT)
os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "false")
os.environ.setdefault("TI_LOG_LEVEL", "warn")

import numpy as np  # noqa: E402
import taichi as ti  # noqa: E402

from taichi_ice import backend  # noqa: E402
from taichi_ice.config import SCHEMA, load_case  # noqa: E402
from taichi_ice.core.model import Model  # noqa: E402
from taichi_ice.core.particles import bytes_per_particle  # noqa: E402
from taichi_ice.core.timers import PhaseTimers  # noqa: E402

PHASES = ("p2g", "momentum", "g2p", "drift", "sort", "density", "thickness")
STAGE = {"sort": "binning"}          # a phase of PHASES -> its name in Model.stage_calls
TABLE_N = {"cpu": (1e4, 1e5, 1e6, 1e7), "gpu": (1e6, 1e7, 1e8)}


def basin(particles: float, per_cell: int, p2g: str, deterministic: bool = False,
          method: str = SCHEMA["solver"]["method"].default) -> dict:
    cells = max(16, int(round(math.sqrt(particles / per_cell ** 2))))
    dx = 1000.0
    return load_case({
        "case": {"name": "bench"},
        "domain": {"length_x": cells * dx, "length_y": cells * dx},
        "grid": {"dx": dx, "dy": dx},
        "particles": {"per_cell": per_cell},
        "time": {"dt": 60.0, "duration": 3600.0},
        "ice": {"thickness": 0.5, "concentration": 1.0},
        "wind": {"speed": 10.0, "direction": 240.0},
        "physics": {"coriolis": 1.46e-4},
        "solver": {"p2g": p2g, "deterministic": deterministic, "method": method},
    })


@ti.kernel
def _strength(p: ti.template(), law: ti.template()):
    for k in range(p.n):     # per-particle strength resultant, for the baselines
        p.scratch[k] = p.mass[k] * law.particle_factor(p.ice_thickness[k],
                                                       p.concentration[k])


def _timed(fn) -> float:
    ti.sync()
    t0 = time.perf_counter()
    fn()
    ti.sync()
    return time.perf_counter() - t0


def phase_calls(m: Model, first: bool) -> dict:
    """The half-step as one callable per phase of PHASES: the model's unfused stages
    (``Model.stage_calls``: the fused kernels' work, one kernel each; momentum: the
    model's own solver, stopped as in a run)."""
    stages = m.stage_calls(first)
    return {k: stages[STAGE.get(k, k)] for k in PHASES}


def measure(args) -> tuple[dict, Model]:
    state = backend.init(args.arch, args.fp, threads=args.threads)
    cfg = basin(args.particles, args.per_cell, args.p2g, method=args.method)
    m = Model(cfg)
    for _ in range(args.warm):
        m.step()
    if m.reorder_interval:
        m.reorder()                                 # compiled before it is timed
    steps, launches0 = [], m.launches
    solves0, iterations0 = m.solver_stats["solves"], m.solver_stats["iterations"]
    m.timers.reset()
    m.timers.enable()
    for _ in range(args.steps):
        steps.append(_timed(m.step))
    m.timers.disable()
    launches = (m.launches - launches0) / (2 * args.steps)
    st = m.solver_stats
    iterations = (st["iterations"] - iterations0) / max(st["solves"] - solves0, 1)
    for call in phase_calls(m, True).values():      # compiles the unfused kernels
        call()
    stages = PhaseTimers(enabled=True)
    for _ in range(args.steps):
        for first in (True, False):
            for name, call in phase_calls(m, first).items():
                with stages[name]:
                    call()
    median = statistics.median(steps) / 2
    n, g = m.particles.n, m.grid
    res = {
        "particles": n, "grid": [g.ny, g.nx], "arch": state["arch"], "fp": state["fp"],
        "p2g_mode": g.p2g_mode, "threads": args.threads or os.cpu_count(),
        "seconds_per_half_step": median,
        "particle_half_steps_per_second": n / median,
        "phases": {k: stages[k].median for k in PHASES},
        "step_phases": {k: {"count": t["count"], "median": t["median"],
                            "per_half_step": t["seconds"] / (2 * args.steps)}
                        for k, t in m.timers.summary().items()},
        "kernel_launches_per_half_step": launches,
        "solver": {"method": m.solver.name, "tolerance": cfg["solver"]["tolerance"],
                   "iterations_per_half_step": iterations,
                   "relative_residual_max": st["relative_max"]},
        "bytes_per_particle": bytes_per_particle(state["fp"]),
        "grid_bytes_per_particle": _grid_bytes(m) / n,
        "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
    }
    return res, m


def roofline_run(args) -> dict:
    """The roofline of ``--particles`` (tools/roofline.py): each stage of a half-step
    timed on its own (median of ``--steps`` rounds of both sweep orders; the drift by a
    zero step, so that every round sees the same particles), its bytes and flops, and
    this machine's limits measured after it in the same process."""
    import roofline as rl
    state = backend.init(args.arch, args.fp, threads=args.threads)
    m = Model(basin(args.particles, args.per_cell, args.p2g, method=args.method))
    for _ in range(args.warm):
        m.step()
    m.reorder()
    stages = {}
    names = ("p2g", "viscosities", "sweeps", "g2p", "drift", "binning", "density",
             "thickness")
    for first in (True, False):
        calls = m.stage_calls(first, solve=False, move_particles=False)
        for call in calls.values():
            call()                                  # compiled before it is timed
        stages[first] = calls
    times = {k: [] for k in names}
    l_saved = m.particles.smoothing_length.to_numpy()
    for _ in range(args.steps):
        for first in (True, False):
            for k in names:
                if k == "density":                  # the same l every round
                    m.particles.smoothing_length.from_numpy(l_saved)
                times[k].append(_timed(stages[first][k]))
    t = {("sort" if k == "binning" else k): statistics.median(v) for k, v in times.items()}
    m.particles.smoothing_length.from_numpy(l_saved)     # the pairs the density summed
    counts, sph_counts = rl.work(m, state["fp"])
    limits = rl.machine_limits(state["fp"], m.grid.gpu, mb=args.stream_mib)
    g = m.grid
    machine = rl.machine_name(g.gpu, state["arch"])
    return {"particles": m.particles.n, "grid": [g.ny, g.nx], "arch": state["arch"],
            "fp": state["fp"], "threads": args.threads or os.cpu_count(), "machine": machine,
            "p2g_mode": g.p2g_mode, "limits": limits, "sph": sph_counts,
            "roofline": rl.rows(t, counts, limits)}


def _grid_bytes(m: Model) -> int:
    """Bytes of every Taichi field owned by the grid and the particles' bin arrays."""
    total = 0
    for owner in (m.grid, m.particles):
        for name, f in vars(owner).items():
            if isinstance(f, ti.Field) and not (owner is m.particles and f.shape == (m.particles.n,)):
                size = 4 if f.dtype in (ti.f32, ti.i32) else 8
                total += size * int(np.prod(f.shape))
    return total


def peers(m: Model, repeat: int = 3) -> dict:
    """NumPy and Numba baselines of P2G, G2P and the SPH density on the model's particles:
    agreement with taichi_ice and time ratios (best of ``repeat``)."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import baselines as bl
    g, p, law = m.grid, m.particles, m.law
    stage = m.stage_calls()
    stage["binning"]()
    _strength(p, law)
    P = {k: getattr(p, k).to_numpy().astype(np.float64) for k in
         ("x", "y", "mass", "density", "concentration", "smoothing_length", "scratch")}
    u, v = g.u.to_numpy().astype(np.float64), g.v.to_numpy().astype(np.float64)
    nx, ny, dx, dy = g.nx, g.ny, g.dx, g.dy

    def best(fn):
        out, times = None, []
        for _ in range(repeat):
            ti.sync()
            t0 = time.perf_counter()
            out = fn()
            ti.sync()
            times.append(time.perf_counter() - t0)
        return min(times), out

    t_p2g, _ = best(stage["p2g"])
    ref_p2g = (g.mass.to_numpy(), g.concentration.to_numpy())
    t_g2p, _ = best(stage["g2p"])
    ref_g2p = (p.u.to_numpy(), p.v.to_numpy())
    l_saved = p.smoothing_length.to_numpy()
    t_den, _ = best(lambda: (p.smoothing_length.from_numpy(l_saved), stage["density"]()))
    ref_den = p.density.to_numpy()

    def rel(a, b):
        return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))

    out = {"taichi_ice": {"p2g": t_p2g, "g2p": t_g2p, "density": t_den}}
    for lib in ("numpy", "numba"):
        f_p2g, f_g2p, f_den = (getattr(bl, f"{k}_{lib}") for k in ("p2g", "g2p", "density"))
        args_p2g = (P["x"], P["y"], P["mass"], P["density"], P["concentration"],
                    P["scratch"], nx, ny, dx, dy)
        args_g2p = (u, v, P["x"], P["y"], nx, ny, dx, dy)
        args_den = (P["x"], P["y"], P["mass"], l_saved.astype(np.float64), g.length_x,
                    g.length_y, p.bin_dx, p.bin_dy)
        if lib == "numba":                              # compile outside the timing
            for f, a in ((f_p2g, args_p2g), (f_g2p, args_g2p), (f_den, args_den)):
                f(*a)
        tp, (gm, gc, _) = best(lambda: f_p2g(*args_p2g))
        tg, (up, vp) = best(lambda: f_g2p(*args_g2p))
        td, dens = best(lambda: f_den(*args_den))
        out[lib] = {"p2g": tp, "g2p": tg, "density": td,
                    "max_rel_diff": max(rel(gm, ref_p2g[0]), rel(np.minimum(gc, 1.0), ref_p2g[1]),
                                        rel(up, ref_g2p[0]), rel(vp, ref_g2p[1]),
                                        rel(dens, ref_den))}
        tot_t = sum(out["taichi_ice"].values())
        out[lib]["speedup"] = {k: out[lib][k] / out["taichi_ice"][k] for k in
                               ("p2g", "g2p", "density")}
        out[lib]["speedup"]["transfer"] = (tp + tg + td) / tot_t
    return out


P2G_COMPARED = {"cpu": "serial,tiles,atomic", "gpu": "atomic,tiles,block"}


def compare_p2g(args) -> dict:
    """The P2G strategies of ``--modes`` side by side in one process, on the same
    particles (those of the first mode's model after ``--warm`` steps), timed in turn
    (median of ``--steps`` rounds), and how far their grids (mass, concentration,
    strength) differ from the first mode's, relative to each field's maximum."""
    backend.init(args.arch, args.fp, threads=args.threads)
    modes = (args.modes or P2G_COMPARED["cpu" if args.arch == "cpu" else "gpu"]).split(",")
    models = {}
    for mode in modes:
        models[mode] = m = Model(basin(args.particles, args.per_cell, mode))
        for _ in range(args.warm):
            m.step()
    src = models[modes[0]].particles                 # the same particles for every mode
    for mode in modes[1:]:
        dst = models[mode].particles
        for name in ("x", "y", "mass", "density", "ice_thickness", "concentration"):
            getattr(dst, name).copy_from(getattr(src, name))
        models[mode].stage_calls()["binning"]()
    times = {mode: [] for mode in modes}
    for _ in range(args.steps):
        for mode, m in models.items():
            times[mode].append(_timed(m.stage_calls()["p2g"]))
    fields = ("mass", "concentration", "strength_raw")
    ref = {f: getattr(models[modes[0]].grid, f).to_numpy() for f in fields}

    def diff(m):
        return max(float(np.max(np.abs(getattr(m.grid, f).to_numpy() - ref[f]))
                         / max(np.max(np.abs(ref[f])), 1e-300)) for f in fields)

    st = backend.current()
    g = models[modes[0]].grid
    return {"particles": models[modes[0]].particles.n, "grid": [g.ny, g.nx],
            "arch": st["arch"], "fp": st["fp"], "threads": args.threads or os.cpu_count(),
            "p2g_seconds": {k: statistics.median(v) for k, v in times.items()},
            f"max_rel_diff_vs_{modes[0]}": {k: diff(m) for k, m in models.items()}}


def compare_deterministic(args) -> dict:
    """The default and the deterministic model side by side in one process, the same
    basin, timed in alternation (median of ``--steps`` whole steps each, after ``--warm``),
    with the binning phase (where the deterministic mode sorts each bin) and P2G timed
    on their own."""
    backend.init(args.arch, args.fp, threads=args.threads)
    p2g = "auto" if args.p2g == "atomic" else args.p2g
    models = {"default": Model(basin(args.particles, args.per_cell, args.p2g)),
              "deterministic": Model(basin(args.particles, args.per_cell, p2g, True))}
    for m in models.values():
        for _ in range(args.warm):
            m.step()
    step = {k: [] for k in models}
    sort = {k: [] for k in models}
    p2g_t = {k: [] for k in models}
    for _ in range(args.steps):
        for k, m in models.items():
            step[k].append(_timed(m.step))
            calls = phase_calls(m, True)
            sort[k].append(_timed(calls["sort"]))
            p2g_t[k].append(_timed(calls["p2g"]))
    med = {k: statistics.median(v) for k, v in step.items()}
    return {"particles": models["default"].particles.n,
            "threads": args.threads or os.cpu_count(), "arch": backend.current()["arch"],
            "p2g_mode": {k: m.grid.p2g_mode for k, m in models.items()},
            "seconds_per_step": med,
            "sort_seconds": {k: statistics.median(v) for k, v in sort.items()},
            "p2g_seconds": {k: statistics.median(v) for k, v in p2g_t.items()},
            "deterministic_over_default": med["deterministic"] / med["default"]}


def compare_methods(args) -> dict:
    """Every momentum solver on one half-step of the same basin (``--strength``, Hibler by
    default: the stiff case), in one process: after ``--warm`` steps the half-step's P2G
    is done once and its start (velocity and stresses) kept; each method then solves
    from that start to its tolerance (``--tolerance``, default: the model's), once to
    compile and ``--steps`` times timed (median).  Work per solve: iterations (jfnk:
    Picard + Newton, and its Krylov iterations), kernel launches; wall time; whether it
    met the tolerance; and the velocity's relative L2 distance to a reference (jfnk to
    1e-3 of that tolerance) -- the same solution, reached at what cost."""
    from taichi_ice.core import solvers
    backend.init(args.arch, args.fp, threads=args.threads)
    if args.box:                     # the stiff case: compact ice under a moving cyclone
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        import solver_study
        cfg = solver_study.box(args.box, 24.0, [f"solver.p2g='{args.p2g}'"])
    else:
        cfg = basin(args.particles, args.per_cell, args.p2g)
        cfg["physics"]["strength"] = args.strength or "hibler"
    if args.tolerance is not None:
        cfg["solver"]["tolerance"] = args.tolerance
    if args.dt is not None:
        cfg["time"]["dt"] = args.dt
    tol = cfg["solver"]["tolerance"]
    cfg["solver"].update(iterations=100000, evp_iterations=100000, jfnk_iterations=1000)
    m = Model(cfg)
    for _ in range(args.warm):
        m.step()
    chosen = {}
    for method in SCHEMA["solver"]["method"].choices:   # all built before any solves (the
        m.cfg["solver"]["method"] = method              # EVP ones give the grid its stresses)
        chosen[method] = m.solver if m.solver.name == method else solvers.make_solver(m)
    g, dt = m.grid, 0.5 * m.dt
    m.update_forcing()
    m.stage_calls()["p2g"]()
    start = {k: getattr(g, k).to_numpy() for k in ("u", "v", "s11", "s22", "s12")}

    def solve(method: str, tolerance: float):
        for k, a in start.items():
            getattr(g, k).from_numpy(a)
        solver = chosen[method]
        solver.tolerance, solver.krylov_iterations = tolerance, 0
        launches, result = m.launches, []
        t = _timed(lambda: result.append(solver.solve(dt, True)))
        return t, m.launches - launches, result[0], solver.krylov_iterations, \
            np.concatenate([g.u.to_numpy().ravel(), g.v.to_numpy().ravel()])

    solve("jfnk", tol * 1e-3)                    # compiled before it is timed
    ref = solve("jfnk", tol * 1e-3)[4]
    rows = {}
    for method in [name for name in chosen if name in args.methods.split(",")]:
        solve(method, tol)                       # compiles this method's kernels
        runs = [solve(method, tol) for _ in range(max(args.steps, 1))]
        _, launches, res, krylov_its, u = runs[-1]
        rows[method] = {
            "seconds": statistics.median(r[0] for r in runs),
            "iterations": res.iterations,
            "krylov_iterations": krylov_its if method == "jfnk" else None,
            "launches": launches, "converged": bool(res.converged),
            "relative_residual": res.relative,
            "error_vs_reference": float(np.linalg.norm(u - ref) / np.linalg.norm(ref))}
    fastest = min(r["seconds"] for r in rows.values() if r["converged"])
    for r in rows.values():
        r["seconds_over_fastest"] = r["seconds"] / fastest
    return {"particles": m.particles.n, "grid": [g.ny, g.nx], "arch": backend.current()["arch"],
            "fp": backend.current()["fp"], "strength": cfg["physics"]["strength"],
            "dt": cfg["time"]["dt"],
            "tolerance": tol, "default_method": SCHEMA["solver"]["method"].default,
            "speed_max": float(np.abs(ref).max()), "methods": rows}


def _methods_table(r: dict) -> str:
    lines = [f"one half-step, {r['particles']:.3g} particles, {r['grid'][1]} x {r['grid'][0]} "
             f"cells, dt {r['dt']:g} s, {r['arch']}/{r['fp']}, {r['strength']} strength, tolerance "
             f"{r['tolerance']:g}, max speed {r['speed_max']:.3g} m/s", "",
             "| method | iterations | Krylov | launches | converged | residual / initial | "
             "s per half-step | / fastest | error vs reference |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, x in r["methods"].items():
        mark = " (default)" if name == r["default_method"] else ""
        lines.append(f"| {name}{mark} | {x['iterations']} | {x['krylov_iterations'] or ''} | "
                     f"{x['launches']} | {'yes' if x['converged'] else 'no'} | "
                     f"{x['relative_residual']:.2g} | {x['seconds']:.3g} | "
                     f"{x['seconds_over_fastest']:.2f} | {x['error_vs_reference']:.2g} |")
    return "\n".join(lines)


def _row(r: dict) -> str:
    ph = " | ".join(f"{1e3 * r['phases'][k]:.3g}" for k in PHASES)
    return (f"| {r['particles']:.3g} | {r['grid'][1]}x{r['grid'][0]} | {r['arch']}/{r['fp']} | "
            f"{r['p2g_mode']} | {r['seconds_per_half_step']:.3g} | "
            f"{r['particle_half_steps_per_second']:.3g} | "
            f"{1e9 / r['particle_half_steps_per_second']:.3g} | {ph} | "
            f"{r['kernel_launches_per_half_step']:.2f} | {r['bytes_per_particle']} | "
            f"{r['peak_rss_bytes'] / 2**20:.0f} |")


def table(args) -> None:
    """One child process per size; the header first and each row as soon as its size is
    done (flushed), so a run cut short still leaves the rows it finished.  With
    ``--budget S`` the sizes share S seconds of wall time: a size that would run past it
    is stopped and its row says so."""
    gpu = args.arch != "cpu"
    sizes = [float(s) for s in args.sizes.split(",")] if args.sizes else TABLE_N["gpu" if gpu else "cpu"]
    end = time.monotonic() + args.budget if args.budget else None
    print(f"| particles | grid | arch/fp | P2G | s per half-step | particle-half-steps/s | "
          f"ns per particle | " + " | ".join(f"{k} ms" for k in PHASES) +
          " | launches | B/particle | peak RSS MB |", flush=True)
    print("|" + "---|" * (11 + len(PHASES)), flush=True)
    for n in sizes:
        cmd = [sys.executable, os.path.abspath(__file__), "--json", "--particles", str(n),
               "--arch", args.arch, "--steps", str(args.steps), "--warm", str(args.warm),
               "--per-cell", str(args.per_cell), "--p2g", args.p2g]
        r = _child(cmd, args, end, f"| {n:.0e} | ", " |")
        if r is not None:
            print(_row(r), flush=True)
    n = args.roofline_particles
    cmd = [sys.executable, os.path.abspath(__file__), "--roofline", "--json", "--particles",
           str(n), "--arch", args.arch, "--steps", str(args.steps), "--warm", str(args.warm),
           "--per-cell", str(args.per_cell), "--p2g", args.p2g, "--stream-mib",
           str(args.stream_mib)]
    print(flush=True)
    r = _child(cmd, args, end, f"Roofline at {n:.0e}: ", "")
    if r is not None:
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        import roofline as rl
        print(rl.markdown(r), flush=True)


def _child(cmd: list, args, end, head: str, tail: str):
    """Run ``cmd`` (+ --fp, --threads) in a child process within what is left of the
    budget (``end``): its JSON, or None after printing head + why + tail."""
    for opt in ("fp", "threads"):
        if getattr(args, opt):
            cmd = cmd + [f"--{opt}", str(getattr(args, opt))]
    left = None if end is None else end - time.monotonic()
    if left is not None and left < 1.0:
        print(f"{head}not run: the {args.budget:g} s budget was spent{tail}", flush=True)
        return None
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=left)
    except subprocess.TimeoutExpired:
        print(f"{head}stopped at the {args.budget:g} s budget{tail}", flush=True)
        return None
    if out.returncode != 0:
        print(f"{head}failed: {out.stderr.strip().splitlines()[-1:]}{tail}", flush=True)
        return None
    return json.loads(out.stdout.strip().splitlines()[-1])


# -- start-up cost (--startup) ------------------------------------------------------------
# The child runs in a fresh interpreter with the tree under test first on sys.path (the
# "before" tree need not have this tool), times its phases and prints one JSON line.
STARTUP_CHILD = r"""
import gc, json, os, sys, time
t0 = time.perf_counter()
import taichi as ti
from taichi_ice import backend
from taichi_ice.config import load_case
from taichi_ice.core.model import Model
t1 = time.perf_counter()
backend.init("cpu", threads=THREADS)
t2 = time.perf_counter()
models = []
for k in range(MODELS):
    cfg = load_case(CASE)
    a, ca = time.perf_counter(), time.process_time()
    m = Model(cfg)
    b = time.perf_counter()
    m.step()
    ti.sync()
    c, cc = time.perf_counter(), time.process_time()
    models.append({"construct": b - a, "first_step": c - b, "cpu": cc - ca,
                   "cpu_since_start": cc,
                   "u": float(abs(m.grid.u.to_numpy()).sum()),
                   "x": float(m.particles.x.to_numpy().sum())})
    del m
    gc.collect()
print(json.dumps({"import": t1 - t0, "init": t2 - t1, "models": models,
                  "file": os.path.dirname(backend.__file__)}))
"""


def startup_case(cells: int = 10) -> dict:
    """The start-up case: the bench's basin at ``cells`` x ``cells`` 1 km cells, the
    package's default solver, one step to take."""
    return {"case": {"name": "startup"},
            "domain": {"length_x": cells * 1000.0, "length_y": cells * 1000.0},
            "grid": {"dx": 1000.0, "dy": 1000.0}, "particles": {"per_cell": 2},
            "time": {"dt": 60.0, "duration": 60.0},
            "ice": {"thickness": 0.5, "concentration": 1.0},
            "wind": {"speed": 10.0, "direction": 240.0},
            "physics": {"coriolis": 1.46e-4}}


def _startup_child(tree: str, cache: str, models: int, threads) -> dict:
    code = (STARTUP_CHILD.replace("THREADS", repr(threads)).replace("MODELS", str(models))
            .replace("CASE", repr(startup_case())))
    env = dict(os.environ, PYTHONPATH=tree, TI_OFFLINE_CACHE_FILE_PATH=cache)
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, cwd=tempfile.gettempdir())
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise SystemExit(f"the start-up child of {tree} failed:\n"
                         + "\n".join(out.stderr.strip().splitlines()[-25:]))
    r = json.loads(out.stdout.strip().splitlines()[-1])
    if os.path.realpath(r["file"]) != os.path.realpath(os.path.join(tree, "taichi_ice")):
        raise SystemExit(f"the child imported {r['file']}, not {tree}'s taichi_ice")
    r["wall"] = wall
    return r


def startup(args) -> dict:
    """Time to the first step, by phase: cold (an empty kernel cache), warm (a new process
    on that cache) and in-process (the 2nd and 3rd model of one process), for each tree
    (``--before`` first, then this one), all in this one run."""
    trees = ([("before", os.path.abspath(args.before))] if args.before else []) + \
        [("after", os.path.abspath(ROOT))]
    rows = []
    for label, tree in trees:
        with tempfile.TemporaryDirectory(prefix="ti_cache_") as cache:
            cold = _startup_child(tree, cache, 3, args.threads)
            warm = _startup_child(tree, cache, 1, args.threads)
        for name, r, k in (("cold", cold, 0), ("warm", warm, 0), ("in-process 2nd", cold, 1),
                           ("in-process 3rd", cold, 2)):
            m = r["models"][k]
            first = k == 0
            total = (r["import"] + r["init"] if first else 0.0) + m["construct"] + m["first_step"]
            rows.append({"code": label, "row": name,
                         "import": r["import"] if first else None,
                         "init": r["init"] if first else None,
                         "construct": m["construct"], "first_step": m["first_step"],
                         "to_first_step": total,
                         "cpu_to_first_step": m["cpu_since_start"] if first else m["cpu"], "process_wall": r["wall"] if first else None,
                         "u": m["u"], "x": m["x"]})
    return {"case": "10 x 10 cells, 400 particles, default solver, one step",
            "targets": STARTUP_TARGETS, "rows": rows}


STARTUP_TARGETS = {"in-process 2nd": 2.0, "warm": 5.0}


def _startup_table(r: dict) -> str:
    f = lambda v: "" if v is None else f"{v:.2f}"   # noqa: E731
    lines = [f"start-up: {r['case']}; wall seconds by phase (CPU seconds: the process's "
             "user + system time, less sensitive to a shared machine's load)", "",
             "| code | row | import | ti.init | Model() | first step | to first step | "
             "CPU s to first step | process wall | target |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for x in r["rows"]:
        target = r["targets"].get(x["row"])
        lines.append(f"| {x['code']} | {x['row']} | {f(x['import'])} | {f(x['init'])} | "
                     f"{f(x['construct'])} | {f(x['first_step'])} | {f(x['to_first_step'])} | "
                     f"{f(x['cpu_to_first_step'])} | "
                     f"{f(x['process_wall'])} | {'' if target is None else f'<= {target:g}'} |")
    same = {}
    for x in r["rows"]:
        same.setdefault(x["row"], set()).add((x["u"], x["x"]))
    lines += ["", "same state after the step in every row and both trees: "
              + ("yes" if len({v for s in same.values() for v in s}) == 1 else
                 f"NO: {same}")]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=float, default=1e6)
    ap.add_argument("--arch", default="cpu", choices=backend.ARCHS)
    ap.add_argument("--fp", choices=backend.FP)
    ap.add_argument("--threads", type=int)
    ap.add_argument("--steps", type=int, default=5, help="timed steps (2 half-steps each)")
    ap.add_argument("--warm", type=int, default=3, help="untimed steps first")
    ap.add_argument("--per-cell", type=int, default=2, help="n for n x n particles per cell")
    ap.add_argument("--p2g", default="auto", choices=SCHEMA["solver"]["p2g"].choices)
    ap.add_argument("--modes", help="--compare-p2g: the strategies, comma-separated, the "
                                    "first the reference (default: "
                                    + "; ".join(f"{k}: {v}" for k, v in P2G_COMPARED.items())
                                    + ")")
    ap.add_argument("--method", default=SCHEMA["solver"]["method"].default,
                    choices=SCHEMA["solver"]["method"].choices,
                    help="momentum solver (solver.method; default: the model's)")
    ap.add_argument("--strength", choices=SCHEMA["physics"]["strength"].choices,
                    help="--compare-methods: the ice strength law (default: hibler)")
    ap.add_argument("--tolerance", type=float,
                    help="--compare-methods: solver.tolerance (default: the model's)")
    ap.add_argument("--dt", type=float, help="--compare-methods: the time step (default: "
                                             "the basin's 60 s; the solve stiffens with dt)")
    ap.add_argument("--compare-methods", action="store_true",
                    help="solve one half-step with every momentum solver instead")
    ap.add_argument("--methods", default=",".join(SCHEMA["solver"]["method"].choices),
                    help="--compare-methods: which solvers (comma-separated; default all)")
    ap.add_argument("--box", type=float, metavar="DX",
                    help="--compare-methods: tools/solver_study.py's box (512 km of compact "
                         "ice, Hibler's strength, the moving cyclone, dt 600 s) with cells "
                         "of DX m instead of the uniform basin; --warm steps spin it up")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--table", action="store_true", help="sweep N (--sizes) and print a table")
    ap.add_argument("--sizes", help="comma-separated N for --table")
    ap.add_argument("--roofline", action="store_true",
                    help="each phase of --particles against the machine's measured limits")
    ap.add_argument("--roofline-particles", type=float, default=1e6,
                    help="--table: the N of the roofline after the sweep (default 1e6)")
    ap.add_argument("--stream-mib", type=float, default=256.0,
                    help="--roofline: MiB per array of the bandwidth copy (default 256)")
    ap.add_argument("--budget", type=float, help="--table: seconds of wall time for all "
                                                 "the sizes together")
    ap.add_argument("--peers", action="store_true", help="also run the NumPy/Numba baselines")
    ap.add_argument("--compare-p2g", action="store_true",
                    help="time the P2G strategies side by side instead")
    ap.add_argument("--compare-deterministic", action="store_true",
                    help="time the default and the deterministic mode side by side instead")
    ap.add_argument("--output", action="store_true",
                    help="time the fields writer per record (tools/output_bench.py)")
    ap.add_argument("--configs", help="--output: CELLSxRECORDSxLEVEL,... (default: records "
                                      "10, 100, 1000 at 256^2; 512^2 to 2560^2; zlib levels)")
    ap.add_argument("--startup", action="store_true",
                    help="time to the first step: cold, warm and in-process (a 10 x 10 case)")
    ap.add_argument("--before", metavar="TREE",
                    help="--startup: also time this checkout of the package (e.g. the main "
                         "branch's), in the same run")
    args = ap.parse_args()
    if args.startup:
        r = startup(args)
        print(json.dumps(r) if args.json else _startup_table(r))
        return
    if args.output:
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        import output_bench
        configs = output_bench.DEFAULT if not args.configs else [
            tuple(int(v) for v in c.split("x")) for c in args.configs.split(",")]
        output_bench.table(configs, args.budget)
        return
    if args.compare_deterministic:
        print(json.dumps(compare_deterministic(args), indent=2))
        return
    if args.compare_methods:
        r = compare_methods(args)
        print(json.dumps(r) if args.json else _methods_table(r))
        return
    if args.compare_p2g:
        print(json.dumps(compare_p2g(args)))
        return
    if args.table:
        table(args)
        return
    if args.roofline:
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        import roofline as rl
        r = roofline_run(args)
        print(json.dumps(r) if args.json else rl.markdown(r))
        return
    res, m = measure(args)
    if args.peers:
        res["peers"] = peers(m)
    if args.json:
        print(json.dumps(res))
        return
    print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
