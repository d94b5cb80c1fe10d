"""The numpy implementation of the world step, observations and rewards, kept as the
test oracle of the compiled kernels (``uav_timewindow_env.kernels``).

This is the code the package ran before the kernels (``core.py``, ``kinematics.py``,
``terrain.py``, ``observations.py``, ``rewards.py`` and ``batched.py`` at commit 0174c48),
moved here verbatim but for the names: :class:`OracleCore` is a :class:`BatchedCore`
(same state and scenario arrays, same reset) whose ``step`` and ``height`` are numpy, and
:class:`OracleEnv` a :class:`BatchedEnv` on it with numpy observations and rewards.
``tests/test_kernels_differential.py`` holds the package to it. Tests only.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from uav_timewindow_env.batched import BatchedEnv, StepOutput
from uav_timewindow_env.core import (
    ARRIVED,
    COLLIDED,
    CRASHED,
    FLYING,
    OUT_OF_BOUNDS,
    TIMEOUT,
    BatchedCore,
    StepEvents,
)
from uav_timewindow_env.kernels import NEAREST
from uav_timewindow_env.observations import LOOKAHEAD, NEIGHBOUR_FEATURES, ROUTE, observation_size
from uav_timewindow_env.rewards import RewardWeights
from uav_timewindow_env.scenario import Scenario

_OWN_SIZE = 22


# ---------------------------------------------------------------------- terrain.py


def terrain_height(
    x: np.ndarray,
    y: np.ndarray,
    base: np.ndarray | float,
    peaks: np.ndarray,
    grids: np.ndarray | None = None,
) -> np.ndarray:
    """Height of one or many terrains at points ``(x, y)`` (Eq 1, usual form).

    :param x: x coordinates, shape ``(..., M)`` broadcastable against the peaks' leading dims.
    :param y: y coordinates, same shape as ``x``.
    :param base: base height ``h0``, a float or shape ``(...)``.
    :param peaks: ``(..., P, 5)`` array of rows ``(x_j, y_j, h_j, sx_j, sy_j)``; the leading
        dims are the batch, matching ``x``'s leading dims.
    :returns: heights of shape ``x.shape``.
    """
    # in place: at large batches the temporaries' memory traffic dominates
    ex = x[..., None] - peaks[..., None, :, 0]
    ex /= peaks[..., None, :, 3]
    np.square(ex, out=ex)
    ey = y[..., None] - peaks[..., None, :, 1]
    ey /= peaks[..., None, :, 4]
    np.square(ey, out=ey)
    ex += ey
    np.negative(ex, out=ex)
    np.exp(ex, out=ex)
    ex *= peaks[..., None, :, 2]
    heights = np.asarray(base)[..., None] + ex.sum(axis=-1)
    if grids is not None:
        heights = heights + grid_height(x, y, grids)
    return heights


def grid_height(x: np.ndarray, y: np.ndarray, grids: np.ndarray) -> np.ndarray:
    """Bilinear interpolation of the elevation grid blocks ``grids`` ``(..., 1 + ny, C)``
    at ``(x, y)`` ``(..., M)`` (the leading dims matching), written for this oracle from
    the grid block's description (``uav_timewindow_env.kernels.grid_height``): 0 where a
    block holds no grid."""
    x, y = np.broadcast_arrays(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
    lead = x.shape[:-1]
    grids = np.broadcast_to(grids, (*lead, *grids.shape[-2:]))
    out = np.zeros(x.shape)
    for idx in np.ndindex(*lead):
        g = grids[idx]
        nx, ny = int(g[0, 4]), int(g[0, 5])
        if nx == 0:
            continue
        nodes = g[1:1 + ny, :nx]
        u = np.clip(np.nan_to_num((x[idx] - g[0, 0]) * g[0, 2], nan=0.0), 0, nx - 1)
        v = np.clip(np.nan_to_num((y[idx] - g[0, 1]) * g[0, 3], nan=0.0), 0, ny - 1)
        i = np.minimum(u.astype(int), nx - 2)
        j = np.minimum(v.astype(int), ny - 2)
        fx, fy = u - i, v - j
        low = nodes[j, i] * (1 - fx) + nodes[j, i + 1] * fx
        high = nodes[j + 1, i] * (1 - fx) + nodes[j + 1, i + 1] * fx
        out[idx] = low * (1 - fy) + high * fy
    return out


# ---------------------------------------------------------------------- kinematics.py


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap angles to ``[-pi, pi)``."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def turn_limit(
    speed: np.ndarray,
    gamma: np.ndarray,
    dt: np.ndarray | float,
    max_turn: np.ndarray | float,
    min_turn_radius: np.ndarray | float,
) -> np.ndarray:
    """Largest heading change (radians) allowed in one step at this speed and climb angle."""
    with np.errstate(divide="ignore", over="ignore"):
        by_radius = speed * np.cos(gamma) * dt / min_turn_radius
    return np.minimum(max_turn, by_radius)


def integrate(
    action: np.ndarray,
    psi: np.ndarray,
    dt,
    v_min,
    v_max,
    max_turn,
    max_climb,
    min_turn_radius,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One kinematic step for any batch shape ``(...)``.

    :param action: ``(..., 3)`` actions in ``[-1, 1]``: turn, climb, speed.
    :param psi: ``(...)`` current headings.
    :param dt, v_min, v_max, max_turn, max_climb, min_turn_radius: limits, scalars or arrays
        broadcastable to ``(...)``; angles in radians.
    :returns: ``(psi', gamma', v', displacement)`` with displacement ``(..., 3)``.
    """
    speed = v_min + 0.5 * (action[..., 2] + 1.0) * (v_max - v_min)
    gamma = action[..., 1] * max_climb
    step = speed * dt
    horiz = step * np.cos(gamma)
    dpsi = action[..., 0] * turn_limit(speed, gamma, dt, max_turn, min_turn_radius)
    new_psi = wrap_angle(psi + dpsi)
    disp = np.empty((*new_psi.shape, 3))
    disp[..., 0] = horiz * np.cos(new_psi)
    disp[..., 1] = horiz * np.sin(new_psi)
    disp[..., 2] = step * np.sin(gamma)
    return new_psi, gamma, speed, disp


# ---------------------------------------------------------------------- core.py


class OracleCore(BatchedCore):
    """:class:`BatchedCore` with the numpy step of commit 0174c48."""

    def __init__(self, scenarios: Sequence[Scenario]) -> None:
        u = scenarios[0].n_uavs
        self._pair_i, self._pair_j = np.triu_indices(u, k=1)
        # _pairs_of[k] lists the pair indices that contain UAV k (U - 1 of them)
        self._pairs_of = np.array(
            [[p for p in range(self._pair_i.size) if k in (self._pair_i[p], self._pair_j[p])]
             for k in range(u)], dtype=np.intp,
        ).reshape(u, max(u - 1, 0))
        super().__init__(scenarios)

    def _load(self, i: int, s: Scenario) -> None:
        super()._load(i, s)
        t = s.terrain
        self.start_clearance[i] = s.starts[:, 2] - terrain_height(
            s.starts[:, 0], s.starts[:, 1], t.base_height, t.peaks, t._kernel_grid[0]
        )

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Terrain height of each slot's terrain at points ``(B, ...)``."""
        shape = x.shape
        xf = x.reshape(self.n_envs, -1)
        yf = y.reshape(self.n_envs, -1)
        return terrain_height(xf, yf, self.base_height, self.peaks, self.grids).reshape(shape)

    def step(self, actions: np.ndarray) -> StepEvents:
        """Advance every slot by one ``dt``. Actions of UAVs not flying are ignored.

        :param actions: ``(B, U, 3)`` finite actions in ``[-1, 1]`` (the caller validates).
        """
        # Written for few numpy calls: at B = 1 their fixed cost dominates.
        active = self.status == FLYING
        prev = self.pos
        new_psi, new_gamma, new_speed, disp = integrate(
            actions, self.psi, self.dt, self.v_min, self.v_max, self.max_turn,
            self.max_climb, self.min_turn_radius,
        )
        # arrival: first intersection of p + s*disp (s in [0, 1]) with the slot sphere;
        # |disp| >= v_min * dt > 0, so the division is safe
        rel = prev - self.goals
        a = (disp * disp).sum(-1)
        half_b = (rel * disp).sum(-1)
        c = (rel * rel).sum(-1) - self.arrival_radius**2
        disc = half_b * half_b - a * c
        s_hit = (-half_b - np.sqrt(np.maximum(disc, 0.0))) / a
        s_hit = np.where(c <= 0, 0.0, s_hit)
        arrived = active & (disc >= 0) & (s_hit >= 0) & (s_hit <= 1)
        # fraction of the step flown: 0 for UAVs not flying, s_hit when arriving
        frac = np.where(arrived, s_hit, active.astype(np.float64))
        new_pos = prev + frac[..., None] * disp
        step_len = frac * new_speed * self.dt

        outside = ((new_pos < self.lower) | (new_pos > self.upper)).any(-1)
        ground = self.height(new_pos[..., 0], new_pos[..., 1])
        clearance = new_pos[..., 2] - ground
        min_sep = self._separation(prev, new_pos, active)
        going = active & ~arrived
        out_of_bounds = going & outside
        going &= ~outside
        crashed = going & (clearance <= 0)
        going &= ~crashed
        collided = going & (min_sep < self.collision_distance)

        self.pos = new_pos
        to_goal = self.goals - new_pos
        self.goal_dist = np.sqrt((to_goal * to_goal).sum(-1))
        self.psi = np.where(active, new_psi, self.psi)
        self.gamma = np.where(active, new_gamma, self.gamma)
        self.speed = np.where(active, new_speed, self.speed)
        self.path_length = self.path_length + step_len
        self.clearance = np.where(active, clearance, self.clearance)
        self.min_clearance = np.minimum(self.min_clearance, self.clearance)
        self.min_separation = np.minimum(self.min_separation, min_sep)
        self.arrival_time = np.where(
            arrived, self.time[:, None] + frac * self.dt, self.arrival_time
        )
        self.time = self.time + self.dt[:, 0]
        self.steps = self.steps + 1
        truncated = self.steps >= self.max_steps[:, 0]
        code = (
            arrived * ARRIVED + out_of_bounds * OUT_OF_BOUNDS + crashed * CRASHED
            + collided * COLLIDED
        )
        timeout = truncated[:, None] & going & ~collided
        self.status = (self.status + code + timeout * TIMEOUT).astype(np.int8)
        return StepEvents(
            active=active,
            prev_pos=prev,
            step_length=step_len,
            clearance=clearance,
            min_separation=min_sep,
            arrived=arrived,
            crashed=crashed,
            collided=collided,
            out_of_bounds=out_of_bounds,
            truncated=truncated,
        )

    def _separation(self, prev: np.ndarray, new: np.ndarray, active: np.ndarray) -> np.ndarray:
        """``(B, U)`` closest approach to any other UAV during the step (linear motions);
        ``inf`` for UAVs not flying or with no other UAV flying and not exempt."""
        if self.n_uavs < 2:
            return np.full(active.shape, np.inf)
        i, j = self._pair_i, self._pair_j  # each unordered pair once
        r0 = prev[:, i] - prev[:, j]  # (B, P, 3)
        d = new - prev
        dr = d[:, i] - d[:, j]
        dd = (dr * dr).sum(-1)
        s = np.clip(-(r0 * dr).sum(-1) / (dd + 1e-300), 0.0, 1.0)
        closest = r0 + s[..., None] * dr
        dist = np.sqrt((closest * closest).sum(-1))
        ok = active[:, i] & active[:, j]
        if self._any_waiver:
            off = new - self.goals
            near = (off * off).sum(-1) <= self.waiver_radius**2
            ok &= ~(near[:, i] & near[:, j])
        dist = np.where(ok, dist, np.inf)
        # per UAV, the closest of the pairs it belongs to
        return dist[:, self._pairs_of].min(-1)


# ---------------------------------------------------------------------- observations.py


def estimated_arrival(core: BatchedCore) -> np.ndarray:
    """``(B, U)`` estimated arrival time: ``t + r / v`` while flying (or timed out), with
    ``r = max(|g - p| - arrival_radius, 0)``; the actual arrival time once arrived; NaN
    after a failure."""
    eta = core.time[:, None] + core.distance_to_go() / core.speed
    status = core.status
    eta = np.where((status == FLYING) | (status == TIMEOUT), eta, np.nan)
    return np.where(status == ARRIVED, core.arrival_time, eta)


def observe(core: BatchedCore, eta: np.ndarray) -> np.ndarray:
    """``(B, U, 22 + 8K)`` float32 observations of every UAV (see the module table)."""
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
    along = pos[:, :, None, :] + ROUTE[:, None] * to_goal[:, :, None, :]  # (B, U, S, 3)
    under = core.height(along[..., 0], along[..., 1])
    out[..., 20] = (under - along[..., 2]).max(-1) * z_scale
    room = np.sqrt(to_goal[..., 0] ** 2 + to_goal[..., 1] ** 2) * np.tan(core.max_climb)
    need = (under - pos[..., 2:3]) / np.maximum(ROUTE * room[..., None], 1e-9)
    out[..., 21] = need.max(-1)
    if k:
        b_idx = np.arange(b)[:, None, None]
        nb, nb_valid = nearest_table(core)  # (B, U, K)
        vel = core.speed[..., None] * direction
        nbr = np.empty((b, u, k, NEIGHBOUR_FEATURES))
        nbr[..., 0:3] = (pos[b_idx, nb] - pos[:, :, None, :]) / extent[:, :, None, :]
        nbr[..., 3:6] = (vel[b_idx, nb] - vel[:, :, None, :]) / (
            2.0 * core.v_max[..., None, None]
        )
        nbr[..., 6] = eta_err[b_idx, nb]
        flag = _STATUS_FLAG[core.status[b_idx, nb]] * nb_valid
        nbr[..., 7] = flag
        nbr *= (flag > 0)[..., None]
        out[..., _OWN_SIZE:] = nbr.reshape(b, u, k * NEIGHBOUR_FEATURES)
    np.clip(out, -1.0, 1.0, out=out)
    return out.astype(np.float32)


def nearest_table(core: BatchedCore) -> tuple[np.ndarray, np.ndarray]:
    """The core's neighbour table with its ``NEAREST`` entries filled (nearest-neighbour
    sensing, written for this oracle with an argsort, not the kernel's selection): each
    UAV's entries, in order, get the other UAVs in the air sorted by squared distance
    (ties by index); an entry left over points at the UAV itself, marked not valid."""
    nb = core.neighbours.copy()
    valid = core.neighbour_valid.copy()
    near = nb == NEAREST
    m = int(near[0, 0].sum()) if nb.size else 0
    if m == 0:
        return nb, valid
    _b, u = core.n_envs, core.n_uavs
    diff = core.pos[:, None, :, :] - core.pos[:, :, None, :]  # [b, i, j] = p_j - p_i
    d = (diff * diff).sum(-1)
    air = (core.status == FLYING) | (core.status == TIMEOUT)
    d = np.where(air[:, None, :] & ~np.eye(u, dtype=bool)[None], d, np.inf)
    order = np.argsort(d, axis=2, kind="stable")[..., :m]
    found = np.isfinite(np.take_along_axis(d, order, axis=2))
    nb[near] = np.where(found, order, np.arange(u)[None, :, None]).reshape(-1)
    valid[near] = found.reshape(-1)
    return nb, valid


# observation flag of a neighbour by status code: flying 1, arrived 0.5, failed 0,
# timed out (still in the air at the last step) 1
_STATUS_FLAG = np.array([1.0, 0.5, 0.0, 0.0, 0.0, 1.0])


# ---------------------------------------------------------------------- rewards.py


def window_distance(t: np.ndarray, windows: np.ndarray) -> np.ndarray:
    """Distance of times ``t`` from windows ``[lo, hi]`` (0 inside): ``(..., 2)`` windows."""
    return np.maximum(windows[..., 0] - t, 0.0) + np.maximum(t - windows[..., 1], 0.0)


def timing_error(early: np.ndarray, late: np.ndarray, windows: np.ndarray, target: str
                 ) -> np.ndarray:
    """The window potential's error of the arrival times ``[early, late]`` (one time when
    ``early == late``): their distance from the window centre ``t_c`` for ``"centre"``,
    from the window ``[lo, hi]`` for ``"window"`` (0 where they meet it)."""
    if target == "centre":
        lo = hi = 0.5 * (windows[..., 0] + windows[..., 1])
    else:
        lo, hi = windows[..., 0], windows[..., 1]
    return np.maximum(early - hi, 0.0) + np.maximum(lo - late, 0.0)


def sync_potential(eta: np.ndarray, members: np.ndarray) -> np.ndarray:
    """``(B,)`` mean over pairs of members of ``|eta_i - eta_j|`` (0 with < 2 members).

    ``eta`` of non-members may be anything, NaN included.
    """
    e = np.where(members, eta, 0.0)
    pair = members[:, :, None] & members[:, None, :]
    diff = np.abs(e[:, :, None] - e[:, None, :]) * pair
    n = members.sum(axis=1)
    n_pairs = n * (n - 1)  # ordered pairs: each unordered pair is counted twice in diff
    return diff.sum(axis=(1, 2)) / np.maximum(n_pairs, 1)


def compute_rewards(
    core: BatchedCore,
    events: StepEvents,
    weights: RewardWeights,
    dist_prev: np.ndarray,
    dist_new: np.ndarray,
    eta_prev: np.ndarray,
    eta_new: np.ndarray,
    failed_before: np.ndarray,
) -> dict[str, np.ndarray]:
    """The named reward parts, each ``(B, U)``, zero for UAVs that did not fly this step.

    :param dist_prev, dist_new: distance to the slot before and after the step.
    :param eta_prev, eta_new: estimated arrival times before and after.
    :param failed_before: ``(B, U)`` UAVs that had failed before this step.
    """
    # Written for few numpy calls: at B = 1 their fixed cost dominates.
    active = events.active
    g = weights.shaping_gamma
    inv_step = 1.0 / (core.v_max * core.dt)
    inv_tau = 1.0 / (weights.time_scale * core.dt)
    lim_h = core.min_height
    lim_s = core.safe_distance
    clear_v = np.maximum(lim_h - events.clearance, 0.0) / np.maximum(lim_h, 1e-12)
    sep_v = np.maximum(lim_s - events.min_separation, 0.0) / np.maximum(lim_s, 1e-12)
    clear_v = np.minimum(clear_v, 1.0)
    sep_v = np.minimum(sep_v, 1.0)
    failed_now = events.failed
    timed = active & ~failed_now  # UAVs paid the timing potentials this step
    eta_kept = np.where(failed_now, eta_prev, eta_new)
    if weights.window_estimate == "speed":
        early_prev = late_prev = eta_prev
        early_new = late_new = eta_kept
    else:
        radius = core.arrival_radius
        t_new = core.time[:, None]
        left_prev = np.maximum(dist_prev - radius, 0.0)
        left_new = np.maximum(dist_new - radius, 0.0)
        early_prev = t_new - core.dt + left_prev / core.v_max
        late_prev = t_new - core.dt + left_prev / core.v_min
        # an arrived UAV's interval is its arrival time (NaN elsewhere: where() drops it)
        early_new = np.where(events.arrived, eta_new, t_new + left_new / core.v_max)
        late_new = np.where(events.arrived, eta_new, t_new + left_new / core.v_min)
    target = weights.window_target
    err_prev = timing_error(early_prev, late_prev, core.windows, target)
    err_new = timing_error(early_new, late_new, core.windows, target)
    members = ~failed_before
    # offsets from each UAV's own window centre: with one common window these are the
    # arrival times themselves up to a constant; with staggered windows, the stagger
    centre = 0.5 * (core.windows[..., 0] + core.windows[..., 1])
    psi_delta = (g * sync_potential(eta_kept - centre, members)
                 - sync_potential(eta_prev - centre, members))
    in_window = events.arrived & (window_distance(eta_kept, core.windows) == 0)
    window = weights.window * (err_prev - g * err_new) * inv_tau + (
        weights.window_bonus * in_window
    )
    return {
        # frozen UAVs do not move: their distance stays and they are not active
        "progress": weights.progress * (dist_prev - g * dist_new) * inv_step * active,
        "step_cost": -weights.step_cost * core.fitness_rate * events.step_length * inv_step,
        "clearance": -weights.clearance * clear_v * active,
        # min_separation is inf for UAVs that did not fly: the violation is 0
        "separation": -weights.separation * sep_v,
        "crash": -weights.crash * failed_now,
        "arrival": weights.arrival * events.arrived,
        "window": np.where(timed, window, 0.0),
        "sync": -(weights.sync * psi_delta)[:, None] * inv_tau * timed,
    }


# ---------------------------------------------------------------------- batched.py


class OracleEnv(BatchedEnv):
    """:class:`BatchedEnv` on :class:`OracleCore` with the numpy observations and rewards
    (``actions`` must already be checked, as before)."""

    def __init__(self, scenarios: Sequence[Scenario], reward: RewardWeights | None = None):
        self.core = OracleCore(scenarios)
        self.reward_weights = RewardWeights() if reward is None else reward
        self.obs_size = observation_size(self.core.n_neighbours)
        self._refresh()

    def _refresh(self) -> None:
        # derived from the state the core is in now; recomputed after every reset and step
        self.eta = estimated_arrival(self.core)

    def observe(self) -> np.ndarray:
        """``(B, U, O)`` observations of the current state."""
        return observe(self.core, self.eta)

    def step(self, actions: np.ndarray) -> StepOutput:
        """Step every slot; ``actions`` ``(B, U, 3)`` must already be checked."""
        core = self.core
        failed_before = (core.status >= CRASHED) & (core.status <= OUT_OF_BOUNDS)
        dist_prev, eta_prev = core.goal_dist, self.eta
        events = core.step(actions)
        self._refresh()
        parts = compute_rewards(
            core, events, self.reward_weights, dist_prev, core.goal_dist, eta_prev, self.eta,
            failed_before,
        )
        reward = sum(parts.values())
        truncated = events.active & ~events.terminated & events.truncated[:, None]
        obs = self.observe()
        obs[~events.active] = 0.0  # the idle observation of the UAVs ended before the step
        return StepOutput(
            obs=obs,
            reward=reward,
            parts=parts,
            terminated=events.terminated,
            truncated=truncated,
            events=events,
        )
