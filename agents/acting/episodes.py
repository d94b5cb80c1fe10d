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

__all__ = ["episode_record", "fly_episode", "fly_policy_episodes", "held_out_scenarios",
           "summarise"]


def held_out_scenarios(preset: str, seed: int, episodes: Sequence[int]) -> list:
    """Episode ``k``'s scenario: ``make_config(preset).sample`` from
    ``SeedSequence([seed, k])`` (:func:`uav_timewindow_env.tasks.held_out_scenarios`; a
    task's own held-out set is this with its ``held_out_seed``)."""
    from uav_timewindow_env import make_config
    from uav_timewindow_env.tasks import held_out_scenarios as draw

    return draw(make_config(preset), seed, episodes)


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
    from uav_timewindow_env import parallel_env, status_name

    from .reference import run_episode

    env = parallel_env(preset=preset)
    timed = _Timed(agent)
    trail: list[np.ndarray] = []
    last = run_episode(env, timed, seed=seed, options={"scenario": scenario},
                       on_step=(lambda e: trail.append(e.unwrapped.core.pos[0].copy()))
                       if trajectory else None)
    flights = [last[a] for a in env.possible_agents]
    statuses = [status_name(f) for f in flights]
    record = episode_record(
        scenario, statuses,
        [f["arrival_time"] if s == "arrived" else None
         for f, s in zip(flights, statuses, strict=True)],
        [float(f["min_separation"]) for f in flights],
        [f["path_length"] for f in flights], [f["fitness"] for f in flights],
        timed.seconds)
    if trajectory:
        record["trajectory"] = np.array(trail).round(3).tolist()
    return record


def fly_policy_episodes(agent: Any, scenarios: Sequence, trajectory: bool = False
                        ) -> list[dict[str, Any]]:
    """Fly a policy agent (:class:`~agents.acting.base.PolicyAgent`: ``act_array``) on
    every scenario at once, in one :class:`~uav_timewindow_env.BatchedEnv` (each step one
    ``act_array`` call for the live UAVs of every scenario, one kernel call); the same
    records as :func:`fly_episode` (plus ``trajectory`` when asked), with
    ``compute_time`` the agent's time spread evenly over the episodes.

    The world is the same as in the PettingZoo env (the PettingZoo env is this core with
    one scenario). The actions are the policy's on a larger batch of rows, which torch
    may reduce in another order than for one episode's rows: tested equal on the
    trainer's policies, but not promised to the last bit for every policy.
    """
    from uav_timewindow_env import STATUS_NAMES, BatchedEnv

    scenarios = list(scenarios)
    env = BatchedEnv(scenarios)
    core = env.core
    agent.check_size(env.obs_size)
    obs = env.reset()
    actions = np.zeros((core.n_envs, core.n_uavs, 3), dtype=np.float32)
    trail = [core.pos.copy()]  # with trajectory: the positions after reset and each step
    lengths = np.zeros(core.n_envs, dtype=np.int64)  # with trajectory: steps flown
    seconds = 0.0
    while True:
        live = core.flying
        if not live.any():
            break
        start = time.perf_counter()
        actions[live] = agent.act_array(obs[live])
        seconds += time.perf_counter() - start
        actions[~live] = 0.0
        obs = env.step(actions).obs
        if trajectory:
            lengths[live.any(axis=1)] = len(trail)
            trail.append(core.pos.copy())
    arrived = core.status == STATUS_NAMES.index("arrived")
    fitness = core.fitness
    records = []
    for b, scenario in enumerate(scenarios):
        record = episode_record(
            scenario, [STATUS_NAMES[c] for c in core.status[b].tolist()],
            [float(t) if a else None for t, a in zip(core.arrival_time[b].tolist(),
                                                      arrived[b].tolist(), strict=True)],
            core.min_separation[b].tolist(), core.path_length[b].tolist(),
            fitness[b].tolist(), seconds / len(scenarios))
        if trajectory:
            record["trajectory"] = np.array(
                [p[b] for p in trail[: lengths[b] + 1]]).round(3).tolist()
        records.append(record)
    return records


def episode_record(scenario, statuses: Sequence[str], times: Sequence[float | None],
                   separations: Sequence[float], path_lengths: Sequence[float],
                   fitness: Sequence[float], compute_time: float) -> dict[str, Any]:
    """One episode's record (module docstring) from every UAV's final ``statuses``,
    arrival ``times`` (``None`` where it did not arrive), closest approach to another
    UAV, path length and fitness, and the agent's ``compute_time``."""
    windows = scenario.windows.tolist()
    arrived = [t for t in times if t is not None]
    failed = sum(s in ("crashed", "collided", "out_of_bounds") for s in statuses)
    safe = scenario.limits.safe_distance
    sep_violation = any(m < safe for m in separations)
    inside, centre_error = timing_summary(times, windows)
    return {
        "on_time": on_time_success(statuses, times, windows, separations, safe),
        "in_window": inside,
        "centre_error": centre_error,
        "success": len(arrived) == len(statuses) and not sep_violation,
        "arrived": len(arrived),
        "failed": int(failed),
        "separation_violation": bool(sep_violation),
        "window_violations": len(arrived) - inside,
        "arrival_spread": flight_time_spread(arrived) if len(arrived) >= 2 else None,
        "flight_time_error": flight_time_error(arrived) if len(arrived) >= 2 else None,
        "path_length": float(np.mean(path_lengths)),
        "fitness": float(np.mean(fitness)),
        "statuses": list(statuses),
        "arrival_times": list(times),
        "windows": windows,
        "min_separations": list(separations),
        "compute_time": compute_time,
    }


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
