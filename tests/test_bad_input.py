"""Bad input: every case raises a clear error that names the parameter or the value."""

from __future__ import annotations

import math
import re
from dataclasses import replace

import gymnasium
import numpy as np
import pytest

import uav_timewindow_env as U
from uav_timewindow_env import ScenarioConfig, Terrain, TerrainConfig, UAVLimits, make_config
from uav_timewindow_env.graph import complete_graph


@pytest.fixture
def env():
    e = U.parallel_env(config="paper")
    e.reset(seed=0)
    return e


def good(env):
    return {a: np.zeros(3, dtype=np.float32) for a in env.agents}


# ------------------------------------------------------------------ actions


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_action(env, bad):
    acts = good(env)
    acts["uav_2"] = np.array([0.0, bad, 0.0])
    with pytest.raises(ValueError, match=r"actions\['uav_2'\] must be finite"):
        env.step(acts)


@pytest.mark.parametrize("shape", [(2,), (4,), (1, 3), ()])
def test_wrong_shape_action(env, shape):
    acts = good(env)
    acts["uav_1"] = np.zeros(shape)
    with pytest.raises(ValueError, match=r"actions\['uav_1'\] must have shape \(3,\), got"):
        env.step(acts)


def test_non_numeric_action(env):
    acts = good(env)
    acts["uav_0"] = ["a", "b", "c"]
    with pytest.raises(ValueError, match=r"actions\['uav_0'\] must be numeric"):
        env.step(acts)


def test_bad_action_does_not_advance_the_env(env):
    pos = env.core.pos.copy()
    acts = good(env)
    acts["uav_3"] = np.array([np.nan, 0.0, 0.0])
    with pytest.raises(ValueError):
        env.step(acts)
    assert np.array_equal(env.core.pos, pos)
    assert env.core.steps[0] == 0


def test_unknown_agent_key(env):
    acts = good(env)
    acts["uav_9"] = np.zeros(3)
    with pytest.raises(KeyError, match=r"unknown agent.*uav_9"):
        env.step(acts)


def test_missing_live_agent(env):
    acts = good(env)
    del acts["uav_1"]
    with pytest.raises(KeyError, match=r"missing live agent.*uav_1"):
        env.step(acts)


def test_actions_not_a_dict(env):
    with pytest.raises(TypeError, match="actions must be a dict"):
        env.step([np.zeros(3)] * 4)


def test_step_after_episode_ended():
    e = U.parallel_env(config="paper", max_steps=1)
    e.reset(seed=0)
    e.step(good(e))
    assert e.agents == []
    with pytest.raises(RuntimeError, match="after the episode ended"):
        e.step({})


def test_step_before_reset():
    e = U.parallel_env(config="paper")
    with pytest.raises(RuntimeError, match=r"step\(\) called before reset\(\)"):
        e.step({a: np.zeros(3) for a in e.possible_agents})
    with pytest.raises(RuntimeError, match="before the first reset"):
        _ = e.scenario
    with pytest.raises(RuntimeError, match="before reset"):
        e.state()


def test_gym_view_bad_actions():
    g = gymnasium.make(U.GYM_ID).unwrapped
    g.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must have shape \(12,\)"):
        g.step(np.zeros(11))
    a = np.zeros(12)
    a[5] = np.nan
    with pytest.raises(ValueError, match="action must be finite"):
        g.step(a)


@pytest.fixture
def batch():
    rng = np.random.default_rng(0)
    return U.BatchedEnv([make_config("paper").sample(rng) for _ in range(3)])


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_batched_env_non_finite_action(batch, bad):
    a = np.zeros((3, 4, 3))
    a[2, 1, 0] = bad
    pos, steps = batch.core.pos.copy(), batch.core.steps.copy()
    want = rf"actions must be finite, got {bad} at index \[2, 1, 0\]"
    with pytest.raises(ValueError, match=want):
        batch.step(a)
    assert np.array_equal(batch.core.pos, pos) and np.array_equal(batch.core.steps, steps)


@pytest.mark.parametrize("shape", [(3, 4), (3, 4, 2), (2, 4, 3), (1, 3, 4, 3)])
def test_batched_env_wrong_action_shape(batch, shape):
    with pytest.raises(ValueError, match=r"actions must have shape \(3, 4, 3\), got"):
        batch.step(np.zeros(shape))


def test_batched_env_non_numeric_actions(batch):
    with pytest.raises(ValueError, match="actions must be numeric"):
        batch.step([["a"] * 3] * 4)


def test_batched_env_clips_out_of_box_actions():
    # an action of 5 flies as 1 (v_max), never faster
    rng = np.random.default_rng(1)
    scenarios = [make_config("random").sample(rng) for _ in range(2)]
    big, unit = U.BatchedEnv(scenarios), U.BatchedEnv(scenarios)
    a = rng.uniform(-1.0, 1.0, (2, 4, 3))
    a[0, :, 2] = 5.0
    a[1, :, 0] = -7.5
    out_big = big.step(a)
    out_unit = unit.step(np.clip(a, -1.0, 1.0))
    assert np.array_equal(big.core.pos, unit.core.pos)
    assert np.array_equal(out_big.reward, out_unit.reward)
    assert np.all(big.core.speed[0] == 3.0)
    assert np.all(out_big.events.step_length <= 3.0 + 1e-12)


def test_core_step_checks_the_action_shape(batch):
    with pytest.raises(ValueError, match=r"actions must have shape \(3, 4, 3\), got \(3, 4\)"):
        batch.core.step(np.zeros((3, 4)))


def test_gym_view_step_before_reset():
    g = gymnasium.make(U.GYM_ID).unwrapped
    with pytest.raises(RuntimeError, match="reset"):
        g.step(np.zeros(12, dtype=np.float32))


# ------------------------------------------------------------------ limits and scenarios


def test_vmin_above_vmax():
    with pytest.raises(ValueError, match=r"v_min=5\.0 must be <= v_max=3\.0"):
        UAVLimits(v_min=5.0, v_max=3.0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"v_min": 0.0}, "v_min must be a finite number > 0"),
        ({"v_max": math.nan}, "v_max must be a finite number > 0"),
        ({"max_turn_deg": 200.0}, "max_turn_deg must be <= 180"),
        ({"max_climb_deg": 90.0}, "max_climb_deg must be < 90"),
        ({"min_turn_radius": -1.0}, "min_turn_radius must be a finite number >= 0"),
        ({"collision_distance": 5.0}, r"collision_distance=5\.0 must be <= safe_distance=4\.0"),
    ],
)
def test_bad_limits(kwargs, match):
    with pytest.raises(ValueError, match=match):
        UAVLimits(**kwargs)


@pytest.mark.parametrize("dt", [0.0, -1.0, math.nan, math.inf])
def test_non_positive_dt_config(dt):
    with pytest.raises(ValueError, match="dt must be a finite number > 0"):
        ScenarioConfig(dt=dt)
    with pytest.raises(ValueError, match="dt must be a finite number > 0"):
        make_config("paper", dt=dt)


@pytest.mark.parametrize("dt", [0.0, -0.5])
def test_non_positive_dt_scenario(dt, make_scenario):
    with pytest.raises(ValueError, match=re.escape(f"dt must be a finite number > 0, got {dt!r}")):
        make_scenario([[10.0, 50.0, 20.0]], [[40.0, 50.0, 20.0]], dt=dt)


def test_start_inside_mountain(make_scenario):
    terrain = Terrain(base_height=0.0, peaks=np.array([[10.0, 50.0, 40.0, 5.0, 5.0]]))
    with pytest.raises(ValueError, match=r"starts\[0\]=.*is inside a mountain"):
        make_scenario([[10.0, 50.0, 20.0]], [[80.0, 50.0, 20.0]], terrain=terrain)


def test_start_too_close_to_terrain(make_scenario):
    terrain = Terrain(base_height=0.0, peaks=np.array([[10.0, 50.0, 17.0, 5.0, 5.0]]))
    with pytest.raises(ValueError, match=r"starts\[0\].*below min_height=5\.0"):
        make_scenario([[10.0, 50.0, 20.0]], [[80.0, 50.0, 20.0]], terrain=terrain)


def test_goal_inside_mountain(make_scenario):
    terrain = Terrain(base_height=0.0, peaks=np.array([[80.0, 50.0, 40.0, 5.0, 5.0]]))
    with pytest.raises(ValueError, match=r"goals\[0\]=.*is inside a mountain"):
        make_scenario([[10.0, 50.0, 20.0]], [[80.0, 50.0, 20.0]], terrain=terrain)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"starts": [[10.0, 50.0, 120.0]]}, r"starts\[0\]=.*lies outside the box"),
        ({"speeds": [5.0]}, r"start_speeds\[0\]=5\.0 outside \[v_min, v_max\]"),
        ({"windows": [[5.0, 2.0]]}, r"windows\[0\]=.*must satisfy 0 <= lo <= hi"),
        ({"max_steps": 0}, "max_steps must be an integer >= 1"),
        ({"arrival_radius": 0.0}, "arrival_radius must be a finite number > 0"),
        ({"mile_weight": 1.5}, r"mile_weight \(k of Eq 10\) must be in \[0, 1\]"),
        ({"oil_per_mile": -1.0}, "oil_per_mile must be a finite number >= 0"),
        ({"lower": (0.0, 0.0, 100.0)}, "must be < upper"),
        ({"goals": [[40.0, 50.0]], "headings": [0.0]}, r"goals must have shape \(1, 3\)"),
    ],
)
def test_bad_scenario_fields(kwargs, match, make_scenario):
    base = {"starts": [[10.0, 50.0, 20.0]], "goals": [[40.0, 50.0, 20.0]]}
    base.update(kwargs)
    starts = base.pop("starts")
    goals = base.pop("goals")
    with pytest.raises(ValueError, match=match):
        make_scenario(starts, goals, **base)


def test_starts_too_close(make_scenario):
    with pytest.raises(ValueError, match=r"starts\[0\] and starts\[1\] are 3\.000 apart"):
        make_scenario([[10.0, 50.0, 20.0], [13.0, 50.0, 20.0]],
                      [[40.0, 40.0, 20.0], [40.0, 60.0, 20.0]])


def test_bad_scenario_graph(make_scenario):
    with pytest.raises(ValueError, match="graph must be balanced"):
        make_scenario([[10.0, 50.0, 20.0], [30.0, 50.0, 20.0]],
                      [[40.0, 40.0, 20.0], [40.0, 60.0, 20.0]], adjacency=[[0, 1], [0, 0]])


# ------------------------------------------------------------------ graphs


def test_non_square_graph():
    g = ((0, 1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1))
    with pytest.raises(ValueError, match=r"graph must be a square matrix, got shape \(3, 4\)"):
        ScenarioConfig(graph=g)


def test_wrong_size_graph():
    g = ((0, 1, 0), (0, 0, 1), (1, 0, 0))
    with pytest.raises(ValueError, match=r"graph must be 4x4 for n_uavs=4"):
        ScenarioConfig(graph=g)


def test_unbalanced_graph():
    g = ((0, 1, 1, 0), (0, 0, 1, 0), (0, 0, 0, 1), (1, 0, 0, 0))
    with pytest.raises(ValueError, match=r"graph must be balanced .*out-degrees \[2\.0, 1\.0"):
        ScenarioConfig(graph=g)


@pytest.mark.parametrize(
    "g, match",
    [
        ("star", "graph must be one of"),
        (((1, 1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1), (1, 0, 0, 0)), "zero diagonal"),
        (((0, -1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1), (1, 0, 0, 0)), "finite and >= 0"),
    ],
)
def test_other_bad_graphs(g, match):
    with pytest.raises(ValueError, match=match):
        make_config("paper", graph=g)


# ------------------------------------------------------------------ presets and overrides


def test_unknown_preset():
    with pytest.raises(ValueError, match=r"unknown preset 'mars'"):
        make_config("mars")
    with pytest.raises(ValueError, match=r"unknown preset 'mars'"):
        U.parallel_env(config="mars")
    with pytest.raises(ValueError, match=r"unknown preset 'mars'"):
        gymnasium.make(U.GYM_ID, config="mars")


def test_unknown_override_field():
    with pytest.raises(ValueError, match=r"unknown ScenarioConfig field\(s\) \['wind'\]"):
        make_config("paper", wind=3.0)
    with pytest.raises(ValueError, match=r"unknown ScenarioConfig field\(s\) \['wind'\]"):
        U.parallel_env(config="random", wind=3.0)


def test_paper_preset_fixed_uav_count():
    with pytest.raises(ValueError, match="the paper preset has 4 UAVs, got n_uavs=6"):
        make_config("paper", n_uavs=6)


def test_bad_config_type_and_render_mode():
    with pytest.raises(TypeError, match="config must be a preset name or a ScenarioConfig"):
        U.parallel_env(config=3)
    with pytest.raises(ValueError, match="render_mode must be None or one of"):
        U.parallel_env(config="paper", render_mode="ascii")


def test_bad_config_fields():
    with pytest.raises(ValueError, match=r"starts must have shape \(n_uavs, 3\) = \(3, 3\)"):
        ScenarioConfig(n_uavs=3)
    with pytest.raises(ValueError, match="n_uavs must be an integer >= 1"):
        make_config("random", n_uavs=0)
    with pytest.raises(ValueError, match=r"windows must have shape \(4, 2\)"):
        make_config("paper", windows=((1.0, 2.0),))
    with pytest.raises(ValueError, match="window_tolerance must be a finite number >= 0"):
        make_config("paper", window_tolerance=-1.0)


def test_impossible_terrain():
    tc = TerrainConfig(n_peaks=60, height_range=(90.0, 100.0), spread_range=(30.0, 40.0),
                       max_tries=2)
    cfg = make_config("paper", terrain=tc)
    with pytest.raises(RuntimeError, match="n_peaks=60"):
        cfg.sample(np.random.default_rng(0))
    e = U.parallel_env(config=cfg)
    with pytest.raises(RuntimeError, match="n_peaks=60"):
        e.reset(seed=0)


def test_impossible_starts():
    cfg = make_config("random", n_uavs=40, max_tries=50)
    with pytest.raises(RuntimeError, match="n_uavs=40"):
        cfg.sample(np.random.default_rng(0))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"n_peaks": -1}, "n_peaks must be an integer >= 0"),
        ({"height_range": (10.0, 5.0)}, "height_range must be finite with low <= high"),
        ({"spread_range": (0.0, 5.0)}, "spread_range must be > 0"),
        ({"max_tries": 0}, "max_tries must be an integer >= 1"),
    ],
)
def test_bad_terrain_config(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TerrainConfig(**kwargs)


# ------------------------------------------------------------------ reset options


def test_reset_scenario_wrong_type_and_size(make_scenario):
    e = U.parallel_env(config="paper")
    with pytest.raises(TypeError, match=r"options\['scenario'\] must be a Scenario"):
        e.reset(options={"scenario": "paper"})
    one = make_scenario([[10.0, 50.0, 20.0]], [[40.0, 50.0, 20.0]])
    with pytest.raises(ValueError, match=r"options\['scenario'\] has n_uavs=1, this env has 4"):
        e.reset(options={"scenario": one})


def paper_with_complete_graph():
    s = make_config("paper").sample(np.random.default_rng(0))
    return replace(s, adjacency=complete_graph(4))


def test_reset_scenario_with_other_graph_degree_rejected():
    e = U.parallel_env(config="paper")
    e.reset(seed=0)
    with pytest.raises(ValueError, match="out-degree"):
        e.reset(options={"scenario": paper_with_complete_graph()})
    # the env stays usable after the rejected scenario
    obs, _ = e.reset(seed=1)
    assert obs["uav_0"].shape == (30,)


def test_env_usable_after_rejected_first_reset():
    """A scenario rejected on the very first reset must not break the env.

    Regression: the first reset used to build the batched core from the rejected
    scenario (out-degree 3) before checking it, so every later valid reset failed with
    "scenario graph has largest out-degree 1, this core was built for 3".
    """
    e = U.parallel_env(config="paper")
    with pytest.raises(ValueError, match="out-degree"):
        e.reset(options={"scenario": paper_with_complete_graph()})
    obs, _ = e.reset(seed=1)
    assert obs["uav_0"].shape == (30,)
