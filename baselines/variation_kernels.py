"""The compiled kernels (numba) of the GA's variation: bounded SBX and polynomial mutation.

Their spec is :class:`baselines.ga.GA`'s docstring (steps 2 and 3). The GA draws every
random number with its own Generator, in the same order and count as before these
kernels existed, and passes them in; the kernels only do the arithmetic, with numpy's
floating-point operations in numpy's order (``fastmath`` off), so the children are the
same to the bit as the numpy expressions they replaced (the GA's own tests and
``reproduce`` runs compared with ``runs.jsonl`` of the numpy version check this).
Conventions as in :mod:`uav_timewindow_env.kernels`: arrays in, preallocated arrays out.
"""

from __future__ import annotations

from uav_timewindow_env.kernels import _kernel

from .cost_kernels import _max, _min

__all__ = ["polynomial_mutation", "sbx"]


@_kernel
def _child(room, diff, u, eta1, mid, side, lo, hi):
    """One SBX child: ``room`` the distance to the bound on its ``side`` (-1 lower,
    +1 upper), clipped to ``[lo, hi]``."""
    beta = room * 2.0
    beta = beta / diff
    beta = beta + 1.0
    alpha = 2.0 - beta ** (-eta1)
    ua = u * alpha
    inner = ua if u <= 1.0 / alpha else 1.0 / _max(2.0 - ua, 1e-300)
    bq = inner ** (1.0 / eta1)
    child = mid - 0.5 * bq * diff if side < 0.0 else mid + 0.5 * bq * diff
    return _min(_max(child, lo), hi)


@_kernel
def sbx(p1, p2, lower, upper, eta_c, cross_pair, cross_var, u, swap, c1, c2, crossed):
    """Bounded SBX of the pairs ``(p1[r], p2[r])`` (``(k, D)``): ``c1``, ``c2`` ``(k, D)``
    the children, ``crossed`` ``(k,)`` whether the pair was crossed in any variable.

    ``cross_pair`` ``(k,)`` and ``cross_var``, ``u``, ``swap`` ``(k, D)`` are the GA's
    draws: pair crossed, variable crossed, the spread's uniform and the swap."""
    eta1 = eta_c + 1.0
    for r in range(p1.shape[0]):
        any_crossed = False
        for c in range(p1.shape[1]):
            a, b = p1[r, c], p2[r, c]
            c1[r, c] = a
            c2[r, c] = b
            y1 = _min(a, b)
            y2 = _max(a, b)
            diff = y2 - y1
            if not (cross_pair[r] and cross_var[r, c] and diff > 1e-14):
                continue
            any_crossed = True
            lo, hi = lower[c], upper[c]
            ur = u[r, c]
            mid = 0.5 * (y1 + y2)
            ch_lo = _child(y1 - lo, diff, ur, eta1, mid, -1.0, lo, hi)
            ch_hi = _child(hi - y2, diff, ur, eta1, mid, 1.0, lo, hi)
            if swap[r, c]:
                c1[r, c], c2[r, c] = ch_hi, ch_lo
            else:
                c1[r, c], c2[r, c] = ch_lo, ch_hi
        crossed[r] = any_crossed


@_kernel
def polynomial_mutation(y, mutate, u, lower, upper, eta_m, out):
    """Polynomial mutation of ``y`` ``(k, D)`` where ``mutate`` is True, into ``out``;
    ``u`` holds one uniform per mutated entry, in row-major order."""
    eta1 = eta_m + 1.0
    i = 0
    for r in range(y.shape[0]):
        for c in range(y.shape[1]):
            v = y[r, c]
            out[r, c] = v
            if not mutate[r, c]:
                continue
            ur = u[i]
            i += 1
            lo, hi = lower[c], upper[c]
            span = hi - lo
            d1 = (v - lo) / span
            d2 = (hi - v) / span
            if ur < 0.5:
                low_val = 2.0 * ur + (1.0 - 2.0 * ur) * (1.0 - d1) ** eta1
                dq = _max(low_val, 0.0) ** (1.0 / eta1) - 1.0
            else:
                high_val = 2.0 * (1.0 - ur) + 2.0 * (ur - 0.5) * (1.0 - d2) ** eta1
                dq = 1.0 - _max(high_val, 0.0) ** (1.0 / eta1)
            out[r, c] = v + dq * span
