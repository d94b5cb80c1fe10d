"""The compiled kernels (numba) of the WPA's phases: the scouts' candidates and moves, the
summoning runs, the siege's candidates, the greedy acceptance and the Manhattan
distances to the lead wolf.

Their spec is :class:`baselines.optimizers.wpa.WPA`'s docstring. The WPA draws every random number
with its own Generator, as before these kernels existed, and passes them in; the kernels
do the arithmetic with numpy's floating-point operations in numpy's order (``fastmath``
off, sums as numpy's pairwise reduction), so the pack is the same to the bit as with the
numpy expressions they replaced. Conventions as in :mod:`uav_timewindow_env.kernels`:
arrays in, preallocated arrays out.
"""

from __future__ import annotations

import numpy as np

from uav_timewindow_env.kernel_cache import kernel

from .numpy_kernels import maximum, minimum, row_sum

__all__ = ["accept_better", "far_from", "scout_candidates", "scout_moves", "siege",
           "summon", "summon_moves"]


@kernel
def _clipped(v, lo, hi):
    return minimum(maximum(v, lo), hi)


@kernel
def scout_candidates(X, ids, offsets, step_a, lower, upper, out):
    """``out[q h + p] = X[ids[q]] + offsets[p] step_a``, clipped (``h`` offsets)."""
    h = offsets.shape[0]
    for q in range(ids.shape[0]):
        i = ids[q]
        for p in range(h):
            for c in range(X.shape[1]):
                out[q * h + p, c] = _clipped(X[i, c] + offsets[p] * step_a[c], lower[c],
                                             upper[c])


@kernel
def scout_moves(X, f, scouts, pos, cand, c, searching, lead):
    """One scouting round's outcome. Scout ``scouts[pos[q]]`` moves to the first best of
    its candidates ``cand[q h:(q + 1) h]`` (costs ``c``) if it improves on its cost, else
    stops ``searching``. Returns the scout that now beats the lead (the first lowest cost
    of this round's scouts), or -1."""
    h = c.shape[0] // pos.shape[0]
    for q in range(pos.shape[0]):
        i = scouts[pos[q]]
        j = 0
        for p in range(1, h):
            if c[q * h + p] < c[q * h + j]:
                j = p
        if c[q * h + j] < f[i]:
            for k in range(X.shape[1]):
                X[i, k] = cand[q * h + j, k]
            f[i] = c[q * h + j]
        else:
            searching[pos[q]] = False
    best = scouts[pos[0]]
    for q in range(1, pos.shape[0]):
        if f[scouts[pos[q]]] < f[best]:
            best = scouts[pos[q]]
    return best if f[best] < f[lead] else -1


@kernel
def far_from(X, lead, fierce, d_near, running, reset):
    """``running`` for the fierce wolves farther than ``d_near`` (Manhattan) from the lead,
    never the lead; with ``reset`` set from scratch, else only cleared where not far."""
    d = X.shape[1]
    diff = np.empty(d)
    for i in range(X.shape[0]):
        for c in range(d):
            diff[c] = abs(X[i, c] - X[lead, c])
        far = row_sum(diff, d) > d_near
        if reset:
            running[i] = fierce[i] and far and i != lead
        else:
            running[i] = running[i] and far


@kernel
def summon(X, ids, lead, step_b, lower, upper, out):
    """``out[q] = X[ids[q]] + step_b sign(X[lead] - X[ids[q]])``, clipped."""
    for q in range(ids.shape[0]):
        i = ids[q]
        for c in range(X.shape[1]):
            v = X[lead, c] - X[i, c]
            s = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
            out[q, c] = _clipped(X[i, c] + step_b[c] * s, lower[c], upper[c])


@kernel
def summon_moves(X, f, ids, new, c, lead, fierce, d_near, running):
    """The runners move whatever their cost; one that beats the lead (the first lowest
    cost) becomes the lead and the running restarts from it. Returns the lead."""
    for q in range(ids.shape[0]):
        for k in range(X.shape[1]):
            X[ids[q], k] = new[q, k]
        f[ids[q]] = c[q]
    b = 0
    for q in range(1, c.shape[0]):
        if c[q] < c[b]:
            b = q
    if c[b] < f[lead]:
        lead = ids[b]
        far_from(X, lead, fierce, d_near, running, True)
    else:
        far_from(X, lead, fierce, d_near, running, False)
    return lead


@kernel
def siege(X, others, lead, lam, step_c, lower, upper, out):
    """``out[q] = X[others[q]] + lam[q] step_c |X[lead] - X[others[q]]|``, clipped."""
    for q in range(others.shape[0]):
        i = others[q]
        for c in range(X.shape[1]):
            out[q, c] = _clipped(X[i, c] + lam[q, c] * step_c[c] * abs(X[lead, c] - X[i, c]),
                                 lower[c], upper[c])


@kernel
def accept_better(X, f, ids, new, c):
    """Greedy: wolf ``ids[q]`` takes ``new[q]`` where its cost ``c[q]`` is lower."""
    for q in range(ids.shape[0]):
        if c[q] < f[ids[q]]:
            for k in range(X.shape[1]):
                X[ids[q], k] = new[q, k]
            f[ids[q]] = c[q]
