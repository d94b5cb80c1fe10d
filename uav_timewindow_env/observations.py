"""Per-UAV observations, computed for the whole batch from the core's state.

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
20+    neighbours         for each neighbour ``j`` on the communication graph (``K`` slots,
                          the largest out-degree; unused slots are zero), 8 entries:
                          ``(p_j - p) / E`` (3), ``(vel_j - vel) / (2 v_max)`` (3),
                          ``(eta_j - t_c) / H`` (its actual arrival time once arrived) and
                          a status flag: 1 flying, 0.5 arrived, 0 failed or unused
=====  =================  ==================================================================

The observation dimension is ``20 + 8 K`` (28 for the default ring).
"""

from __future__ import annotations

import numpy as np

from .core import ARRIVED, FLYING, TIMEOUT, BatchedCore

__all__ = [
    "FEATURES",
    "LOOKAHEAD",
    "NEIGHBOUR_FEATURES",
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
)
NEIGHBOUR_FEATURES = 8
LOOKAHEAD = np.array([5.0, 10.0, 20.0])
_OWN_SIZE = sum(n for _, n in FEATURES)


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


def estimated_arrival(core: BatchedCore) -> np.ndarray:
    """``(B, U)`` estimated arrival time: ``t + r / v`` while flying (or timed out), with
    ``r = max(|g - p| - arrival_radius, 0)``; the actual arrival time once arrived; NaN
    after a failure."""
    eta = core.time[:, None] + core.distance_to_go() / core.speed
    status = core.status
    eta = np.where((status == FLYING) | (status == TIMEOUT), eta, np.nan)
    return np.where(status == ARRIVED, core.arrival_time, eta)


def observe(core: BatchedCore, eta: np.ndarray) -> np.ndarray:
    """``(B, U, 20 + 8K)`` float32 observations of every UAV (see the module table)."""
    # Written for few numpy calls: at B = 1 their fixed cost dominates.
    b, u, k = core.n_envs, core.n_uavs, core.n_neighbours
    out = np.empty((b, u, observation_size(k)))
    extent = core.upper - core.lower  # (B, 1, 3)
    pos = core.pos
    to_goal = core.goals - pos
    dist = core.goal_dist
    horizon = core.max_steps * core.dt  # (B, 1)
    t = core.time[:, None]
    lo, hi = core.windows[..., 0], core.windows[..., 1]
    t_c = 0.5 * (lo + hi)
    v_span = np.maximum(core.v_max - core.v_min, 1e-12)
    direction = np.empty((b, u, 3))
    cos_g = np.cos(core.gamma)
    cos_p = np.cos(core.psi)
    sin_p = np.sin(core.psi)
    direction[..., 0] = cos_g * cos_p
    direction[..., 1] = cos_g * sin_p
    direction[..., 2] = np.sin(core.gamma)
    left = t_c - t
    to_go = np.maximum(dist - core.arrival_radius, 0.0)
    on_time = np.where(left > 0, to_go / np.where(left > 0, left, 1.0), np.inf)
    z_scale = 5.0 / extent[..., 2]  # (B, 1)
    probes = pos[:, :, None, :] + LOOKAHEAD[:, None] * direction[:, :, None, :]
    ground = core.height(probes[..., 0], probes[..., 1])
    eta_off = np.where(np.isnan(eta), 0.0, eta - t_c)
    eta_err = eta_off / horizon
    out[..., 0:3] = 2.0 * (pos - core.lower) / extent - 1.0
    out[..., 3] = cos_p
    out[..., 4] = sin_p
    out[..., 5] = core.gamma / core.max_climb
    out[..., 6] = 2.0 * (core.speed - core.v_min) / v_span - 1.0
    out[..., 7:10] = to_goal / extent
    out[..., 10] = dist / np.sqrt((extent * extent).sum(-1))
    out[..., 11] = (lo - t) / horizon
    out[..., 12] = (hi - t) / horizon
    out[..., 13] = 2.0 * (on_time - core.v_min) / v_span - 1.0
    out[..., 14] = eta_err
    out[..., 15] = eta_off / (hi - lo + 2.0 * core.dt)
    out[..., 16] = core.clearance * z_scale
    out[..., 17:20] = (probes[..., 2] - ground) * z_scale[..., None]
    if k:
        b_idx = np.arange(b)[:, None, None]
        nb = core.neighbours  # (B, U, K)
        vel = core.speed[..., None] * direction
        nbr = np.empty((b, u, k, NEIGHBOUR_FEATURES))
        nbr[..., 0:3] = (pos[b_idx, nb] - pos[:, :, None, :]) / extent[:, :, None, :]
        nbr[..., 3:6] = (vel[b_idx, nb] - vel[:, :, None, :]) / (
            2.0 * core.v_max[..., None, None]
        )
        nbr[..., 6] = eta_err[b_idx, nb]
        flag = _STATUS_FLAG[core.status[b_idx, nb]] * core.neighbour_valid
        nbr[..., 7] = flag
        nbr *= (flag > 0)[..., None]
        out[..., _OWN_SIZE:] = nbr.reshape(b, u, k * NEIGHBOUR_FEATURES)
    np.clip(out, -1.0, 1.0, out=out)
    return out.astype(np.float32)


# observation flag of a neighbour by status code: flying 1, arrived 0.5, failed 0,
# timed out (still in the air at the last step) 1
_STATUS_FLAG = np.array([1.0, 0.5, 0.0, 0.0, 0.0, 1.0])
