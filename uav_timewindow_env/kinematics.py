"""UAV kinematics: how an action in ``[-1, 1]^3`` moves a UAV for one step ``dt``.

State per UAV: position ``p``, heading ``psi`` (radians, from +x toward +y), flight-path
angle ``gamma`` (radians, positive climbs) and speed ``v``. The action
``a = (turn, climb, speed)`` maps to the next step so that the constraints hold *by
construction*:

- speed (Eq 5): ``v' = v_min + (a_speed + 1) / 2 * (v_max - v_min)``, so
  ``v_min <= v' <= v_max``;
- climb/dive (Eq 3): ``gamma' = a_climb * theta_max``, so ``|dz| / |a_i| = tan|gamma'| <=
  tan(theta_max)``;
- turn (Eqs 2 and 4): ``psi' = psi + a_turn * dpsi_max`` with
  ``dpsi_max = min(phi_max, v' cos(gamma') dt / r_min)``: the heading change between two
  consecutive steps is at most the maximum turning angle, and the horizontal arc of length
  ``v' cos(gamma') dt`` turns at a radius of at least ``r_min``.

Then ``p' = p + v' dt (cos gamma' cos psi', cos gamma' sin psi', sin gamma')``: each step is
a straight segment flown at the new heading, so the angle between consecutive horizontal
segments is exactly ``|psi' - psi|`` (the quantity Eq 2 bounds).

The paper's Eq 4 (``phi >= 2 arcsin(r_min / (r_d + r_min))``) is garbled (``r_d`` is never
defined); we use the arc-length reading above, which is the standard minimum-turn-radius
constraint for a discretised path.
"""

from __future__ import annotations

import math

import numpy as np

from . import kernels

__all__ = ["integrate", "speed_to_action", "turn_limit", "wrap_angle"]


def _flat(arrays: list[np.ndarray], tails: list[tuple[int, ...]]
          ) -> tuple[tuple[int, ...], list[np.ndarray]]:
    """The common batch shape of ``arrays`` (each with its trailing ``tails`` shape) and
    each broadcast to it and flattened, C-contiguous and writable, for a kernel."""
    shape = np.broadcast_shapes(*(a.shape[: a.ndim - len(t)] for a, t in
                                  zip(arrays, tails, strict=True)))
    n = math.prod(shape)
    return shape, [np.require(np.broadcast_to(a, (*shape, *t)).reshape(n, *t),
                              requirements=("C", "W"))
                   for a, t in zip(arrays, tails, strict=True)]


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap angles to ``[-pi, pi)`` (:func:`.kernels.wrap_angle`, any shape)."""
    a = np.asarray(a, dtype=np.float64)
    shape, (flat,) = _flat([a], [()])
    out = np.empty(flat.shape)
    kernels.wrap_angles(flat, out)
    return out.reshape(shape)


def turn_limit(
    speed: np.ndarray,
    gamma: np.ndarray,
    dt: np.ndarray | float,
    max_turn: np.ndarray | float,
    min_turn_radius: np.ndarray | float,
) -> np.ndarray:
    """Largest heading change (radians) allowed in one step at this speed and climb angle
    (:func:`.kernels.turn_limit`; arguments broadcast together)."""
    args = [np.asarray(v, dtype=np.float64)
            for v in (speed, gamma, dt, max_turn, min_turn_radius)]
    shape, flat = _flat(args, [()] * len(args))
    out = np.empty(flat[0].shape)
    kernels.turn_limits(*flat, out)
    return out.reshape(shape)


def speed_to_action(speed: np.ndarray, v_min, v_max) -> np.ndarray:
    """The speed command in ``[-1, 1]`` that flies at ``speed`` (clipped into the limits)."""
    span = np.maximum(np.asarray(v_max) - v_min, 1e-12)
    return np.clip(2.0 * (speed - v_min) / span - 1.0, -1.0, 1.0)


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
    """One kinematic step for any batch shape ``(...)`` (the compiled
    :func:`.kernels.integrate` the core steps with, per UAV).

    :param action: ``(..., 3)`` actions in ``[-1, 1]``: turn, climb, speed.
    :param psi: ``(...)`` current headings.
    :param dt, v_min, v_max, max_turn, max_climb, min_turn_radius: limits, scalars or arrays
        broadcastable to ``(...)``; angles in radians.
    :returns: ``(psi', gamma', v', displacement)`` with displacement ``(..., 3)``.
    """
    action = np.asarray(action, dtype=np.float64)
    psi = np.asarray(psi, dtype=np.float64)
    limits = [np.asarray(v, dtype=np.float64)
              for v in (dt, v_min, v_max, max_turn, max_climb, min_turn_radius)]
    if action.ndim < 1 or action.shape[-1] != 3:
        raise ValueError(f"action must have shape (..., 3), got {action.shape}")
    shape, (action, psi, *limits) = _flat([action, psi, *limits], [(3,), (), *[()] * 6])
    n = psi.shape[0]
    new_psi, new_gamma, new_speed = np.empty(n), np.empty(n), np.empty(n)
    disp = np.empty((n, 3))
    kernels.integrate_many(action, psi, *limits, new_psi, new_gamma, new_speed, disp)
    return (new_psi.reshape(shape), new_gamma.reshape(shape), new_speed.reshape(shape),
            disp.reshape(*shape, 3))
