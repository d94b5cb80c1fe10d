"""Flying held-out episodes, shared by the trainer and the evaluation.

:func:`held_out_scenarios` builds episode ``k``'s scenario (``make_config(preset).sample``
from ``SeedSequence([seed, k])``: the same terrain, starts and windows for every agent);
:func:`fly_episode` flies one agent on one scenario in the PettingZoo env and returns the
episode's record: ``on_time`` (:func:`uav_timewindow_env.metrics.on_time_success`),
``in_window``, ``centre_error`` (mean ``|arrival - window centre|`` of the arrived UAVs),
``success`` (every UAV arrives, no separation violation), ``arrived``, ``failed``,
``separation_violation``, ``window_violations``, ``arrival_spread`` and
``flight_time_error`` (the paper's Table 3 metric on the flown arrival times), mean
``path_length`` and ``fitness``, every UAV's ``statuses``, ``arrival_times`` (``None``
where it did not arrive), ``windows`` and ``min_separations``, and ``compute_time`` (the
agent's ``reset``, i.e. planning, plus every ``act``). :func:`summarise` turns such records
into one row per agent (rates with the on-time 95% Wilson interval, means).

It sits below :mod:`agents.training` and :mod:`agents.measuring`, which both fly episodes.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from baselines.planning.time_sync import flight_time_error, flight_time_spread
from uav_timewindow_env.metrics import on_time_success, timing_summary, wilson_interval

__all__ = ["fly_episode", "held_out_scenarios", "summarise"]


def held_out_scenarios(preset: str, seed: int, episodes: Sequence[int]) -> list:
    """Episode ``k``'s scenario: ``make_config(preset).sample`` from
    ``SeedSequence([seed, k])``."""
    from uav_timewindow_env import make_config

    config = make_config(preset)
    return [config.sample(np.random.default_rng(np.random.SeedSequence([seed, k])))
            for k in episodes]


class _Timed:
    """An agent wrapper that adds up the seconds spent in ``reset`` and ``act``."""

    def __init__(self, agent: Any) -> None:
        self.agent = agent
        self.seconds = 0.0

    def reset(self, env: Any, seed: int | None = None) -> None:
        start = time.perf_counter()
        self.agent.reset(env, seed=seed)
        self.seconds += time.perf_counter() - start

    def act(self, observations):
        start = time.perf_counter()
        actions = self.agent.act(observations)
        self.seconds += time.perf_counter() - start
        return actions


def fly_episode(agent: Any, preset: str, scenario, seed: int | None = None,
                trajectory: bool = False) -> dict[str, Any]:
    """Fly ``agent`` on ``scenario`` in the PettingZoo env; the episode's metrics (see the
    module docstring), plus ``trajectory`` ``(T, U, 3)`` when asked."""
    from uav_timewindow_env import parallel_env

    from .reference import run_episode

    env = parallel_env(preset=preset)
    timed = _Timed(agent)
    trail: list[np.ndarray] = []
    last = run_episode(env, timed, seed=seed, options={"scenario": scenario},
                       on_step=(lambda e: trail.append(e.unwrapped.core.pos[0].copy()))
                       if trajectory else None)
    flights = [last[a] for a in env.possible_agents]
    statuses = [f["status"] for f in flights]
    times = [f["arrival_time"] if f["status"] == "arrived" else None for f in flights]
    windows = scenario.windows.tolist()
    arrived = [t for t in times if t is not None]
    failed = sum(s in ("crashed", "collided", "out_of_bounds") for s in statuses)
    safe = scenario.limits.safe_distance
    separations = [float(f["min_separation"]) for f in flights]
    sep_violation = any(m < safe for m in separations)
    inside, centre_error = timing_summary(times, windows)
    record: dict[str, Any] = {
        "on_time": on_time_success(statuses, times, windows, separations, safe),
        "in_window": inside,
        "centre_error": centre_error,
        "success": len(arrived) == len(flights) and not sep_violation,
        "arrived": len(arrived),
        "failed": int(failed),
        "separation_violation": bool(sep_violation),
        "window_violations": int(sum(f["status"] == "arrived" and f["window_violation"] > 0
                                     for f in flights)),
        "arrival_spread": flight_time_spread(arrived) if len(arrived) >= 2 else None,
        "flight_time_error": flight_time_error(arrived) if len(arrived) >= 2 else None,
        "path_length": float(np.mean([f["path_length"] for f in flights])),
        "fitness": float(np.mean([f["fitness"] for f in flights])),
        "statuses": statuses,
        "arrival_times": times,
        "windows": windows,
        "min_separations": separations,
        "compute_time": timed.seconds,
    }
    if trajectory:
        record["trajectory"] = np.array(trail).round(3).tolist()
    return record


def summarise(records: Sequence[dict[str, Any]], agents: Sequence[str]) -> list[dict]:
    """One row per agent of ``agents`` that has records (in that order): the episode count,
    the on-time rate with its 95% Wilson interval, the share of UAVs inside their window,
    the success, crash, separation-violation and window-violation rates, and the means of
    the per-episode numbers (``None`` left out; NaN where none)."""
    rows = []
    for spec in agents:
        recs = [r for r in records if r["agent"] == spec]
        if not recs:
            continue
        n_uavs = len(recs[0]["statuses"])

        def mean_of(key, recs=recs):
            vals = [r[key] for r in recs if r[key] is not None]
            return float(np.mean(vals)) if vals else float("nan")

        arrived = sum(r["arrived"] for r in recs)
        on_time = sum(bool(r["on_time"]) for r in recs)
        lo, hi = wilson_interval(on_time, len(recs))
        rows.append({
            "agent": spec,
            "episodes": len(recs),
            "on_time_rate": on_time / len(recs),
            "on_time_low": lo,
            "on_time_high": hi,
            "in_window_share": float(sum(r["in_window"] for r in recs) / (n_uavs * len(recs))),
            "centre_error": mean_of("centre_error"),
            "success_rate": float(np.mean([r["success"] for r in recs])),
            "crash_rate": float(sum(r["failed"] for r in recs) / (n_uavs * len(recs))),
            "separation_violations": float(np.mean([r["separation_violation"] for r in recs])),
            "window_violations": (float(sum(r["window_violations"] for r in recs) / arrived)
                                  if arrived else float("nan")),
            "arrival_spread": mean_of("arrival_spread"),
            "flight_time_error": mean_of("flight_time_error"),
            "path_length": mean_of("path_length"),
            "fitness": mean_of("fitness"),
            "compute_time": mean_of("compute_time"),
        })
    return rows
