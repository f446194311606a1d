"""Fields and compiled kernels reused from one model to the next in a process.

Taichi compiles a kernel once per set of template arguments.  Our kernels take the
model's objects (:class:`~taichi_ice.core.grid.Grid`, ``Particles``, ``Physics``, the
strength law) and fields as ``ti.template()`` arguments, and read the objects' plain
attributes (``g.rx``, ``g.has_land``, ``phys.*``) as compile-time constants.  Out of the
box Taichi keys an object by its identity, so every new model compiled (or re-transformed
and fetched from the offline cache, whose key holds the fields' ids) every kernel again:
~20 s before the first step of a 10 x 10 case, in every run.

Two things here make a second model of the same case find its kernels compiled:

* **Fields are leased, not made.**  A model takes its fields from a :class:`Lease`
  (:func:`field` while the lease is :func:`active`); when the model is closed or
  garbage-collected, the fields go back to a pool, by dtype and shape, and the next model
  asking for the same dtypes and shapes in the same order gets the same fields back,
  zeroed (as new fields are).  A field belongs to one live lease at a time: two models
  alive together never share one.
* **Objects are keyed by what the kernels read** (:func:`template_key`, installed into
  Taichi's template mapper by :mod:`taichi_ice.backend`): the class, every attribute's
  value (floats by ``repr``, so -0.0 and 0.0 differ) and every field's identity.  Two
  objects with the same key compile to the same kernels, so one compiled for the first
  model is exactly the one the second would compile; any attribute that differs (another
  strength law, grid size, land mask or not, any physics parameter) is another key and
  compiles its own.  An object with an attribute of a kind that is not understood here (a
  list, an array, a function) gets no key and Taichi's own identity key: correct, only
  not reused.

Outside a lease (a Grid made on its own, in a test) :func:`field` is ``ti.field``.
``backend.reset`` empties the pool (Taichi's fields are gone then).
"""
# (no ``from __future__ import annotations``: Taichi reads the kernel's annotations)
import bisect
import contextlib
import gc
import itertools
import weakref

import numpy as np
import taichi as ti
from taichi.lang import impl
from taichi.lang.field import Field

_serials = itertools.count(1)          # every field's identity, never reused
_free: dict = {}                       # (dtype, shape) -> [(serial, field)], by serial
_leases: "weakref.WeakSet[Lease]" = weakref.WeakSet()
_stack: list = []                      # the active leases, innermost last
_keys: dict = {}                       # an object's snapshot -> its small serial
_generation = [0]                      # bumped by clear(): older leases return nothing


def _serial(f) -> int:
    s = getattr(f, "_ti_ice_serial", None)
    if s is None:
        s = next(_serials)
        f._ti_ice_serial = s
    return s


class Lease:
    """The fields of one model.  :meth:`release` (or the collection of every owner given
    to :meth:`own`) hands them back to the pool."""

    def __init__(self):
        self.fields: list = []               # [(pool key, serial, field)]
        self.generation = _generation[0]
        self.owners = 0
        self.released = False
        _leases.add(self)

    def field(self, dtype, shape):
        shape = (shape,) if isinstance(shape, (int, np.integer)) else tuple(int(s) for s in shape)
        key = (str(dtype), shape)
        free = _free.get(key)
        if free:
            s, f = free.pop(0)                   # the oldest: the same order every time
            _pending.append((shape, f))          # zeroed before use (a new one is zero)
        else:
            f = ti.field(dtype, shape)
            s = _serial(f)
        self.fields.append((key, s, f))
        return f

    def own(self, *owners) -> None:
        """Release when every one of ``owners`` has been garbage-collected."""
        for o in owners:
            if o is None:
                continue
            self.owners += 1
            weakref.finalize(o, self._owner_gone)

    def _owner_gone(self) -> None:
        self.owners -= 1
        if self.owners <= 0:
            self.release()

    def release(self) -> None:
        """Hand the fields back (their contents are zeroed when next taken)."""
        if self.released:
            return
        self.released = True
        if self.generation == _generation[0]:
            for key, s, f in self.fields:
                bisect.insort(_free.setdefault(key, []), (s, f), key=lambda e: e[0])
        self.fields = []


_pending: list = []                        # (shape, field): reused, not yet zeroed


@contextlib.contextmanager
def active(lease: Lease):
    """Make ``lease`` the one :func:`field` takes from."""
    _stack.append(lease)
    try:
        yield lease
    finally:
        _stack.pop()


def new_lease() -> Lease:
    """A lease for a new model.  Models dropped but not yet collected (a model is in
    reference cycles: its solver, its forcing callbacks) are collected first, so that
    their fields are free."""
    runtime = impl.get_runtime()
    if runtime is not _runtime[0]:           # Taichi was reset (not through backend)
        clear()
        _runtime[0] = runtime
    if any(not lz.released for lz in list(_leases)):
        gc.collect()
    return Lease()


_runtime = [None]


def field(dtype, shape):
    """A zeroed field: from the active lease (reused from an earlier model where one is
    free) or, outside a lease, ``ti.field``.  Inside :func:`batch` it is zeroed at the
    batch's end (nothing may write it before), otherwise at once."""
    if not _stack:
        return ti.field(dtype, shape)
    f = _stack[-1].field(dtype, shape)
    if not _depth[0]:
        zero_pending()
    return f


_depth = [0]


@contextlib.contextmanager
def batch():
    """The fields taken inside are zeroed together, in one kernel launch, at its end:
    nothing may read or write them before."""
    _depth[0] += 1
    try:
        yield
    finally:
        _depth[0] -= 1
    if not _depth[0]:
        zero_pending()


@ti.kernel
def _zero(groups: ti.template()):
    for k in ti.static(range(len(groups))):          # one loop per shape
        for I in ti.grouped(groups[k][0]):
            for f in ti.static(groups[k]):
                f[I] = 0


def zero_pending() -> None:
    """Zero the reused fields taken since the last call, in one launch (new fields are
    zero already).  One loop per shape: the kernel is small to compile, once per set of
    fields in a process (or from the offline cache)."""
    if _pending:
        groups: dict = {}
        for shape, f in _pending:
            groups.setdefault(shape, []).append(f)
        _pending.clear()
        _zero(tuple(tuple(g) for g in groups.values()))


def clear() -> None:
    """Forget every field (after ``ti.reset``)."""
    _free.clear()
    _pending.clear()
    _generation[0] += 1


# -- the template key ---------------------------------------------------------------------
_UNKNOWN = object()
_PLAIN = (bool, int, str, type(None))


def _value_key(v):
    if isinstance(v, float):
        return ("float", repr(v))
    if isinstance(v, _PLAIN):
        return (type(v).__name__, v)
    if isinstance(v, np.generic):
        return (type(v).__name__, repr(v.item()))
    if isinstance(v, Field):
        return ("field", _serial(v))
    if isinstance(v, tuple):
        items = tuple(_value_key(x) for x in v)
        return _UNKNOWN if any(x is _UNKNOWN for x in items) else ("tuple", items)
    return _UNKNOWN           # lists, arrays, functions, other objects (also Keyed ones,
                              # whose own attributes could change under our cached key)


class Keyed:
    """Mixin of a ``@ti.data_oriented`` class whose instances are template keys by value
    (:func:`template_key`).  The key is kept until an attribute is set or deleted."""

    def _template_key(self):
        d = object.__getattribute__(self, "__dict__")
        k = d.get("_ti_ice_key", _UNKNOWN)
        if k is not _UNKNOWN:
            return k
        items = []
        for name in sorted(d):
            if name == "_ti_ice_key":
                continue
            vk = _value_key(d[name])
            if vk is _UNKNOWN:
                items = None
                break
            items.append((name, vk))
        if items is None:
            k = None
        else:
            snap = (type(self), tuple(items))
            k = ("taichi_ice", type(self).__qualname__, _keys.setdefault(snap, len(_keys)))
        d["_ti_ice_key"] = k
        return k

    def __setattr__(self, name, value):
        self.__dict__.pop("_ti_ice_key", None)
        object.__setattr__(self, name, value)

    def __delattr__(self, name):
        self.__dict__.pop("_ti_ice_key", None)
        object.__delattr__(self, name)


def template_key(obj):
    """The template key of ``obj`` (a :class:`Keyed` object), or None: key it by
    identity."""
    return obj._template_key() if isinstance(obj, Keyed) else None
