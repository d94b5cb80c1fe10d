"""Rewards with named parts, computed for the whole batch.

Each UAV flying at the start of a step receives the sum of these parts (each ``(B, U)``,
weights from :class:`RewardWeights`; ``L = v_max * dt`` is one full step, ``tau =
time_scale * dt``, ``g = shaping_gamma``; a potential ``Phi`` is paid as
``g Phi(s') - Phi(s)``):

- ``progress``: potential ``Phi_d = -w d / L`` with ``d`` the straight distance to the
  slot (potential-based shaping, Ng, Harada & Russell 1999);
- ``step_cost``: ``-w (k mile + (1 - k) oil) / L`` for the distance flown this step
  (Eqs 10-11, ``oil = K mile``);
- ``clearance``: ``-w min(1, max(0, H_min - h) / H_min)`` for the height ``h`` above the
  terrain (Eq 6; 0 when ``H_min = 0``; capped at 1, the crash itself is ``crash``);
- ``separation``: ``-w min(1, max(0, d_safe - s) / d_safe)`` for the closest approach ``s``
  to any other UAV during the step (Eqs 7-9);
- ``crash``: ``-w`` once, on a terrain crash, a collision or leaving the box;
- ``arrival``: ``+w`` once, on arrival at the slot;
- ``window``: potential ``Phi_w = -w e(eta) / tau`` plus ``window_bonus`` once on an
  arrival inside the window. ``eta`` is the estimated arrival time (``t + r / v`` at the
  current speed while flying, ``r`` the distance still to fly; the actual arrival time
  once arrived) and ``e`` its timing error: with ``window_target="centre"`` (default)
  ``|eta - t_c|``, the distance to the window's centre ``t_c = (lo + hi) / 2``; with
  ``"window"`` (the version before 0.2) ``dist(eta, [lo, hi])``, 0 inside the window;
- ``sync`` (team): potential ``Psi = -w mean_{i<j} |o_i - o_j| / tau`` over the team's
  UAVs that have not failed, ``o_i = eta_i - t_c,i`` the offset of UAV ``i``'s estimated
  arrival from its own window's centre (with one common window, ``|eta_i - eta_j|``: the
  paper's Table 3 metric on the estimates; with staggered windows it asks for the
  stagger, not for equal times); every UAV still flying receives it.

A UAV that fails (crash, collision, box) in a step receives no ``window`` or ``sync`` part
in that step, and keeps its last ``eta`` in the team's ``Psi'``, so a crash never looks
like an improvement of anybody's timing.

Why arriving inside the window is learnable with this reward. Arriving on time is an
event at the end of a ~40-step flight; rewarded only then, its credit would have to
travel back through noisy returns. The timing terms are potentials of the current state,
so they are *dense*: every speed or heading change moves ``eta`` and is rewarded or
penalised in the same step. Paid as ``g Phi' - Phi`` with ``g`` the learner's discount
they are exactly policy-invariant shaping: the discounted sum over a flight is
``g^T Phi(s_T) - Phi(s_0)`` whatever the path, so they add the *final* timing error
``-w |t_arrival - t_c| / tau`` and nothing else to what the learner maximises (paid as
``Phi' - Phi`` under discounting, the progress term alone rewarded flying fast early by
about as much as the whole window potential was worth). Three choices make the window's
centre, not its edge, the optimum:

1. the error is the distance to the *centre*: flat inside the window (``"window"``), the
   potential gave no reason to stay away from the edges, and a policy whose flights
   scatter by a second lost the bonus half of the time;
2. its slope ``w / tau`` (0.5 per second by default) is well above the pull of
   discounting toward an early arrival (the arrival bonus ``A`` arriving ``1 s`` earlier
   is worth ``A (1 - g^dt) g^T`` more, ~0.065 for ``A = 10``, ``T = 43``): with an
   absolute error the optimum then lies *at* ``t_c``, not beside it;
3. the in-window bonus marks the success event itself.

The team term carries the other UAVs' timing to every UAV while it flies: a UAV that has
arrived keeps its actual arrival time in ``Psi``, so the ones still flying are pulled
toward it, which matters because under the PettingZoo API a terminated UAV receives no
more rewards. The observation carries the timing error at a fine scale too
(``eta_error_fine``, :mod:`.observations`), so the policy can see a one-second error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .core import BatchedCore, StepEvents
from .validation import check_non_negative_fields

__all__ = [
    "REWARD_PARTS",
    "WINDOW_ESTIMATES",
    "WINDOW_TARGETS",
    "RewardWeights",
    "compute_rewards",
    "sync_potential",
    "timing_error",
    "window_distance",
]

REWARD_PARTS = (
    "progress", "step_cost", "clearance", "separation", "crash", "arrival", "window", "sync"
)


WINDOW_TARGETS = ("centre", "window")
WINDOW_ESTIMATES = ("reachable", "speed")


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward parts (see the module docstring); all numbers must be finite
    and >= 0.

    :param progress: weight of the progress toward the slot.
    :param step_cost: weight of Eq 10's per-step fitness cost.
    :param clearance: weight of the terrain-clearance violation.
    :param separation: weight of the separation violation.
    :param crash: penalty for a crash, collision or leaving the box.
    :param arrival: bonus for arriving.
    :param window: weight of the window potential (per ``tau`` of timing error).
    :param window_bonus: bonus for arriving inside the window.
    :param sync: weight of the team synchrony potential.
    :param time_scale: ``tau`` in steps: timing errors are counted in units of this many
        steps.
    :param shaping_gamma: ``g`` in ``g Phi(s') - Phi(s)``, in ``(0, 1]``: set it to the
        learner's discount factor (the trainers do) for policy-invariant shaping; 1 pays
        plain differences.
    :param window_target: what the window potential measures the timing error from:
        ``"centre"`` (``t_c``) or ``"window"`` (``[lo, hi]``, 0 inside).
    :param window_estimate: which arrival time the window potential judges while a UAV
        flies: ``"reachable"`` the interval ``[t + r / v_max, t + r / v_min]`` of arrival
        times a straight flight at an admissible speed can still reach (independent of
        the speed flown now), ``"speed"`` ``eta = t + r / v`` at the current speed.
    """

    progress: float = 1.0
    step_cost: float = 0.1
    clearance: float = 1.0
    separation: float = 1.0
    crash: float = 10.0
    arrival: float = 10.0
    window: float = 5.0
    window_bonus: float = 5.0
    sync: float = 1.0
    time_scale: float = 10.0
    shaping_gamma: float = 0.99
    window_target: str = "centre"
    window_estimate: str = "reachable"

    def __post_init__(self) -> None:
        if self.window_estimate not in WINDOW_ESTIMATES:
            raise ValueError(
                f"reward weight window_estimate must be one of {WINDOW_ESTIMATES}, got"
                f" {self.window_estimate!r}"
            )
        if self.window_target not in WINDOW_TARGETS:
            raise ValueError(
                f"reward weight window_target must be one of {WINDOW_TARGETS}, got"
                f" {self.window_target!r}"
            )
        check_non_negative_fields(self, "reward weight",
                                  skip=("window_target", "window_estimate"))
        if self.time_scale <= 0:
            raise ValueError(f"reward weight time_scale must be > 0, got {self.time_scale}")
        if not 0 < self.shaping_gamma <= 1:
            raise ValueError(
                f"reward weight shaping_gamma must be in (0, 1], got {self.shaping_gamma}"
            )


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
