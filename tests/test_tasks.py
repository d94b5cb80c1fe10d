"""The task suite (:mod:`uav_timewindow_env.tasks`): the registry, each task's recipe
(staggered windows, edge starts, nearest-neighbour sensing), the held-out sets, the
Gymnasium ids and the official API checkers on every task."""

from __future__ import annotations

import json
from dataclasses import replace

import gymnasium
import numpy as np
import pytest
from conftest import build_scenario
from pettingzoo.test import parallel_api_test

import uav_timewindow_env as U
from uav_timewindow_env import TASKS, Task
from uav_timewindow_env.core import ARRIVED, CRASHED, BatchedCore
from uav_timewindow_env.observations import estimated_arrival, feature_slice, observe
from uav_timewindow_env.scenario import ScenarioConfig

NEIGHBOURS = feature_slice("neighbours").start  # 22


def test_registry_names_are_the_presets_in_order():
    assert tuple(TASKS) == U.PRESETS
    assert {"paper", "random", "staggered", "swarm8", "swarm16", "dense"} <= set(TASKS)
    for name, task in TASKS.items():
        assert task.name == name == task.config.name
        assert task.description and "\n" not in task.description
        assert U.make_config(name) == task.config


def test_paper_and_random_are_the_presets_as_before():
    assert TASKS["paper"].config == ScenarioConfig(name="paper")
    assert TASKS["random"].config == ScenarioConfig(name="random", n_uavs=4, starts=None,
                                                    goal=None)
    # evaluate's held-out seed of before: old evaluations resume
    assert TASKS["paper"].held_out_seed == TASKS["random"].held_out_seed == 2024


def test_new_tasks_have_their_own_held_out_seeds():
    seeds = [t.held_out_seed for n, t in TASKS.items() if n not in ("paper", "random")]
    assert len(set(seeds)) == len(seeds) and 2024 not in seeds


@pytest.mark.parametrize("name", list(TASKS))
def test_registry_round_trips_through_to_json(name):
    task = TASKS[name]
    data = json.loads(json.dumps(task.to_json()))
    assert Task.from_json(data) == task
    assert ScenarioConfig.from_json(data["config"]) == task.config


def test_to_json_leaves_the_task_fields_out_at_their_defaults():
    d = TASKS["paper"].config.to_json()
    assert not {"window_gap", "nearest", "start_layout"} & set(d)
    assert TASKS["swarm16"].config.to_json()["nearest"] == 4
    with pytest.raises(ValueError, match="unknown ScenarioConfig field"):
        ScenarioConfig.from_json({**d, "n_drones": 3})


@pytest.mark.parametrize("name", list(TASKS))
def test_held_out_sets_are_fixed_by_seed(name):
    task = TASKS[name]
    a, b = task.held_out(2), task.held_out(range(1, 2))
    assert a[1] == b[0]
    again = task.held_out(2)
    assert all(x == y for x, y in zip(a, again, strict=True))
    assert not np.array_equal(a[0].starts, a[1].starts) or a[0].terrain != a[1].terrain
    rng = np.random.default_rng(np.random.SeedSequence([task.held_out_seed, 0]))
    assert task.config.sample(rng) == a[0]


def test_staggered_windows_open_one_gap_apart():
    cfg = TASKS["staggered"].config
    w = cfg.sample(np.random.default_rng(3)).windows
    gap = cfg.window_gap
    assert gap == 4.0
    np.testing.assert_allclose(w - w[0], gap * np.arange(cfg.n_uavs)[:, None] * [1, 1])
    # given windows are shifted too
    given = U.make_config("random", n_uavs=2, windows=((10.0, 12.0), (10.0, 13.0)),
                          window_gap=5.0).sample(np.random.default_rng(0))
    np.testing.assert_array_equal(given.windows, [[10.0, 12.0], [15.0, 18.0]])


@pytest.mark.parametrize("name", ["swarm8", "swarm16", "swarm32"])
def test_swarm_starts_lie_on_the_box_edge(name):
    cfg = TASKS[name].config
    for seed in range(5):
        s = cfg.sample(np.random.default_rng(seed))
        x, y = s.starts[:, 0], s.starts[:, 1]
        hi = cfg.upper[0] - 5  # the box shrunk by half the terrain margin (10)
        on_edge = np.isclose(x, 5) | np.isclose(x, hi) | np.isclose(y, 5) | np.isclose(y, hi)
        assert on_edge.all() and (x >= 5 - 1e-9).all() and (x <= hi + 1e-9).all()
        gaps = np.linalg.norm(s.goals[:, None] - s.goals[None], axis=-1)
        gaps[np.diag_indices(cfg.n_uavs)] = np.inf
        assert gaps.min() >= 2 * cfg.limits.safe_distance  # slots 2 safe distances apart
        # no slot next to a start: each at least min_start_goal_distance / 2 (15) inside
        # the starts' rectangle
        apart = np.linalg.norm(s.starts[:, None, :2] - s.goals[None, :, :2], axis=-1)
        assert apart.min() >= 0.5 * cfg.min_start_goal_distance
        d = np.linalg.norm(s.starts[:, None] - s.starts[None], axis=-1)
        d[np.diag_indices(cfg.n_uavs)] = np.inf
        assert d.min() >= cfg.limits.safe_distance
        assert s.nearest == cfg.nearest


def test_edge_starts_refuse_a_crowded_perimeter():
    with pytest.raises(ValueError, match="edge starts"):
        # 30 starts 12 apart along the perimeter: 5.09 across a corner at worst, < 6
        U.make_config("random", n_uavs=30, goal=(50.0, 50.0, 50.0), start_layout="edge",
                      limits=U.UAVLimits(safe_distance=6.0)).sample(np.random.default_rng(0))


def test_bad_task_fields_are_refused_naming_them():
    with pytest.raises(ValueError, match="start_layout"):
        U.make_config("random", start_layout="ring")
    with pytest.raises(ValueError, match="nearest"):
        U.make_config("random", nearest=4)  # 4 UAVs: at most 3 others
    with pytest.raises(ValueError, match="window_gap"):
        U.make_config("random", window_gap=-1.0)
    with pytest.raises(ValueError, match="unknown task"):
        U.parallel_env(task="swarm9")
    with pytest.raises(TypeError, match="not both"):
        U.parallel_env("random", task="dense")
    with pytest.raises(ValueError, match="unknown task"):
        U.gym_id("nope")


# ---------------------------------------------------------------- nearest neighbours

def _core(starts, nearest):
    """A core on flat ground with the given starts (goals far to +x, ring graph)."""
    starts = np.asarray(starts, dtype=np.float64)
    goals = starts + np.array([40.0, 0.0, 0.0])
    s = build_scenario(starts, goals, headings=np.zeros(len(starts)), nearest=nearest)
    return BatchedCore([s])


def _obs(core):
    return observe(core, estimated_arrival(core))[0]


def test_nearest_neighbours_by_hand():
    # UAV 0 at (10, 10, 20); UAV 1 7 away (+y), UAV 2 4 away (+x), UAV 3 far (30 along x
    # and y). All fly at the same velocity (heading 0, v_mid 2): relative velocity 0.
    starts = [(10, 10, 20), (10, 17, 20), (14, 10, 20), (40, 40, 20)]
    core = _core(starts, nearest=2)
    assert core.n_neighbours == 3  # the ring's one neighbour, then 2 nearest
    obs = _obs(core)
    assert obs.shape == (4, NEIGHBOURS + 3 * 8)
    # UAV 0: slot 0 is its ring neighbour UAV 1, slot 1 the nearest (UAV 2, 4 away),
    # slot 2 the next (UAV 1, 7 away); offsets over the box extent 100
    np.testing.assert_allclose(obs[0, NEIGHBOURS:NEIGHBOURS + 3], [0.0, 0.07, 0.0], atol=1e-7)
    np.testing.assert_allclose(obs[0, NEIGHBOURS + 8:NEIGHBOURS + 11], [0.04, 0.0, 0.0],
                               atol=1e-7)
    np.testing.assert_allclose(obs[0, NEIGHBOURS + 16:NEIGHBOURS + 19], [0.0, 0.07, 0.0],
                               atol=1e-7)
    for at in (NEIGHBOURS + 7, NEIGHBOURS + 15, NEIGHBOURS + 23):
        assert obs[0, at] == 1.0  # status flag: flying
    np.testing.assert_array_equal(obs[0, NEIGHBOURS + 11:NEIGHBOURS + 14], 0.0)  # same vel
    # UAV 3 (40, 40): nearest UAV 1 (30, 23 away: 37.80), then UAV 2 (26, 30: 39.70)
    np.testing.assert_allclose(obs[3, NEIGHBOURS + 8:NEIGHBOURS + 11], [-0.30, -0.23, 0.0],
                               atol=1e-7)
    np.testing.assert_allclose(obs[3, NEIGHBOURS + 16:NEIGHBOURS + 19], [-0.26, -0.30, 0.0],
                               atol=1e-7)


def test_nearest_relative_velocity_and_timing_by_hand():
    # as above, but UAV 2 flies +y (its slot 40 up y): heading pi/2 at v_mid 2, so its
    # velocity relative to UAV 0's (2, 0, 0) is (-2, 2, 0), over 2 v_max = 6; its timing
    # entry: eta = (40 - arrival radius 2) / 2 = 19 s against its window's centre 20 s,
    # over the horizon max_steps * dt = 100 s: -0.01
    starts = np.array([(10, 10, 20), (10, 17, 20), (14, 10, 20), (40, 40, 20)], float)
    goals = starts + np.array([(40, 0, 0), (40, 0, 0), (0, 40, 0), (40, 0, 0)], float)
    s = build_scenario(starts, goals, nearest=2, windows=[[10.0, 30.0]] * 4)
    core = BatchedCore([s])
    obs = _obs(core)
    at = NEIGHBOURS + 8  # slot 1: the nearest, UAV 2
    np.testing.assert_allclose(obs[0, at:at + 3], [0.04, 0.0, 0.0], atol=1e-7)
    np.testing.assert_allclose(obs[0, at + 3:at + 6], [-1 / 3, 1 / 3, 0.0], atol=1e-7)
    assert obs[0, at + 6] == pytest.approx(-0.01, abs=1e-7)
    assert obs[0, at + 7] == 1.0


def test_nearest_skips_uavs_no_longer_in_the_air():
    starts = [(10, 10, 20), (10, 17, 20), (14, 10, 20), (40, 40, 20)]
    core = _core(starts, nearest=2)
    core.status[0, 2] = ARRIVED  # left the airspace: no longer among the nearest
    core.status[0, 1] = CRASHED
    obs = _obs(core)
    # UAV 0: its nearest in the air is UAV 3 (30, 30 away); no second one: zeros
    np.testing.assert_allclose(obs[0, NEIGHBOURS + 8:NEIGHBOURS + 11], [0.30, 0.30, 0.0],
                               atol=1e-7)
    assert obs[0, NEIGHBOURS + 15] == 1.0
    np.testing.assert_array_equal(obs[0, NEIGHBOURS + 16:NEIGHBOURS + 24], 0.0)
    # the ring slot still shows the crashed neighbour as failed (zeros)
    np.testing.assert_array_equal(obs[0, NEIGHBOURS:NEIGHBOURS + 8], 0.0)


def test_nearest_ties_go_to_the_lower_index():
    # UAVs 1 and 2 both 5 from UAV 0 (one along +y, one along -y)
    starts = [(50, 50, 20), (50, 55, 20), (50, 45, 20)]
    obs = _obs(_core(starts, nearest=2))
    np.testing.assert_allclose(obs[0, NEIGHBOURS + 8:NEIGHBOURS + 11], [0, 0.05, 0], atol=1e-7)
    np.testing.assert_allclose(obs[0, NEIGHBOURS + 16:NEIGHBOURS + 19], [0, -0.05, 0],
                               atol=1e-7)


def test_nearest_follows_current_positions_after_steps():
    # UAVs 0 and 2 fly apart along y while UAV 1 comes toward UAV 0: the order changes
    starts = [(10, 50, 20), (40, 40, 20), (10, 62, 20)]
    goals = [(10, 5, 20), (5, 40, 20), (10, 95, 20)]
    s = build_scenario(starts, goals, nearest=1, windows=[[0, 1000]] * 3)
    env = U.BatchedEnv([s])
    obs = env.reset()[0]
    # at the start UAV 0's nearest is UAV 2 (12 away), not UAV 1 (30)
    np.testing.assert_allclose(obs[0, NEIGHBOURS + 8:NEIGHBOURS + 10], [0.0, 0.12], atol=1e-7)
    hold = np.zeros((1, 3, 3))
    hold[..., 2] = 1.0  # full speed, straight on
    for _ in range(8):
        out = env.step(hold)
    pos = env.core.pos[0]
    d = np.linalg.norm(pos[1:] - pos[0], axis=1)
    j = 1 + int(np.argmin(d))
    assert j == 1  # UAV 1 is now the nearer
    np.testing.assert_allclose(out.obs[0, 0, NEIGHBOURS + 8:NEIGHBOURS + 11],
                               np.clip((pos[j] - pos[0]) / 100.0, -1, 1), atol=1e-6)


# ---------------------------------------------------------------- APIs and checkers

@pytest.mark.parametrize("name", list(TASKS))
def test_each_task_passes_the_parallel_api_test(name):
    env = U.parallel_env(task=name)
    parallel_api_test(env, num_cycles=40)


@pytest.mark.parametrize("name", list(TASKS))
def test_each_task_passes_the_gymnasium_and_sb3_checkers(name):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gymnasium.make(U.gym_id(name))
    assert env.unwrapped.multi.config == TASKS[name].config
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped, warn=False)
    env.close()


def test_the_original_gym_id_is_the_paper_task():
    env = gymnasium.make(U.GYM_ID)
    assert env.unwrapped.multi.config == TASKS["paper"].config
    env.close()


def test_a_given_scenario_of_another_nearest_is_refused():
    env = U.parallel_env(task="swarm8")
    s = replace(TASKS["swarm8"].held_out(1)[0], nearest=2)
    with pytest.raises(ValueError, match="observation space was built for 4"):
        env.reset(options={"scenario": s})


# ---------------------------------------------------------------- the command line

@pytest.mark.parametrize("command", [
    ["train"], ["evaluate"], ["render"], ["plan"], ["bench", "env"], ["reproduce"]])
def test_every_command_takes_task_and_the_older_preset_spelling(command):
    from agents.cli import build_parser

    parser = build_parser()
    field = "task" if command[0] in ("plan", "reproduce") else "preset"
    assert getattr(parser.parse_args([*command, "--task", "swarm16"]), field) == "swarm16"
    if field == "preset":
        assert parser.parse_args([*command, "--preset", "dense"]).preset == "dense"


def test_evaluate_takes_the_tasks_held_out_seed_unless_given():
    from agents.measuring.evaluate import EvaluationConfig

    assert EvaluationConfig(agents=("straight",)).seed == 2024
    assert EvaluationConfig(agents=("straight",), preset="swarm8").seed == 2402
    assert EvaluationConfig(agents=("straight",), preset="swarm8", seed=5).seed == 5
    # stored resolved: the same identity as before for paper
    assert EvaluationConfig(agents=("straight",)).to_json()["seed"] == 2024
    with pytest.raises(ValueError, match="preset must be a task"):
        EvaluationConfig(agents=("straight",), preset="swarm9")


def test_experiment_task_enters_its_identity_only_when_not_paper():
    from baselines.paper.experiment import ExperimentConfig

    assert "task" not in ExperimentConfig(runs=1).to_json()
    cfg = ExperimentConfig(runs=1, task="swarm8")
    assert cfg.to_json()["task"] == "swarm8"
    assert cfg.scenario_of(0).n_uavs == 8
    with pytest.raises(ValueError, match="goal_slot_radius"):
        ExperimentConfig(runs=1, task="dense", goal_slot_radius=0.0)
