"""The compiled kernels (numba) of the GA: tournaments, bounded SBX, polynomial mutation,
the children-equal-to-a-parent check and the ``(mu + lambda)`` survival.

Their spec is :class:`baselines.optimizers.ga.GA`'s docstring (steps 1 to 4). The GA draws every
random number with its own Generator, in the same order and count as before these
kernels existed, and passes them in; the kernels only do the arithmetic, with numpy's
floating-point operations in numpy's order (``fastmath`` off), so the children are the
same to the bit as the numpy expressions they replaced (the GA's own tests and
``reproduce`` runs compared with ``runs.jsonl`` of the numpy version check this).
Conventions as in :mod:`uav_timewindow_env.kernels`: arrays in, preallocated arrays out.
"""

from __future__ import annotations

import numpy as np

from uav_timewindow_env.kernel_cache import kernel

from .numpy_kernels import maximum, minimum

__all__ = ["mutate_distinct", "polynomial_mutation", "sbx", "select_cross", "survive_plus"]


@kernel
def _child(room, diff, u, eta1, mid, side, lo, hi):
    """One SBX child: ``room`` the distance to the bound on its ``side`` (-1 lower,
    +1 upper), clipped to ``[lo, hi]``."""
    beta = room * 2.0
    beta = beta / diff
    beta = beta + 1.0
    alpha = 2.0 - beta ** (-eta1)
    ua = u * alpha
    inner = ua if u <= 1.0 / alpha else 1.0 / maximum(2.0 - ua, 1e-300)
    bq = inner ** (1.0 / eta1)
    child = mid - 0.5 * bq * diff if side < 0.0 else mid + 0.5 * bq * diff
    return minimum(maximum(child, lo), hi)


@kernel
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
            y1 = minimum(a, b)
            y2 = maximum(a, b)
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


@kernel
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
                dq = maximum(low_val, 0.0) ** (1.0 / eta1) - 1.0
            else:
                high_val = 2.0 * (1.0 - ur) + 2.0 * (ur - 0.5) * (1.0 - d2) ** eta1
                dq = 1.0 - maximum(high_val, 0.0) ** (1.0 / eta1)
            out[r, c] = v + dq * span


@kernel
def select_cross(X, f, entrants, draws, p_c, p_m, lower, upper, eta_c, plus, winners,
                 children, mask, copy):
    """Tournaments, SBX and the mutation mask of one GA generation, from its uniforms.

    ``entrants`` ``(2k, t)`` the tournaments (the first lowest cost ``f`` wins, into
    ``winners``); pair ``r`` is ``(X[winners[2r]], X[winners[2r + 1]])``. ``draws`` holds,
    in this order, the ``k`` pair-crossing uniforms, then the ``(k, D)`` variable-crossing,
    spread and swap uniforms, then the ``(m, D)`` mutation uniforms. Out: ``children``
    ``(m, D)`` the first ``m`` of the pairs' first children followed by their second
    children (not yet mutated), ``mask`` where a uniform is below ``p_m``, and (``plus``
    only) ``copy``, the children that neither crossover nor the mask would change. Returns
    the number of entries set in ``mask`` and of children in ``copy``."""
    n_pairs = entrants.shape[0] // 2
    d = X.shape[1]
    m = children.shape[0]
    for r in range(entrants.shape[0]):
        w = entrants[r, 0]
        for q in range(1, entrants.shape[1]):
            e = entrants[r, q]
            if f[e] < f[w]:
                w = e
        winners[r] = w
    p1 = np.empty((n_pairs, d))
    p2 = np.empty((n_pairs, d))
    for r in range(n_pairs):
        for c in range(d):
            p1[r, c] = X[winners[2 * r], c]
            p2[r, c] = X[winners[2 * r + 1], c]
    kd = n_pairs * d
    cross_pair = draws[:n_pairs] < p_c
    cross_var = (draws[n_pairs:n_pairs + kd] < 0.5).reshape(n_pairs, d)
    u = draws[n_pairs + kd:n_pairs + 2 * kd].reshape(n_pairs, d)
    swap = (draws[n_pairs + 2 * kd:n_pairs + 3 * kd] < 0.5).reshape(n_pairs, d)
    c1 = np.empty((n_pairs, d))
    c2 = np.empty((n_pairs, d))
    crossed = np.empty(n_pairs, dtype=np.bool_)
    sbx(p1, p2, lower, upper, eta_c, cross_pair, cross_var, u, swap, c1, c2, crossed)
    base = n_pairs + 3 * kd
    n_mask = 0
    n_copy = 0
    for q in range(m):
        r = q if q < n_pairs else q - n_pairs
        any_mask = False
        for c in range(d):
            children[q, c] = c1[r, c] if q < n_pairs else c2[r, c]
            hit = draws[base + q * d + c] < p_m
            mask[q, c] = hit
            if hit:
                any_mask = True
                n_mask += 1
        copy[q] = plus and not crossed[r] and not any_mask
        n_copy += copy[q]
    return n_mask, n_copy


@kernel
def mutate_distinct(y, mask, u, lower, upper, eta_m, X, winners, check, out):
    """Polynomial mutation of ``y`` where ``mask`` is set (``u`` its uniforms), clipped to
    the box, into ``out``; with ``check``, returns the children (rows of ``out``) equal to
    either parent of their pair (child ``q`` of ``k`` pairs belongs to pair ``q mod k``,
    its parents ``X[winners[2r]]``, ``X[winners[2r + 1]]``), else an empty array."""
    polynomial_mutation(y, mask, u, lower, upper, eta_m, out)
    m, d = out.shape
    n_pairs = winners.shape[0] // 2
    for q in range(m):
        for c in range(d):
            out[q, c] = minimum(maximum(out[q, c], lower[c]), upper[c])
    dup = np.empty(m if check else 0, dtype=np.intp)
    n_dup = 0
    if check:
        for q in range(m):
            r = q if q < n_pairs else q - n_pairs
            a, b = winners[2 * r], winners[2 * r + 1]
            same_a = True
            same_b = True
            for c in range(d):
                same_a = same_a and out[q, c] == X[a, c]
                same_b = same_b and out[q, c] == X[b, c]
            if same_a or same_b:
                dup[n_dup] = q
                n_dup += 1
    return dup[:n_dup]


@kernel
def survive_plus(X, f, children, f_children, X_out, f_out):
    """``(mu + lambda)`` survival: of parents and children together, the ``len(X_out)``
    lowest costs, in order, ties to the earlier (parents first)."""
    n, d = X.shape
    pool_f = np.concatenate((f, f_children))
    keep = np.argsort(pool_f, kind="mergesort")
    for q in range(X_out.shape[0]):
        i = keep[q]
        for c in range(d):
            X_out[q, c] = X[i, c] if i < n else children[i - n, c]
        f_out[q] = pool_f[i]
