"""The compiled kernels (numba) of the optimisers' ask/tell loop: clipping a batch to the
box in place, and finding the first NaN cost.

Both do what the numpy expressions they replace do, to the bit: ``clip_rows`` is
``numpy.maximum(x, lower, out=x)`` then ``numpy.minimum(x, upper, out=x)`` (a NaN stays
NaN), ``first_nan`` the first index of ``numpy.isnan(y)``. They exist because numpy's
per-call cost dominates on batches of a few hundred numbers. Conventions as in
:mod:`uav_timewindow_env.kernels`.
"""

from __future__ import annotations

from uav_timewindow_env.kernel_cache import kernel

from .numpy_kernels import maximum, minimum

__all__ = ["clip_rows", "first_nan"]


@kernel
def clip_rows(x, lower, upper):
    """Clip the ``(N, D)`` batch ``x`` to ``[lower, upper]`` in place."""
    for i in range(x.shape[0]):
        for c in range(x.shape[1]):
            x[i, c] = minimum(maximum(x[i, c], lower[c]), upper[c])


@kernel
def first_nan(y):
    """The first index where ``y`` ``(k,)`` is NaN, -1 if none."""
    for i in range(y.shape[0]):
        if y[i] != y[i]:
            return i
    return -1
