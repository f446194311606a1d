"""Batched tridiagonal line solver: one thread per line, a serial Thomas sweep inside.

Lines are the rows (x-lines) or columns (y-lines) of the ADI sweeps; they are independent
inside a sweep, so the outer loop runs in parallel.  Coefficients live in 2-D fields
indexed ``[line, k]``: ``a`` below, ``b`` on and ``c`` above the diagonal, ``d`` the right
side; the solution overwrites ``dp``.  No pivoting: the momentum systems are diagonally
dominant (mass, drag and the viscous terms all add to the diagonal).
"""
import taichi as ti


@ti.func
def thomas(a: ti.template(), b: ti.template(), c: ti.template(), d: ti.template(),
           cp: ti.template(), dp: ti.template(), line, n):
    """Solve line ``line`` of length ``n``; the solution is left in ``dp[line, :n]``."""
    cp[line, 0] = c[line, 0] / b[line, 0]
    dp[line, 0] = d[line, 0] / b[line, 0]
    for k in range(1, n):
        m = b[line, k] - a[line, k] * cp[line, k - 1]
        cp[line, k] = c[line, k] / m
        dp[line, k] = (d[line, k] - a[line, k] * dp[line, k - 1]) / m
    for kk in range(n - 1):
        k = n - 2 - kk
        dp[line, k] -= cp[line, k] * dp[line, k + 1]


@ti.kernel
def solve_batched(a: ti.template(), b: ti.template(), c: ti.template(), d: ti.template(),
                  cp: ti.template(), dp: ti.template()):
    """Solve every line of the batch (``a.shape == (lines, n)``) in parallel."""
    for line in range(a.shape[0]):
        thomas(a, b, c, d, cp, dp, line, a.shape[1])


@ti.func
def thomas_block(a: ti.template(), b: ti.template(), c: ti.template(), d: ti.template(),
                 cp: ti.template(), dp: ti.template(), line0, stride, count: ti.template(),
                 valid, n):
    """Solve up to ``count`` lines ``line0 + q * stride`` (q < valid) together, the
    coefficients indexed ``[k, line]`` (lines contiguous): each step of the recurrence
    touches neighbouring memory for all the block's lines."""
    for q in range(count):
        if q < valid:
            j = line0 + q * stride
            cp[0, j] = c[0, j] / b[0, j]
            dp[0, j] = d[0, j] / b[0, j]
    for k in range(1, n):
        for q in range(count):
            if q < valid:
                j = line0 + q * stride
                m = b[k, j] - a[k, j] * cp[k - 1, j]
                cp[k, j] = c[k, j] / m
                dp[k, j] = (d[k, j] - a[k, j] * dp[k - 1, j]) / m
    for kk in range(n - 1):
        k = n - 2 - kk
        for q in range(count):
            if q < valid:
                j = line0 + q * stride
                dp[k, j] -= cp[k, j] * dp[k + 1, j]
