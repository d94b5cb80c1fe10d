"""The batched route of ``--engine rllib`` (BatchedEnvRunner): the same per-UAV episodes
as the PettingZoo route on the same seeds, no idle slots, its filter and reward scaler.

Marked ``rllib``: they need ``ray[rllib]`` (the second CI venv).
"""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest

pytestmark = pytest.mark.rllib

from agents.cli import main  # noqa: E402


def _constant_policy(module, action) -> None:
    """The module's deterministic action is ``action`` whatever it observes."""
    import torch

    state = module.state_dict()
    state["pi.net.mlp.0.weight"].zero_()
    bias = state["pi.net.mlp.0.bias"]
    bias[:3] = torch.as_tensor(action)
    bias[3:] = -1.0
    module.load_state_dict(state)


def _flights(episodes) -> dict[bytes, dict]:
    """Every UAV flight of ``episodes`` (single-agent, or the agents of multi-agent ones)
    keyed by its first observation."""
    out = {}
    for ep in episodes:
        for sa in (ep.agent_episodes.values() if hasattr(ep, "agent_episodes") else [ep]):
            obs = np.asarray(sa.get_observations(slice(None)), dtype=np.float32)
            key = obs[0].tobytes()
            assert key not in out
            out[key] = {"obs": obs, "rewards": np.asarray(sa.get_rewards(slice(None))),
                        "terminated": sa.is_terminated, "truncated": sa.is_truncated,
                        "done": sa.is_done}
    return out


def test_both_routes_fly_the_same_per_uav_episodes_on_the_same_seeds(local_ray):
    """Two scenarios at a time, episodes cut at 20 steps (UAVs crash at 7-16 steps, the
    others are truncated): each UAV flight of the PettingZoo route (RLlib's multi-agent
    runner) is a single-agent episode of the batched route with the same observations,
    rewards and end (terminated: no bootstrap; truncated: bootstrapped from its last
    observation, which both hold)."""
    from agents.training.rllib_ppo import RLlibTrainConfig

    runners = {}
    algos = []
    for route in ("pettingzoo", "batched"):
        config = RLlibTrainConfig(route=route, seed=11, num_envs_per_env_runner=2,
                                  train_batch_size=400, batch_size=100, n_epochs=1,
                                  net_arch=(8,), normalize_observations=False,
                                  reward_scaling="none"  # the raw rewards of both routes
                                  ).algorithm_config()
        config.environment(env_config={**config.env_config, "max_steps": 20})
        algo = config.build_algo()
        algos.append(algo)
        runner = algo.env_runner
        module = runner.module["shared"] if route == "pettingzoo" else runner.module
        _constant_policy(module, [0.0, 0.0, 0.0])
        runners[route] = runner
    try:
        pz = _flights(runners["pettingzoo"].sample(num_episodes=4, explore=False))
        batched = _flights(runners["batched"].sample(num_episodes=40, explore=False))
    finally:
        for algo in algos:
            algo.stop()
    done = {k: v for k, v in pz.items() if v["done"]}
    assert len(done) >= 16
    kinds = {(v["terminated"], v["truncated"]) for v in done.values()}
    assert kinds == {(True, False), (False, True)}  # both ends occur
    for key, flight in done.items():
        other = batched[key]
        assert other["terminated"] == flight["terminated"]
        assert other["truncated"] == flight["truncated"]
        assert len(other["rewards"]) == len(flight["rewards"]) == len(flight["obs"]) - 1
        assert np.array_equal(other["obs"], flight["obs"])
        np.testing.assert_allclose(other["rewards"], flight["rewards"], rtol=1e-6, atol=1e-6)
    assert all(v["done"] for v in batched.values())  # num_episodes: finished flights only


def test_no_idle_slot_reaches_the_learner_and_chunks_continue(local_ray):
    """Sampling by timesteps: every step of every episode is a step a UAV flew (the
    batched core's idle observation, all zeros, never appears), the chunk of an
    unfinished flight continues in the next call from its last observation, and the
    counted timesteps are those of the episodes."""
    from agents.training.rllib_ppo import RLlibTrainConfig

    config = RLlibTrainConfig(seed=3, num_envs_per_env_runner=3, train_batch_size=300,
                              batch_size=100, n_epochs=1, net_arch=(8,)).algorithm_config()
    config.environment(env_config={**config.env_config, "max_steps": 25})
    algo = config.build_algo()
    try:
        runner = algo.env_runner
        first = runner.sample(num_timesteps=150, explore=True)
        second = runner.sample(num_timesteps=150, explore=True)
    finally:
        algo.stop()
    for episodes in (first, second):
        assert 150 <= sum(len(e) for e in episodes) < 150 + 12
        for e in episodes:
            obs = np.asarray(e.get_observations(slice(None)))
            assert not (obs == 0).all(axis=1).any()
            assert len(e.get_extra_model_outputs("action_logp")) == len(e)
    unfinished = {e.id_: e for e in first if not e.is_done}
    assert unfinished
    for e in second:
        if e.id_ in unfinished:
            before = unfinished.pop(e.id_)
            assert e.t_started == before.t_started + len(before)
            assert np.array_equal(e.get_observations(0), before.get_observations(-1))
    assert not unfinished  # every cut flight went on


def test_numpy_built_episodes_equal_the_list_built_ones(local_ray):
    """The runner builds its episodes numpy-backed (``episodes_to_numpy``, RLlib's
    default); with ``episodes_to_numpy=False`` it keeps RLlib's list form. Same seed,
    same steps: the same observations, actions, rewards, log-probabilities and ends, and
    the numpy episodes hold copies, not views of the runner's reused buffers."""
    from agents.training.rllib_ppo import RLlibTrainConfig

    sampled = {}
    for to_numpy in (True, False):
        config = RLlibTrainConfig(seed=5, num_envs_per_env_runner=3, train_batch_size=300,
                                  batch_size=100, n_epochs=1, net_arch=(8,)).algorithm_config()
        config.environment(env_config={**config.env_config, "max_steps": 25})
        config.env_runners(episodes_to_numpy=to_numpy)
        algo = config.build_algo()
        try:
            first = algo.env_runner.sample(num_timesteps=150, explore=True)
            algo.env_runner.sample(num_timesteps=150, explore=True)  # reuses the buffers
        finally:
            algo.stop()
        assert all(e.is_numpy == to_numpy for e in first)
        sampled[to_numpy] = first
    assert len(sampled[True]) == len(sampled[False])
    for a, b in zip(sampled[True], sampled[False], strict=True):
        assert (a.is_terminated, a.is_truncated, a.t_started, len(a)) == (
            b.is_terminated, b.is_truncated, b.t_started, len(b))
        assert np.array_equal(a.get_observations(slice(None)),
                              np.stack(b.get_observations(slice(None))))
        assert np.array_equal(a.get_actions(slice(None)), np.stack(b.get_actions(slice(None))))
        assert np.array_equal(a.get_rewards(slice(None)), np.asarray(b.get_rewards(slice(None))))
        for column in ("action_logp", "action_dist_inputs", "weights_seq_no"):
            assert np.array_equal(a.get_extra_model_outputs(column),
                                  np.asarray(b.get_extra_model_outputs(column)))


def test_push_batch_matches_rllibs_per_row_push():
    from ray.rllib.utils.filter import MeanStdFilter

    from agents.training.rllib_batched import push_batch

    rng = np.random.default_rng(0)
    one, many = MeanStdFilter((5,)), MeanStdFilter((5,))
    for rows in (rng.normal(3, 2, (7, 5)), rng.normal(-1, 4, (1, 5)), rng.normal(0, 1, (40, 5))):
        for row in rows:
            one.running_stats.push(row)
            one.buffer.push(row)
        push_batch(many, rows)
    for a, b in ((one.running_stats, many.running_stats), (one.buffer, many.buffer)):
        assert a.num_pushes == b.num_pushes == 48 and a.num_pushes_delta == b.num_pushes_delta
        for name in ("mean_array", "sum_sq_diff_array", "mean_delta_array",
                     "sum_sq_diff_delta_array"):
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-10)


def test_return_scaler_by_hand():
    """Two slots, gamma 0.5, epsilon 0, the statistics and scaled rewards of two steps by
    hand: returns (1, 1), then (2, 0.5) (slot 0's flight ended in step 1, so its return
    restarts: 0 * 0.5 + 2; slot 1's: 1 * 0.5 + 0)."""
    from agents.training.rllib_reward_norm import ReturnScaler, combine

    s = ReturnScaler(gamma=0.5, clip=1e9, epsilon=0.0)
    r1 = s.scale(np.array([0, 1]), np.array([1.0, 1.0]), np.array([True, False]), 2)
    # returns (1, 1): count 1e-4 + 2, mean ~1, var = (1e-4 * 1 + 0 + 1 * 1e-4 * 2 / n) / n
    n = 1e-4 + 2
    var = (1e-4 * 1.0 + 0.0 + 1.0 * 1e-4 * 2 / n) / n
    assert s.stats == pytest.approx((n, 2 / n, var))
    np.testing.assert_allclose(r1, np.array([1.0, 1.0]) / np.sqrt(var), rtol=1e-6)
    r2 = s.scale(np.array([0, 1]), np.array([2.0, 0.0]), np.array([False, False]), 2)
    # slot 0 restarted: return 2; slot 1: 0.5 * 1 + 0 = 0.5
    expected = combine((n, 2 / n, var), (2.0, 1.25, 0.5625))
    assert s.stats == pytest.approx(expected)
    np.testing.assert_allclose(r2, np.array([2.0, 0.0]) / np.sqrt(expected[2]), rtol=1e-6)
    assert combine((2.0, 0.0, 1.0), (2.0, 2.0, 1.0)) == pytest.approx((4.0, 1.0, 2.0))
    clipped = ReturnScaler(gamma=0.5, clip=10.0)
    assert clipped.scale(np.array([1]), np.array([1e6]), np.array([False]), 2)[0] == 10.0
    # merging: the deltas of two runners on top of the common statistics
    state = s.get_state()
    other = ReturnScaler(gamma=0.5)
    other.set_state({**state, "delta": [0, 0, 0]})
    other.scale(np.array([0]), np.array([3.0]), np.array([True]), 2)
    merged = s.merge_states([other.get_state()])
    assert merged["stats"] == pytest.approx(list(combine(tuple(state["stats"]),
                                                         (1.0, 3.0, 0.0))))
    assert merged["delta"] == [0.0, 0.0, 0.0]


def _scaler_count(checkpoint) -> float:
    path = (checkpoint / "env_runner" / "env_to_module_connector" / "ReturnScaler"
            / "state.pkl")
    with path.open("rb") as f:  # this test's own checkpoint
        return pickle.load(f)["stats"][0]


def test_the_reward_scaler_survives_resume(tmp_path, local_ray):
    tiny = ["--engine", "rllib", "--train-batch-size", "400", "--batch-size", "200",
            "--n-epochs", "1", "--net-arch", "8", "--num-envs-per-env-runner", "2",
            "--checkpoint-every", "400", "--reward-scaling", "return_std", "--no-progress"]
    out = tmp_path / "rl"
    assert main(["train", *tiny, "--total-steps", "800", "--out", str(out)]) == 0
    assert json.loads((out / "config.json").read_text())["reward_scaling"] == "return_std"
    done = json.loads((out / "checkpoint" / "progress.json").read_text())["agent_steps"]
    counted = _scaler_count(out / "checkpoint")
    assert counted == pytest.approx(1e-4 + done)  # one return per UAV-step
    assert main(["train", *tiny, "--total-steps", "1600", "--out", str(out), "--resume"]) == 0
    progress = json.loads((out / "checkpoint" / "progress.json").read_text())
    more = progress["agent_steps"]
    assert progress["wall_seconds"] > 0
    assert _scaler_count(out / "checkpoint") == pytest.approx(1e-4 + more)


def test_bench_rllib_rows_count_learner_samples_and_flying_uav_steps(local_ray):
    """``bench rl --engine rllib``'s rows: the adapter's samples include its idle slots
    (a fresh policy's UAVs end at different steps), so its flying UAV-steps are fewer
    than its samples; RLlib's samples are all flying UAV-steps; the table gives both
    ratios."""
    from agents.measuring.bench_rl import bench_rllib
    from agents.measuring.bench_tables import format_rllib_report

    rows = bench_rllib(total_steps=1024, setups=(("batched", 0, 2),), n_envs=2,
                       n_steps=64, batch_size=256, n_epochs=1, rounds=2)
    sb3, rl = rows[("sb3", 0, 2)], rows[("batched", 0, 2)]
    assert 0 < sb3["live_share"] < 1 and sb3["live_rate"] < sb3["rate"]
    assert rl["live_share"] == 1 and rl["live_rate"] == rl["rate"]
    report = format_rllib_report(rows)
    assert "x in learner samples," in report and "x in flying UAV-steps" in report
    assert f"{sb3['live_share']:.0%}" in report
