"""baselines.plan: the paper protocol, the joint protocol, budgets and determinism."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.planner import plan
from baselines.planning.time_sync import adjust_speeds
from uav_timewindow_env import make_config


@pytest.fixture(scope="module")
def scenario():
    return make_config("paper").sample(np.random.default_rng(3))


@pytest.mark.parametrize("algorithm", ["gwo", "wpa", "pso", "afsa", "ga"])
def test_paper_protocol_shapes_histories_and_determinism(scenario, algorithm):
    a = plan(scenario, algorithm, seed=5, iterations=3, pop_size=12)
    b = plan(scenario, algorithm, seed=5, iterations=3, pop_size=12)
    assert a.paths.shape == (4, 6, 3)
    np.testing.assert_array_equal(a.paths[:, 0], scenario.starts)
    np.testing.assert_array_equal(a.paths[:, -1], scenario.goals)
    assert a.fitness_history.shape == a.time_history.shape == (3, 4)
    np.testing.assert_allclose(a.flight_times, (a.miles - scenario.arrival_radius) / a.speeds)
    np.testing.assert_allclose(a.time_history[-1], a.flight_times)
    assert np.all((a.speeds >= 1.0) & (a.speeds <= 3.0))
    np.testing.assert_array_equal(a.paths, b.paths)
    np.testing.assert_array_equal(a.time_history, b.time_history)
    assert a.n_evals == b.n_evals > 0
    c = plan(scenario, algorithm, seed=6, iterations=3, pop_size=12)
    assert not np.array_equal(a.paths, c.paths)


@pytest.mark.parametrize("algorithm", ["gwo", "ga"])
def test_paper_protocol_scores_all_uavs_in_each_cost_call(scenario, algorithm, monkeypatch):
    """The UAVs' iterations see the others' paths of the last generation (module
    docstring), so their batches are scored together: with one batch per iteration, every
    cost call holds rows of every UAV."""
    from baselines.planning.problem import PathProblem

    seen = []
    real = PathProblem.evaluate

    def spy(self, uav, x, speed=None, others=()):
        seen.append(np.unique(uav).tolist())
        return real(self, uav, x, speed, others)

    monkeypatch.setattr(PathProblem, "evaluate", spy)
    plan(scenario, algorithm, seed=1, iterations=3, pop_size=10)
    assert seen and all(ids == [0, 1, 2, 3] for ids in seen)
    # per generation: re-score (not in the first), iterate, the best paths' terms
    assert len(seen) == 2 * 3 + 2


def test_paper_sync_is_one_round_of_eqs_18_to_20_per_generation(scenario):
    r = plan(scenario, "gwo", seed=0, iterations=4, pop_size=10)
    lim = scenario.limits
    # replay the speed updates: one round per generation, starting from v_mid
    speeds = np.full(4, lim.v_mid)
    for g in range(4):
        # the miles of generation g are its recorded fitness (k = 0.5, K = 1: fitness == mile);
        # the times are measured to the arrival sphere
        miles = r.fitness_history[g] - scenario.arrival_radius
        v_g, t_g, _ = adjust_speeds(miles, speeds, scenario.adjacency, lim.v_min, lim.v_max)
        np.testing.assert_allclose(t_g, r.time_history[g])
        speeds = v_g
    np.testing.assert_allclose(speeds, r.speeds)


def test_consensus_sync_ends_at_a_fixed_point_of_eqs_18_to_20(scenario):
    lim = scenario.limits
    for seed in range(3):
        r = plan(scenario, "pso", seed=seed, iterations=5, pop_size=20, sync="consensus")
        again, _, _ = adjust_speeds(r.miles - scenario.arrival_radius, r.speeds,
                                    scenario.adjacency, lim.v_min, lim.v_max)
        np.testing.assert_allclose(again, r.speeds, rtol=1e-9)
        if np.all((r.speeds > lim.v_min) & (r.speeds < lim.v_max)):
            assert r.flight_time_error == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("algorithm", ["gwo", "wpa", "pso", "afsa", "ga"])
def test_equal_evaluation_budget_is_spent_exactly(scenario, algorithm):
    r = plan(scenario, algorithm, seed=1, budget=600, pop_size=20)
    assert r.n_evals == 4 * 600
    j = plan(scenario, algorithm, protocol="joint", seed=1, budget=300, pop_size=20)
    assert j.n_evals == 4 * 300


def test_joint_protocol_flies_on_time_speeds(scenario):
    r = plan(scenario, "pso", protocol="joint", seed=2, iterations=5, pop_size=20)
    lim = scenario.limits
    t_c = scenario.windows.mean(axis=1)
    to_sphere = r.miles - scenario.arrival_radius
    np.testing.assert_allclose(r.speeds, np.clip(to_sphere / t_c, lim.v_min, lim.v_max))
    assert r.fitness_history.shape == (5, 4)


def test_more_iterations_do_not_worsen_the_best_cost(scenario):
    r = plan(scenario, "pso", protocol="joint", seed=2, iterations=15, pop_size=30)
    total = r.cost_history.sum(axis=1)
    assert total[-1] <= total[0]
    assert total[-1] < total[0]  # 15 PSO iterations must improve on the random start


def test_bad_plan_arguments(scenario):
    with pytest.raises(ValueError, match="unknown algorithm 'nope'"):
        plan(scenario, "nope")
    with pytest.raises(ValueError, match="unknown protocol 'x'"):
        plan(scenario, protocol="x")
    with pytest.raises(ValueError, match="unknown sync 'y'"):
        plan(scenario, sync="y")
    with pytest.raises(ValueError, match="budget must be 'paper' or an integer >= 1, got 0"):
        plan(scenario, budget=0)
    with pytest.raises(ValueError, match="iterations must be an integer >= 1"):
        plan(scenario, iterations=0)
