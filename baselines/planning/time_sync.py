"""The paper's time adjustment (Section 3.2, Eqs 18-20) on the communication graph.

**Flight time.** Each UAV ``i`` flies its path at one constant speed ``v_i``; its flight
time is ``t_i = A_i / v_i`` with ``A_i = max(mile_i - R, 0)`` (:func:`flight_lengths`) the
length flown until the arrival sphere of radius ``R = arrival_radius`` around its slot,
where the env records the arrival. One definition for every number that says when a UAV
arrives: the planner's flight times (Eqs 18-20 and Table 3), the on-time speed
(:meth:`~baselines.planning.problem.PathProblem.on_time_speed`, ``A_i / t_c``) and the cost's window
term (``[A_i / v_max, A_i / v_min]``) all use ``A_i``, and the env's arrival time of a UAV
that flies the path exactly is ``A_i / v_i`` whenever the path's last segment is at least
``R`` long and no earlier point of it comes within ``R`` of the slot (the sphere is then
entered on the last segment, ``R`` before its end). The paper's Eq 20 divides the whole
``mile`` by the speed: it has no arrival sphere.

**One adjustment round** (:func:`adjust_speeds`), for every UAV at once (a synchronous,
Jacobi-style update from the previous round's times):

- Eq 18: ``b_i = t_i / t_j`` if ``t_i < t_j`` else ``1``, with ``j`` the neighbour of ``i``
  on the graph (``A[i, j] != 0``). With several neighbours we take the slowest one
  (largest ``t_j``): applying Eq 18 neighbour by neighbour gives the same result, since
  after matching one neighbour the UAV only slows further for a slower one;
- Eq 19: ``v_i' = b_i v_i``, then clipped to ``[v_min, v_max]`` (Eq 5);
- Eq 20: ``t_i' = A_i / v_i'``.

A UAV that is early slows down to arrive with its slowest neighbour; repeated on a
connected balanced graph, all times move toward the latest one, unless a speed limit
stops them (which is where a residual flight-time error comes from). The paper prints Eq
18's second case as ``t(i) > t(j)``; equal times give ``b = 1`` either way.

**One generation's interaction** (Section 3.3, Steps 5-6; :func:`generation_speeds`). The
paper leaves two things open, here two options:

- ``speed_start``, the speeds the interaction starts from (Step 5 "according to the mile
  and the velocity of the UAV" names no velocity): ``"carry"`` the speeds the last
  generation's interaction ended with (the first generation: ``v_mid``), ``"v_mid"``
  ``(v_min + v_max) / 2`` every generation, ``"on_time"`` every UAV's on-time speed for
  its current path (the speed that reaches its sphere at its window's centre, clipped);
- ``sync_rounds``, how often Eqs 18-20 run (Step 6 "according to Equations (18)-(20),
  update the flight time of each UAV" says neither once nor until the times agree):
  ``"once"`` one round, ``"fixed_point"`` rounds until a round changes no speed (to a
  relative 1e-12; at most ``2U`` rounds: a change crosses a ring of ``U`` UAVs in
  ``U - 1``).

The planner's two older names are presets of the two (:data:`SYNC_PRESETS`):
``sync="paper"`` is ``("carry", "once")`` and ``sync="consensus"`` is
``("on_time", "fixed_point")``.
"""

from __future__ import annotations

import numpy as np

from uav_timewindow_env.kernels import sync_potentials

__all__ = [
    "SPEED_STARTS",
    "SYNC_PRESETS",
    "SYNC_ROUNDS",
    "adjust_speeds",
    "flight_lengths",
    "flight_time_error",
    "flight_time_spread",
    "generation_speeds",
    "resolve_sync",
]

SPEED_STARTS = ("carry", "v_mid", "on_time")
SYNC_ROUNDS = ("once", "fixed_point")
#: The planner's ``sync`` names as ``(speed_start, sync_rounds)``.
SYNC_PRESETS = {"paper": ("carry", "once"), "consensus": ("on_time", "fixed_point")}


def resolve_sync(sync: str, speed_start: str | None = None,
                 sync_rounds: str | None = None) -> tuple[str, str]:
    """``(speed_start, sync_rounds)``: the preset ``sync``, each part overridden where given.

    :raises ValueError: an unknown preset or option, naming it.
    """
    if sync not in SYNC_PRESETS:
        raise ValueError(f"unknown sync {sync!r}; choose one of {tuple(SYNC_PRESETS)}")
    start, rounds = SYNC_PRESETS[sync]
    if speed_start is not None:
        if speed_start not in SPEED_STARTS:
            raise ValueError(f"unknown speed_start {speed_start!r}; choose one of {SPEED_STARTS}")
        start = speed_start
    if sync_rounds is not None:
        if sync_rounds not in SYNC_ROUNDS:
            raise ValueError(f"unknown sync_rounds {sync_rounds!r}; choose one of {SYNC_ROUNDS}")
        rounds = sync_rounds
    return start, rounds


def flight_lengths(miles: np.ndarray, arrival_radius: float) -> np.ndarray:
    """``max(mile - R, 0)``: the length flown until the arrival sphere (module docstring)."""
    return np.maximum(np.asarray(miles, dtype=np.float64) - arrival_radius, 0.0)


def adjust_speeds(
    lengths: np.ndarray,
    speeds: np.ndarray,
    adjacency: np.ndarray,
    v_min: float,
    v_max: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One round of Eqs 18-20.

    :param lengths: ``(U,)`` lengths flown until arrival (:func:`flight_lengths`).
    :param speeds: ``(U,)`` current speeds.
    :param adjacency: ``(U, U)`` graph, ``A[i, j] != 0`` when ``j`` is a neighbour of ``i``.
    :returns: ``(new_speeds, new_times, b)``, each ``(U,)``.
    """
    lengths = np.asarray(lengths, dtype=np.float64)
    speeds = np.asarray(speeds, dtype=np.float64)
    times = lengths / speeds
    neighbour_times = np.where(np.asarray(adjacency) != 0, times[None, :], -np.inf)
    slowest = neighbour_times.max(axis=1)  # -inf for a UAV with no neighbour
    b = np.where(times < slowest, times / np.where(np.isfinite(slowest), slowest, 1.0), 1.0)
    new_speeds = np.clip(b * speeds, v_min, v_max)
    return new_speeds, lengths / new_speeds, b


def generation_speeds(
    lengths: np.ndarray,
    carried: np.ndarray,
    on_time: np.ndarray,
    adjacency: np.ndarray,
    v_min: float,
    v_max: float,
    *,
    speed_start: str,
    sync_rounds: str,
) -> tuple[np.ndarray, np.ndarray]:
    """One generation's interaction (module docstring): ``(speeds, times)``, each ``(U,)``.

    :param lengths: ``(U,)`` lengths flown until arrival of the current best paths.
    :param carried: ``(U,)`` the speeds the last generation ended with.
    :param on_time: ``(U,)`` the on-time speeds of the current best paths.
    :param speed_start: ``"carry"``, ``"v_mid"`` or ``"on_time"``.
    :param sync_rounds: ``"once"`` or ``"fixed_point"``.
    """
    lengths = np.asarray(lengths, dtype=np.float64)
    if speed_start == "carry":
        speeds = np.asarray(carried, dtype=np.float64)
    elif speed_start == "v_mid":
        speeds = np.full(lengths.shape, 0.5 * (v_min + v_max))
    elif speed_start == "on_time":
        speeds = np.asarray(on_time, dtype=np.float64)
    else:
        raise ValueError(f"unknown speed_start {speed_start!r}; choose one of {SPEED_STARTS}")
    if sync_rounds not in SYNC_ROUNDS:
        raise ValueError(f"unknown sync_rounds {sync_rounds!r}; choose one of {SYNC_ROUNDS}")
    for _ in range(1 if sync_rounds == "once" else 2 * lengths.size):
        new, times, _ = adjust_speeds(lengths, speeds, adjacency, v_min, v_max)
        done = np.allclose(new, speeds, rtol=1e-12, atol=0.0)
        speeds = new
        if done:
            break
    return speeds, times


def flight_time_error(times: np.ndarray) -> float:
    """The paper's Table 3 metric: mean over UAV pairs ``i < j`` of ``|t_i - t_j|``
    (0 with fewer than two). Computed by the env's
    :func:`~uav_timewindow_env.kernels.sync_potentials`, the kernel of the reward's team
    term, which is the same mean: one copy of the formula."""
    t = np.ascontiguousarray(times, dtype=np.float64).reshape(1, -1)
    out = np.empty(1)
    sync_potentials(t, np.ones(t.shape, dtype=np.bool_), out)
    return float(out[0])


def flight_time_spread(times: np.ndarray) -> float:
    """``max - min`` of the flight times."""
    t = np.asarray(times, dtype=np.float64)
    return float(t.max() - t.min()) if t.size else 0.0
