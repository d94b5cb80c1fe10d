"""The compiled kernel (numba) of the planners' batched path cost, and its helpers.

Its spec is :mod:`baselines.planning.problem`'s docstring (the cost terms, the pruning and the
penalty scheme); :meth:`PathProblem.evaluate <baselines.planning.problem.PathProblem.evaluate>`
validates the input and calls :func:`path_costs` once per call, for every row at once;
``PathProblem.joint_terms`` calls :func:`joint_separations` for the separation of joint
candidates. This module is the only copy of that arithmetic in the package;
``tests/numpy_cost_oracle.py`` keeps the numpy versions it replaced and
``tests/test_cost_kernels.py`` holds ``path_costs`` to them to 1e-12 on recorded calls of
every optimiser (on x86-64 with FMA they agree to the bit, see below) and
``joint_separations`` to the bit on random joint candidates.

Conventions as in :mod:`uav_timewindow_env.kernels` (whose Eq 1 kernel,
``terrain_height``, these reuse), each kernel made by
:func:`uav_timewindow_env.kernel_cache.kernel`: arrays in, a preallocated array out;
``fastmath`` off; numpy's division semantics; compiled code cached on disk. The rows of
the limit and output blocks are named once, below (``LIM_*``, ``T_*``). The caller
passes C-contiguous float64 (and intp) arrays, the traffic's read-only and the rest
writable, so there is one compiled specialisation (``PathProblem.evaluate`` sees to it).

The floating-point operations are those of the numpy computation, in its order, so
that the terms agree to the bit: sums over a row follow numpy's pairwise summation
(:func:`~baselines.optimizers.numpy_kernels.row_sum`), ``max``/``min`` numpy's
``maximum``/``minimum`` (a NaN propagates), and a position on a polyline is
``P_0 + sum_k frac_k seg_k`` accumulated with fused multiply-adds in segment order
(:func:`_fma`), which is what the BLAS ``matmul`` of the numpy oracle computes on x86-64
with FMA (:func:`path_positions` is this computation for whole flights, and
:func:`baselines.planning.problem.path_positions` calls it). Under
``NUMBA_DISABLE_JIT=1`` the fused multiply-add is computed exactly with fractions (same
value, slowly).
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
from numba import config

from uav_timewindow_env.kernel_cache import kernel
from uav_timewindow_env.kernels import terrain_height
from uav_timewindow_env.layouts import Rows

from ..optimizers.numpy_kernels import maximum as _max
from ..optimizers.numpy_kernels import minimum as _min
from ..optimizers.numpy_kernels import row_sum as _row_sum

__all__ = ["CONSTRAINT_TERMS", "LIMITS", "TERMS", "joint_separations", "on_time_speeds",
           "path_costs", "path_positions"]

# the rows of path_costs's output, one line a row (see uav_timewindow_env.layouts)
_terms = Rows()
T_MILE = _terms.row("mile")  # Eq 12
T_FITNESS = _terms.row("fitness")  # Eq 10
T_TERRAIN = _terms.row("terrain")  # Eq 6
T_TURN = _terms.row("turn")  # Eq 2
T_CLIMB = _terms.row("climb")  # Eq 3
T_RADIUS = _terms.row("radius")  # Eq 4
T_BOUNDS = _terms.row("bounds")
T_WINDOW = _terms.row("window")
T_SEPARATION = _terms.row("separation")  # Eqs 7-9
T_TOTAL = _terms.row("total")  # fitness + the weighted violations
#: The rows of ``path_costs``'s output, in order.
TERMS = tuple(_terms.names)
#: The terms a penalty weight multiplies, in the order of the ``weights`` argument.
CONSTRAINT_TERMS = TERMS[T_TERRAIN:T_TOTAL]

# the scalars of path_costs's limits argument, one line a row: a row marked "derived" is
# computed by PathProblem, every other one is the scenario's UAVLimits attribute of its name
_limits = Rows()
LIM_V_MIN = _limits.row("v_min")
LIM_V_MAX = _limits.row("v_max")
LIM_MAX_TURN = _limits.row("max_turn")
LIM_TAN_CLIMB = _limits.row("tan_climb")  # derived: tan(max_climb)
LIM_MIN_TURN_RADIUS = _limits.row("min_turn_radius")
LIM_MIN_HEIGHT = _limits.row("min_height")
LIM_SAFE_DISTANCE = _limits.row("safe_distance")
LIM_ARRIVAL_RADIUS = _limits.row("arrival_radius")  # derived: the scenario's
LIM_WAIVER_RADIUS = _limits.row("waiver_radius")  # derived: the scenario's
LIM_FITNESS_RATE = _limits.row("fitness_rate")  # derived: the scenario's (Eqs 10-11)
LIM_TIME_STEP = _limits.row("time_step")  # derived: the separation samples' spacing
#: The entries of its ``limits`` argument, in order.
LIMITS = tuple(_limits.names)

#: Samples per block of the separation term's coarse test (odd); see problem.py.
BLOCK = 5
#: Blocks per group of the separation term's coarse test (see :func:`_separation`).
GROUP = 5
#: Widening of the conservative tests against rounding (far above float64's error on
#: coordinates of the order of 100, far below any distance that matters).
MARGIN = 1e-6

if config.DISABLE_JIT:  # plain Python: an intrinsic cannot run, fractions are exact

    def _fma(a, b, c):
        """``a * b + c`` rounded once."""
        if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
            return a * b + c
        return float(Fraction(a) * Fraction(b) + Fraction(c))

else:
    from llvmlite import ir
    from numba import types
    from numba.core import cgutils
    from numba.extending import intrinsic

    @intrinsic
    def _fma_intrinsic(typingctx, a, b, c):
        """LLVM's ``llvm.fma.f64``: ``a * b + c`` rounded once."""
        sig = types.float64(types.float64, types.float64, types.float64)

        def codegen(context, builder, signature, args):
            f64 = ir.DoubleType()
            fn = cgutils.get_or_insert_function(builder.module,
                                                ir.FunctionType(f64, [f64, f64, f64]),
                                                "llvm.fma.f64")
            return builder.call(fn, args)

        return sig, codegen

    @kernel
    def _fma(a, b, c):
        """``a * b + c`` rounded once."""
        return _fma_intrinsic(a, b, c)


@kernel
def _dist2(p, q):
    """Squared distance of two points ``(3,)``, summed x, y, z."""
    dx = p[0] - q[0]
    d2 = dx * dx
    dx = p[1] - q[1]
    d2 += dx * dx
    dx = p[2] - q[2]
    d2 += dx * dx
    return d2


@kernel
def _position(pts, seg, cum, div, s, out):
    """Where a polyline is at arc length ``s`` (``path_positions``): ``out`` ``(3,)``."""
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    for i in range(seg.shape[0]):
        ahead = s - cum[i]
        if ahead <= 0.0:  # frac <= 0 clips to (-)0: adding 0 * seg changes nothing
            continue
        # frac >= 1 clips to 1 (a / b >= 1 when a >= b > 0); else the division
        f = 1.0 if ahead >= div[i] else _min(_max(ahead / div[i], 0.0), 1.0)
        a0 = _fma(f, seg[i, 0], a0)
        a1 = _fma(f, seg[i, 1], a1)
        a2 = _fma(f, seg[i, 2], a2)
    out[0] = pts[0, 0] + a0
    out[1] = pts[0, 1] + a1
    out[2] = pts[0, 2] + a2


@kernel
def path_positions(points, speed, times, out):
    """Where ``N`` polylines ``points`` ``(N, S + 1, 3)``, flown at the constant speeds
    ``speed`` ``(N,)``, are at the ``times`` ``(K,)``: :func:`_position` at arc length
    ``speed[n] * times[k]`` into ``out`` ``(N, K, 3)`` (a polyline stays at its last point
    once flown)."""
    n_s = points.shape[1] - 1
    seg = np.empty((n_s, 3))
    cum = np.empty(n_s)
    div = np.empty(n_s)
    for n in range(points.shape[0]):
        pts = points[n]
        acc = 0.0
        for i in range(n_s):
            for c in range(3):
                seg[i, c] = pts[i + 1, c] - pts[i, c]
            length = math.sqrt(seg[i, 0] * seg[i, 0] + seg[i, 1] * seg[i, 1]
                               + seg[i, 2] * seg[i, 2])
            acc += length
            cum[i] = acc - length
            div[i] = _max(length, 1e-300)
        for k in range(times.shape[0]):
            _position(pts, seg, cum, div, speed[n] * times[k], out[n, k])


@kernel
def _terrain(pts, seg, fractions, bound, slope, shift, cells, base, peaks, grid, min_height,
             buf):
    """Eq 6 term of one path; a sample that clears the ground bound by ``min_height``
    contributes exactly 0 without the terrain model."""
    m = fractions.shape[0]
    top = cells + 1.0
    width = cells + 2
    for i in range(seg.shape[0]):
        for q in range(m):
            f = fractions[q]
            x = seg[i, 0] * f + pts[i, 0]
            y = seg[i, 1] * f + pts[i, 1]
            z = seg[i, 2] * f + pts[i, 2]
            # cell of the bound (numpy: fmax(c, 0), fmin(c, cells + 1), truncate)
            cx = x * slope[0] + shift[0]
            cy = y * slope[1] + shift[1]
            cx = cx if cx >= 0.0 else 0.0  # NaN -> 0, as fmax
            cy = cy if cy >= 0.0 else 0.0
            cx = cx if cx <= top else top
            cy = cy if cy <= top else top
            v = 0.0
            if not (z - bound[int(cx) * width + int(cy)] >= min_height):
                v = _max(min_height - (z - terrain_height(x, y, base, peaks, grid)), 0.0)
            buf[i * m + q] = v
    return _row_sum(buf, seg.shape[0] * m) / m


@kernel(inline="always")
def _approx_dist2(pts, seg, cum, inv, i, s, q):
    """Squared distance from ``q`` ``(3,)`` to an approximation of the point at arc length
    ``s`` of a polyline, ``i`` the segment it lies on: within a few roundings of the
    coordinates' and the length's scale of the exact :func:`_position`."""
    f = (s - cum[i]) * inv[i]
    f = 0.0 if f < 0.0 else (1.0 if f > 1.0 else f)
    dx = pts[i, 0] + f * seg[i, 0] - q[0]
    d2 = dx * dx
    dx = pts[i, 1] + f * seg[i, 1] - q[1]
    d2 += dx * dx
    dx = pts[i, 2] + f * seg[i, 2] - q[2]
    d2 += dx * dx
    return d2


@kernel(inline="always")
def _segment_at(cum, i, s):
    """The segment, from ``i`` on, that arc length ``s`` lies on (``cum`` ``(S,)`` the
    arc lengths of the segments' starts): a walk forward, as the samples' times grow."""
    while i + 1 < cum.shape[0] and cum[i + 1] < s:
        i += 1
    return i


@kernel(inline="always")
def _block_last(times, first, t_own, end_j):
    """The last sample of the block from sample ``first`` at which both UAVs still fly
    (this one until ``t_own``, the other until ``end_j``)."""
    n_k = times.shape[0]
    last = min(first + BLOCK, n_k) - 1
    if not (times[last] <= t_own and times[last] <= end_j):
        last = first
        while (last + 1 < min(first + BLOCK, n_k) and times[last + 1] <= t_own
               and times[last + 1] <= end_j):
            last += 1
    return last


@kernel(inline="always")
def _block_deficits(total, pts, seg, cum, div, speed, times, positions, their_goals, j,
                    first, last, goal, safe, waive, own):
    """``total`` plus the deficits ``d_safe - d`` of the samples ``first ... last`` closer
    than ``d_safe`` to flight ``j`` (exact positions, :func:`_position` into ``own``),
    but those where both are within the waiver radius of their own slots, added in
    sample order."""
    for kk in range(first, last + 1):
        _position(pts, seg, cum, div, speed * times[kk], own)
        d2 = _dist2(own, positions[j, kk])
        if not (d2 < safe * safe):
            continue
        if (waive > 0.0 and _dist2(own, goal) <= waive * waive
                and _dist2(positions[j, kk], their_goals[j]) <= waive * waive):
            continue  # both near their own slots
        total += safe - math.sqrt(d2)
    return total


@kernel(inline="always")
def _separation(row_uav, pts, seg, cum, div, inv, speed, t_own, goal, lim, times, positions,
                ends, their_goals, step_move, owners, passing, n_pass, slack, own):
    """Eqs 7-9 term of one path flown at ``speed`` against the traffic (module
    docstring of :mod:`baselines.planning.problem`: the exact filters, then the samples left,
    summed in (flight, sample) order).

    ``passing[j, :n_pass[j]]`` are the blocks filter 1 keeps for flight ``j``, in order
    (:func:`_start_gaps`). Filter 2 first tests an approximate position of this path at
    the block's middle sample (found by walking the segments forward, as the samples'
    times only grow): it lies within ``slack`` of the exact one (``slack`` far above the
    rounding of either, see :func:`path_costs`), so a block it puts farther than
    ``|reach| (1 + 1e-12) + slack`` is farther than ``reach`` exactly (the relative
    part covers the rounding of the squared distances) and is skipped, as the exact test
    would skip it; any other block (also one where the approximation or ``reach`` is not
    finite) goes through the exact test, so the blocks left are exactly those the exact
    test alone leaves.

    Before that, the coarse test: for a finite, non-negative ``speed`` and
    ``step_move[j]``, a group of ``GROUP`` blocks whose middle sample's approximate
    position is farther than ``|far| (1 + 1e-12) + slack`` from flight ``j``, ``far =
    d_safe + hg (speed * time_step + step_move[j]) + 1e-6`` with ``hg = GROUP * BLOCK //
    2`` (no sample of the group is more than ``hg`` samples from it), has no sample
    closer than ``d_safe`` (the argument of the exact test, over ``hg`` samples instead of
    ``h``): its blocks are skipped, and contribute nothing in any case. The group's and
    the blocks' approximate positions walk the segments separately (each sequence of
    times only grows; :func:`_segment_at`). The samples a block's flights share end at
    :func:`_block_last`; the exact deficits are :func:`_block_deficits`.

    :param row_uav: the UAV of the row; flights it owns are skipped.
    :param pts: ``(S + 1, 3)`` the path; ``seg`` ``(S, 3)``; ``cum``, ``div``, ``inv``
        ``(S,)`` its segments' start arc lengths, lengths (at least 1e-300) and their
        reciprocals; ``speed`` and ``t_own`` its speed and arrival time; ``goal`` ``(3,)``
        its slot; ``lim`` the limit scalars (rows ``LIM_*``).
    :param times: ``(K,)``, ``positions`` ``(J, K, 3)``, ``ends``, ``step_move``,
        ``owners`` ``(J,)``, ``their_goals`` ``(J, 3)``: the traffic; ``passing``
        ``(J, nb)``, ``n_pass`` ``(J,)`` filter 1's blocks of this row's UAV.
    :param own: ``(3,)`` scratch for an exact position.
    """
    safe = lim[LIM_SAFE_DISTANCE]
    waive = lim[LIM_WAIVER_RADIUS]
    step = lim[LIM_TIME_STEP]
    h = BLOCK // 2
    hg = GROUP * BLOCK // 2
    n_k = times.shape[0]
    total = 0.0
    for j in range(ends.shape[0]):
        if owners[j] == row_uav:
            continue
        end_j = ends[j]
        reach = safe + h * (speed * step + step_move[j]) + 1e-6
        near = abs(reach) * (1.0 + 1e-12) + slack
        near2 = near * near
        # the coarse test's reach over a group of GROUP blocks (its middle sample)
        coarse = (speed >= 0.0 and step_move[j] >= 0.0)
        far = (abs(safe + hg * (speed * step + step_move[j]) + 1e-6) * (1.0 + 1e-12)
               + slack)
        far2 = far * far
        i = 0  # the segment of the block's approximate position
        ig = 0  # and of the group's (each only moves forward)
        group = -1  # the group of blocks the coarse test last looked at
        q = 0
        while q < n_pass[j]:
            b = passing[j, q]
            first = b * BLOCK
            if first >= n_k or times[first] > t_own or times[first] > end_j:
                break  # (the times grow: so would every later block)
            if coarse and b // GROUP != group:
                group = b // GROUP
                mid = group * GROUP * BLOCK + hg
                if mid < n_k:  # the coarse test at the group's middle sample
                    s = speed * times[mid]
                    ig = _segment_at(cum, ig, s)
                    d2a = _approx_dist2(pts, seg, cum, inv, ig, s, positions[j, mid])
                    if d2a >= far2 and d2a < math.inf:
                        q += 1  # no sample of the group comes close: skip its blocks
                        while q < n_pass[j] and passing[j, q] // GROUP == group:
                            q += 1
                        continue
            q += 1
            last = _block_last(times, first, t_own, end_j)
            rep = min(first + h, last)
            # filter 2, approximately: the block's middle sample
            s = speed * times[rep]
            i = _segment_at(cum, i, s)
            d2a = _approx_dist2(pts, seg, cum, inv, i, s, positions[j, rep])
            if d2a >= near2 and d2a < math.inf:
                continue
            # filter 2 exactly: no sample of the block is within h samples' moves of it
            _position(pts, seg, cum, div, speed * times[rep], own)
            if not (_dist2(own, positions[j, rep]) < reach * reach):
                continue
            total = _block_deficits(total, pts, seg, cum, div, speed, times, positions,
                                    their_goals, j, first, last, goal, safe, waive, own)
    return total


@kernel
def _start_gaps(x, uav, speed, on_time, starts, lim, times, positions, ends):
    """Filter 1 of the separation term: ``(passing, n_pass)``, ``passing[u, j,
    :n_pass[u, j]]`` the blocks of ``BLOCK`` samples (in order) where the gap to flight
    ``j`` may close for UAV ``u``'s rows: the least over the block's samples of
    ``|p_j(t_k) - start_u| - v_u t_k`` is at most ``d_safe`` (plus ``MARGIN``), ``v_u`` the
    top speed of ``u``'s rows (``v_max`` for on-time speeds). A UAV that left ``start_u``
    at time 0 no faster than ``v_u`` is within ``v_u t`` of it at time ``t``, so none of
    its samples in another block is closer to flight ``j`` than ``d_safe``. A UAV without
    rows has no blocks."""
    n_u = starts.shape[0]
    n_j = ends.shape[0]
    n_k = times.shape[0]
    nb = -(-n_k // BLOCK)
    v_top = np.full(n_u, -np.inf)
    for r in range(x.shape[0]):
        v = lim[LIM_V_MAX] if on_time else speed[r]
        v_top[uav[r]] = v if (v != v or not (v <= v_top[uav[r]])) else v_top[uav[r]]
    gaps = np.full((n_u, n_j, nb), np.inf)
    passing = np.empty((n_u, n_j, nb), dtype=np.intp)
    n_pass = np.zeros((n_u, n_j), dtype=np.intp)
    if n_j == 0:
        return passing, n_pass
    for u in range(n_u):
        if v_top[u] == -np.inf:  # no rows of this UAV
            continue
        for j in range(n_j):
            for k in range(n_k):
                dx = positions[j, k, 0] - starts[u, 0]
                d2 = dx * dx
                dx = positions[j, k, 1] - starts[u, 1]
                d2 += dx * dx
                dx = positions[j, k, 2] - starts[u, 2]
                d2 += dx * dx
                g = math.sqrt(d2) - v_top[u] * times[k]
                if not (g >= gaps[u, j, k // BLOCK]):  # the min (NaN propagates)
                    gaps[u, j, k // BLOCK] = g
    keep = lim[LIM_SAFE_DISTANCE] + MARGIN
    for u in range(n_u):
        for j in range(n_j):
            m = 0
            for b in range(nb):
                if gaps[u, j, b] <= keep:
                    passing[u, j, m] = b
                    m += 1
            n_pass[u, j] = m
    return passing, n_pass


@kernel(inline="always")
def on_time_speed(to_sphere, lo, hi, v_min, v_max):
    """The speed that flies ``to_sphere`` (the length before the arrival sphere) in the
    window's centre time ``(lo + hi) / 2``, clipped into ``[v_min, v_max]``."""
    return _min(_max(to_sphere / (0.5 * (lo + hi)), v_min), v_max)


@kernel
def on_time_speeds(mile, lo, hi, radius, v_min, v_max, out):
    """:func:`on_time_speed` of ``N`` paths of length ``mile`` with their windows ``lo``,
    ``hi`` (all ``(N,)``), the sphere ``radius`` before the slot."""
    for n in range(mile.shape[0]):
        out[n] = on_time_speed(_max(mile[n] - radius, 0.0), lo[n], hi[n], v_min, v_max)


@kernel(inline="always")
def _polyline(x, r, u, starts, goals, pts, seg, seg_len, horiz):
    """Row ``r``'s path of UAV ``u``: its points ``pts`` ``(S + 1, 3)`` (start, the
    row's waypoints, slot), segments ``seg`` ``(S, 3)``, their lengths ``seg_len`` and
    horizontal lengths ``horiz`` ``(S,)``, all out."""
    s = seg.shape[0]
    w = s - 1
    for c in range(3):
        pts[0, c] = starts[u, c]
        pts[s, c] = goals[u, c]
    for k in range(w):
        for c in range(3):
            pts[k + 1, c] = x[r, 3 * k + c]
    for i in range(s):
        for c in range(3):
            seg[i, c] = pts[i + 1, c] - pts[i, c]
        seg_len[i] = math.sqrt(seg[i, 0] * seg[i, 0] + seg[i, 1] * seg[i, 1]
                               + seg[i, 2] * seg[i, 2])
        horiz[i] = math.sqrt(seg[i, 0] * seg[i, 0] + seg[i, 1] * seg[i, 1])


@kernel(inline="always")
def _turn_and_fillet(seg, horiz, max_turn, r_min, terms, fillet):
    """Eq 2 (turn) and Eq 4 (fillet) terms of one path, ``(turn, radius)``: at each
    waypoint the turn angle beyond ``max_turn`` into ``terms``, and the length the fillet
    of radius ``r_min`` needs beyond half the shorter leg into ``fillet`` (scratch,
    ``(>= S - 1,)``), each summed as numpy does."""
    s = seg.shape[0]
    for i in range(s - 1):
        la, lb = horiz[i], horiz[i + 1]
        cos_phi = (seg[i, 0] * seg[i + 1, 0] + seg[i, 1] * seg[i + 1, 1]) / _max(
            la * lb, 1e-12)
        c = _min(_max(cos_phi, -1.0), 1.0)
        half = 0.5 * _min(la, lb)
        if la > 1e-12 and lb > 1e-12 and r_min >= 0.0:
            # both terms are exactly 0 where a bound says so: phi = acos(c) is at most
            # pi sqrt((1 - c) / 2) (asin y <= pi y / 2 on [0, 1]), and tan(x) at most
            # 4 x / pi on [0, pi / 4] (convex), so r_min tan(phi / 2) is at most
            # r_min (2 / pi) phi_top; widened by 1e-9 against rounding and the 1-ulp
            # error of acos and tan
            phi_top = np.pi * math.sqrt(0.5 * (1.0 - c)) * (1.0 + 1e-9)
            if (phi_top < max_turn and phi_top <= 0.5 * np.pi
                    and r_min * (2.0 / np.pi) * phi_top * (1.0 + 1e-9) < half):
                terms[i] = 0.0
                fillet[i] = 0.0
                continue
        p = math.acos(c)
        p = p if (la > 1e-12 and lb > 1e-12) else 0.0
        terms[i] = _max(p - max_turn, 0.0)
        need = r_min * math.tan(_min(p, np.pi - 1e-6) / 2.0)
        fillet[i] = _max(need - half, 0.0)
    return _row_sum(terms, s - 1), _row_sum(fillet, s - 1)


@kernel(inline="always")
def _climb(seg, horiz, tan_climb, terms):
    """Eq 3 term of one path: per segment the climb or dive beyond ``tan_climb`` times
    its horizontal length, summed (``terms`` scratch)."""
    s = seg.shape[0]
    for i in range(s):
        terms[i] = _max(abs(seg[i, 2]) - tan_climb * horiz[i], 0.0)
    return _row_sum(terms, s)


@kernel(inline="always")
def _bounds(pts, lower, upper, terms):
    """The bounds term of one path: how far each waypoint coordinate lies outside the box
    ``[lower, upper]``, summed (``terms`` scratch, ``(>= 3 W,)``)."""
    w = pts.shape[0] - 2
    for k in range(w):
        for c in range(3):
            v = pts[k + 1, c]
            terms[3 * k + c] = _max(lower[c] - v, 0.0) + _max(v - upper[c], 0.0)
    return _row_sum(terms, 3 * w)


@kernel(inline="always")
def _row_separation(u, pts, seg, seg_len, mile, v, goals, lim, times, positions, ends,
                    their_goals, step_move, owners, passing, n_pass, cum, div, inv, own):
    """Eqs 7-9 term of one path of UAV ``u`` of length ``mile`` flown at ``v``: its arc
    lengths (``cum``, ``div``, ``inv`` ``(S,)`` out), the error bound ``slack`` of the
    approximate positions, then :func:`_separation` against the traffic."""
    s = seg.shape[0]
    acc = 0.0
    for i in range(s):
        acc += seg_len[i]
        cum[i] = acc - seg_len[i]
        div[i] = _max(seg_len[i], 1e-300)
        inv[i] = 1.0 / div[i]
    # the approximate positions' error bound (filter 2): rounding is below 1e-15 of the
    # coordinates' and the length's scale per operation, at most a few operations per
    # segment
    scale = 1.0
    for k in range(s + 1):
        for c in range(3):
            scale = _max(scale, abs(pts[k, c]))
    slack = 1e-9 * (s + 1) * (scale + mile)
    return _separation(u, pts, seg, cum, div, inv, v, mile / v, goals[u], lim, times,
                       positions, ends, their_goals, step_move, owners, passing[u],
                       n_pass[u], slack, own)


@kernel
def path_costs(x, uav, speed, on_time, starts, goals, windows, lower, upper, fractions,
               bound, slope, shift, cells, base, peaks, grid, lim, weights, times,
               positions, ends, their_goals, step_move, owners, out):
    """Every cost term of ``N`` candidate paths (:mod:`baselines.planning.problem`'s
    docstring), row by row in named stages: the polyline (:func:`_polyline`), its length,
    terrain (:func:`_terrain`), turn and fillet (:func:`_turn_and_fillet`), climb
    (:func:`_climb`), bounds (:func:`_bounds`), window, on-time speed and separation
    (:func:`_row_separation`), then the penalised total.

    :param x: ``(N, 3 W)`` decision vectors; ``uav`` ``(N,)`` their UAVs.
    :param speed: ``(N,)`` speeds; ignored where ``on_time`` (each row then flies at its
        on-time speed).
    :param starts: ``(U, 3)``; ``goals`` ``(U, 3)``; ``windows`` ``(U, 2)``; ``lower``,
        ``upper`` ``(3,)`` the box.
    :param fractions: ``(m,)`` terrain sample fractions; ``bound`` the flattened ground
        bound of ``cells + 2`` squared cells, ``slope``, ``shift`` ``(2,)`` its cell map;
        ``base``, ``peaks`` ``(P, 5)``, ``grid`` ``(1, 1 + ny, C)`` the terrain (Eq 1 and
        the elevation grid, :func:`uav_timewindow_env.kernels.terrain_height`: the
        env's terrain).
    :param lim: ``(len(LIMITS),)`` the scalars of :data:`LIMITS` (rows ``LIM_*``);
        ``weights`` ``(len(CONSTRAINT_TERMS),)`` the penalty weights in
        :data:`CONSTRAINT_TERMS` order.
    :param times: ``(K,)``, ``positions`` ``(J, K, 3)``, ``ends``, ``step_move``,
        ``owners`` ``(J,)``, ``their_goals`` ``(J, 3)``: the traffic.
    :param out: ``(len(TERMS), N)``, rows :data:`TERMS` (``T_*``).
    """
    n = x.shape[0]
    w = x.shape[1] // 3
    s = w + 1
    v_min, v_max = lim[LIM_V_MIN], lim[LIM_V_MAX]
    radius_r = lim[LIM_ARRIVAL_RADIUS]
    pts = np.empty((s + 1, 3))  # scratch, reused row after row
    seg = np.empty((s, 3))
    seg_len = np.empty(s)
    horiz = np.empty(s)
    cum = np.empty(s)
    div = np.empty(s)
    inv = np.empty(s)
    fillet = np.empty(max(s - 1, 1))
    terms = np.empty(max(s, 3 * w))
    buf = np.empty(s * fractions.shape[0])
    own = np.empty(3)
    passing, n_pass = _start_gaps(x, uav, speed, on_time, starts, lim, times, positions,
                                  ends)
    for r in range(n):
        u = uav[r]
        _polyline(x, r, u, starts, goals, pts, seg, seg_len, horiz)
        mile = _row_sum(seg_len, s)
        terrain = _terrain(pts, seg, fractions, bound, slope, shift, cells, base, peaks,
                           grid, lim[LIM_MIN_HEIGHT], buf)
        turn, radius = _turn_and_fillet(seg, horiz, lim[LIM_MAX_TURN],
                                        lim[LIM_MIN_TURN_RADIUS], terms, fillet)
        climb = _climb(seg, horiz, lim[LIM_TAN_CLIMB], terms)
        bounds = _bounds(pts, lower, upper, terms)
        lo, hi = windows[u, 0], windows[u, 1]
        to_sphere = _max(mile - radius_r, 0.0)
        window = _max(to_sphere / v_max - hi, 0.0) + _max(lo - to_sphere / v_min, 0.0)
        v = on_time_speed(to_sphere, lo, hi, v_min, v_max) if on_time else speed[r]
        separation = 0.0
        if ends.shape[0] > 0:
            separation = _row_separation(u, pts, seg, seg_len, mile, v, goals, lim, times,
                                         positions, ends, their_goals, step_move, owners,
                                         passing, n_pass, cum, div, inv, own)
        fitness = lim[LIM_FITNESS_RATE] * mile
        out[T_MILE, r] = mile
        out[T_FITNESS, r] = fitness
        out[T_TERRAIN, r] = terrain
        out[T_TURN, r] = turn
        out[T_CLIMB, r] = climb
        out[T_RADIUS, r] = radius
        out[T_BOUNDS, r] = bounds
        out[T_WINDOW, r] = window
        out[T_SEPARATION, r] = separation
        # fitness + each violation times its weight (weights: CONSTRAINT_TERMS order)
        total = fitness
        for k in range(T_TERRAIN, T_TOTAL):
            total += weights[k - T_TERRAIN] * out[k, r]
        out[T_TOTAL, r] = total


@kernel
def joint_separations(x, starts, goals, windows, lim, out):
    """Eqs 7-9 term of every UAV of ``N`` joint candidates, each UAV flying its path at
    its on-time speed, separated from the other UAVs' paths of the same candidate: for
    each row, those paths are the traffic (sampled at ``k * time_step``, owned by their
    UAVs) and each UAV's term is :func:`_row_separation` against it, so a pair's deficits
    count for both UAVs of the pair. Filter 1 (:func:`_start_gaps`) is not used (every
    block passes it); the coarse and the exact filter 2 and the summation order are the
    shared-traffic term's.

    :param x: ``(N, U * 3 W)`` joint decision vectors (UAV ``u``'s waypoints in columns
        ``u * 3 W`` to ``(u + 1) * 3 W``), finite.
    :param starts: ``(U, 3)``; ``goals`` ``(U, 3)``; ``windows`` ``(U, 2)``.
    :param lim: ``(len(LIMITS),)`` the scalars of :data:`LIMITS` (rows ``LIM_*``).
    :param out: ``(U, N)`` the terms.
    """
    n = x.shape[0]
    n_u = starts.shape[0]
    d = x.shape[1] // n_u
    s = d // 3 + 1
    v_min, v_max = lim[LIM_V_MIN], lim[LIM_V_MAX]
    radius_r = lim[LIM_ARRIVAL_RADIUS]
    step = lim[LIM_TIME_STEP]
    # every row's paths, lengths, on-time speeds and arrival times
    pts = np.empty((n, n_u, s + 1, 3))
    seg = np.empty((n, n_u, s, 3))
    seg_len = np.empty((n, n_u, s))
    horiz = np.empty(s)
    mile = np.empty((n, n_u))
    speed = np.empty((n, n_u))
    ends = np.empty((n, n_u))
    n_k = np.empty(n, dtype=np.intp)
    k_top = 1
    for r in range(n):
        t_top = 0.0
        for u in range(n_u):
            _polyline(x[:, u * d:(u + 1) * d], r, u, starts, goals, pts[r, u], seg[r, u],
                      seg_len[r, u], horiz)
            mile[r, u] = _row_sum(seg_len[r, u], s)
            speed[r, u] = on_time_speed(_max(mile[r, u] - radius_r, 0.0), windows[u, 0],
                                        windows[u, 1], v_min, v_max)
            ends[r, u] = mile[r, u] / speed[r, u]
            t_top = max(t_top, ends[r, u])
        # the samples k * time_step up to two past the row's last arrival
        n_k[r] = int(t_top / step) + 3
        k_top = max(k_top, n_k[r])
    times = np.arange(k_top) * step
    positions = np.empty((n_u, k_top, 3))
    step_move = np.empty(n_u)
    owners = np.arange(n_u)
    nb_top = -(-k_top // BLOCK)
    passing = np.empty((n_u, n_u, nb_top), dtype=np.intp)
    for b in range(nb_top):
        passing[:, :, b] = b
    n_pass = np.empty((n_u, n_u), dtype=np.intp)
    cum = np.empty(s)
    div = np.empty(s)
    inv = np.empty(s)
    own = np.empty(3)
    for r in range(n):
        k_r = n_k[r]
        row_times = times[:k_r]
        flights = positions[:, :k_r]
        path_positions(pts[r], speed[r], row_times, flights)
        for u in range(n_u):
            top = 0.0
            for k in range(k_r - 1):
                top = _max(top, math.sqrt(_dist2(flights[u, k + 1], flights[u, k])))
            step_move[u] = top
        n_pass[:, :] = -(-k_r // BLOCK)
        for u in range(n_u):
            out[u, r] = _row_separation(u, pts[r, u], seg[r, u], seg_len[r, u], mile[r, u],
                                        speed[r, u], goals, lim, row_times, flights,
                                        ends[r], goals, step_move, owners, passing, n_pass,
                                        cum, div, inv, own)
