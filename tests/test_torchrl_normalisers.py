"""The normalisers of the BenchMARL engine, each against a numpy oracle over a rollout
with per-UAV ends and auto-resets: the reward scaling by the running std of the
discounted return (:mod:`agents.training.torchrl_return_scaling`) and the observations'
running mean and std (:mod:`agents.training.torchrl_obs_norm`).

Marked ``marl``: they need torchrl, which CI installs in ``.venv-marl`` (``.ci/run``).
"""

from __future__ import annotations

import numpy as np
import pytest
from optional_deps import require

pytestmark = pytest.mark.marl


def _envs(gamma: float, clip: float = 1e9):
    require("torchrl", "marl")
    from torchrl.envs import TransformedEnv

    from agents.training.torchrl_env import UAVTorchRLEnv
    from agents.training.torchrl_return_scaling import ReturnStdScaling

    scaler = ReturnStdScaling(gamma=gamma, clip=clip, epsilon=0.0)
    return UAVTorchRLEnv(3, seed=5), TransformedEnv(UAVTorchRLEnv(3, seed=5), scaler), scaler


def _steps(env, steps: int):
    """``(reward, done before the step, done after it)`` of each step, random actions."""
    import torch

    rng = np.random.default_rng(2)
    td = env.reset()
    out = []
    for _ in range(steps):
        before = td["uavs", "done"][..., 0].numpy().copy()
        td["uavs", "action"] = torch.from_numpy(
            rng.uniform(-1, 1, (3, 4, 3)).astype(np.float32))
        full, td = env.step_and_maybe_reset(td)
        nxt = full["next"]
        out.append((nxt["uavs", "reward"][..., 0].numpy().astype(np.float64), before,
                    nxt["uavs", "done"][..., 0].numpy()))
    return out


def test_rewards_are_divided_by_the_std_of_the_discounted_return():
    """The same seed and actions with and without the transform: each scaled reward is
    the raw one over ``sqrt(var)`` of the returns so far, where each UAV's return restarts
    when its flight ends and an ended UAV's idle steps are left out of the statistics
    (the oracle: numpy, the merge formula of SB3's RunningMeanStd)."""
    from agents.training.running_moments import START, combine

    gamma = 0.9
    raw_env, env, scaler = _envs(gamma)
    raw, scaled = _steps(raw_env, 200), _steps(env, 200)
    assert sum(int(d.all(axis=1).sum()) for _, _, d in raw) >= 3  # scenarios reset
    stats, returns = START, np.zeros((3, 4))
    idle_seen = False
    for (r, before, done), (s, s_before, s_done) in zip(raw, scaled, strict=True):
        np.testing.assert_array_equal(before, s_before)
        np.testing.assert_array_equal(done, s_done)
        flew = ~before
        idle_seen |= bool(before.any())
        returns = np.where(flew, returns * gamma + r, returns)
        seen = returns[flew]
        if seen.size:
            stats = combine(stats, (float(seen.size), float(seen.mean()), float(seen.var())))
        returns = np.where(done, 0.0, returns)
        np.testing.assert_allclose(s, r / np.sqrt(stats[2]), rtol=1e-5, atol=1e-7)
        assert not s[before].any()  # idle UAVs: reward 0, scaled or not
    assert idle_seen
    np.testing.assert_allclose(scaler.stats.numpy(), stats, rtol=1e-9)
    assert list(scaler.state_dict()) == ["stats"]  # what a checkpoint holds


def test_clipping_freezing_and_bad_settings():
    import torch

    _, env, scaler = _envs(0.99, clip=0.01)
    rewards = np.concatenate([s for s, _, _ in _steps(env, 30)])
    assert np.abs(rewards).max() == pytest.approx(0.01)
    scaler.frozen = True
    before = scaler.stats.clone()
    _steps(env, 5)
    assert torch.equal(scaler.stats, before)
    from agents.training.torchrl_return_scaling import ReturnStdScaling

    for kwargs, name in (({"gamma": 0.0}, "gamma"), ({"clip": -1.0}, "clip"),
                         ({"epsilon": float("nan")}, "epsilon"), ({"gamma": True}, "gamma")):
        with pytest.raises(ValueError, match=f"^{name} must be"):
            ReturnStdScaling(**kwargs)


def test_observations_are_normalised_by_their_running_mean_and_std():
    """The same seed and actions with and without the normaliser: its statistics are the
    mean and variance of every observation of a UAV in the air (a step's, and a reset
    scenario's first ones; idle zeros left out), each observation normalised with the
    statistics that include it; the spec becomes unbounded."""
    import torch
    from torchrl.envs import TransformedEnv
    from torchrl.envs.utils import check_env_specs

    from agents.acting.benchmarl_folder import normalise
    from agents.training.torchrl_env import UAVTorchRLEnv
    from agents.training.torchrl_obs_norm import ObservationMeanStd

    raw_env = UAVTorchRLEnv(3, seed=5)
    norm = ObservationMeanStd(raw_env.batch.obs_size)
    env = TransformedEnv(UAVTorchRLEnv(3, seed=5), norm)
    check_env_specs(TransformedEnv(UAVTorchRLEnv(2, seed=1), ObservationMeanStd(30)), seed=0)
    rng = np.random.default_rng(2)
    seen = []

    def add(raw_obs, got):
        """Add ``raw_obs``'s UAVs in the air to the oracle's sample; check ``got``, the
        normalised ``raw_obs``, with the statistics that include them."""
        seen.append(raw_obs[np.abs(raw_obs).sum(-1) > 0].astype(np.float64))
        allv = np.concatenate(seen)
        n = 1e-4 + len(allv)  # VecNormalize's start: count 1e-4, mean 0, var 1
        mean = allv.sum(0) / n
        var = (1e-4 * 1.0 + ((allv - mean) ** 2).sum(0) + 1e-4 * mean**2) / n
        np.testing.assert_allclose(got, normalise(raw_obs, mean, var, 10.0, 1e-8),
                                   rtol=1e-5, atol=1e-5)
        return mean, var

    td_raw, td = raw_env.reset(), env.reset()
    add(td_raw["uavs", "observation"].numpy(), td["uavs", "observation"].numpy())
    resets = 0
    for _ in range(160):
        a = torch.from_numpy(rng.uniform(-1, 1, (3, 4, 3)).astype(np.float32))
        td_raw["uavs", "action"], td["uavs", "action"] = a, a.clone()
        full_raw, td_raw = raw_env.step_and_maybe_reset(td_raw)
        full, td = env.step_and_maybe_reset(td)
        mean, var = add(full_raw["next", "uavs", "observation"].numpy(),
                        full["next", "uavs", "observation"].numpy())
        over = full_raw["next", "done"][:, 0].numpy()
        if over.any():  # the reset scenarios' first observations
            resets += int(over.sum())
            mean, var = add(td_raw["uavs", "observation"][over].numpy(),
                            td["uavs", "observation"][over].numpy())
        np.testing.assert_allclose(norm.mean.numpy(), mean, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(norm.var.numpy(), var, rtol=1e-6, atol=1e-9)
    assert resets >= 3
    assert isinstance(env.full_observation_spec["uavs", "observation"],
                      type(env.full_reward_spec["uavs", "reward"]))  # Unbounded
    norm.frozen = True
    before = norm.mean.clone()
    env.rollout(3, break_when_any_done=False)
    assert torch.equal(norm.mean, before)
    assert set(norm.state_dict()) == {"count", "mean", "var"}
    with pytest.raises(ValueError, match=r"^clip must be > 0"):
        ObservationMeanStd(30, clip=0)
