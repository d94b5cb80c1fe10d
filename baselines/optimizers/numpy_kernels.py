"""numpy's ``maximum``, ``minimum`` and ``sum`` of a row, compiled (numba), to the bit.

The kernels of the optimisers (:mod:`.box_kernels`, :mod:`.ga_kernels`,
:mod:`.wpa_kernels`, :mod:`.afsa_kernels`) and the planners' path cost
(:mod:`baselines.planning.cost_kernels`) call these where the numpy code they replaced
called ``numpy.maximum``, ``numpy.minimum`` or ``numpy.sum``, so that the results agree
with it to the bit: a NaN propagates through ``maximum``/``minimum``, and a sum follows
numpy's pairwise summation. Conventions as in :mod:`uav_timewindow_env.kernels`.
"""

from __future__ import annotations

from uav_timewindow_env.kernel_cache import kernel

__all__ = ["maximum", "minimum", "row_sum"]


@kernel
def maximum(a, b):
    """``numpy.maximum`` of two floats (``a`` when it is NaN)."""
    return a if (a >= b or a != a) else b


@kernel
def minimum(a, b):
    """``numpy.minimum`` of two floats (``a`` when it is NaN)."""
    return a if (a <= b or a != a) else b


@kernel
def row_sum(a, n):
    """``numpy.sum`` of ``a[:n]`` (contiguous): pairwise, 8 partial sums per block of at
    most 128, as numpy's reduction does."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[i]
        return res
    if n <= 128:
        r0, r1, r2, r3 = a[0], a[1], a[2], a[3]
        r4, r5, r6, r7 = a[4], a[5], a[6], a[7]
        i = 8
        while i < n - (n % 8):
            r0 += a[i]
            r1 += a[i + 1]
            r2 += a[i + 2]
            r3 += a[i + 3]
            r4 += a[i + 4]
            r5 += a[i + 5]
            r6 += a[i + 6]
            r7 += a[i + 7]
            i += 8
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        while i < n:
            res += a[i]
            i += 1
        return res
    n2 = n // 2
    n2 -= n2 % 8
    return row_sum(a, n2) + row_sum(a[n2:], n - n2)
