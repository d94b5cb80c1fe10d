"""The compiled kernels (numba) of the AFSA's phases: neighbourhoods, centres, behaviours,
moves, prey offsets, the swarm/follow choice and the prey bookkeeping.

Their spec is :class:`baselines.optimizers.afsa.AFSA`'s docstring. The AFSA draws every
random number with its own Generator, in the same order and count as the numpy version,
and passes them in; the two matrix products (``X @ X.T`` for the distances, the neighbour
sums of the centres) stay numpy's (BLAS sums in its own order). The kernels do the rest with numpy's
floating-point operations in numpy's order (``fastmath`` off, sums as numpy's pairwise
reduction), so the fish are the same to the bit as with the numpy expressions they
replaced. Conventions as in :mod:`uav_timewindow_env.kernels`: arrays in, preallocated
arrays out.
"""

from __future__ import annotations

import math

import numpy as np

from uav_timewindow_env.kernel_cache import kernel

from .numpy_kernels import maximum, minimum, row_sum

__all__ = ["behaviours", "centres", "move", "neighbours", "offset", "prey_found", "take_moves"]


@kernel
def neighbours(X, f, gram, visual2, delta, nb, n_f, ok, best, y_best):
    """The neighbours of every fish: ``nb`` ``(N, N)`` (within ``visual``, not itself),
    their number ``n_f``, ``ok`` (``n_f > 0`` and ``n_f / N < delta``), the best neighbour
    ``best`` (the first lowest cost; 0 when none is finite) and its cost ``y_best`` (inf
    when none). ``gram`` is ``X @ X.T``; squared distances ``|x_i|^2 + |x_k|^2 - 2 x_i.x_k``,
    at least 0."""
    n, d = X.shape
    sq = np.empty(n)
    prod = np.empty(d)
    for i in range(n):
        for c in range(d):
            prod[c] = X[i, c] * X[i, c]
        sq[i] = row_sum(prod, d)
    for i in range(n):
        count = 0
        jb = 0
        yb = math.inf
        for k in range(n):
            d2 = maximum(sq[i] + sq[k] - 2.0 * gram[i, k], 0.0)
            near = d2 < visual2 and k != i
            nb[i, k] = near
            if near:
                count += 1
                if f[k] < yb:
                    yb = f[k]
                    jb = k
        n_f[i] = count
        ok[i] = count > 0 and count / n < delta
        best[i] = jb
        y_best[i] = yb


@kernel
def move(X, rows, T, targets, r, step, lower, upper, out, at):
    """``out[at + q] = move(X[rows[q]], T[targets[q]])``: ``x + r_q step (t - x) / |t - x|``
    (no move where ``t = x``), clipped to the box."""
    d = X.shape[1]
    diff = np.empty(d)
    sq = np.empty(d)
    for q in range(rows.shape[0]):
        i, t = rows[q], targets[q]
        for c in range(d):
            diff[c] = T[t, c] - X[i, c]
            sq[c] = diff[c] * diff[c]
        norm = math.sqrt(row_sum(sq, d))
        rs = r[q] * step
        for c in range(d):
            unit = diff[c] / norm if norm > 0 else 0.0
            out[at + q, c] = minimum(maximum(X[i, c] + rs * unit, lower[c]), upper[c])


@kernel
def offset(X, rows, visual, u, lower, upper, out):
    """``out[q] = X[rows[q]] + visual u[q]``, clipped to the box (prey trials, random
    moves)."""
    for q in range(rows.shape[0]):
        i = rows[q]
        for c in range(X.shape[1]):
            out[q, c] = minimum(maximum(X[i, c] + visual * u[q, c], lower[c]), upper[c])


@kernel
def take_moves(X, f, swarm, follow, x_move, c_move):
    """Each fish with ``swarm`` or ``follow`` set takes its candidate of ``x_move`` (the
    swarmers' moves, then the followers', in fish order) with its cost ``c_move``: the
    follow move where it is the only one or strictly better, else the swarm move."""
    n_s = 0
    for i in range(swarm.shape[0]):
        n_s += swarm[i]
    ps = 0
    pf = n_s
    for i in range(swarm.shape[0]):
        s = -1
        g = -1
        if swarm[i]:
            s = ps
            ps += 1
        if follow[i]:
            g = pf
            pf += 1
        if s < 0 and g < 0:
            continue
        p = g if (s < 0 or (g >= 0 and c_move[g] < c_move[s])) else s
        for c in range(X.shape[1]):
            X[i, c] = x_move[p, c]
        f[i] = c_move[p]


@kernel
def prey_found(c, f_prey, act, trial, found, target):
    """Prey attempt bookkeeping: fish ``act[q]`` (of the prey) whose trial beats its cost
    is found, its trial the target; returns how many of the prey are still searching."""
    for q in range(act.shape[0]):
        a = act[q]
        if c[q] < f_prey[a]:
            found[a] = True
            for k in range(trial.shape[1]):
                target[a, k] = trial[q, k]
    left = 0
    for a in range(found.shape[0]):
        left += not found[a]
    return left


@kernel
def centres(sums, n_f, has, lower, upper, centre, out):
    """The centres of the fish ``has`` (``sums`` their neighbours' coordinate sums, in
    that order): ``sums / n_f`` clipped, into ``centre[has]`` and ``out``."""
    for q in range(has.shape[0]):
        i = has[q]
        for c in range(sums.shape[1]):
            v = minimum(maximum(sums[q, c] / n_f[i], lower[c]), upper[c])
            centre[i, c] = v
            out[q, c] = v


@kernel
def behaviours(ok, f, y_c, y_j, swarm, follow):
    """``swarm = ok & (y_c < f)``, ``follow = ok & (y_j < f)``; returns the swarmers, the
    followers and the other fish (the prey), each in fish order."""
    n = f.shape[0]
    i_s = np.empty(n, dtype=np.intp)
    i_f = np.empty(n, dtype=np.intp)
    prey = np.empty(n, dtype=np.intp)
    ns = 0
    nf = 0
    npr = 0
    for i in range(n):
        swarm[i] = ok[i] and y_c[i] < f[i]
        follow[i] = ok[i] and y_j[i] < f[i]
        if swarm[i]:
            i_s[ns] = i
            ns += 1
        if follow[i]:
            i_f[nf] = i
            nf += 1
        if not (swarm[i] or follow[i]):
            prey[npr] = i
            npr += 1
    return i_s[:ns], i_f[:nf], prey[:npr]
