"""Taichi kernels of the modified PIC method, with the maths in small ``@ti.func``s."""
