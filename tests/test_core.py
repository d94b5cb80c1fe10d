"""The core's physics and episode logic on constructed scenarios, and PettingZoo == batched."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import uav_timewindow_env as U
from agents.acting.reference import StraightLineAgent, run_episode
from uav_timewindow_env.core import ARRIVED, COLLIDED, CRASHED, FLYING, OUT_OF_BOUNDS, TIMEOUT
from uav_timewindow_env.infos import reward_parts, status_name

# the flat layout of uav_timewindow_env.infos, written out
INFO_KEYS = {
    "arrival_time", "path_length", "fitness", "min_clearance", "min_separation",
    "window_violation", "status", "reward_progress", "reward_step_cost", "reward_clearance",
    "reward_separation", "reward_crash", "reward_arrival", "reward_window", "reward_sync",
}
FULL = np.array([0.0, 0.0, 1.0], dtype=np.float32)  # straight, level, v_max


def head_on(make_scenario, dy: float, x0: float = 40.0, x1: float = 60.0, goals=None, **kw):
    """Two UAVs at y = 50 -/+ dy/2 flying toward each other along x at v_max."""
    starts = [[x0, 50.0 - dy / 2, 50.0], [x1, 50.0 + dy / 2, 50.0]]
    if goals is None:
        goals = [[95.0, 50.0 - dy / 2, 50.0], [5.0, 50.0 + dy / 2, 50.0]]
    return make_scenario(starts, goals, headings=[0.0, math.pi], speeds=[3.0, 3.0], **kw)


# ------------------------------------------------------------------ Eq 12 and Eqs 10-11


def test_path_length_straight_level_vmax(make_scenario, make_env, same_actions):
    s = make_scenario([[10.0, 50.0, 50.0]], [[90.0, 50.0, 50.0]], dt=0.5)
    env, _, _ = make_env(s)
    for _ in range(3):
        _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
    assert infos["uav_0"]["path_length"] == pytest.approx(3 * 3.0 * 0.5, abs=1e-12)
    np.testing.assert_allclose(env.core.pos[0, 0], [14.5, 50.0, 50.0], atol=1e-12)


def test_path_length_is_sum_of_segment_lengths(make_scenario, make_env):
    s = make_scenario([[50.0, 50.0, 50.0]], [[95.0, 95.0, 90.0]])
    env, _, _ = make_env(s)
    acts = [(0.5, 0.3, -1.0), (-1.0, -0.7, 0.2), (1.0, 1.0, 1.0), (0.0, -1.0, 0.0)]
    speeds, total = [], 0.0
    for a in acts:
        before = env.core.pos[0, 0].copy()
        _, _, _, _, infos = env.step({"uav_0": np.array(a, dtype=np.float64)})
        total += float(np.linalg.norm(env.core.pos[0, 0] - before))
        speeds.append(1.0 + (a[2] + 1.0))  # v_min + (a+1)/2 * (3 - 1)
    assert infos["uav_0"]["path_length"] == pytest.approx(total, rel=1e-12)
    assert infos["uav_0"]["path_length"] == pytest.approx(sum(speeds) * 1.0, rel=1e-12)


def test_fitness_eqs_10_11_with_custom_weights(make_scenario, make_env, same_actions):
    k, oil = 0.3, 2.5
    s = make_scenario([[10.0, 50.0, 50.0]], [[90.0, 50.0, 50.0]], dt=0.5,
                      mile_weight=k, oil_per_mile=oil)
    env, _, infos0 = make_env(s)
    assert infos0["uav_0"]["fitness"] == 0.0
    for _ in range(3):
        _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
    mile = 3 * 3.0 * 0.5
    assert infos["uav_0"]["fitness"] == pytest.approx(k * mile + (1 - k) * oil * mile, rel=1e-12)
    # and through a preset config
    env2 = U.parallel_env(preset="paper", mile_weight=0.8, oil_per_mile=4.0)
    env2.reset(seed=0)
    _, _, _, _, infos2 = env2.step(same_actions(env2.agents, [0.0, 0.0, -1.0]))
    for info in infos2.values():
        assert info["path_length"] == pytest.approx(1.0, abs=1e-12)  # v_min * dt
        assert info["fitness"] == pytest.approx(0.8 * 1.0 + 0.2 * 4.0 * 1.0, rel=1e-12)


# ------------------------------------------------------------------ arrival


def test_arrival_time_interpolated_and_segment_cut(make_scenario, make_env, same_actions):
    s = make_scenario([[10.0, 50.0, 20.0]], [[40.0, 50.0, 20.0]], windows=[[9.0, 10.0]])
    env, _, _ = make_env(s)
    for _step in range(1, 10):
        _, _, terms, truncs, infos = env.step(same_actions(env.agents, FULL))
        assert not terms["uav_0"] and not truncs["uav_0"]
        assert math.isinf(infos["uav_0"]["arrival_time"])
        assert status_name(infos["uav_0"]) == "flying"
        assert env.agents == ["uav_0"]
    assert env.core.pos[0, 0, 0] == pytest.approx(37.0)
    _, _rewards, terms, truncs, infos = env.step(same_actions(env.agents, FULL))
    info = infos["uav_0"]
    assert terms["uav_0"] is True and truncs["uav_0"] is False
    assert status_name(info) == "arrived"
    # enters the radius-2 sphere at x = 38, one third into step 10
    assert info["arrival_time"] == pytest.approx(9.0 + 1.0 / 3.0, abs=1e-9)
    assert info["path_length"] == pytest.approx(28.0, abs=1e-9)
    np.testing.assert_allclose(env.core.pos[0, 0], [38.0, 50.0, 20.0], atol=1e-9)
    assert info["window_violation"] == 0.0
    assert env.agents == []


def test_arrival_outside_window_reports_violation(make_scenario, make_env, same_actions):
    s = make_scenario([[10.0, 50.0, 20.0]], [[40.0, 50.0, 20.0]], windows=[[0.0, 5.0]])
    env, _, _ = make_env(s)
    violations = []
    while env.agents:
        _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
        violations.append(infos["uav_0"]["window_violation"])
    # before arrival: lateness so far max(0, t - hi); at arrival: 28/3 - 5
    assert violations[:9] == pytest.approx([max(0.0, t - 5.0) for t in range(1, 10)])
    assert violations[-1] == pytest.approx(28.0 / 3.0 - 5.0, abs=1e-9)
    s_early = make_scenario([[10.0, 50.0, 20.0]], [[40.0, 50.0, 20.0]], windows=[[20.0, 30.0]])
    env, _, _ = make_env(s_early)
    while env.agents:
        _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
    assert infos["uav_0"]["window_violation"] == pytest.approx(20.0 - 28.0 / 3.0, abs=1e-9)


def test_agents_shrink_and_finished_uav_is_frozen(make_scenario, make_env, same_actions):
    s = make_scenario(
        [[10.0, 20.0, 20.0], [10.0, 80.0, 20.0]], [[40.0, 20.0, 20.0], [90.0, 80.0, 20.0]]
    )
    env, obs, infos = make_env(s)
    assert set(obs) == set(infos) == {"uav_0", "uav_1"}
    for _ in range(10):
        obs, rewards, terms, truncs, infos = env.step(same_actions(env.agents, FULL))
    assert terms == {"uav_0": True, "uav_1": False}
    assert env.agents == ["uav_1"]
    frozen = env.core.pos[0, 0].copy()
    obs, rewards, terms, truncs, infos = env.step(same_actions(["uav_1"], FULL))
    assert set(obs) == set(rewards) == set(terms) == set(truncs) == set(infos) == {"uav_1"}
    assert np.array_equal(env.core.pos[0, 0], frozen)
    assert env.core.status[0, 0] == ARRIVED and env.core.status[0, 1] == FLYING


# ------------------------------------------------------------------ separation and collision


def test_head_on_separation_violation_recorded(make_scenario, make_env, same_actions):
    s = head_on(make_scenario, dy=2.0)
    env, _, _ = make_env(s)
    seps = []
    for _ in range(5):
        _, _, terms, _, infos = env.step(same_actions(env.agents, FULL))
        assert not any(terms.values())
        seps.append(infos["uav_0"]["min_separation"])
        assert infos["uav_1"]["min_separation"] == infos["uav_0"]["min_separation"]
    # step 3 ends 2 apart in x (sqrt 8); the closest approach (2.0) is inside step 4
    assert seps[1] == pytest.approx(math.hypot(8.0, 2.0), abs=1e-9)
    assert seps[2] == pytest.approx(math.sqrt(8.0), abs=1e-9)
    assert seps[3] == pytest.approx(2.0, abs=1e-9)
    assert seps[4] == pytest.approx(2.0, abs=1e-9)
    assert [status_name(infos[a]) for a in infos] == ["flying", "flying"]


def test_head_on_collision(make_scenario, make_env, same_actions):
    s = head_on(make_scenario, dy=0.5)
    env, _, _ = make_env(s)
    for _ in range(3):
        _, _, terms, _, _ = env.step(same_actions(env.agents, FULL))
        assert not any(terms.values())
    _, _rewards, terms, truncs, infos = env.step(same_actions(env.agents, FULL))
    assert terms == {"uav_0": True, "uav_1": True}
    assert truncs == {"uav_0": False, "uav_1": False}
    for a in ("uav_0", "uav_1"):
        assert status_name(infos[a]) == "collided"
        assert infos[a]["min_separation"] == pytest.approx(0.5, abs=1e-9)
        assert reward_parts(infos[a])["crash"] == -10.0
    assert env.agents == []
    assert list(env.core.status[0]) == [COLLIDED, COLLIDED]


def test_collision_detected_between_step_endpoints(make_scenario, make_env, same_actions):
    # endpoints of step 4 are 3.04 apart; the closest approach 0.5 is mid-step
    s = head_on(make_scenario, dy=0.5, x0=40.0, x1=61.0)
    env, _, _ = make_env(s)
    for _ in range(3):
        _, _, terms, _, _ = env.step(same_actions(env.agents, FULL))
        assert not any(terms.values())
    _, _, terms, _, infos = env.step(same_actions(env.agents, FULL))
    assert terms == {"uav_0": True, "uav_1": True}
    assert status_name(infos["uav_0"]) == "collided"
    assert infos["uav_0"]["min_separation"] == pytest.approx(0.5, abs=1e-9)


def test_separation_waived_near_own_slots(make_scenario, make_env, same_actions):
    goals = [[53.0, 49.0, 50.0], [47.0, 51.0, 50.0]]
    waived = head_on(make_scenario, dy=2.0, goals=goals, arrival_radius=0.1,
                     separation_waiver_radius=2.0)
    plain = head_on(make_scenario, dy=2.0, goals=goals, arrival_radius=0.1)
    out = {}
    for name, s in (("waived", waived), ("plain", plain)):
        env, _, _ = make_env(s)
        for _ in range(4):
            _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
        out[name] = infos["uav_0"]["min_separation"]
    assert out["plain"] == pytest.approx(2.0, abs=1e-9)
    assert out["waived"] == pytest.approx(math.sqrt(8.0), abs=1e-9)  # step 4 exempt


def test_single_uav_has_infinite_separation(make_scenario, make_env, same_actions):
    s = make_scenario([[10.0, 50.0, 50.0]], [[90.0, 50.0, 50.0]])
    env, _, _ = make_env(s)
    _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
    assert infos["uav_0"]["min_separation"] == math.inf


# ------------------------------------------------------------------ other terminations


def test_out_of_bounds_x_and_z(make_scenario, make_env, same_actions):
    s = make_scenario([[95.0, 50.0, 50.0]], [[10.0, 50.0, 50.0]], headings=[0.0])
    env, _, _ = make_env(s)
    _, _, terms, _, infos = env.step(same_actions(env.agents, FULL))
    assert not terms["uav_0"] and status_name(infos["uav_0"]) == "flying"
    _, _, terms, truncs, infos = env.step(same_actions(env.agents, FULL))
    assert terms["uav_0"] and not truncs["uav_0"]
    assert status_name(infos["uav_0"]) == "out_of_bounds"
    assert env.core.status[0, 0] == OUT_OF_BOUNDS
    assert env.agents == []
    s2 = make_scenario([[50.0, 50.0, 97.0]], [[10.0, 10.0, 50.0]], headings=[0.0])
    env2, _, _ = make_env(s2)
    climb = [0.0, 1.0, 1.0]
    _, _, terms, _, infos = env2.step(same_actions(env2.agents, climb))
    assert not terms["uav_0"]
    assert env2.core.pos[0, 0, 2] == pytest.approx(97.0 + 3.0 * math.sin(math.pi / 4))
    _, _, terms, _, infos = env2.step(same_actions(env2.agents, climb))
    assert terms["uav_0"] and status_name(infos["uav_0"]) == "out_of_bounds"


def test_crash_into_mountain_with_clearance_by_hand(make_scenario, make_env, same_actions):
    terrain = U.Terrain(base_height=0.0, peaks=np.array([[30.0, 50.0, 40.0, 3.0, 3.0]]))
    s = make_scenario([[20.0, 50.0, 10.0]], [[90.0, 50.0, 10.0]], terrain=terrain)
    env, _, infos0 = make_env(s)

    def h(x):
        return 40.0 * math.exp(-(((x - 30.0) / 3.0) ** 2))

    assert infos0["uav_0"]["min_clearance"] == pytest.approx(10.0 - h(20.0), abs=1e-12)
    _, _, terms, _, infos = env.step(same_actions(env.agents, FULL))
    assert not terms["uav_0"]
    assert infos["uav_0"]["min_clearance"] == pytest.approx(10.0 - h(23.0), abs=1e-12)
    _, _, terms, _, infos = env.step(same_actions(env.agents, FULL))
    assert not terms["uav_0"] and status_name(infos["uav_0"]) == "flying"
    assert infos["uav_0"]["min_clearance"] == pytest.approx(10.0 - h(26.0), abs=1e-12)
    assert infos["uav_0"]["min_clearance"] < 5.0  # a violation, not terminal
    _, _, terms, _, infos = env.step(same_actions(env.agents, FULL))
    assert terms["uav_0"]
    assert status_name(infos["uav_0"]) == "crashed"
    assert env.core.status[0, 0] == CRASHED
    assert infos["uav_0"]["min_clearance"] == pytest.approx(10.0 - h(29.0), abs=1e-12)
    assert reward_parts(infos["uav_0"])["crash"] == -10.0


def test_truncation_at_max_steps(make_scenario, make_env, same_actions):
    s = make_scenario([[50.0, 50.0, 50.0]], [[90.0, 50.0, 50.0]], headings=[math.pi],
                      windows=[[0.0, 2.0]], max_steps=5)
    env, _, _ = make_env(s)
    slow = [0.0, 0.0, -1.0]
    for t in range(1, 5):
        _, _, terms, truncs, infos = env.step(same_actions(env.agents, slow))
        assert not terms["uav_0"] and not truncs["uav_0"]
        assert infos["uav_0"]["window_violation"] == pytest.approx(max(0.0, t - 2.0))
    _, _, terms, truncs, infos = env.step(same_actions(env.agents, slow))
    assert truncs == {"uav_0": True}
    assert terms == {"uav_0": False}
    assert status_name(infos["uav_0"]) == "timeout"
    assert infos["uav_0"]["window_violation"] == pytest.approx(3.0)
    assert env.core.status[0, 0] == TIMEOUT
    assert env.agents == []


def test_dive_onto_flat_ground_crashes_just_below_zero(make_scenario, make_env, same_actions):
    # start 6 above flat ground, dive at 45 deg at v_min: dz = -sin(45 deg) per step; the
    # box reaches below the ground so that the crash (not leaving the box) ends the flight
    s = make_scenario([[20.0, 50.0, 6.0]], [[90.0, 50.0, 6.0]], lower=(0.0, 0.0, -10.0))
    env, _, _ = make_env(s)
    dive = [0.0, -1.0, -1.0]
    dz = math.sin(math.radians(45.0))
    for k in range(1, 9):
        _, _, terms, _, infos = env.step(same_actions(env.agents, dive))
        assert not terms["uav_0"], k
        assert infos["uav_0"]["min_clearance"] == pytest.approx(6.0 - k * dz, abs=1e-9)
    assert 0.0 < infos["uav_0"]["min_clearance"] < 0.5
    _, _, terms, _, infos = env.step(same_actions(env.agents, dive))
    assert terms["uav_0"] and status_name(infos["uav_0"]) == "crashed"
    assert infos["uav_0"]["min_clearance"] == pytest.approx(6.0 - 9 * dz, abs=1e-9)
    assert -0.5 < infos["uav_0"]["min_clearance"] < 0.0
    # with the box floor on the ground, going below it leaves the box first
    s2 = make_scenario([[20.0, 50.0, 6.0]], [[90.0, 50.0, 6.0]])
    env2, _, _ = make_env(s2)
    for _ in range(9):
        _, _, terms, _, infos = env2.step(same_actions(env2.agents, dive))
    assert terms["uav_0"] and status_name(infos["uav_0"]) == "out_of_bounds"


@pytest.mark.parametrize("preset", ["paper", "random"])
def test_every_episode_ends_by_max_steps(preset):
    rng = np.random.default_rng(4)
    env = U.parallel_env(preset=preset)
    for seed in range(4):
        env.reset(seed=seed)
        steps = 0
        while env.agents and steps <= env.scenario.max_steps:
            env.step({a: rng.uniform(-1, 1, 3) for a in env.agents})
            steps += 1
        assert not env.agents
        assert steps <= env.scenario.max_steps
        assert not (env.core.status == FLYING).any()


def test_truncation_through_preset(same_actions):
    env = U.parallel_env(preset="paper", max_steps=3)
    env.reset(seed=0)
    for _ in range(3):
        _, _, terms, truncs, infos = env.step(same_actions(env.agents, [0.0, 0.0, -1.0]))
    assert all(truncs.values()) and len(truncs) == 4
    assert not any(terms.values())
    assert {status_name(i) for i in infos.values()} == {"timeout"}
    assert env.agents == []


# ------------------------------------------------------------------ reset and infos


def test_reset_with_scenario_flies_exactly_that_scenario(make_scenario):
    s = make_scenario(
        [[12.0, 34.0, 20.0], [70.0, 20.0, 25.0], [30.0, 80.0, 15.0], [85.0, 85.0, 40.0]],
        [[50.0, 45.0, 50.0], [55.0, 50.0, 50.0], [50.0, 55.0, 50.0], [45.0, 50.0, 50.0]],
        headings=[0.1, 0.2, 0.3, 0.4],
        speeds=[1.0, 1.5, 2.5, 3.0],
        windows=[[1.0, 2.0], [3.0, 4.0], [5.0, 6.0], [7.0, 8.0]],
        max_steps=33,
    )
    env = U.parallel_env(preset="paper")
    env.reset(seed=0, options={"scenario": s})
    assert env.scenario is s
    core = env.core
    assert np.array_equal(core.pos[0], s.starts)
    assert np.array_equal(core.psi[0], s.start_headings)
    assert np.array_equal(core.speed[0], s.start_speeds)
    assert np.array_equal(core.goals[0], s.goals)
    assert np.array_equal(core.windows[0], s.windows)
    assert core.max_steps[0, 0] == 33
    env.reset()
    assert env.scenario is not s
    assert not np.array_equal(env.scenario.starts, s.starts)  # back to the paper starts


def test_infos_always_hold_all_keys(same_actions):
    rng = np.random.default_rng(0)
    for preset in ("paper", "random"):
        env = U.parallel_env(preset=preset)
        _, infos = env.reset(seed=1)
        assert set(infos) == set(env.possible_agents)
        for info in infos.values():
            assert set(info) == INFO_KEYS
            assert set(reward_parts(info)) == set(U.REWARD_PARTS)
            assert math.isinf(info["arrival_time"]) and info["path_length"] == 0.0
        for _ in range(env.scenario.max_steps):
            if not env.agents:
                break
            acts = {a: rng.uniform(-1, 1, 3).astype(np.float32) for a in env.agents}
            _, rewards, _, _, infos = env.step(acts)
            assert set(infos) == set(acts)
            for a, info in infos.items():
                assert set(info) == INFO_KEYS
                assert tuple(info) == U.INFO_KEYS  # the documented order
                assert type(info["status"]) is int
                assert all(type(v) is float for k, v in info.items() if k != "status")
                assert status_name(info) in U.STATUS_NAMES
                assert rewards[a] == pytest.approx(sum(reward_parts(info).values()), abs=1e-9)


def test_reset_restores_state_after_episode(make_scenario, make_env, same_actions):
    s = make_scenario([[10.0, 50.0, 20.0]], [[40.0, 50.0, 20.0]])
    env, obs0, _ = make_env(s)
    while env.agents:
        env.step(same_actions(env.agents, FULL))
    obs1, infos1 = env.reset(options={"scenario": s})
    assert np.array_equal(obs0["uav_0"], obs1["uav_0"])
    assert env.agents == ["uav_0"]
    assert infos1["uav_0"]["path_length"] == 0.0 and status_name(infos1["uav_0"]) == "flying"
    assert env.core.time[0] == 0.0 and env.core.steps[0] == 0


# ------------------------------------------------------------------ reference agent


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_straight_line_agent_arrives_in_window_on_flat_paper(seed, flat_terrain):
    from dataclasses import replace

    env = U.parallel_env(preset="paper")
    env.reset(seed=seed)
    s = replace(env.scenario, terrain=flat_terrain())
    infos = run_episode(env, StraightLineAgent(), options={"scenario": s})
    assert env.scenario is s
    for i, a in enumerate(env.possible_agents):
        info = infos[a]
        assert status_name(info) == "arrived", (a, info)
        lo, hi = s.windows[i]
        assert lo <= info["arrival_time"] <= hi
        assert info["window_violation"] == 0.0


def test_straight_line_agent_on_constructed_flat_scenario(make_scenario):
    s = make_scenario(
        [[10.0, 20.0, 20.0], [90.0, 80.0, 30.0]],
        [[50.0, 48.0, 40.0], [50.0, 52.0, 40.0]],
        headings=[1.0, -2.0],  # not toward the slot: the agent must turn first
        windows=[[30.0, 33.0], [30.0, 33.0]],
        max_steps=80,
    )
    env = U.parallel_env(preset="random", n_uavs=2)
    infos = run_episode(env, StraightLineAgent(), options={"scenario": s})
    for a in env.possible_agents:
        assert status_name(infos[a]) == "arrived"
        assert 30.0 <= infos[a]["arrival_time"] <= 33.0


# ------------------------------------------------------------------ PettingZoo == batched

ACTIONS = arrays(np.float32, st.tuples(st.integers(1, 30), st.just(4), st.just(3)),
                 elements=st.one_of(st.sampled_from([-1.0, 1.0]),
                                    st.floats(-1, 1, width=32)))


@given(seed=st.integers(0, 2**31 - 1), preset=st.sampled_from(["paper", "random"]),
       actions=ACTIONS)
def test_pettingzoo_and_batched_give_identical_trajectories(seed, preset, actions):
    env = U.parallel_env(preset=preset)
    obs, _ = env.reset(seed=seed)
    batch = U.BatchedEnv([env.scenario])
    bobs = batch.reset()
    for i, a in enumerate(env.possible_agents):
        assert np.array_equal(obs[a], bobs[0, i])
    k = 0
    for _ in range(env.scenario.max_steps):
        if not env.agents:
            break
        joint = actions[k % len(actions)].astype(np.float64)
        live = list(env.agents)
        obs, rewards, terms, truncs, infos = env.step(
            {a: actions[k % len(actions), int(a[4:])] for a in live}
        )
        out = batch.step(U.check_actions(joint[None], (1, 4, 3)))
        k += 1
        assert np.array_equal(env.core.pos, batch.core.pos)
        assert np.array_equal(env.core.status, batch.core.status)
        assert np.array_equal(env.core.psi, batch.core.psi)
        for a in live:
            i = int(a[4:])
            assert rewards[a] == float(out.reward[0, i])
            assert np.array_equal(obs[a], out.obs[0, i])
            assert terms[a] == bool(out.terminated[0, i])
            assert truncs[a] == bool(out.truncated[0, i])
            for name in U.REWARD_PARTS:
                assert reward_parts(infos[a])[name] == float(out.parts[name][0, i])
        dead = ~batch.core.flying[0]
        for i in np.flatnonzero(dead):
            assert env.possible_agents[i] not in env.agents
    assert not env.agents  # every episode ends by max_steps
    assert not batch.core.flying.any()


@given(seeds=st.lists(st.integers(0, 2**31 - 1), min_size=2, max_size=3),
       peaks=st.lists(st.integers(0, 7), min_size=3, max_size=3),
       actions=arrays(np.float64, st.tuples(st.integers(1, 20), st.just(4), st.just(3)),
                      elements=st.floats(-1, 1)))
def test_batched_slots_are_independent(seeds, peaks, actions):
    scenarios = [
        U.make_config("random", n_peaks=peaks[j]).sample(np.random.default_rng(sd))
        for j, sd in enumerate(seeds)
    ]
    together = U.BatchedEnv(scenarios)
    alone = [U.BatchedEnv([s]) for s in scenarios]
    for k in range(40):
        a = actions[k % len(actions)]
        out = together.step(np.repeat(a[None], len(scenarios), axis=0))
        for j, e in enumerate(alone):
            o = e.step(a[None])
            np.testing.assert_allclose(together.core.pos[j], e.core.pos[0], rtol=0, atol=1e-9)
            assert np.array_equal(together.core.status[j], e.core.status[0])
            np.testing.assert_allclose(out.reward[j], o.reward[0], rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(out.obs[j], o.obs[0], atol=1e-5)


def test_batched_partial_reset(make_scenario):
    s1 = make_scenario([[10.0, 50.0, 20.0]], [[40.0, 50.0, 20.0]])
    s2 = make_scenario([[80.0, 50.0, 20.0]], [[40.0, 50.0, 20.0]])
    s3 = make_scenario([[50.0, 10.0, 30.0]], [[50.0, 90.0, 30.0]])
    env = U.BatchedEnv([s1, s2])
    a = np.tile(FULL.astype(np.float64), (2, 1, 1))
    for _ in range(3):
        env.step(a)
    moved = env.core.pos[1].copy()
    env.reset([0])
    assert np.array_equal(env.core.pos[0], s1.starts)
    assert np.array_equal(env.core.pos[1], moved)
    assert env.core.steps.tolist() == [0, 3]
    env.reset([1], [s3])
    assert env.core.scenarios[1] is s3
    assert np.array_equal(env.core.pos[1], s3.starts)
    with pytest.raises(ValueError, match="scenarios has 2 entries for 1 reset slots"):
        env.reset([0], [s1, s2])


# ------------------------------------------------------------------ observations by hand


def test_observation_features_by_hand(make_scenario, make_env):
    terrain = U.Terrain(base_height=0.0, peaks=np.array([[30.0, 20.0, 4.0, 5.0, 5.0]]))
    s = make_scenario(
        [[10.0, 20.0, 10.0], [10.0, 80.0, 10.0]], [[40.0, 20.0, 10.0], [70.0, 80.0, 10.0]],
        headings=[0.0, math.pi / 2], speeds=[2.0, 3.0], windows=[[10.0, 14.0], [10.0, 14.0]],
        max_steps=50, terrain=terrain,
    )
    env, obs, _ = make_env(s)
    o = obs["uav_0"].astype(np.float64)
    assert o.shape == (30,)

    def h(x):
        return 4.0 * math.exp(-(((x - 30.0) / 5.0) ** 2))

    # the straight line to the slot, z = 10, probed at x = 15, 20, 25, 30, 35 (s = k / 6):
    # the peak's top at x = 30 is 6 below it; climb needed against s * 30 * tan(45 deg)
    fractions = [k / 6.0 for k in range(1, 6)]
    above_line = max(h(10.0 + 30.0 * f) - 10.0 for f in fractions)
    climb_need = max((h(10.0 + 30.0 * f) - 10.0) / (f * 30.0) for f in fractions)
    assert above_line == pytest.approx(-6.0) and climb_need == pytest.approx(-6.0 / 20.0)

    t_c, horizon = 12.0, 50.0
    want = [
        2 * 10 / 100 - 1, 2 * 20 / 100 - 1, 2 * 10 / 100 - 1,  # position
        1.0, 0.0,  # heading
        0.0,  # climb
        2 * (2.0 - 1.0) / 2.0 - 1,  # speed
        0.3, 0.0, 0.0,  # goal vector
        30.0 / math.sqrt(3 * 100.0**2),  # goal distance
        10.0 / horizon, 14.0 / horizon,  # time to window
        2 * (28.0 / t_c - 1.0) / 2.0 - 1,  # on-time speed
        (28.0 / 2.0 - t_c) / horizon,  # eta error
        (28.0 / 2.0 - t_c) / (4.0 + 2.0),  # eta error at the window's scale (hi - lo + 2 dt)
        (10.0 - h(10.0)) / 20.0,  # clearance, scale E_z / 5
        (10.0 - h(15.0)) / 20.0, (10.0 - h(20.0)) / 20.0, (10.0 - h(30.0)) / 20.0,
        above_line / 20.0, climb_need,  # route_block, route_climb
        0.0, 0.6, 0.0,  # neighbour uav_1: relative position / E
        (0.0 - 2.0) / 6.0, (3.0 - 0.0) / 6.0, 0.0,  # relative velocity / (2 v_max)
        (58.0 / 3.0 - t_c) / horizon,  # its eta error
        1.0,  # flying
    ]
    np.testing.assert_allclose(o, want, atol=1e-6)
    assert o[U.feature_slice("lookahead")][2] < o[U.feature_slice("lookahead")][0]
    # one step later the clock has advanced and the window is nearer
    obs, *_ = env.step({"uav_0": np.array(MID_ACTION), "uav_1": np.array(MID_ACTION)})
    o1 = obs["uav_0"]
    np.testing.assert_allclose(o1[U.feature_slice("time_to_window")], [9 / 50, 13 / 50],
                               atol=1e-6)
    np.testing.assert_allclose(o1[U.feature_slice("position")], [-0.76, -0.6, -0.8], atol=1e-6)


MID_ACTION = [0.0, 0.0, 0.0]


def test_observation_neighbour_flags(make_scenario, make_env):
    s = make_scenario(
        [[10.0, 20.0, 20.0], [98.0, 80.0, 20.0]], [[40.0, 20.0, 20.0], [70.0, 80.0, 20.0]],
        headings=[0.0, 0.0],
    )
    env, obs, _ = make_env(s)
    nb = U.feature_slice("neighbours")
    assert obs["uav_0"][nb][-1] == 1.0
    obs, *_ = env.step({"uav_0": np.array(MID_ACTION), "uav_1": np.array(FULL)})
    assert env.core.status[0, 1] == OUT_OF_BOUNDS
    assert np.array_equal(obs["uav_0"][nb], np.zeros(8, dtype=np.float32))  # failed: zeros
    s2 = make_scenario(
        [[10.0, 20.0, 20.0], [37.0, 80.0, 20.0]], [[90.0, 20.0, 20.0], [40.0, 80.0, 20.0]],
        windows=[[10.0, 14.0], [10.0, 14.0]], max_steps=50,
    )
    env2, _, _ = make_env(s2)
    obs, *_ = env2.step({"uav_0": np.array(MID_ACTION), "uav_1": np.array(FULL)})
    assert env2.core.status[0, 1] == ARRIVED
    o = obs["uav_0"][nb]
    assert o[-1] == 0.5
    # arrived neighbour: its actual arrival time (1/3 s: 1 of 3 to the sphere) in eta_error
    assert o[-2] == pytest.approx((1.0 / 3.0 - 12.0) / 50.0, abs=1e-6)


def test_a_pickled_core_keeps_its_views_and_loads_new_scenarios_as_the_original():
    """The limit columns and the start arrays are views of one block each; a pickle copies
    arrays apart, so the core binds them again (before: a clone's kernel read the limits
    of its last scenario, while a reset wrote the new ones beside them)."""
    import pickle

    from uav_timewindow_env import BatchedEnv, kernels, make_config

    cfg = make_config("random", n_uavs=3)
    rng = np.random.default_rng(4)
    env = BatchedEnv([cfg.sample(rng) for _ in range(2)])
    clone = pickle.loads(pickle.dumps(env))
    core = clone.core
    for name, column in zip(kernels.LIMITS, core._limits, strict=True):
        assert np.shares_memory(getattr(core, name), column), name
    for name in ("start_psi", "start_speed", "start_clearance", "start_goal_dist"):
        assert np.shares_memory(getattr(core, name), core._start_state), name
    new = [cfg.sample(rng) for _ in range(2)]
    assert {s.max_steps for s in new} != {s.max_steps for s in env.core.scenarios}
    a, b = env.reset(None, new), clone.reset(None, new)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(core.max_steps, env.core.max_steps)
    for _ in range(30):
        acts = rng.uniform(-1, 1, (2, 3, 3))
        x, y = env.step(acts), clone.step(acts)
        np.testing.assert_array_equal(x.obs, y.obs)
        np.testing.assert_array_equal(x.reward, y.reward)


def test_a_core_pickled_before_the_start_block_loads():
    """A pickle of a core from before commit edff51e holds the start arrays and no
    ``_start_state``: it loads with the block rebuilt from them, the same as a reset makes
    it."""
    from uav_timewindow_env import BatchedEnv, make_config

    env = BatchedEnv([make_config("paper").sample(np.random.default_rng(i)) for i in range(2)])
    core = env.core
    state = core.__getstate__()
    block = state.pop("_start_state")
    for name in ("start_psi", "start_speed", "start_clearance", "start_goal_dist"):
        state[name] = getattr(core, name).copy()  # as the old pickles held them
    old = object.__new__(type(core))
    old.__setstate__(state)
    np.testing.assert_array_equal(old._start_state, block)
    assert np.shares_memory(old.start_psi, old._start_state)


# ------------------------------------------------------------------ separation at the goal


def test_an_arrived_uav_has_left_the_airspace(make_scenario, make_env):
    """Separation holds between UAVs in flight only (docs/environment.md): UAV 0 arrives
    first and is frozen at (50, 48, 50); UAV 1 then flies past it 2 m away and arrives
    at (52.5, 50, 50), 3.2 m from it, below the safe distance of 4: neither is a
    separation violation, a penalty or a collision."""
    s = make_scenario([[50.0, 40.0, 50.0], [30.0, 50.0, 50.0]],
                      [[50.0, 50.0, 50.0], [54.5, 50.0, 50.0]], speeds=[3.0, 1.0])
    assert s.arrival_radius == 2.0 and s.limits.safe_distance == 4.0
    env, _, _ = make_env(s)
    fast, slow = np.array([0.0, 0.0, 1.0], np.float32), np.array([0.0, 0.0, -1.0], np.float32)
    penalties, last = [], {}
    while env.agents:
        actions = {a: fast if a == "uav_0" else slow for a in env.agents}
        _, _, _, _, infos = env.step(actions)
        penalties += [reward_parts(i)["separation"] for i in infos.values()]
        last.update(infos)
    core = env.unwrapped.core
    assert [status_name(last[a]) for a in ("uav_0", "uav_1")] == ["arrived", "arrived"]
    np.testing.assert_allclose(core.pos[0, 0], [50.0, 48.0, 50.0], atol=1e-9)
    np.testing.assert_allclose(core.pos[0, 1], [52.5, 50.0, 50.0], atol=1e-9)
    assert np.linalg.norm(core.pos[0, 0] - core.pos[0, 1]) == pytest.approx(math.hypot(2.5, 2))
    # while both flew they stayed far apart; after UAV 0 arrived, no pair was checked
    assert min(last[a]["min_separation"] for a in last) > s.limits.safe_distance
    assert penalties and all(p == 0.0 for p in penalties)
