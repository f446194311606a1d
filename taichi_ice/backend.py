"""The one place that calls ``ti.init``.

The backend (``cpu``, ``vulkan``, ``cuda``, ``metal``) and the float precision are chosen
once per process by the caller -- the CLI's ``--arch``, :func:`taichi_ice.run`'s ``arch``
or :func:`init` -- never at import time.  Taichi cannot switch backend inside a process,
so a second :func:`init` with other settings is an error.
"""
from __future__ import annotations

import contextlib
import io
import linecache
import os
import sys

import taichi as ti

ARCHS = ("cpu", "vulkan", "cuda", "metal")
FP = ("f32", "f64")
# the kernel cache's size limit (Taichi's int32 setting): 1 GiB, where Taichi keeps 100 MB
CACHE_BYTES = 1 << 30

_state: dict = {}


def _memoise_source_positions() -> None:
    """Taichi's AST transformer formats a source excerpt with a caret line (``^^^``,
    wrapped by ``textwrap``) for every expression and statement of every kernel it
    transforms, to attach as debug info -- also when the kernel then comes from the
    offline cache, and again for every new template instance (each new model's fields).
    Measured: half of the transform's time and a quarter of a small test's (40 x 40 cells,
    two models, 60 steps each).  The excerpt depends only on the source position, so it
    is kept per position: the same strings, each formatted once per process.  Skipped
    (Taichi unchanged) where Taichi's internals differ from 1.7's."""
    try:
        from taichi.lang.ast.ast_transformer_utils import ASTTransformerContext
    except ImportError:
        return
    original = getattr(ASTTransformerContext, "get_pos_info", None)
    if original is None or getattr(original, "_memoised", False):
        return
    memo: dict = {}

    def get_pos_info(self, node):
        try:
            body = getattr(node, "body", None)
            first = body[0].lineno if isinstance(body, list) and body else None
            key = (self.file, self.lineno_offset, self.func.func.__name__, self.indent,
                   type(node).__name__, node.lineno, node.end_lineno, node.col_offset,
                   node.end_col_offset, first, self.src[node.lineno - 1])
        except (AttributeError, IndexError, TypeError):
            return original(self, node)
        info = memo.get(key)
        if info is None:
            info = memo[key] = original(self, node)
        return info

    get_pos_info._memoised = True
    get_pos_info.__wrapped__ = original
    ASTTransformerContext.get_pos_info = get_pos_info


def _memoise_sources() -> None:
    """Taichi looks a kernel's source up again (``inspect``, which walks every module
    loaded) at every new template instance: a sixth of the transform.  A function's source
    file and lines do not change in a process (as Python's own ``linecache`` assumes), so
    they are kept per function.  Skipped where Taichi's internals differ from 1.7's."""
    try:
        from taichi.lang import kernel_impl
    except ImportError:
        return
    for name in ("getsourcefile", "getsourcelines"):
        original = getattr(kernel_impl, name, None)
        if original is None or getattr(original, "_memoised", False):
            continue
        memo: dict = {}

        def lookup(obj, original=original, memo=memo):
            try:
                return memo[obj]
            except KeyError:
                got = memo[obj] = original(obj)
                return got
            except TypeError:                    # not hashable: as Taichi does
                return original(obj)

        lookup._memoised = True
        lookup.__wrapped__ = original
        setattr(kernel_impl, name, lookup)


def _cheap_class_check() -> None:
    """``@ti.kernel`` asks whether it decorates a method by reading the source line of the
    calling frame through ``inspect.getframeinfo``, which walks every loaded module for
    each of our ~220 kernels: 1.5 s of every process's import.  The same line comes from
    ``linecache`` directly.  Done at import (before our kernels are decorated), without
    initialising Taichi; skipped where Taichi's internals differ from 1.7's."""
    try:
        from taichi.lang import kernel_impl
    except ImportError:
        return
    original = getattr(kernel_impl, "_inside_class", None)
    patterns = getattr(kernel_impl, "_KERNEL_CLASS_STACKFRAME_STMT_RES", None)
    if original is None or patterns is None or getattr(original, "_memoised", False):
        return

    def inside_class(level_of_class_stackframe):
        try:
            frame = sys._getframe(level_of_class_stackframe)   # as Taichi's own
            line = linecache.getline(frame.f_code.co_filename, frame.f_lineno).strip()
        except ValueError:
            return False
        if not line:                         # no source (an interactive session)
            return original(level_of_class_stackframe + 1)
        return any(p.match(line) for p in patterns)

    inside_class._memoised = True
    inside_class.__wrapped__ = original
    kernel_impl._inside_class = inside_class


def _cast_before_from_numpy() -> None:
    """``field.from_numpy(a)`` compiles Taichi's copy kernel for ``a``'s dtype; an f64
    array into an f32 field (an f32 run's forcing, depths and metric, or an f64 run's
    checkpoint resumed with ``--fp f32``) prints Taichi's five-line "Assign may lose
    precision" warning with a source excerpt of Taichi's own, the first time.  NumPy
    casts it first -- the same rounding to nearest -- so the copy is always between equal
    dtypes (and compiled once a dtype).  Skipped where Taichi's internals differ from
    1.7's."""
    try:
        import numpy as np
        from taichi.lang.field import ScalarField
        from taichi.lang.util import to_numpy_type
    except ImportError:
        return
    original = getattr(ScalarField, "from_numpy", None)
    if original is None or getattr(original, "_cast", False):
        return

    def from_numpy(self, arr):
        if isinstance(arr, np.ndarray):
            try:
                want = np.dtype(to_numpy_type(self.dtype))
            except (TypeError, ValueError):     # a type NumPy has not: as Taichi does
                want = arr.dtype
            if arr.dtype != want and arr.dtype.kind in "biuf" and want.kind in "biuf":
                arr = np.ascontiguousarray(arr, dtype=want)
        return original(self, arr)

    from_numpy._cast = True
    from_numpy.__wrapped__ = original
    ScalarField.from_numpy = from_numpy

def _value_template_keys() -> None:
    """Taichi keys a data-oriented template argument by its identity (a weak reference),
    so each new model compiled every kernel again.  Objects of the package's
    :class:`taichi_ice.core.pool.Keyed` classes are keyed instead by their class, their
    attributes' values and their fields' identities (``Keyed._template_key``): what a
    kernel compiled for them reads.  Others, and Keyed objects with attributes of other
    kinds, keep Taichi's key.  Skipped where Taichi's internals differ from 1.7's."""
    try:
        from taichi.lang import kernel_impl
        template = kernel_impl.template
    except (ImportError, AttributeError):
        return
    mapper = getattr(kernel_impl, "TaichiCallableTemplateMapper", None)
    original = getattr(mapper, "extract_arg", None)
    if original is None or getattr(original, "_memoised", False):
        return
    from .core.pool import Keyed

    attributes = object.__getattribute__     # past data_oriented's own __getattribute__
    key_of = Keyed._template_key
    missing = object()

    def extract_arg(arg, anno, arg_name):    # at every launch: a dict look-up
        if isinstance(arg, Keyed) and isinstance(anno, template):
            key = attributes(arg, "__dict__").get("_ti_ice_key", missing)
            if key is missing:
                key = key_of(arg)
            if key is not None:
                return key
        return original(arg, anno, arg_name)

    extract_arg._memoised = True
    extract_arg.__wrapped__ = original
    mapper.extract_arg = staticmethod(extract_arg)


# Taichi's compile-time bookkeeping, cheaper (pure Python: no ti.init needed); at import,
# before the package's kernels are decorated
_memoise_source_positions()
_memoise_sources()
_cheap_class_check()
_cast_before_from_numpy()
_value_template_keys()


@contextlib.contextmanager
def _cache_lock_quiet():
    """Capture the process's stderr (the file descriptor: Taichi's C++ logger writes
    there) and pass it on without Taichi's warnings about its offline kernel cache's
    lock ("Lock .../ticache.lock failed. Please run 'ti cache clean' ..."): another
    process holding the cache costs this one a compile, and the user nothing to do."""
    import tempfile
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:                     # no stderr (a daemon): nothing to keep clean
        yield
        return
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            text = tmp.read().decode(errors="replace")
            rest = [line for line in text.splitlines() if line.strip()
                    and "ticache" not in line and "ti cache clean" not in line]
            if rest:
                print("\n".join(rest), file=sys.stderr, flush=True)


def shut_down_quietly() -> None:
    """Shut Taichi down (:func:`reset`), which writes its offline kernel cache, without
    its warnings about the cache's lock (:func:`_cache_lock_quiet`)."""
    if _state:
        with _cache_lock_quiet():
            reset()


@ti.kernel
def _open_cache():
    pass


class BackendError(RuntimeError):
    """The requested backend cannot be used in this process."""


def default_fp(arch: str) -> str:
    """f64 on the CPU (tests, exact conservation), f32 on GPU backends (speed; Metal has
    no f64)."""
    return "f64" if arch == "cpu" else "f32"


THREADS_PER_CORE = 4        # the most CPU threads asked of a core (--threads)


def max_threads() -> int:
    """The most CPU threads Taichi may start here: :data:`THREADS_PER_CORE` per core.
    (Taichi starts what it is asked: 100000 filled the machine's process table.)"""
    return THREADS_PER_CORE * (os.cpu_count() or 1)


def check_threads(threads: int | None, what: str = "threads") -> None:
    """Refuse a thread count below 1 or above :func:`max_threads`, in one line."""
    if threads is None:
        return
    if isinstance(threads, bool) or not isinstance(threads, int) or not (
            1 <= threads <= max_threads()):
        raise BackendError(f"{what} {threads!r}: allowed: an integer from 1 to "
                           f"{max_threads()} ({THREADS_PER_CORE} x the "
                           f"{os.cpu_count() or 1} cores of this machine)")


def init(arch: str = "cpu", fp: str | None = None, threads: int | None = None) -> dict:
    """Initialise Taichi once; later calls with the same settings are no-ops.

    Parameters
    ----------
    arch : one of :data:`ARCHS`.
    fp : ``"f32"`` or ``"f64"``; default :func:`default_fp`.
    threads : CPU threads (cpu backend only); default all cores.
    """
    if arch not in ARCHS:
        raise BackendError(f"unknown arch '{arch}'; allowed: {', '.join(ARCHS)}")
    check_threads(threads)
    fp = fp or default_fp(arch)
    if fp not in FP:
        raise BackendError(f"unknown fp '{fp}'; allowed: {', '.join(FP)}")
    if arch == "metal" and fp == "f64":
        raise BackendError("arch 'metal' has no f64; allowed: fp f32")
    wanted = {"arch": arch, "fp": fp}
    if _state:
        if {k: _state[k] for k in wanted} != wanted:
            raise BackendError(f"Taichi already runs on {_state['arch']}/{_state['fp']} in this "
                               f"process; cannot switch to {arch}/{fp}")
        return dict(_state)
    kwargs = dict(arch=getattr(ti, arch), default_fp=ti.f64 if fp == "f64" else ti.f32,
                  default_ip=ti.i32, offline_cache=True,
                  unrolling_limit=0)   # the transfer stencils are unrolled on purpose (up to
                                       # 7 x 7 on coarse lon/lat grids): no warning
    if not os.environ.get("TI_OFFLINE_CACHE_MAX_SIZE_OF_FILES"):
        # Taichi keeps 100 MB of compiled kernels and then drops the least recently used
        # quarter at exit: one run of the Arctic, the box and the tests' cases compile
        # more than that, so each process evicted the next one's kernels (measured: the
        # test suite 7:59 to 9:43 warm, 13:52 after a validate run had trimmed the cache)
        kwargs["offline_cache_max_size_of_files"] = CACHE_BYTES
    if not os.environ.get("TI_LOG_LEVEL"):
        kwargs["log_level"] = ti.WARN
    if threads and arch == "cpu":
        kwargs["cpu_max_num_threads"] = int(threads)
    with contextlib.redirect_stdout(io.StringIO()), _cache_lock_quiet():
        ti.init(**kwargs)               # (prints its arch to stdout)
        _open_cache()                   # Taichi opens its kernel cache at the first kernel
    got = ti.lang.impl.current_cfg().arch
    if got != getattr(ti, arch):
        ti.reset()
        raise BackendError(f"arch '{arch}' is not available on this machine (Taichi fell back "
                           f"to {got.name}); allowed here: cpu")
    _state.update(wanted, threads=threads)
    return dict(_state)


def current() -> dict:
    """The settings of :func:`init`; empty before it was called."""
    return dict(_state)


def require() -> dict:
    if not _state:
        raise BackendError("taichi_ice.init(arch=...) must be called before building a model or splatting particles")
    return dict(_state)


def reset() -> None:
    """Forget the backend (``ti.reset``): every field made so far becomes invalid.  For
    test suites that run the same kernels on several backends in one process."""
    if _state:
        ti.reset()
        _state.clear()
        from .core import pool
        pool.clear()


def restart() -> dict:
    """Reset Taichi and initialise it again with the same settings.  Every field made so
    far becomes invalid; the fields made next get the ids a new process's would, so a
    model built again finds its kernels in the offline cache instead of compiling them
    for new fields (a small case: 13 s a run without, 5 s with)."""
    state = require()
    reset()
    return init(state["arch"], state["fp"], state.get("threads"))


def available(arch: str) -> bool:
    """Whether Taichi can start ``arch`` here (probes by initialising it; resets after)."""
    reset()
    try:
        init(arch)
    except BackendError:
        return False
    finally:
        reset()
    return True
