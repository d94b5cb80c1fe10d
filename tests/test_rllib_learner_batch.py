"""The batched route's learner batch (``learner_batch="flights"``) is RLlib's own, and the
env runner's shortcuts (episode metrics of the last window only, a frozen heap) change
no number RLlib reports.

Marked ``rllib``: they need ``ray[rllib]`` (the second CI venv).
"""

from __future__ import annotations

import copy
import gc

import numpy as np
import pytest

pytestmark = pytest.mark.rllib


def _episodes_layout(rng, n_episodes):
    lengths = rng.integers(1, 40, n_episodes)
    n = int((lengths + 1).sum())
    last = np.cumsum(lengths + 1) - 2
    terminated = rng.random(n_episodes) < 0.6
    term, trunc = np.zeros(n, bool), np.zeros(n, bool)
    term[last], trunc[last] = terminated, ~terminated
    return lengths, term, trunc


def test_value_targets_are_rllibs_bit_for_bit():
    """Random batches of 1-29 episodes of 1-39 steps (some of one step), each ended by a
    termination or a truncation, random values and rewards: the vectorised recursion
    gives RLlib's float32 targets exactly."""
    from ray.rllib.utils.postprocessing.value_predictions import compute_value_targets

    from agents.training.rllib_learner_batch import value_targets

    rng = np.random.default_rng(0)
    for _ in range(100):
        lengths, term, trunc = _episodes_layout(rng, rng.integers(1, 30))
        values = (3 * rng.normal(size=len(term))).astype(np.float32)
        rewards = rng.normal(size=len(term)).astype(np.float32)
        rewards[np.cumsum(lengths + 1) - 1] = 0.0  # the phantom rows' reward
        for gamma, lam in [(0.99, 0.95), (1.0, 1.0), (0.9, 0.0)]:
            want = compute_value_targets(values=values, rewards=rewards, terminateds=term,
                                         truncateds=trunc, gamma=gamma, lambda_=lam)
            got = value_targets(values, rewards, term, trunc, lengths, gamma, lam)
            assert got.dtype == want.dtype == np.float32
            assert np.array_equal(got, want)


def test_a_one_step_episode_by_hand():
    """Two episodes of one step, gamma 0.5, lambda 1: the first terminated (r 1, V 0.5;
    its phantom row V 4), the second truncated (r 2, V 1; its phantom row, the
    bootstrap, V 3). Each phantom row's advantage reaches into the next row, as in
    RLlib's recursion over the flat batch."""
    from agents.training.rllib_learner_batch import value_targets

    # rows: first episode's step and phantom row, second episode's step and phantom row
    values = np.array([0.5, 4.0, 1.0, 3.0], np.float32)
    rewards = np.array([1.0, 0.0, 2.0, 0.0], np.float32)
    term = np.array([True, False, False, False])
    trunc = np.array([False, False, True, False])
    got = value_targets(values, rewards, term, trunc, np.array([1, 1]), 0.5, 1.0)
    # e0 s0: delta = 1 - 0.5 = 0.5 (terminated: no bootstrap), A = 0.5, target = 1
    # e1 s0: delta = 2 + 0.5 * 3 - 1 = 2.5 (truncated: bootstrap), A = 2.5, target = 3.5
    # e0 phantom: delta = 0 + 0.5 * 1 - 4 = -3.5, A = -3.5 + 0.5 * 2.5 = -2.25, target 1.75
    # e1 phantom (last row): delta = 0 + 0.5 * 0 - 3 = -3, A = -3, target 0
    assert np.array_equal(got, np.array([1.0, 1.75, 3.5, 0.0], np.float32))


@pytest.mark.parametrize("max_steps", [None, 7], ids=["terminations", "truncations"])
def test_the_flights_batch_is_rllibs_default_pipelines_batch(local_ray, max_steps):
    """Episodes sampled by the batched runner (flights that crash or arrive, flights the
    env truncates at ``max_steps``, chunks cut at the end of ``sample()``): the batch of
    :class:`FlightsToTrainBatch` equals the one RLlib's default learner pipeline builds
    from copies of the same episodes, column by column, in the same order and dtype,
    advantages and value targets included."""
    import torch

    from agents.training.rllib_learner_batch import FlightsToTrainBatch
    from agents.training.rllib_ppo import RLlibTrainConfig

    config = RLlibTrainConfig(num_envs_per_env_runner=4, train_batch_size=600,
                              batch_size=200, net_arch=(16,), learner_batch="rllib")
    algo_config = config.algorithm_config()
    if max_steps:
        algo_config.environment(env_config={**algo_config.env_config, "max_steps": max_steps})
    algo = algo_config.build_algo()
    try:
        learner = algo.learner_group._learner
        runner = algo.env_runner_group.local_env_runner
        kinds = set()
        for _ in range(3):
            episodes = runner.sample(num_timesteps=600, explore=True)
            kinds |= {(e.is_terminated, e.is_truncated) for e in episodes}
            want = learner._learner_connector(
                rl_module=learner.module, batch={}, episodes=copy.deepcopy(episodes),
                shared_data={}, metrics=learner.metrics)["default_policy"]
            lengths = [len(e) for e in episodes]
            got = FlightsToTrainBatch(gamma=config.gamma, lambda_=config.gae_lambda)(
                rl_module=learner.module, batch={}, episodes=episodes,
                shared_data={})["default_policy"]
            assert [len(e) for e in episodes] == lengths  # the episodes are left alone
            assert list(got) == list(want)
            for column in want:
                assert got[column].dtype == want[column].dtype, column
                assert torch.equal(got[column], want[column]), column
            _check_without_bootstrap_rows(learner, episodes, want, config)
    finally:
        algo.stop()
    # chunks (neither flag) always; terminations, and env truncations when cut short
    assert (False, False) in kinds and (True, False) in kinds
    assert ((False, True) in kinds) == bool(max_steps)


def _check_without_bootstrap_rows(learner, episodes, want, config) -> None:
    """``bootstrap_rows=False``: RLlib's batch ``want`` without its phantom rows and its
    loss mask, the same value targets on the real rows, and the advantages (targets
    minus the module's values) standardised over the real rows only."""
    import torch
    from ray.rllib.core.columns import Columns
    from ray.rllib.evaluation.postprocessing import Postprocessing

    from agents.training.rllib_learner_batch import FlightsToTrainBatch

    got = FlightsToTrainBatch(gamma=config.gamma, lambda_=config.gae_lambda,
                              bootstrap_rows=False)(
        rl_module=learner.module, batch={}, episodes=episodes,
        shared_data={})["default_policy"]
    real = want[Columns.LOSS_MASK]
    assert int(real.sum()) == sum(len(e) for e in episodes) < len(real)
    assert list(got) == [c for c in want if c != Columns.LOSS_MASK]
    adv = Postprocessing.ADVANTAGES
    for column in got:
        assert got[column].dtype == want[column].dtype, column
        if column != adv:
            assert torch.equal(got[column], want[column][real]), column
    with torch.no_grad():
        values = learner.module["default_policy"].compute_values(want).numpy()[real.numpy()]
    raw = want[Postprocessing.VALUE_TARGETS].numpy()[real.numpy()] - values
    np.testing.assert_allclose(got[adv].numpy(), (raw - raw.mean()) / raw.std(),
                               rtol=1e-5, atol=1e-6)


def test_learner_batch_defaults_and_refusals():
    from agents.training.rllib_ppo import RLlibTrainConfig

    assert RLlibTrainConfig().learner_batch == "flights"
    assert RLlibTrainConfig(route="pettingzoo").learner_batch == "rllib"
    config = RLlibTrainConfig().algorithm_config()
    assert config.add_default_connectors_to_learner_pipeline is False
    assert config._learner_connector is not None
    rllib = RLlibTrainConfig(learner_batch="rllib").algorithm_config()
    assert rllib.add_default_connectors_to_learner_pipeline is True
    assert rllib._learner_connector is None
    with pytest.raises(ValueError, match="learner_batch='flights' needs route='batched'"):
        RLlibTrainConfig(route="pettingzoo", learner_batch="flights")
    with pytest.raises(ValueError, match="learner_batch must be one of"):
        RLlibTrainConfig(learner_batch="fast")
    with pytest.raises(ValueError, match="bootstrap_rows=False needs learner_batch='flights'"):
        RLlibTrainConfig(learner_batch="rllib", bootstrap_rows=False)
    with pytest.raises(ValueError, match="bootstrap_rows must be true or false"):
        RLlibTrainConfig(bootstrap_rows="no")
    partial = RLlibTrainConfig(bootstrap_rows=False).algorithm_config()._learner_connector
    assert partial.keywords["bootstrap_rows"] is False


def test_episode_metrics_are_those_of_every_flight_and_the_heap_is_frozen(local_ray):
    """The runner logs RLlib's per-episode metrics for the last window of flights only:
    the reported mean, min and max return and length are those of the last 100 flights
    that ended (raw rewards here, so an episode's return is its metric)."""
    from ray.rllib.utils.metrics import (
        EPISODE_LEN_MAX,
        EPISODE_LEN_MEAN,
        EPISODE_RETURN_MAX,
        EPISODE_RETURN_MEAN,
        EPISODE_RETURN_MIN,
    )

    from agents.training.rllib_ppo import RLlibTrainConfig

    config = RLlibTrainConfig(num_envs_per_env_runner=16, train_batch_size=4096,
                              batch_size=512, net_arch=(8,), reward_scaling="none")
    algo = config.algorithm_config().build_algo()
    try:
        runner = algo.env_runner_group.local_env_runner
        gc.unfreeze()
        episodes = runner.sample(num_timesteps=4096, explore=True)
        assert gc.get_freeze_count() > 0
        ended = [e for e in episodes if e.is_done]
        assert len(ended) > 100  # more flights than the window
        metrics = runner.get_metrics()
    finally:
        algo.stop()
        gc.unfreeze()
    window = ended[-100:]
    returns = np.array([e.get_return() for e in window])
    lengths = np.array([len(e) for e in window])

    def value(key):
        stat = metrics[key]
        return stat.peek() if hasattr(stat, "peek") else stat

    assert value(EPISODE_RETURN_MEAN) == pytest.approx(returns.mean(), rel=1e-6)
    assert value(EPISODE_RETURN_MIN) == pytest.approx(returns.min(), rel=1e-6)
    assert value(EPISODE_RETURN_MAX) == pytest.approx(returns.max(), rel=1e-6)
    assert value(EPISODE_LEN_MEAN) == pytest.approx(lengths.mean())
    assert value(EPISODE_LEN_MAX) == lengths.max()
