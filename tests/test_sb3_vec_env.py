"""The SB3 VecEnv adapter: SB3's contract per slot, auto-reset, seeding, and agreement
with the PettingZoo env."""

from __future__ import annotations

import numpy as np
import pytest
from optional_deps import require

require("stable_baselines3", "rl")

from stable_baselines3 import PPO  # noqa: E402

from agents.training.sb3_vec_env import UAVVecEnv  # noqa: E402
from uav_timewindow_env import make_config, parallel_env  # noqa: E402


def test_spaces_shapes_and_dtypes_follow_the_vecenv_contract():
    env = UAVVecEnv(3, seed=0)
    assert env.num_envs == 12
    obs = env.reset()
    assert obs.shape == (12, 30) and obs.dtype == np.float32
    assert all(env.observation_space.contains(o) for o in obs)
    obs, rew, done, infos = env.step(np.zeros((12, 3), dtype=np.float32))
    assert obs.shape == (12, 30) and rew.shape == (12,) and done.shape == (12,)
    assert done.dtype == bool and isinstance(infos, list) and len(infos) == 12
    assert all(env.observation_space.contains(o) for o in obs)
    assert env.get_attr("render_mode") == [None] * 12
    assert env.env_is_wrapped(object) == [False] * 12


def test_truncation_sets_timelimit_and_terminal_observation_then_auto_resets():
    env = UAVVecEnv(2, preset=make_config("paper", max_steps=3), seed=1)
    env.reset()
    level = np.tile([0.0, 0.0, 0.0], (8, 1))
    for _ in range(2):
        _, _, done, _ = env.step(level)
        assert not done.any()
    first = env.batch.core.scenarios[0]
    obs, _, done, infos = env.step(level)
    assert done.all()
    for info in infos:
        assert info["TimeLimit.truncated"] is True
        assert info["episode"]["l"] == 3 and info["episode"]["status"] == "timeout"
        assert info["terminal_observation"].shape == (30,)
        assert np.abs(info["terminal_observation"]).sum() > 0
    assert env.batch.core.scenarios[0] is not first  # new scenarios were drawn
    assert np.all(env.batch.core.steps == 0)
    # the returned observations are the new episodes' first ones
    np.testing.assert_array_equal(obs, env.batch.observe().reshape(8, 30))


def test_a_crashed_uav_ends_then_idles_with_zero_observation_and_reward():
    env = UAVVecEnv(1, seed=2)
    env.reset()
    act = np.zeros((4, 3))
    act[0] = [0.0, -1.0, 1.0]  # UAV 0 dives at full speed: terrain crash in a few steps
    for _ in range(20):
        _, _, done, infos = env.step(act)
        if done[0]:
            break
    assert done[0] and not done[1:].any()
    assert infos[0]["TimeLimit.truncated"] is False
    assert infos[0]["episode"]["status"] == "crashed"
    obs, rew, done, infos = env.step(act)
    assert done[0] and infos[0]["idle"] is True and "episode" not in infos[0]
    assert rew[0] == 0.0 and not obs[0].any()
    assert not done[1:].any() and obs[1:].any(axis=1).all()


def test_live_steps_counts_flying_uavs_not_idle_slots():
    """UAV 0 crashes, then idles: from then on each step adds 3 live steps, not 4; over
    the run, live_steps is the samples SB3 counts minus the idle ones."""
    env = UAVVecEnv(1, seed=2)
    env.reset()
    act = np.zeros((4, 3))
    act[0] = [0.0, -1.0, 1.0]
    samples = idle = 0
    for step in range(1, 30):
        before = env.live_steps
        _, _, _, infos = env.step(act)
        samples += 4
        idle += sum(1 for i in infos if i.get("idle"))
        if step == 1:
            assert env.live_steps == 4
        if infos[0].get("idle"):
            assert env.live_steps - before == 3
    assert idle > 0 and env.live_steps == samples - idle


def test_seed_gives_identical_rollouts():
    def rollout(seed):
        env = UAVVecEnv(3, seed=123)
        env.seed(seed)
        out = [env.reset()]
        rng = np.random.default_rng(0)
        for _ in range(60):
            obs, rew, done, _ = env.step(rng.uniform(-1, 1, (12, 3)))
            out += [obs, rew, done]
        return out

    a, b, c = rollout(7), rollout(7), rollout(8)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[0], c[0])


def _stepped(adapter: UAVVecEnv, steps: int) -> tuple[UAVVecEnv, np.random.Generator]:
    """``adapter`` reset and stepped ``steps`` times with seeded random actions, and the
    generator of the actions, to go on with."""
    adapter.reset()
    rng = np.random.default_rng(0)
    for _ in range(steps):
        adapter.step(rng.uniform(-1, 1, (adapter.num_envs, 3)))
    return adapter, rng


def test_set_state_continues_bit_for_bit_across_resets():
    """An adapter given another's get_state() steps on identically, through crashes and
    the auto-resets that draw new scenarios from the restored generator."""
    cfg = make_config("paper", max_steps=15)
    a, rng = _stepped(UAVVecEnv(2, config=cfg, seed=3), 9)
    b = UAVVecEnv(2, config=cfg, seed=99)  # another seed: other scenarios until restored
    b.reset()
    b.set_state(a.get_state())
    resets = 0
    for _ in range(40):
        act = rng.uniform(-1, 1, (8, 3))
        oa, ra, da, ia = a.step(act)
        ob, rb, db, ib = b.step(act)
        np.testing.assert_array_equal(oa, ob)
        np.testing.assert_array_equal(ra, rb)
        np.testing.assert_array_equal(da, db)
        assert [i.get("episode", {}).get("r") for i in ia] == [
            i.get("episode", {}).get("r") for i in ib]
        resets += int(da.all())
    assert resets >= 2  # max_steps 15 in 40 steps: new scenarios were drawn
    np.testing.assert_array_equal(a.batch.core.goals, b.batch.core.goals)
    with pytest.raises(ValueError, match=r"state: core\.\w+ is float64\[2.*has float64\[3"):
        UAVVecEnv(3, config=cfg, seed=0).set_state(a.get_state())


def test_same_trajectories_as_the_pettingzoo_env():
    vec = UAVVecEnv(1, seed=5)
    vec.seed(5)
    vobs = vec.reset()
    pz = parallel_env(preset="paper")
    pobs, _ = pz.reset(options={"scenario": vec.batch.core.scenarios[0]})
    agents = pz.possible_agents
    np.testing.assert_array_equal(vobs, np.stack([pobs[a] for a in agents]))
    rng = np.random.default_rng(1)
    for _ in range(200):
        if not pz.agents:
            break
        act = rng.uniform(-1, 1, (4, 3)).astype(np.float32)
        vobs, vrew, vdone, _ = vec.step(act)
        pobs, prew, pterm, ptrunc, _ = pz.step({a: act[agents.index(a)] for a in pz.agents})
        for a in prew:
            i = agents.index(a)
            assert vrew[i] == pytest.approx(prew[a], rel=0, abs=1e-6)
            assert vdone[i] == (pterm[a] or ptrunc[a])
            if not vdone[i]:
                np.testing.assert_array_equal(vobs[i], pobs[a])


def test_bad_actions_are_rejected_where_they_enter():
    env = UAVVecEnv(1, seed=0)
    env.reset()
    with pytest.raises(ValueError, match=r"actions must have shape \(4, 3\)"):
        env.step(np.zeros((3, 3)))
    bad = np.zeros((4, 3))
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="slot 2"):
        env.step(bad)
    with pytest.raises(ValueError, match="n_scenarios"):
        UAVVecEnv(0)


def test_ppo_learns_through_the_adapter_with_a_seed():
    def train():
        model = PPO("MlpPolicy", UAVVecEnv(4, seed=0), n_steps=32, batch_size=128,
                    n_epochs=2, seed=3, device="cpu")
        model.learn(256)
        return model.policy.state_dict()

    a, b = train(), train()
    for k in a:
        np.testing.assert_array_equal(a[k].numpy(), b[k].numpy())


def test_the_supersuit_route_runs_ppo_to_the_end_of_episodes():
    require("supersuit", "rl")
    from agents.training.supersuit_route import make_supersuit_vec_env

    venv = make_supersuit_vec_env(2)
    assert venv.num_envs == 8
    model = PPO("MlpPolicy", venv, n_steps=128, batch_size=256, n_epochs=1, device="cpu")
    model.learn(1024)  # > 2 episodes of max_steps: the route must reset at episode ends
    assert model.num_timesteps >= 1024


def test_set_state_rebinds_the_views_and_takes_a_state_saved_before_the_start_block():
    """set_state keeps the core's limit columns and start arrays views of their blocks
    (a restored copy beside the block went stale at the next scenario with another
    max_steps), and a state saved without ``core._start_state`` (the format before commit
    edff51e, in checkpoints of runs to resume) continues as the full state does."""
    from uav_timewindow_env import kernels

    cfg = make_config("random", n_uavs=4)
    a, rng = _stepped(UAVVecEnv(2, preset=cfg, seed=3), 5)
    state = a.get_state()
    old = {**state, "arrays": {k: v for k, v in state["arrays"].items()
                               if k != "core._start_state"}}
    clones = []
    for given in (state, old):
        b = UAVVecEnv(2, preset=cfg, seed=99)
        b.reset()
        b.set_state(given)
        core = b.batch.core
        for name, column in zip(kernels.LIMITS, core._limits, strict=True):
            assert np.shares_memory(getattr(core, name), column), name
        assert np.shares_memory(core.start_psi, core._start_state)
        np.testing.assert_array_equal(core._start_state, a.batch.core._start_state)
        clones.append(b)
    steps = set()
    for _ in range(80):  # through auto-resets to new random scenarios
        act = rng.uniform(-1, 1, (8, 3))
        want = a.step(act)
        for b in clones:
            got = b.step(act)
            np.testing.assert_array_equal(got[0], want[0])
            np.testing.assert_array_equal(got[1], want[1])
            np.testing.assert_array_equal(b.batch.core.max_steps, a.batch.core.max_steps)
        steps.add(tuple(a.batch.core.max_steps.ravel()))
    assert len(steps) > 1  # scenarios with other max_steps were loaded
