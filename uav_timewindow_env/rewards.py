"""Rewards with named parts, computed for the whole batch (by the compiled
:func:`.kernels.reward_parts`).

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
- ``separation``: ``-w min(1, max(0, D - s) / D)`` for the closest approach ``s`` to any
  other UAV during the step, ``D = (1 + m) d_safe`` with ``m = separation_margin`` (Eqs
  7-9 with ``m = 0``; a margin ``m > 0`` starts the penalty before the constraint breaks,
  so that a policy keeps a buffer: without one, a near miss of a few percent costs a few
  percent of ``w`` per step, less than a policy gains by cutting the corner);
- ``crash``: ``-w`` once, on a terrain crash, a collision or leaving the box;
- ``arrival``: ``+w`` once, on arrival at the slot;
- ``window``: potential ``Phi_w = -w e / tau`` plus ``window_bonus`` once on an arrival
  inside the window. ``e`` is the distance between the arrival times the UAV can still
  reach and its target: with ``window_estimate="reachable"`` (default) the reachable
  times are ``[t + r / v_max, t + r / v_min]`` (``r`` the distance still to fly: every
  admissible constant speed on a straight line), with ``"speed"`` the single estimate
  ``eta = t + r / v`` at the current speed; once arrived, both are the actual arrival
  time. The target is the window's centre ``t_c = (lo + hi) / 2`` with
  ``window_target="centre"`` (default), the window ``[lo, hi]`` itself with ``"window"``
  (0 inside it). So at arrival ``e = |t_arrival - t_c|``, and while a straight flight at
  an admissible speed can still arrive at ``t_c``, ``e = 0`` (the reachable estimate does
  not move with the speed flown now, so speed changes pay nothing until the target falls
  out of reach). The version before 0.2 was ``"speed"`` with ``"window"``, weight 1;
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

import functools
from dataclasses import dataclass

import numpy as np

from . import kernels
from .layouts import REWARD_PARTS, WEIGHTS
from .validation import check_non_negative_fields

__all__ = [
    "REWARD_PARTS",
    "WINDOW_ESTIMATES",
    "WINDOW_TARGETS",
    "RewardWeights",
    "sync_potential",
    "timing_error",
    "window_distance",
]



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
    :param separation_margin: ``m``: the separation penalty starts at a closest approach
        of ``(1 + m) d_safe`` (0: at ``d_safe``, Eqs 7-9); what counts as a violation
        (``metrics``, the episode records) stays ``d_safe``.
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
    separation_margin: float = 0.0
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
    """Distance of times ``t`` from windows ``[lo, hi]`` (0 inside): ``(..., 2)`` windows
    (:func:`timing_error` of the single time ``t`` from the window)."""
    return timing_error(t, t, windows, "window")


def timing_error(early: np.ndarray, late: np.ndarray, windows: np.ndarray, target: str
                 ) -> np.ndarray:
    """The window potential's error of the arrival times ``[early, late]`` (one time when
    ``early == late``): their distance from the window centre ``t_c`` for ``"centre"``,
    from the window ``[lo, hi]`` for ``"window"`` (0 where they meet it)."""
    if target not in WINDOW_TARGETS:
        raise ValueError(f"target must be one of {WINDOW_TARGETS}, got {target!r}")
    early, late, windows = (np.asarray(a, dtype=np.float64) for a in (early, late, windows))
    shape = np.broadcast_shapes(early.shape, late.shape, windows.shape[:-1])
    flat = [np.require(np.broadcast_to(a, shape).reshape(-1), requirements=("C", "W"))
            for a in (early, late, windows[..., 0], windows[..., 1])]
    out = np.empty(flat[0].shape)
    kernels.timing_errors(*flat, target == "centre", out)
    return out.reshape(shape)


def sync_potential(eta: np.ndarray, members: np.ndarray) -> np.ndarray:
    """``(B,)`` mean over pairs of members of ``|eta_i - eta_j|`` (0 with < 2 members).

    ``eta`` of non-members may be anything, NaN included.
    """
    eta = np.ascontiguousarray(eta, dtype=np.float64)
    members = np.ascontiguousarray(members, dtype=bool)
    if eta.ndim != 2 or members.shape != eta.shape:
        raise ValueError(f"eta and members must have the same shape (B, U), got {eta.shape}"
                         f" and {members.shape}")
    out = np.empty(eta.shape[0])
    kernels.sync_potentials(eta, members, out)
    return out


@functools.lru_cache(maxsize=64)
def _weight_vector(weights: RewardWeights) -> np.ndarray:
    """The numbers of ``weights`` as :func:`.kernels.reward_parts` reads them: the rows of
    :data:`.layouts.WEIGHTS`, each the field of that name."""
    return np.array([getattr(weights, name) for name in WEIGHTS], dtype=np.float64)
