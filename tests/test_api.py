"""API conformance (PettingZoo, Gymnasium, SB3), determinism, spaces and pickling."""

from __future__ import annotations

import pickle
import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test
from pettingzoo.utils.conversions import parallel_to_aec

import uav_timewindow_env as U
from uav_timewindow_env.infos import reward_parts, status_name

PRESETS = ["paper", "random"]


# ------------------------------------------------------------------ PettingZoo checkers


@pytest.mark.parametrize("preset", PRESETS)
def test_parallel_api_test(preset):
    parallel_api_test(U.parallel_env(preset=preset), num_cycles=200)


@pytest.mark.parametrize("preset", PRESETS)
def test_parallel_seed_test(preset):
    parallel_seed_test(lambda: U.parallel_env(preset=preset), num_cycles=200)


@pytest.mark.parametrize("preset", PRESETS)
def test_aec_api_test(preset):
    api_test(parallel_to_aec(U.parallel_env(preset=preset)), num_cycles=200)


def test_aec_env_factory_api_test():
    env = U.env(preset="random", n_uavs=3)
    api_test(env, num_cycles=100)
    assert U.uav_timewindow_v0.raw_env is U.UAVTimeWindowParallelEnv


# ------------------------------------------------------------------ determinism


def run_episodes(seed: int, preset: str, n_episodes: int = 3):
    env = U.parallel_env(preset=preset)
    rng = np.random.default_rng(seed + 1000)
    record = []
    for ep in range(n_episodes):
        obs, infos = env.reset(seed=seed if ep == 0 else None)
        record.append(("reset", obs, infos))
        for _ in range(env.scenario.max_steps):
            if not env.agents:
                break
            acts = {a: rng.uniform(-1.0, 1.0, 3).astype(np.float32) for a in env.agents}
            record.append(("step", *env.step(acts)))
        assert not env.agents
    return record, env


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("seed", [0, 123])
def test_same_seed_same_everything(preset, seed, equal_outputs):
    rec1, env1 = run_episodes(seed, preset)
    rec2, env2 = run_episodes(seed, preset)
    assert len(rec1) == len(rec2) > 3
    for a, b in zip(rec1, rec2, strict=True):
        assert equal_outputs(a, b)
    assert env1.scenario == env2.scenario


@pytest.mark.parametrize("preset", PRESETS)
def test_float32_actions_fly_as_their_float64_values(preset, equal_outputs):
    """float32 actions reach the step kernel uncast; the same values given as float64
    (or as lists) fly the same episodes to the bit."""
    envs = {kind: U.parallel_env(preset=preset) for kind in ("f32", "f64", "list")}
    outs = {kind: [env.reset(seed=5)] for kind, env in envs.items()}
    rng = np.random.default_rng(9)
    for _ in range(200):
        if not envs["f32"].agents:
            for kind, env in envs.items():
                outs[kind].append(env.reset())
        acts = {a: rng.uniform(-1.2, 1.2, 3).astype(np.float32) for a in envs["f32"].agents}
        outs["f32"].append(envs["f32"].step(acts))
        outs["f64"].append(envs["f64"].step({a: v.astype(np.float64) for a, v in acts.items()}))
        outs["list"].append(envs["list"].step({a: v.tolist() for a, v in acts.items()}))
    for a, b, c in zip(outs["f32"], outs["f64"], outs["list"], strict=True):
        assert equal_outputs(a, b) and equal_outputs(a, c)


def test_equal_outputs_helper_detects_differences(equal_outputs):
    # the comparison used above must be able to fail
    rec, _ = run_episodes(0, "paper", n_episodes=1)
    rec_other, _ = run_episodes(1, "paper", n_episodes=1)
    assert not equal_outputs(rec[0], rec_other[0])
    x = np.zeros(3, dtype=np.float32)
    assert not equal_outputs(x, x.astype(np.float64))
    assert not equal_outputs({"a": 1.0}, {"a": 1.0 + 1e-15})
    assert equal_outputs({"a": [float("nan"), None]}, {"a": [float("nan"), None]})


@pytest.mark.parametrize("preset", PRESETS)
def test_different_seeds_different_terrains(preset):
    env = U.parallel_env(preset=preset)
    terrains = []
    for seed in range(5):
        env.reset(seed=seed)
        terrains.append(env.scenario.terrain)
    for i in range(5):
        for j in range(i + 1, 5):
            assert terrains[i] != terrains[j]
            assert not np.array_equal(terrains[i].peaks, terrains[j].peaks)
    if preset == "random":
        env.reset(seed=0)
        s0 = env.scenario
        env.reset(seed=1)
        assert not np.array_equal(s0.starts, env.scenario.starts)


def test_reset_without_seed_continues_the_stream():
    env = U.parallel_env(preset="paper")
    env.reset(seed=9)
    first = env.scenario
    env.reset()
    second = env.scenario
    assert first != second
    env.reset(seed=9)
    assert env.scenario == first
    env.reset()
    assert env.scenario == second


# ------------------------------------------------------------------ spaces and state


def test_spaces_are_stable_objects_and_match_observations():
    env = U.parallel_env(preset="paper")
    for a in env.possible_agents:
        assert env.observation_space(a) is env.observation_space(a)
        assert env.action_space(a) is env.action_space(a)
        assert env.observation_space(a).dtype == np.float32
        assert env.action_space(a).shape == (3,)
    obs, _ = env.reset(seed=0)
    spaces_before = [env.observation_space(a) for a in env.possible_agents]
    for a, o in obs.items():
        assert o.dtype == np.float32 and env.observation_space(a).contains(o)
    env.step({a: env.action_space(a).sample() for a in env.agents})
    assert [env.observation_space(a) for a in env.possible_agents] == spaces_before
    assert all(
        x is y for x, y in zip(spaces_before, [env.observation_space(a)
                                               for a in env.possible_agents], strict=True)
    )


def test_state_is_concatenated_observations():
    env = U.parallel_env(preset="paper")
    obs, _ = env.reset(seed=0)
    st = env.state()
    assert st.shape == env.state_space.shape == (4 * 30,)
    assert np.array_equal(st, np.concatenate([obs[a] for a in env.possible_agents]))
    obs, *_ = env.step({a: env.action_space(a).sample() for a in env.agents})
    assert np.array_equal(env.state()[:30], obs["uav_0"])


# ------------------------------------------------------------------ Gymnasium / SB3


def test_returned_observations_are_the_users_to_keep():
    env = U.parallel_env(config="paper")
    rng = np.random.default_rng(4)
    kept, copies = [], []
    obs, _ = env.reset(seed=4)
    for _ in range(3):
        while env.agents:
            kept.append(obs)
            copies.append({a: o.copy() for a, o in obs.items()})
            obs, *_ = env.step({a: rng.uniform(-1, 1, 3) for a in env.agents})
        obs, _ = env.reset()
    for got, want in zip(kept, copies, strict=True):  # later steps and resets wrote elsewhere
        assert got.keys() == want.keys()
        for a in got:
            assert np.array_equal(got[a], want[a])


def test_gymnasium_check_env():
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make(U.GYM_ID)
    assert isinstance(env.unwrapped, U.single_agent.UAVTimeWindowEnv)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any checker warning fails the test
        check_env(env.unwrapped)


def test_sb3_check_env():
    from stable_baselines3.common.env_checker import check_env

    env = gymnasium.make(U.GYM_ID, preset="random")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, warn=True)


def test_gymnasium_make_entry_point_in_fresh_process():
    code = (
        "import sys, gymnasium;"
        "assert 'uav_timewindow_env' not in sys.modules;"
        "env = gymnasium.make('uav_timewindow_env:uav_timewindow_env/UAVTimeWindow-v0');"
        "obs, info = env.reset(seed=0);"
        "assert obs.shape == (120,), obs.shape;"
        "out = env.step(env.action_space.sample());"
        "print('OK', type(env.unwrapped).__name__)"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    assert "OK UAVTimeWindowEnv" in res.stdout


def test_import_does_not_pull_heavy_dependencies():
    code = (
        "import sys; import uav_timewindow_env; import agents;"
        "heavy = [m for m in ('torch', 'stable_baselines3', 'matplotlib') if m in sys.modules];"
        "print('HEAVY', heavy)"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    assert "HEAVY []" in res.stdout


def test_gym_view_episode_semantics():
    env = gymnasium.make(U.GYM_ID).unwrapped
    obs, info = env.reset(seed=4)
    assert obs.shape == env.observation_space.shape == (4 * 30,)
    assert set(info["agents"]) == set(env.multi.possible_agents)
    multi = U.parallel_env(preset="paper")
    mobs, _ = multi.reset(seed=4)
    assert np.array_equal(obs, np.concatenate([mobs[a] for a in multi.possible_agents]))
    rng = np.random.default_rng(0)
    done = False
    while not done:
        action = rng.uniform(-1, 1, 12).astype(np.float32)
        live = list(multi.agents)
        _, mr, _mterm, mtrunc, _ = multi.step({a: action[3 * int(a[4:]):3 * int(a[4:]) + 3]
                                               for a in live})
        obs, reward, terminated, truncated, info = env.step(action)
        assert env.observation_space.contains(obs)
        assert reward == pytest.approx(sum(mr.values()), abs=1e-12)
        assert set(info["agents"]) == set(live)
        done = terminated or truncated
        assert done == (not multi.agents)
    assert terminated != truncated
    assert truncated == any(mtrunc.values())
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(12, dtype=np.float32))


def test_gym_view_truncation():
    env = gymnasium.make(U.GYM_ID, max_steps=2).unwrapped
    env.reset(seed=0)
    _, _, term, trunc, _ = env.step(np.tile([0.0, 0.0, -1.0], 4).astype(np.float32))
    assert not term and not trunc
    _, _, term, trunc, info = env.step(np.tile([0.0, 0.0, -1.0], 4).astype(np.float32))
    assert trunc and not term
    assert {status_name(i) for i in info["agents"].values()} == {"timeout"}


# ------------------------------------------------------------------ pickling


def test_env_and_scenario_pickle_and_step_identically(equal_outputs):
    env = U.parallel_env(preset="random")
    env.reset(seed=3)
    rng = np.random.default_rng(1)
    for _ in range(3):
        if env.agents:
            env.step({a: rng.uniform(-1, 1, 3).astype(np.float32) for a in env.agents})
    clone = pickle.loads(pickle.dumps(env))
    assert clone.scenario == env.scenario
    assert clone.agents == env.agents
    assert np.array_equal(clone.core.pos, env.core.pos)
    while env.agents:
        acts = {a: rng.uniform(-1, 1, 3).astype(np.float32) for a in env.agents}
        assert equal_outputs(env.step(acts), clone.step(acts))
    assert clone.agents == []
    # the random streams travel too: the next episodes match
    assert equal_outputs(env.reset(), clone.reset())
    assert clone.scenario == env.scenario
    s = pickle.loads(pickle.dumps(env.scenario))
    assert s == env.scenario and s is not env.scenario


def test_fresh_env_pickles_before_reset():
    env = U.parallel_env(preset="paper")
    clone = pickle.loads(pickle.dumps(env))
    a = env.reset(seed=2)
    b = clone.reset(seed=2)
    assert np.array_equal(a[0]["uav_0"], b[0]["uav_0"])


def test_parallel_env_dicts_are_the_batched_step_while_uavs_end_one_by_one():
    # the same scenario and actions through the PettingZoo env and a BatchedEnv (B = 1):
    # every live agent's entries are the batched step's numbers for its row, in the
    # agents' order, also once some UAVs have ended (actions of ended UAVs: 0 there)
    env = U.parallel_env(preset="random")
    rng = np.random.default_rng(21)
    ended_midway = 0
    for episode in range(12):
        env.reset(seed=episode)
        batch = U.BatchedEnv([env.scenario], env.reward_weights)
        batch.reset()
        while env.agents:
            live = list(env.agents)
            rows = [env.possible_agents.index(a) for a in live]
            acts = {a: rng.uniform(-1, 1, 3).astype(np.float32) for a in live}
            joint = np.zeros((1, 4, 3))
            for a, i in zip(live, rows, strict=True):
                joint[0, i] = acts[a]
            obs, rewards, terms, truncs, infos = env.step(acts)
            out = batch.step(joint)
            assert list(obs) == list(rewards) == list(terms) == list(truncs) == list(infos) == live
            for a, i in zip(live, rows, strict=True):
                assert obs[a].tobytes() == out.obs[0, i].tobytes()
                assert rewards[a] == out.reward[0, i] and type(rewards[a]) is float
                assert terms[a] is bool(out.terminated[0, i])
                assert truncs[a] is bool(out.truncated[0, i])
                parts = reward_parts(infos[a])
                assert parts == {n: out.parts[n][0, i] for n in U.REWARD_PARTS}
                assert infos[a]["path_length"] == batch.core.path_length[0, i]
                assert infos[a]["min_separation"] == batch.core.min_separation[0, i]
            assert env.agents == [a for a in live if not (terms[a] or truncs[a])]
            if 0 < len(env.agents) < len(live) and len(live) < 4:
                ended_midway += 1
    assert ended_midway > 0  # the index path (some UAVs already ended) ran
