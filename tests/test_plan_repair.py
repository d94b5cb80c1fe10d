"""agents.acting.plan_repair: the check of a plan as flown, and the repair of the UAVs it flags.

The crafted case: two UAVs on straight lines that cross at the same instant (80 long, slots
at their ends, flat ground), both flown at speed 2: they meet at (50, 50, 30) at t = 20.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import uav_timewindow_env as U
from agents.acting.plan_repair import flown_violations, repair_plan
from agents.acting.plan_timing import window_speeds
from agents.acting.planner_agent import PlannerAgent
from agents.acting.reference import run_episode
from baselines.planner import PlanResult
from baselines.planning.problem import PathProblem
from uav_timewindow_env import Scenario, Terrain
from uav_timewindow_env.infos import status_name

BUDGET = {"pop_size": 30, "iterations": 30}


def crossing(safe_distance: float = 4.0) -> Scenario:
    starts = np.array([[10.0, 50.0, 30.0], [50.0, 10.0, 30.0]])
    goals = np.array([[90.0, 50.0, 30.0], [50.0, 90.0, 30.0]])
    return Scenario(
        lower=np.zeros(3), upper=np.full(3, 100.0),
        terrain=Terrain(base_height=0.0, peaks=np.zeros((0, 5))),
        starts=starts, goals=goals, windows=np.array([[38.0, 40.0]] * 2),
        start_headings=np.array([0.0, np.pi / 2]), start_speeds=np.full(2, 2.0),
        limits=dataclasses.replace(U.UAVLimits(), safe_distance=safe_distance), max_steps=80,
    )


def straight_paths(s: Scenario) -> np.ndarray:
    f = np.linspace(0.0, 1.0, 6)[:, None]  # 4 evenly spaced waypoints
    return np.stack([s.starts[i] + f * (s.goals[i] - s.starts[i]) for i in range(2)])


def closest_approach(paths, speeds, t_end, step=0.01) -> float:
    from baselines.planning.problem import path_positions

    pos = path_positions(paths, speeds, np.arange(0.0, t_end, step))
    return float(np.linalg.norm(pos[0] - pos[1], axis=-1).min())


def test_flown_violations_of_a_crossing_by_hand():
    s = crossing()
    paths = straight_paths(s)
    # samples every dt / 2 = 0.5 s; k samples from the meeting the UAVs are 2 * 0.5 * k * sqrt 2
    # apart: deficits 4, 4 - sqrt 2 (twice), 4 - 2 sqrt 2 (twice), none from k = 3 on
    by_hand = 4.0 + 2 * (4.0 - np.sqrt(2.0)) + 2 * (4.0 - 2 * np.sqrt(2.0))
    got = flown_violations(PathProblem(s), paths, np.array([2.0, 2.0]))
    np.testing.assert_allclose(got, [by_hand, by_hand], rtol=1e-12)
    # flown one after the other (UAV 1 at half speed meets the point at t = 40) nothing breaks
    np.testing.assert_allclose(flown_violations(PathProblem(s), paths, np.array([2.0, 1.0])),
                               [0.0, 0.0], atol=1e-12)


def test_repair_keeps_a_crossing_apart_and_is_reproducible():
    s = crossing()
    planned = crossing(safe_distance=5.5)  # plans with a margin of 1.5, as the agent does
    paths = straight_paths(s)

    def speeds_of(p):
        return window_speeds(p, np.full(2, 2.0), s)

    runs = [repair_plan(PathProblem(planned), paths, speeds_of, "pso", rounds=2, seed=seed,
                        **BUDGET) for seed in (0, 0, 1)]
    a, b, c = runs
    assert np.all(a.violations_before > 10.0)
    np.testing.assert_array_equal(a.violations, 0.0)
    assert a.repaired and a.n_evals > 0
    assert np.array_equal(paths, straight_paths(s))  # the input is not modified
    np.testing.assert_array_equal(a.speeds, speeds_of(a.paths))
    # flown as the agent flies it, the pair keeps the env's safe distance at every instant
    assert closest_approach(a.paths, a.speeds, 45.0) >= s.limits.safe_distance
    assert a.paths.tobytes() == b.paths.tobytes() and a.repaired == b.repaired
    assert not np.array_equal(a.paths, c.paths)


def test_repair_leaves_a_plan_that_breaks_nothing_alone():
    s = crossing()
    paths = straight_paths(s)
    out = repair_plan(PathProblem(s), paths, lambda p: np.array([2.0, 1.0]), "ga", rounds=3,
                      seed=0, **BUDGET)
    assert out.repaired == [] and out.n_evals == 0
    np.testing.assert_array_equal(out.paths, paths)
    np.testing.assert_array_equal(out.violations, 0.0)


def _crossing_plan(s: Scenario) -> PlanResult:
    paths = straight_paths(s)
    miles = np.full(2, 80.0)
    speeds = np.full(2, 2.0)
    zeros = np.zeros(2)
    return PlanResult(algorithm="pso", protocol="paper", paths=paths, speeds=speeds,
                      flight_times=miles / speeds, miles=miles, fitness=miles, costs=miles,
                      violations=zeros, fitness_history=np.zeros((1, 2)),
                      cost_history=np.zeros((1, 2)), time_history=np.zeros((1, 2)),
                      speed_history=np.zeros((1, 2)),
                      n_evals=0, wall_time=0.0)


@pytest.mark.parametrize("timing", ["plan", "window"])
def test_the_agent_flies_a_repaired_crossing_apart_and_on_time(monkeypatch, timing):
    import agents.acting.planner_agent as pa

    s = crossing()
    monkeypatch.setattr(pa, "plan_paths", lambda scenario, algorithm, **kw: _crossing_plan(s))
    config = U.make_config("random", n_uavs=2)
    results = {}
    for rounds in (0, 2):
        env = U.parallel_env(config=config)
        agent = PlannerAgent("pso", separation_margin=1.5, timing=timing,
                             repair_rounds=rounds, **BUDGET)
        last = run_episode(env, agent, seed=0, options={"scenario": s})
        results[rounds] = (agent, last)
    _, plain = results[0]
    assert min(f["min_separation"] for f in plain.values()) < s.limits.safe_distance
    agent, last = results[2]
    assert agent.repair.repaired
    assert [status_name(f) for f in last.values()] == ["arrived", "arrived"]
    assert min(f["min_separation"] for f in last.values()) >= s.limits.safe_distance
    # both timings arrive at the window centre, 39 s: the plan reaches the arrival spheres
    # (2 before the slots) at 78 / 2 = 39 s, and a repaired path keeps its UAV's arrival
    arrivals = [f["arrival_time"] for f in last.values()]
    np.testing.assert_allclose(arrivals, [39.0, 39.0], atol=0.05)
    np.testing.assert_allclose(agent.planned_arrival_times, [39.0, 39.0], atol=1e-9)


def test_repair_rounds_are_validated():
    for bad in (-1, 1.5, True, "2"):
        with pytest.raises(ValueError, match="repair_rounds must be an integer >= 0"):
            PlannerAgent(repair_rounds=bad)


def test_a_repair_never_leaves_the_plan_worse_than_it_was():
    s = crossing()
    paths = straight_paths(s)

    def speeds_of(p):
        return window_speeds(p, np.full(2, 2.0), s)

    for budget in ({"pop_size": 5, "iterations": 1}, {"pop_size": 10, "iterations": 3}):
        for seed in range(3):
            out = repair_plan(PathProblem(s), paths, speeds_of, "ga", rounds=2, seed=seed,
                              targets=np.array([39.0, 39.0]), **budget)
            assert out.violations.sum() <= out.violations_before.sum()
            np.testing.assert_array_equal(out.violations,
                                          flown_violations(PathProblem(s), out.paths,
                                                           out.speeds))
            if not out.repaired:  # nothing better found: the plan as it was
                np.testing.assert_array_equal(out.paths, paths)
