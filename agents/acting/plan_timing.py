"""When a UAV that flies a planned polyline at a constant speed arrives, and the speeds that
put every UAV's arrival at its window's centre.

- :func:`sphere_entry_times`: the first time a polyline flown at a constant speed comes
  within the env's ``arrival_radius`` of its slot, which is when the env records the UAV's
  arrival (the plan's own flight times run to the slot itself).
- :func:`window_speeds`: the speeds of ``timing="window"``
  (:class:`~agents.acting.planner_agent.PlannerAgent`), one common offset from the window centres.
"""

from __future__ import annotations

import numpy as np

from uav_timewindow_env import kernels

__all__ = ["sphere_entry_times", "window_speeds"]


def sphere_entry_times(
    paths: np.ndarray, speeds: np.ndarray, centres: np.ndarray, radius: float
) -> np.ndarray:
    """``(U,)`` first time each polyline, flown at its constant speed, comes within ``radius``
    of its centre (``inf`` if never): the env's arrival time of a UAV that flies its plan
    (the arc lengths from :func:`uav_timewindow_env.kernels.sphere_entry_arcs`, which
    meets each segment with the env's arrival test).

    :param paths: ``(U, P, 3)`` polylines; :param speeds: ``(U,)``; :param centres: ``(U, 3)``.
    """
    paths = np.ascontiguousarray(paths, dtype=np.float64)
    centres = np.ascontiguousarray(centres, dtype=np.float64)
    entry = np.empty(len(paths))
    kernels.sphere_entry_arcs(paths, centres, float(radius), entry)
    return entry / speeds


def window_speeds(paths: np.ndarray, speeds: np.ndarray, scenario) -> np.ndarray:
    """``(U,)`` speeds that fly each planned path to its arrival sphere at its window's
    centre shifted by one common offset ``delta`` (``timing="window"``).

    With ``E_i`` the arc length to UAV ``i``'s arrival sphere and ``t_c,i`` its window
    centre, UAV ``i`` can arrive at ``t_c,i + delta`` for ``delta`` in
    ``[E_i / v_max - t_c,i, E_i / v_min - t_c,i]``. ``delta`` is 0 where every UAV's range
    holds it, else the admissible value closest to 0 (the ranges' intersection, clipped),
    else (no common value) the smallest at which the slowest path can be flown; then
    ``v_i = clip(E_i / (t_c,i + delta), v_min, v_max)``. With one common window every UAV
    thus aims at one arrival time, as close to the centre as the longest path allows: the
    synchrony of the time adjustment is kept, its lateness corrected. A path that never
    reaches its sphere keeps its speed from ``speeds``.
    """
    lim = scenario.limits
    entry = sphere_entry_times(paths, np.ones(len(paths)), scenario.goals,
                               scenario.arrival_radius)
    centre = 0.5 * (scenario.windows[:, 0] + scenario.windows[:, 1])
    reach = np.isfinite(entry)
    if not reach.any():
        return speeds.copy()
    earliest = float(np.max((entry / lim.v_max - centre)[reach]))
    latest = float(np.min((entry / lim.v_min - centre)[reach]))
    delta = min(max(0.0, earliest), latest) if earliest <= latest else earliest
    target = np.where(reach, entry / np.maximum(centre + delta, 1e-9), speeds)
    return np.clip(target, lim.v_min, lim.v_max)
