"""Why a held-out episode failed: each cause of a missed on-time success, named and located.

An episode misses on-time success (:func:`uav_timewindow_env.metrics.on_time_success`)
for one or more of these causes, listed most severe first; :func:`classify_episode`
returns every cause present, and :func:`primary_cause` the first of them:

============== ======================================================================
cause           what happened (a UAV's final status, or what its flight shows)
============== ======================================================================
``crash``       a UAV flew into the terrain (status ``crashed``)
``collision``   a UAV collided with another (status ``collided``)
``out_of_bounds`` a UAV left the flight box
``timeout``     a UAV was still flying at ``max_steps``
``separation``  two flying UAVs came closer than the safe distance (the env's
                ``min_separation``); located at the step of the pair's closest approach
``late_detour`` a UAV arrived after its window and flew more than :data:`DETOUR_RATIO`
                times the straight distance from its start to its slot
``late``        a UAV arrived after its window, without such a detour (it flew slowly)
``early``       a UAV arrived before its window
============== ======================================================================

Each cause is a dict with ``cause`` and its particulars: ``uav`` (index), ``step`` and
``position`` where it ended (failures); ``pair``, ``distance``, ``step``, ``position`` (the
midpoint of the pair then) and ``goal_distance`` (that midpoint's distance from the common
goal) for a separation violation; ``uav``, ``by`` (seconds outside the window) and
``detour`` (flown length over straight distance) for timing.

The classifier reads an episode record of
:func:`agents.acting.episodes.fly_episode` flown with ``trajectory=True`` (the positions
after reset and after every step) and the episode's scenario. The separation test is the
env's own per-UAV ``min_separation``; the trajectory only says where: the pair is the
violating UAV and the UAV it came closest to, over the step positions.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

__all__ = ["CAUSES", "DETOUR_RATIO", "classify_episode", "count_causes", "primary_cause"]

CAUSES = ("crash", "collision", "out_of_bounds", "timeout", "separation", "late_detour",
          "late", "early")
DETOUR_RATIO = 1.15
"""A late UAV whose flown length exceeds this multiple of its straight start-to-slot
distance is late *after a detour* (the planners and the policy fly close to 1.0-1.05 on
the ``paper`` preset when they do not detour)."""

_FAILED = {"crashed": "crash", "collided": "collision", "out_of_bounds": "out_of_bounds",
           "timeout": "timeout"}


def _flown_length(track: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(track, axis=0), axis=1).sum())


def _end_step(track: np.ndarray) -> int:
    """The step after which the UAV's position no longer changes (its last flown step)."""
    moved = np.flatnonzero(np.any(np.diff(track, axis=0) != 0.0, axis=1))
    return int(moved[-1]) + 1 if moved.size else 0


def _closest_partner(traj: np.ndarray, u: int, upto: Sequence[int]) -> tuple[int, int, float]:
    """``(partner, step, distance)`` of UAV ``u``'s closest approach to another UAV over
    the step positions at which both were still flying (``upto[k]``: UAV ``k``'s end)."""
    best = (-1, -1, np.inf)
    for v in range(traj.shape[1]):
        if v == u:
            continue
        last = min(upto[u], upto[v])
        if last < 1:
            continue
        d = np.linalg.norm(traj[1:last + 1, u] - traj[1:last + 1, v], axis=1)
        k = int(np.argmin(d))
        if d[k] < best[2]:
            best = (v, k + 1, float(d[k]))
    return best


def classify_episode(record: dict[str, Any], scenario) -> list[dict[str, Any]]:
    """Every cause of ``record``'s failure (module docstring), most severe first; an empty
    list for an on-time success.

    :param record: a :func:`~agents.acting.episodes.fly_episode` record with
        ``trajectory`` (``(T + 1, U, 3)`` positions).
    :param scenario: the episode's :class:`~uav_timewindow_env.Scenario`.
    :raises ValueError: the record has no trajectory, or its shapes do not match the
        scenario.
    """
    if "trajectory" not in record:
        raise ValueError("record has no trajectory: fly it with fly_episode(...,"
                         " trajectory=True)")
    traj = np.asarray(record["trajectory"], dtype=np.float64)
    n = len(record["statuses"])
    if traj.ndim != 3 or traj.shape[1:] != (n, 3) or scenario.starts.shape[0] != n:
        raise ValueError(f"trajectory of shape {traj.shape} does not match {n} UAVs and"
                         f" the scenario's {scenario.starts.shape[0]}")
    ends = [_end_step(traj[:, u]) for u in range(n)]
    causes: list[dict[str, Any]] = []
    for u, status in enumerate(record["statuses"]):
        if status in _FAILED:
            causes.append({"cause": _FAILED[status], "uav": u, "step": ends[u],
                           "position": traj[ends[u], u].round(3).tolist()})
    safe = scenario.limits.safe_distance
    seen: set[tuple[int, int]] = set()
    for u, m in enumerate(record["min_separations"]):
        if not m < safe:
            continue
        v, step, dist = _closest_partner(traj, u, ends)
        pair = (min(u, v), max(u, v))
        if v < 0 or pair in seen:
            continue
        seen.add(pair)
        mid = 0.5 * (traj[step, u] + traj[step, v])
        causes.append({"cause": "separation", "pair": list(pair), "distance": round(dist, 3),
                       "step": step, "position": mid.round(3).tolist(),
                       "goal_distance": round(float(np.linalg.norm(
                           mid - scenario.common_goal)), 3)})
    for u, (t, (lo, hi)) in enumerate(zip(record["arrival_times"], record["windows"],
                                          strict=True)):
        if t is None or lo <= t <= hi:
            continue
        straight = float(np.linalg.norm(scenario.goals[u] - scenario.starts[u]))
        detour = _flown_length(traj[:ends[u] + 1, u]) / straight if straight > 0 else 1.0
        if t > hi:
            cause = "late_detour" if detour > DETOUR_RATIO else "late"
            by = t - hi
        else:
            cause, by = "early", lo - t
        causes.append({"cause": cause, "uav": u, "by": round(float(by), 3),
                       "detour": round(detour, 3)})
    causes.sort(key=lambda c: CAUSES.index(c["cause"]))
    return causes


def primary_cause(causes: Sequence[dict[str, Any]]) -> str | None:
    """The most severe cause of :func:`classify_episode`'s list, ``None`` when empty."""
    return causes[0]["cause"] if causes else None


def count_causes(classified: Iterable[Sequence[dict[str, Any]]]) -> dict[str, int]:
    """Episodes by primary cause, every cause of :data:`CAUSES` present (zeros kept), in
    that order, plus ``"on_time"`` for the episodes with no cause."""
    counts = Counter(primary_cause(c) or "on_time" for c in classified)
    return {name: counts.get(name, 0) for name in ("on_time", *CAUSES)}
