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
from uav_timewindow_env.scenario import SLOT_MARGIN


@pytest.fixture
def env():
    e = U.parallel_env(preset="paper")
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


def test_actions_of_ended_agents_are_ignored_and_live_ones_still_checked(make_scenario):
    # uav_1 arrives in its first step (its slot 1 ahead, inside the arrival radius 2);
    # from then on its action is ignored, whatever it is, and the others' are checked
    s = make_scenario([[10.0, 10.0, 20.0], [50.0, 50.0, 20.0], [90.0, 10.0, 20.0]],
                      [[90.0, 90.0, 20.0], [51.0, 50.0, 20.0], [10.0, 90.0, 20.0]])
    e = U.parallel_env(preset="random", n_uavs=3)
    e.reset(seed=0, options={"scenario": s})
    _, _, terms, _, _ = e.step({a: np.zeros(3) for a in e.agents})
    assert terms == {"uav_0": False, "uav_1": True, "uav_2": False}
    assert e.agents == ["uav_0", "uav_2"]
    pos = e.core.pos.copy()
    acts = {"uav_0": np.zeros(3), "uav_1": np.array([np.nan, "x", 0.0]),
            "uav_2": np.array([0.0, 0.0, np.inf])}
    with pytest.raises(ValueError, match=r"actions\['uav_2'\] must be finite"):
        e.step(acts)
    assert np.array_equal(e.core.pos, pos) and e.core.steps[0] == 1
    with pytest.raises(KeyError, match=r"missing live agent.*uav_2"):
        e.step({"uav_0": np.zeros(3), "uav_1": np.zeros(3)})
    acts["uav_2"] = np.zeros(3)
    obs, rewards, *_ = e.step(acts)  # uav_1's garbage is ignored
    assert list(obs) == list(rewards) == ["uav_0", "uav_2"] and e.core.steps[0] == 2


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
    e = U.parallel_env(preset="paper", max_steps=1)
    e.reset(seed=0)
    e.step(good(e))
    assert e.agents == []
    with pytest.raises(RuntimeError, match="after the episode ended"):
        e.step({})


def test_step_before_reset():
    e = U.parallel_env(preset="paper")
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
        U.parallel_env(preset="mars")
    with pytest.raises(ValueError, match=r"unknown preset 'mars'"):
        gymnasium.make(U.GYM_ID, preset="mars")


def test_unknown_override_field():
    with pytest.raises(ValueError, match=r"unknown ScenarioConfig field\(s\) \['wind'\]"):
        make_config("paper", wind=3.0)
    with pytest.raises(ValueError, match=r"unknown ScenarioConfig field\(s\) \['wind'\]"):
        U.parallel_env(preset="random", wind=3.0)


def test_paper_preset_fixed_uav_count():
    with pytest.raises(ValueError, match="the paper preset has 4 UAVs, got n_uavs=6"):
        make_config("paper", n_uavs=6)


def test_bad_config_type_and_render_mode():
    with pytest.raises(TypeError, match="preset must be a preset name or a ScenarioConfig"):
        U.parallel_env(preset=3)
    with pytest.raises(ValueError, match="render_mode must be None or one of"):
        U.parallel_env(preset="paper", render_mode="ascii")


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
    e = U.parallel_env(preset=cfg)
    with pytest.raises(RuntimeError, match="n_peaks=60"):
        e.reset(seed=0)


def test_a_terrain_that_fails_once_is_drawn_again(monkeypatch):
    """One draw whose peaks cannot be placed (about one in 10,000 of swarm16) redraws
    the goal, the starts and the terrain from where the generator stands: same seed, same
    scenario; a draw that succeeds at once is unchanged; after SCENARIO_REDRAWS failures
    the error names the count."""
    from uav_timewindow_env.scenario import SCENARIO_REDRAWS
    from uav_timewindow_env.terrain import PeakPlacementError

    cfg = make_config("random")
    first = cfg.sample(np.random.default_rng(5))
    original = TerrainConfig.sample
    calls = []

    def fails_first(self, rng, *args):
        calls.append(1)
        if len(calls) == 1:
            rng.random(7)  # a failed draw takes numbers from the generator
            raise PeakPlacementError("could not place peak 1 of n_peaks=6 (test)")
        return original(self, rng, *args)

    monkeypatch.setattr(TerrainConfig, "sample", fails_first)
    rng = np.random.default_rng(5)
    cfg.sample(rng)
    cfg.sample(rng)
    assert len(calls) == 3  # one failure redrawn, then the next sample() at once
    calls.clear()
    a = cfg.sample(np.random.default_rng(5))
    calls.clear()
    b = cfg.sample(np.random.default_rng(5))
    assert np.array_equal(a.starts, b.starts) and np.array_equal(a.terrain.peaks, b.terrain.peaks)
    assert not np.array_equal(a.starts, first.starts)  # a redraw, from where rng stood

    def always_fails(self, rng, *args):
        raise PeakPlacementError("could not place peak 6 of n_peaks=6 (test)")

    monkeypatch.setattr(TerrainConfig, "sample", always_fails)
    with pytest.raises(PeakPlacementError, match=f"in each of {SCENARIO_REDRAWS} draws"):
        cfg.sample(np.random.default_rng(5))


def test_impossible_starts():
    cfg = make_config("random", n_uavs=20, max_tries=19)  # 19 draws cannot give 20 starts
    with pytest.raises(RuntimeError, match="n_uavs=20"):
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
    e = U.parallel_env(preset="paper")
    with pytest.raises(TypeError, match=r"options\['scenario'\] must be a Scenario"):
        e.reset(options={"scenario": "paper"})
    one = make_scenario([[10.0, 50.0, 20.0]], [[40.0, 50.0, 20.0]])
    with pytest.raises(ValueError, match=r"options\['scenario'\] has n_uavs=1, this env has 4"):
        e.reset(options={"scenario": one})


def paper_with_complete_graph():
    s = make_config("paper").sample(np.random.default_rng(0))
    return replace(s, adjacency=complete_graph(4))


def test_reset_scenario_with_other_graph_degree_rejected():
    e = U.parallel_env(preset="paper")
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
    e = U.parallel_env(preset="paper")
    with pytest.raises(ValueError, match="out-degree"):
        e.reset(options={"scenario": paper_with_complete_graph()})
    obs, _ = e.reset(seed=1)
    assert obs["uav_0"].shape == (30,)


# ------------------------------------------------------------------ input at the edges (issue 13)


def test_goal_slots_closer_than_safe_distance_refused():
    # 8 slots on the radius-5 circle are 3.827 apart, below the safe distance of 4 plus
    # the slots' margin of 1% (4.04 on a radius of 5.2785)
    want = (r"goal_slot_radius=5 puts the n_uavs=8 goal slots 3\.827 apart, below"
            r" safe_distance=4 plus the slots' margin SLOT_MARGIN=1% \(4\.040\); use"
            r" goal_slot_radius >= 5\.279")
    with pytest.raises(ValueError, match=want):
        make_config("random", n_uavs=8, goal_slot_radius=5.0)
    # the radius that puts 12 slots exactly safe_distance apart leaves no margin: refused
    with pytest.raises(ValueError, match=r"n_uavs=12 goal slots 4\.000 apart, below"
                                         r" safe_distance=4 plus the slots' margin"):
        make_config("random", n_uavs=12, goal_slot_radius=4.0 / (2 * math.sin(math.pi / 12)))
    # the radius the message names is accepted
    assert make_config("random", n_uavs=8, goal_slot_radius=5.279).slot_radius == 5.279
    with pytest.raises(ValueError, match="goal_slot_radius=5 puts the n_uavs=32"):
        U.parallel_env("random", n_uavs=32, goal_slot_radius=5.0)


@pytest.mark.parametrize("n_uavs, radius", [(4, 5.0), (7, 5.0), (8, 5.2785), (12, 7.8047),
                                            (32, 20.6086)])
def test_default_slot_radius_widens_with_n_uavs(n_uavs, radius):
    # 4.04 / (2 sin(pi / n)) by hand: 8 UAVs 4.04 / 0.765367 = 5.2785, 12: 4.04 / 0.517638
    cfg = make_config("random", n_uavs=n_uavs, n_peaks=0, min_start_goal_distance=20.0)
    assert cfg.slot_radius == pytest.approx(radius, abs=1e-4)
    s = cfg.sample(np.random.default_rng(0))
    d = np.linalg.norm(s.goals[:, None] - s.goals[None], axis=-1)
    d[np.diag_indices(n_uavs)] = np.inf
    assert d.min() >= s.limits.safe_distance  # as computed, no tolerance: the margin holds
    if n_uavs >= 8:  # widened: the nearest slots lie safe_distance plus the margin apart
        assert d.min() == pytest.approx((1 + SLOT_MARGIN) * s.limits.safe_distance, rel=1e-12)


def test_slot_circle_outside_the_box_refused():
    with pytest.raises(ValueError, match=r"goal slot radius 77\.167.*n_uavs=120.*outside the box"):
        make_config("random", n_uavs=120)
    with pytest.raises(ValueError, match=r"goal slot radius .*outside the box"):
        make_config("paper", goal=(50.0, 3.0, 50.0))


def test_zero_slot_radius_still_allowed_for_many_uavs():
    assert make_config("random", n_uavs=12, goal_slot_radius=0.0).slot_radius == 0.0


@pytest.mark.parametrize("kwargs, want", [
    ({"dt": 1e-9}, r"max_steps=2,000,000,000 \(derived: 2 \* latest window end at least 1"
                   r" \(window_tolerance\) / dt=1e-09\) exceeds MAX_STEPS=1,000,000"),
    ({"windows": ((0.0, 1e9),) * 4}, r"max_steps=2,000,000,000 \(derived: 2 \* latest window"
                                     r" end 1e\+09 \(the windows\) / dt=1\) exceeds MAX_STEPS"),
    ({"window_center": 1e9}, r"max_steps=2,000,000,002 .*\(window_center \+ window_tolerance\)"
                             r" .*exceeds MAX_STEPS"),
    ({"max_steps": 10**7}, r"max_steps=10,000,000 \(given\) exceeds MAX_STEPS"),
])
def test_max_steps_bounded(kwargs, want):
    with pytest.raises(ValueError, match=want):
        make_config("paper", **kwargs)


def test_max_steps_bounded_at_sample_time():
    # a derived window found only when sampling: dt small enough for the config check
    cfg = make_config("paper", dt=3e-6)
    with pytest.raises(ValueError, match=r"max_steps=[\d,]+ \(derived: 2 \* latest window end"
                                         r" [\d.]+ / dt=3e-06\) exceeds MAX_STEPS"):
        cfg.sample(np.random.default_rng(0))


def test_scenario_max_steps_bounded(make_scenario):
    with pytest.raises(ValueError, match=r"max_steps=2,000,000 \(given\) exceeds MAX_STEPS"):
        make_scenario([[10.0, 50.0, 20.0]], [[40.0, 50.0, 20.0]], max_steps=2_000_000)


@pytest.mark.parametrize("options", ["str", 3, ["scenario"]])
def test_options_not_a_dict(options):
    e = U.parallel_env("paper")
    with pytest.raises(TypeError, match="options must be a dict or None, got"):
        e.reset(seed=0, options=options)
    g = gymnasium.make(U.GYM_ID)
    with pytest.raises(TypeError, match="options must be a dict or None, got"):
        g.reset(seed=0, options=options)


@pytest.mark.parametrize("field", ["n_uavs", "max_steps", "max_tries"])
def test_bool_is_not_an_integer(field):
    with pytest.raises(ValueError, match=f"{field} must be an integer >= 1.*got True"):
        make_config("random", **{field: True})
    with pytest.raises(ValueError, match=f"{field} must be an integer >= 1.*got True"):
        U.parallel_env("random", **{field: True})
    with pytest.raises(ValueError, match=f"{field} must be an integer >= 1.*got True"):
        gymnasium.make(U.GYM_ID, preset="random", **{field: True})


@pytest.mark.parametrize("field, minimum", [("n_peaks", 0), ("max_tries", 1)])
def test_terrain_bool_is_not_an_integer(field, minimum):
    with pytest.raises(ValueError, match=f"{field} must be an integer >= {minimum}, got True"):
        TerrainConfig(**{field: True})


@pytest.mark.parametrize("seed", [np.int64(3), np.int32(3), np.uint8(3)])
def test_numpy_integer_seeds_accepted(seed):
    e = U.parallel_env("paper")
    want, _ = e.reset(seed=3)
    got, _ = e.reset(seed=seed)
    assert all(np.array_equal(want[a], got[a]) for a in want)
    g = gymnasium.make(U.GYM_ID)
    want_g, _ = g.reset(seed=3)
    got_g, _ = g.reset(seed=seed)
    assert np.array_equal(want_g, got_g)


@pytest.mark.parametrize("seed", [-1, 1.5, "3", True])
def test_bad_reset_seeds(seed):
    with pytest.raises(ValueError, match="seed must be None or an integer >= 0, got"):
        U.parallel_env("paper").reset(seed=seed)
    with pytest.raises(ValueError, match="seed must be None or an integer >= 0, got"):
        gymnasium.make(U.GYM_ID).reset(seed=seed)


@pytest.mark.parametrize("seed", [-1, 2.5, "x", True])
def test_minimize_bad_seed_names_seed(seed):
    from baselines.optimizers.minimize import minimize

    with pytest.raises(ValueError, match="seed must be None, an integer >= 0 or a numpy"
                                         " Generator, got"):
        minimize(lambda x: (x**2).sum(axis=1), np.full(2, -1.0), np.full(2, 1.0), seed=seed,
                 max_iters=2)


def test_batched_env_mixed_uav_counts():
    rng = np.random.default_rng(0)
    four = make_config("paper").sample(rng)
    six = make_config("random", n_uavs=6).sample(rng)
    with pytest.raises(ValueError, match=r"scenarios\[1\] has n_uavs=6, the batch has n_uavs=4"):
        U.BatchedEnv([four, six])
    b = U.BatchedEnv([four, four])
    with pytest.raises(ValueError, match=r"scenarios\[0\] has n_uavs=6, the batch has n_uavs=4"):
        b.reset([1], [six])
    with pytest.raises(TypeError, match=r"scenarios\[1\] must be a Scenario, got str"):
        U.BatchedEnv([four, "paper"])
    # a mixed graph degree is refused before any slot changes
    with pytest.raises(ValueError, match=r"scenarios\[1\] has a communication graph of largest"
                                         r" out-degree 3, the batch has 1"):
        U.BatchedEnv([four, paper_with_complete_graph()])


@pytest.mark.parametrize("index, want", [
    ([5], r"index must hold slots in \[0, 2\] \(n_envs=3\), got \[5\]"),
    ([-1], r"index must hold slots in \[0, 2\] \(n_envs=3\), got \[-1\]"),
    ([0.5], r"index must be a 1-D sequence of integer slot numbers, got \[0\.5\]"),
    ([[0, 1]], "index must be a 1-D sequence of integer slot numbers"),
])
def test_batched_env_bad_reset_index(batch, index, want):
    pos = batch.core.pos.copy()
    with pytest.raises(ValueError, match=want):
        batch.reset(index)
    assert np.array_equal(batch.core.pos, pos)


def test_goal_below_the_box_names_the_goal():
    with pytest.raises(ValueError, match=r"goal=\[50\.0, 50\.0, -5\.0\] lies outside the box"
                                         r" lower=\[0\.0, 0\.0, 0\.0\]"):
        make_config("paper", goal=(50.0, 50.0, -5.0))
    with pytest.raises(ValueError, match=r"starts\[1\]=\[10\.0, 90\.0, 120\.0\] lies outside"):
        make_config("paper", starts=((10.0, 10.0, 10.0), (10.0, 90.0, 120.0),
                                     (90.0, 10.0, 10.0), (90.0, 90.0, 10.0)))


def test_positional_preset_as_the_docstring_shows():
    from uav_timewindow_env import uav_timewindow_v0

    e = U.parallel_env("random", n_uavs=6)
    assert e.config.name == "random" and len(e.possible_agents) == 6
    assert uav_timewindow_v0.env("random", n_uavs=3).possible_agents == [
        "uav_0", "uav_1", "uav_2"]


def test_config_keyword_is_a_deprecated_alias_of_preset():
    with pytest.warns(DeprecationWarning, match="config= is deprecated; use preset="):
        e = U.parallel_env(config="random", n_uavs=5)
    assert e.config == U.parallel_env(preset="random", n_uavs=5).config
    with pytest.warns(DeprecationWarning, match="config= is deprecated"):
        g = gymnasium.make(U.GYM_ID, config="random")
    assert g.unwrapped.multi.config.name == "random"
    with pytest.raises(TypeError, match="give preset= or its deprecated alias config=, not"):
        U.parallel_env(preset="random", config="paper")


BAD_VALUES = {"complex": np.array([0.5 + 1j, 0.0, 0.0]), "strings": np.array(["0.5", "0", "0"]),
              "string": "0.5"}


@pytest.mark.parametrize("kind", list(BAD_VALUES))
def test_complex_or_string_actions_refused(env, kind):
    acts = good(env)
    acts["uav_1"] = BAD_VALUES[kind]
    with pytest.raises(ValueError, match=r"actions\['uav_1'\] must be numeric \(real floats or"
                                         r" integers\), got dtype"):
        env.step(acts)
    assert env.core.steps[0] == 0


@pytest.mark.parametrize("dtype", [complex, str])
def test_gym_and_batched_refuse_non_real_actions(batch, dtype):
    g = gymnasium.make(U.GYM_ID).unwrapped
    g.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must be numeric \(real floats or integers\)"):
        g.step(np.zeros(12).astype(dtype))
    with pytest.raises(ValueError, match=r"actions must be numeric .*of shape \(3, 4, 3\)"):
        batch.step(np.zeros((3, 4, 3)).astype(dtype))
    assert batch.core.steps.tolist() == [0, 0, 0]


def test_integer_actions_still_accepted(env):
    env.step({a: np.array([1, 0, -1]) for a in env.agents})
    assert env.core.steps[0] == 1


def test_a_derived_episode_length_past_float_range_is_the_max_steps_error():
    # 2 * (1e308 + 1) / dt overflows to inf: refused in one line, not an OverflowError
    with pytest.raises(ValueError, match=r"max_steps=inf \(derived"):
        U.make_config("random", window_center=1e308)
