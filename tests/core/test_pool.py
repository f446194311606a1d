"""Fields and compiled kernels reused from one model to the next (core/pool.py): a second
model of the same case compiles nothing and gives bit for bit what a model in a fresh
Taichi gives; a model whose compile-time parameters differ (strength law, grid size,
land) gets its own kernels and its own correct results; two live models never share a
field.  "Fresh" is a model built after ``backend.restart()``: Taichi and the pool empty,
new fields, the kernels compiled (or read from the offline cache) for them, as in a new
process."""
import gc

import numpy as np
import pytest
import taichi as ti
from taichi.lang import kernel_impl

from conftest import FIXED_SOLVE_TABLE
from taichi_ice import backend
from taichi_ice.config import load_case
from taichi_ice.core.model import Model

STEPS = 2


def case(nx=8, strength="shen", solver=FIXED_SOLVE_TABLE):
    return load_case({
        "domain": {"length_x": nx * 1000.0, "length_y": 8000.0},
        "grid": {"dx": 1000.0, "dy": 1000.0},
        "time": {"dt": 60.0, "duration": 600.0},
        "ice": {"thickness": 0.5, "concentration": 1.0},
        "wind": {"speed": 12.0, "direction": 240.0},
        "physics": {"strength": strength, "coriolis": 1.46e-4},
        "solver": dict(solver, deterministic=True),   # no float atomics on a GPU either
    })


def land(nx=8):
    mask = np.ones((nx, 8), np.int32)
    mask[5:, 5:] = 0                        # a land corner
    return mask


def state(m: Model) -> dict:
    g = m.grid
    out = {k: getattr(g, k).to_numpy() for k in ("u", "v", "mass", "pressure", "zeta")}
    out.update({"p_" + k: v for k, v in m.particles.to_numpy().items()})
    return out


def run(cfg, mask=None) -> tuple[dict, set]:
    """The state after STEPS steps and the serials of the grid's fields; the model is
    dropped (and collected) after."""
    m = Model(cfg, mask)
    for _ in range(STEPS):
        m.step()
    ti.sync()
    out = state(m), serials(m)
    del m
    gc.collect()
    return out


def serials(m: Model) -> set:
    return {f._ti_ice_serial for f in vars(m.grid).values() if hasattr(f, "_ti_ice_serial")}


def fresh(cfg, mask=None) -> dict:
    backend.restart()
    return run(cfg, mask)[0]


def same(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@pytest.fixture
def compiles(monkeypatch):
    """The names of the kernel instances Taichi materialises (transforms, and compiles or
    takes from the offline cache), in order."""
    n = []
    original = kernel_impl.Kernel.materialize

    def materialize(self, key=None, args=None, arg_features=None):
        if key is None or key not in self.compiled_kernels:
            n.append(self.func.__name__)
        return original(self, key, args, arg_features)

    monkeypatch.setattr(kernel_impl.Kernel, "materialize", materialize)
    return n


def test_second_model_compiles_nothing_and_matches_a_fresh_one(arch, compiles):
    """The same case three times in one process (each backend: the pool's zeroing kernel
    runs on Vulkan too): the second model reuses the first
    one's fields and compiled kernels (the old code materialised all ~50 again), only the
    pool's kernels that zero reused fields are new; the third materialises none.  Each
    ends bit for bit where the first and a fresh model end."""
    first, s1 = run(case())
    made = len(compiles)
    assert made > 10                         # the first model compiled its kernels
    second, s2 = run(case())
    assert set(compiles[made:]) == {"_zero"}  # one per set of reused fields
    made = len(compiles)
    third, s3 = run(case())
    assert compiles[made:] == []
    assert s3 == s2 == s1                    # on the first one's fields
    same(second, first)
    same(third, first)
    same(fresh(case()), first)


OTHERS = {"hibler": lambda: (case(strength="hibler"), None),   # same shapes, other law
          "land": lambda: (case(), land()),                    # same shapes, g.has_land
          "grid": lambda: (case(nx=9), None)}                  # other shapes


def check_others(names) -> None:
    """After a first model (Shen, 8 x 8, no land), each of ``names`` in turn: a model
    that differs in a compile-time constant compiles its own kernels and gives what it
    gives in a fresh Taichi, also where it runs on the first one's fields (the same
    shapes: the kernels told apart are those of the same fields); the first case after
    them is its own again, and so is each of them run a second time."""
    base, s0 = run(case())
    got, again = {}, {}
    for name in names:
        got[name], s = run(*OTHERS[name]())
        if name != "grid":
            assert s == s0                   # the same fields, other constants
    same(run(case())[0], base)
    for name in names:
        again[name] = run(*OTHERS[name]())[0]
    for name in names:
        ref = fresh(*OTHERS[name]())
        same(got[name], ref)
        same(again[name], ref)


def test_other_compile_time_parameters_get_their_own_kernels(cpu_arch):
    """Another strength law, a land mask (see :func:`check_others`)."""
    check_others(["hibler", "land"])


@pytest.mark.slow
def test_other_grid_size_gets_its_own_kernels(cpu_arch):
    """Another grid size between them (new fields: its own kernels by construction;
    the pool and the zeroing checked with it)."""
    check_others(["grid", "hibler"])


def test_two_live_models_share_no_field(cpu_arch):
    """A model alive while another is built: no field in common, and stepping the second
    leaves the first as it would be alone."""
    a = Model(case())
    b = Model(case())
    assert not serials(a) & serials(b)
    pa = {id(f) for f in vars(a.particles).values() if hasattr(f, "_ti_ice_serial")}
    pb = {id(f) for f in vars(b.particles).values() if hasattr(f, "_ti_ice_serial")}
    assert pa and not pa & pb
    for _ in range(STEPS):
        b.step()
    for _ in range(STEPS):
        a.step()
    same(state(a), state(b))
    ref = state(a)
    del b
    gc.collect()
    c = Model(case())                        # takes b's fields, not a's
    assert not serials(a) & serials(c)
    c.step()
    same(state(a), ref)


def test_closed_model_hands_its_fields_back(cpu_arch):
    """close(): the next model gets the fields at once; the closed one refuses to step."""
    a = Model(case())
    s = serials(a)
    a.close()
    b = Model(case())
    assert serials(b) == s
    with pytest.raises(RuntimeError, match="closed"):
        a.step()
