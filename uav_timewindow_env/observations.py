"""Per-UAV observations, computed for the whole batch from the core's state (by the
compiled :func:`.kernels.observe`).

Every entry is float32 and saturates at ``[-1, 1]`` (the observation space is
``Box(-1, 1)``). With ``p`` the position, ``g`` the slot, ``E = upper - lower`` the box
extent, ``t`` the clock, ``[lo, hi]`` the UAV's window, ``t_c = (lo + hi) / 2``,
``H = max_steps * dt`` the horizon, ``r = max(|g - p| - R, 0)`` the distance still to fly
before the arrival sphere of radius ``R = arrival_radius`` and ``eta = t + r / v`` the
estimated arrival time at the current speed:

=====  =================  ==================================================================
index  name               value
=====  =================  ==================================================================
0-2    position           ``2 (p - lower) / E - 1``
3-4    heading            ``cos psi``, ``sin psi``
5      climb              ``gamma / theta_max``
6      speed              ``2 (v - v_min) / (v_max - v_min) - 1``
7-9    goal_vector        ``(g - p) / E``
10     goal_distance      ``|g - p| / |E|``
11-12  time_to_window     ``(lo - t) / H``, ``(hi - t) / H``
13     on_time_speed      the speed that arrives at ``t_c`` in a straight line,
                          ``r / (t_c - t)``, scaled like ``speed`` (saturates when
                          ``t >= t_c`` or when it lies outside ``[v_min, v_max]``)
14     eta_error          ``(eta - t_c) / H``
15     eta_error_fine     ``(eta - t_c) / S`` with ``S = (hi - lo) + 2 dt``: the same
                          error at the window's scale (``+-0.25`` at the edges of a
                          2 s window with ``dt = 1``; saturates ``dt`` beyond
                          them), so a policy can see a one-second error
16     clearance          height above terrain below the UAV, ``/ (E_z / 5)``
17-19  lookahead          clearance of the points 5, 10 and 20 ahead along the velocity
                          direction, same scale
20     route_block        height of the terrain above the straight line from ``p`` to the
                          slot, the largest over the probes at fractions 1/6 ... 5/6 of
                          it, scaled like ``clearance`` (negative: the line is clear by
                          that much)
21     route_climb        the largest ``(ground - p_z) / (s d_h tan theta_max)`` over the
                          same probes, ``s`` the fraction and ``d_h`` the horizontal
                          distance to the slot: at least 1 when climbing at the limit
                          straight towards the slot cannot clear that terrain (a detour,
                          or an early climb, is needed)
22+    neighbours         for each neighbour ``j`` on the communication graph (``K`` slots,
                          the largest out-degree; unused slots are zero), then for each of
                          the scenario's ``N = nearest`` closest other UAVs still in the
                          air (nearest-neighbour sensing, by current distance, nearest
                          first, ties to the lower index; zeros when fewer are in the air),
                          8 entries: ``(p_j - p) / E`` (3), ``(vel_j - vel) / (2 v_max)``
                          (3), ``(eta_j - t_c) / H`` (its actual arrival time once arrived)
                          and a status flag: 1 flying, 0.5 arrived, 0 failed or unused
=====  =================  ==================================================================

The observation dimension is ``22 + 8 (K + N)`` (30 for the default ring and ``N = 0``;
62 for the swarm tasks' ring and 4 nearest). The nearest UAVs are chosen in the kernel
(:func:`.kernels.next_nearest`, ``O(N U)`` per UAV), from the positions after the step:
at 16 UAVs, separation depends on who is near, which the ring does not say.

After a step, a UAV that had already ended before it gets zeros, the idle observation:
no API passes it on (the PettingZoo env drops ended agents, the SB3 adapter feeds zeros to
its idle slots), so the step spends no terrain probes on it. One that ends in the step
gets its last observation, as above.

Why the route features: the timing features measure the distance still to fly in a
straight line, so a mountain on the way shows as lateness only once the detour is flown;
``route_block`` and ``route_climb`` show it before, while speed can still buy the time.
"""

from __future__ import annotations

import numpy as np

from . import kernels
from .core import BatchedCore, CoreRows
from .threads import use_parallel

__all__ = [
    "FEATURES",
    "LOOKAHEAD",
    "NEIGHBOUR_FEATURES",
    "ROUTE",
    "estimated_arrival",
    "feature_slice",
    "observation_size",
    "observe",
]

FEATURES: tuple[tuple[str, int], ...] = (
    ("position", 3),
    ("heading", 2),
    ("climb", 1),
    ("speed", 1),
    ("goal_vector", 3),
    ("goal_distance", 1),
    ("time_to_window", 2),
    ("on_time_speed", 1),
    ("eta_error", 1),
    ("eta_error_fine", 1),
    ("clearance", 1),
    ("lookahead", 3),
    ("route_block", 1),
    ("route_climb", 1),
)
NEIGHBOUR_FEATURES = 8
LOOKAHEAD = np.array([5.0, 10.0, 20.0])
ROUTE = np.arange(1, 6) / 6.0  # fractions of the straight line to the slot probed
_OWN_SIZE = sum(n for _, n in FEATURES)
# the layout the compiled kernel writes (kernels.observe)
assert _OWN_SIZE == kernels._OWN and kernels._NEIGHBOUR == NEIGHBOUR_FEATURES
assert len(LOOKAHEAD) == dict(FEATURES)["lookahead"]
# the kernel probes both lines in equal steps (kernels.two_line_heights): the look-ahead
# distances are whole multiples of the first, the route fractions 1, 2, ... times the first
assert np.array_equal(LOOKAHEAD, LOOKAHEAD[0] * np.round(LOOKAHEAD / LOOKAHEAD[0]))
assert np.allclose(ROUTE, ROUTE[0] * np.arange(1, len(ROUTE) + 1), rtol=1e-15, atol=0)


def observation_size(n_neighbours: int) -> int:
    """Length of one UAV's observation vector."""
    return _OWN_SIZE + NEIGHBOUR_FEATURES * n_neighbours


def feature_slice(name: str) -> slice:
    """Where a named own-state feature lies in the observation vector."""
    start = 0
    for fname, size in FEATURES:
        if fname == name:
            return slice(start, start + size)
        start += size
    if name == "neighbours":
        return slice(_OWN_SIZE, None)
    raise KeyError(f"unknown observation feature {name!r}")


def estimated_arrival(core: BatchedCore | CoreRows) -> np.ndarray:
    """``(B, U)`` estimated arrival time: ``t + r / v`` while flying (or timed out), with
    ``r = max(|g - p| - arrival_radius, 0)``; the actual arrival time once arrived; NaN
    after a failure."""
    out = np.empty((core.n_envs, core.n_uavs))
    kernels.estimated_arrival(core.time, core.goal_dist, core.arrival_radius, core.speed,
                              core.status, core.arrival_time, out)
    return out


def observe(core: BatchedCore | CoreRows, eta: np.ndarray,
            observed: np.ndarray | None = None) -> np.ndarray:
    """``(B, U, 22 + 8 (K + N))`` float32 observations of every UAV (see the module table).

    :param core: the core, or some of its rows (:meth:`BatchedCore.rows`).
    :param eta: ``(B, U)`` estimated arrival times (:func:`estimated_arrival`).
    :param observed: ``(B, U)`` bool, the UAVs observed; the others get zeros, the idle
        observation (in :meth:`BatchedEnv.step`: the UAVs that had ended before the
        step); ``None``: every UAV.
    """
    b, u, k = core.n_envs, core.n_uavs, core.n_neighbours
    eta = np.ascontiguousarray(eta, dtype=np.float64)
    if eta.shape != (b, u):
        raise ValueError(f"eta must have shape {(b, u)}, got {eta.shape}")
    observed = (np.ones((b, u), dtype=bool) if observed is None
                else np.ascontiguousarray(observed, dtype=bool))
    out = np.empty((b, u, observation_size(k)), dtype=np.float32)
    kernel = kernels.observe_parallel if use_parallel(b, core.threads) else kernels.observe
    kernel(
        eta, core.pos, core.state_block, core.status, core.time, core.goals, core.windows,
        core.lower, core.upper, core.base_height, core.peaks, core.grids, core.limit_block,
        core.neighbours, core.neighbour_valid, LOOKAHEAD, ROUTE, observed, out,
    )
    return out
