"""Taichi kernels of the modified PIC method, with the maths in small ``@ti.func``s."""

from ... import backend  # noqa: F401,E402  (its import-time speed-up of @ti.kernel, first)
