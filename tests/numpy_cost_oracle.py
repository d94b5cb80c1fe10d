"""The numpy path cost that the compiled kernel (``baselines/planning/cost_kernels.py``) replaced:
the oracle of ``tests/test_cost_kernels.py``.

This is ``PathProblem.evaluate`` as it was in numpy (the terms, the pruning, the penalty
scheme of ``baselines/planning/problem.py``'s docstring), and the joint protocol's
separation between a candidate's own paths as ``PathProblem.joint_terms`` computed it
(:func:`joint_separations`), written as functions of a
:class:`~baselines.planning.problem.PathProblem` (``self``): only tests import it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from baselines.planning.problem import (
    _BLOCK,
    _MARGIN,
    PathCost,
    PathProblem,
    Traffic,
    path_positions,
)

__all__ = ["evaluate", "joint_separations"]


def evaluate(
    self: PathProblem,
    uav: int | np.ndarray,
    x: np.ndarray,
    speed: np.ndarray | float | None = None,
    others: Sequence[tuple[np.ndarray, float]] | Traffic = (),
) -> PathCost:
    """``PathProblem.evaluate`` in numpy (same arguments, same result)."""
    uav = self._check_uav(uav, np.shape(x)[0] if np.ndim(x) == 2 else 1)
    pts = self.decode(uav, x)
    n = pts.shape[0]
    s = self.scenario
    lim = s.limits
    seg = pts[:, 1:] - pts[:, :-1]  # (N, S, 3)
    seg_len = np.sqrt((seg * seg).sum(-1))
    mile = seg_len.sum(-1)
    horiz = np.sqrt(seg[..., 0] ** 2 + seg[..., 1] ** 2)  # (N, S)

    terrain = _terrain(self, pts, seg)

    a, b = seg[:, :-1, :2], seg[:, 1:, :2]
    la, lb = horiz[:, :-1], horiz[:, 1:]
    cos_phi = (a * b).sum(-1) / np.maximum(la * lb, 1e-12)
    phi = np.arccos(np.minimum(np.maximum(cos_phi, -1.0, out=cos_phi), 1.0, out=cos_phi))
    phi = np.where((la > 1e-12) & (lb > 1e-12), phi, 0.0)
    turn = np.maximum(phi - lim.max_turn, 0.0).sum(-1)
    climb = np.maximum(np.abs(seg[..., 2]) - self._tan_climb * horiz, 0.0).sum(-1)
    need = lim.min_turn_radius * np.tan(np.minimum(phi, np.pi - 1e-6) / 2.0)
    radius = np.maximum(need - 0.5 * np.minimum(la, lb), 0.0).sum(-1)
    way = pts[:, 1:-1]
    bounds = (np.maximum(s.lower - way, 0.0) + np.maximum(way - s.upper, 0.0)).sum((1, 2))
    lo, hi = s.windows[uav].T
    to_sphere = np.maximum(mile - s.arrival_radius, 0.0)
    window = (np.maximum(to_sphere / lim.v_max - hi, 0.0)
              + np.maximum(lo - to_sphere / lim.v_min, 0.0))

    if speed is None:
        speed = self.on_time_speed(uav, mile)
    speed = np.asarray(speed, dtype=np.float64)
    speed = np.full(n, speed) if speed.ndim == 0 else np.broadcast_to(speed, (n,))
    separation = _separation(self, uav, pts, seg, seg_len, speed, mile, others)

    fitness = self.scenario.fitness_rate * mile
    w = self.penalties
    total = (
        fitness + w.terrain * terrain + w.turn * turn + w.climb * climb + w.radius * radius
        + w.bounds * bounds + w.window * window + w.separation * separation
    )
    return PathCost(mile, fitness, terrain, turn, climb, radius, bounds, window,
                    separation, total)



def _terrain(self: PathProblem, pts: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """Eq 6 term: samples far enough above a bound on the ground skip the terrain."""
    n = pts.shape[0]
    lim = self.scenario.limits
    # (3, N, S, m): coordinate-major, each segment's samples in order
    samples = np.ascontiguousarray(seg.transpose(2, 0, 1))[..., None] * self._fractions
    samples += np.ascontiguousarray(pts[:, :-1].transpose(2, 0, 1))[..., None]
    samples = samples.reshape(3, n, seg.shape[1] * self.samples)
    sx, sy, sz = samples
    # exactly 0 where z - ground >= min_height surely holds; the rest exactly as Eq 6
    need = ~(sz - _ground_bound(self._ground_bound, samples[:2]) >= lim.min_height)
    viol = np.zeros(sz.shape)
    if need.any():
        ground = self.scenario.terrain.height(sx[need], sy[need])
        viol[need] = np.maximum(lim.min_height - (sz[need] - ground), 0.0)
    terrain = viol.sum(-1)
    terrain /= self.samples
    return terrain



def _separation(self: PathProblem, uav, pts, seg, seg_len, speed, mile, others) -> np.ndarray:
    n = pts.shape[0]
    traffic = others if isinstance(others, Traffic) else self.traffic(others)
    n_j = traffic.ends.size
    if n_j == 0 or n == 0:
        return np.zeros(n)
    scen = self.scenario
    t_own = mile / speed
    their_end = traffic.ends
    times = traffic.times
    # separation only counts while both fly: no need to sample past either end
    k = int(times.searchsorted(float(t_own.max()), side="right"))
    safe = scen.limits.safe_distance
    cum = seg_len.cumsum(axis=1)
    cum -= seg_len  # as path_positions
    div = np.maximum(seg_len, 1e-300)

    # The time grid in blocks of B samples. Filter 1, for all candidates of a UAV at
    # once: a block where UAV j is farther from this UAV's start than safe + what its
    # fastest candidate can have flown holds no sample closer than safe
    # (Traffic.start_gap). A flight the candidate's own UAV owns is never tested.
    bsz, h = _BLOCK, _BLOCK // 2
    nb = -(-k // bsz)
    own_flight = traffic.owners[None, :] == (uav if isinstance(uav, int) else uav[:, None])
    if isinstance(uav, int):
        gap = _start_gap(traffic, scen.starts[uav], float(speed.max()))
        maybe = (gap[:, :nb] <= safe + _MARGIN)[None]  # (1, J, nb)
    else:
        ids, inv = np.unique(uav, return_inverse=True)
        v_top = np.full(ids.size, -np.inf)
        np.maximum.at(v_top, inv, speed)
        gaps = np.stack([_start_gap(traffic, scen.starts[u], float(v))
                         for u, v in zip(ids, v_top, strict=True)])
        maybe = (gaps[:, :, :nb] <= safe + _MARGIN)[inv]  # (N, J, nb)
    maybe = maybe & ~own_flight[:, :, None]
    cols = maybe.any(axis=(0, 1)).nonzero()[0]
    if cols.size == 0:
        return np.zeros(n)
    # Filter 2, per (candidate, UAV j, block): the block's middle sample r. Within
    # h = B // 2 samples of r, candidate n moves at most h * v_n * dt_s and UAV j at
    # most h * step_move_j, so a block whose middle is farther apart than safe + both
    # (plus 1e-6 for rounding) has no sample closer than safe.
    first = cols * bsz
    rep = np.minimum(first + h, k - 1)
    frac = speed[:, None, None] * times[rep][None, None, :] - cum[:, :, None]
    frac /= div[:, :, None]
    np.minimum(np.maximum(frac, 0.0, out=frac), 1.0, out=frac)  # clip, (N, S, nc)
    own = pts[:, 0, :, None] + np.swapaxes(seg, 1, 2) @ frac  # (N, 3, nc)
    theirs = np.ascontiguousarray(np.swapaxes(traffic.positions[:, rep, :], 1, 2))
    dx = own[:, None, 0, :] - theirs[None, :, 0, :]  # (N, J, nc)
    d2 = dx * dx
    dx = own[:, None, 1, :] - theirs[None, :, 1, :]
    d2 += dx * dx
    dx = own[:, None, 2, :] - theirs[None, :, 2, :]
    d2 += dx * dx
    reach = safe + h * (speed[:, None] * self.time_step + traffic.step_move[None, :]) + 1e-6
    live = (times[first][None, :] <= their_end[:, None])[None] & maybe[:, :, cols]
    live = live & (times[first][None, :] <= t_own[:, None])[:, None, :]
    near = (d2 < (reach * reach)[:, :, None]) & live  # (N, J, nc)
    t_n, t_j, t_b = np.nonzero(near)
    if t_n.size == 0:
        return np.zeros(n)
    t_b = cols[t_b]

    # Exact: every sample of the (candidate, other UAV, block) triples that passed,
    # computed as path_positions does
    kk = t_b[:, None] * bsz + np.arange(bsz)  # (M, B)
    inside = kk < k
    kc = np.minimum(kk, k - 1)
    s = speed[t_n][:, None] * times[kc]
    frac = (s[:, :, None] - cum[t_n][:, None, :]) / div[t_n][:, None, :]
    np.minimum(np.maximum(frac, 0.0, out=frac), 1.0, out=frac)
    own = pts[t_n, :1, :] + frac @ seg[t_n]  # (M, B, 3)
    theirs = traffic.positions[t_j[:, None], kc]  # (M, B, 3)
    dx = own[..., 0] - theirs[..., 0]  # (M, B)
    d2 = dx * dx
    dx = own[..., 1] - theirs[..., 1]
    d2 += dx * dx
    dx = own[..., 2] - theirs[..., 2]
    d2 += dx * dx
    close = (d2 < safe * safe) & inside
    if not close.any():
        return np.zeros(n)
    c_m, c_b = np.nonzero(close)
    c_n, c_j, c_k = t_n[c_m], t_j[c_m], kk[c_m, c_b]
    ok = (times[c_k] <= t_own[c_n]) & (times[c_k] <= their_end[c_j])
    waive = scen.separation_waiver_radius
    if waive > 0:
        goals = traffic.goals
        own_goal = scen.goals[uav] if isinstance(uav, int) else scen.goals[uav[c_n]]
        near_own = ((own[c_m, c_b] - own_goal) ** 2).sum(-1) <= waive**2
        near_j = ((traffic.positions[c_j, c_k] - goals[c_j]) ** 2).sum(-1) <= waive**2
        ok &= ~(near_own & near_j)
    deficit = safe - np.sqrt(d2[c_m[ok], c_b[ok]])
    c_n, c_j, c_k = c_n[ok], c_j[ok], c_k[ok]
    # sum each candidate's deficits in (j, k) order, as one pass over (N, J, K) would
    order = np.argsort((c_n * n_j + c_j) * (nb * bsz) + c_k, kind="stable")
    return np.bincount(c_n[order], weights=deficit[order], minlength=n)



def joint_separations(self: PathProblem, x: np.ndarray) -> np.ndarray:
    """``(U, N)`` separation term of each UAV of ``N`` joint candidates ``(N, U * dim)``
    (``cost_kernels.joint_separations``): each UAV at its on-time speed, against the
    other UAVs' paths of the same candidate, all sampled at ``k * time_step`` until the
    last arrival; a sample counts while both fly and not both are within the waiver
    radius of their own slots, with the deficit ``d_safe - d`` where ``d^2 < d_safe^2``.
    Each UAV's deficits are summed one by one in (other UAV, sample) order (a
    cumulative sum), the order of the kernel's loop, so the two agree to the bit."""
    x = np.atleast_2d(np.asarray(x, dtype=np.float64))
    d = self.dim
    n_u = self.n_uavs
    scen = self.scenario
    pts = [self.decode(i, x[:, i * d:(i + 1) * d]) for i in range(n_u)]
    miles = [np.sqrt((np.diff(p, axis=1) ** 2).sum(-1)).sum(-1) for p in pts]
    speeds = [self.on_time_speed(i, m) for i, m in enumerate(miles)]
    ends = [m / v for m, v in zip(miles, speeds, strict=True)]
    times = np.arange(0.0, float(np.max(ends)) + self.time_step, self.time_step)
    pos = [path_positions(p, v, times) for p, v in zip(pts, speeds, strict=True)]
    waive = scen.separation_waiver_radius
    near = [((q - scen.goals[i]) ** 2).sum(-1) <= waive**2 for i, q in enumerate(pos)]
    flying = [times <= e[:, None] for e in ends]
    safe = scen.limits.safe_distance
    deficits = {}  # (i, j) -> (N, K), the same for (j, i)
    for i in range(n_u):
        for j in range(i + 1, n_u):
            diff = pos[i] - pos[j]
            d2 = (diff * diff).sum(-1)
            count = flying[i] & flying[j] & (d2 < safe * safe)
            if waive > 0:
                count &= ~(near[i] & near[j])
            deficits[i, j] = deficits[j, i] = np.where(count, safe - np.sqrt(d2), 0.0)
    sep = np.zeros((n_u, x.shape[0]))
    for i in range(n_u):
        row = np.concatenate([deficits[i, j] for j in range(n_u) if j != i], axis=1)
        if row.shape[1]:
            sep[i] = np.cumsum(row, axis=1)[:, -1]
    return sep



def _ground_bound(self, xy: np.ndarray) -> np.ndarray:
    """The bound at points ``xy``, shape ``(2, ...)``: x then y."""
    # cell 0 and cells + 1 lie outside the box (fmax/fmin also send NaN there); a point
    # on a cell edge may land in either cell (each bound covers its enlarged cell)
    shape = (2,) + (1,) * (xy.ndim - 1)
    c = xy * self.slope.reshape(shape)
    c += self.shift.reshape(shape)
    np.fmax(c, 0.0, out=c)
    np.fmin(c, self.cells + 1, out=c)
    ix, iy = c.astype(np.intp)
    ix *= self.cells + 2
    ix += iy
    return self.bound[ix]


def _start_gap(self: Traffic, start: np.ndarray, v_max: float) -> np.ndarray:
    """``(J, ceil(K / B))``: per block of ``B = _BLOCK`` samples, the least over its
    samples of ``|p_j(t_k) - start| - v_max t_k``.

    A UAV that left ``start`` at time 0 at a speed of at most ``v_max`` is within
    ``v_max t`` of it at time ``t``, so none of its samples in a block is closer to
    UAV ``j`` than this."""
    k = self.times.size
    nb = -(-k // _BLOCK)
    d = self.positions - start
    gap = np.full((self.ends.size, nb * _BLOCK), np.inf)
    gap[:, :k] = np.sqrt((d * d).sum(-1)) - v_max * self.times
    return gap.reshape(-1, nb, _BLOCK).min(-1)
