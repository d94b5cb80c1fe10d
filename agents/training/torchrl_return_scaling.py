"""Reward scaling by the running std of the discounted return, as a TorchRL transform:
what the SB3 trainer's ``VecNormalize(norm_reward=True)`` does, for the BenchMARL engine.

Per UAV slot of the batched env (:class:`~agents.training.torchrl_env.UAVTorchRLEnv`),
:class:`ReturnStdScaling` keeps the discounted return so far (``R <- gamma * R + r``,
reset to 0 when the UAV's flight ends), a running ``(count, mean, var)`` of those returns
over every slot that flew in a step (an ended UAV's idle steps are left out, as in the
RLlib connector :mod:`agents.training.rllib_reward_norm`; counts start at ``1e-4``, mean 0,
variance 1, as ``VecNormalize``'s), and replaces each UAV's reward by
``clip(r / sqrt(var + epsilon), -clip, clip)``, the statistics updated by the step's
returns first. The rewards are not centred.

TorchRL's own transforms do something else: ``RewardScaling`` is a fixed affine map, and
``VecNorm``/``VecNormV2`` standardise the reward by its own running mean and variance
(exponentially decayed), not by the return's std.

**State.** The statistics are the registered buffer ``stats`` (float64 ``[count, mean,
var]``), so they are in the transform's ``state_dict`` and, through the collector's
``env_state_dict``, in every BenchMARL checkpoint; ``--resume`` restores them. The
running returns are not (a resumed run restarts every flight's return at 0, as it
restarts every scenario). The policy never reads rewards, so nothing of this is needed
to fly a trained policy. ``frozen = True`` keeps the statistics fixed (the rewards are
still scaled).

BenchMARL's task adds it with ``get_env_transforms``
(:class:`~agents.training.benchmarl_task.UAVTaskClass`, ``reward_scaling="return_std"``);
BenchMARL's ``RewardSum`` comes after it, so the episode returns BenchMARL logs are sums
of scaled rewards.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from torchrl.envs import Transform

from .running_moments import START, combine
from .torchrl_env import GROUP

__all__ = ["ReturnStdScaling"]


class ReturnStdScaling(Transform):
    """Scale each UAV's reward by the running std of its discounted return (module
    docstring).

    :param gamma: the discount of the returns (the learner's), in ``(0, 1]``.
    :param clip: scaled rewards are clipped to ``[-clip, clip]``, ``> 0``.
    :param epsilon: added to the variance, ``>= 0``.
    :param group: the agent group whose ``reward`` and ``done`` it reads.
    """

    def __init__(self, gamma: float = 0.99, clip: float = 10.0, epsilon: float = 1e-8,
                 group: str = GROUP) -> None:
        for name, value, ok, want in (
                ("gamma", gamma, lambda v: 0 < v <= 1, "in (0, 1]"),
                ("clip", clip, lambda v: v > 0, "> 0"),
                ("epsilon", epsilon, lambda v: 0 <= v < math.inf, "a finite number >= 0")):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not ok(value):
                raise ValueError(f"{name} must be {want}, got {value!r}")
        self.reward_key, self.done_key = (group, "reward"), (group, "done")
        super().__init__(in_keys=[self.reward_key], out_keys=[self.reward_key])
        self.gamma, self.clip, self.epsilon = float(gamma), float(clip), float(epsilon)
        self.register_buffer("stats", torch.tensor(START, dtype=torch.float64))
        self.frozen = False
        self._returns: torch.Tensor | None = None

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
               ) -> TensorDictBase:
        if tensordict is None or tensordict.get("_reset", None) is None:
            self._returns = None  # a full reset: every flight starts anew
        return tensordict_reset  # a partial one resets scenarios whose UAVs all ended

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase
              ) -> TensorDictBase:
        reward = next_tensordict.get(self.reward_key)
        r = reward.to(torch.float64)
        idle = tensordict.get(self.done_key, None)  # ended on an earlier step
        flew = torch.ones_like(r, dtype=torch.bool) if idle is None else ~idle
        if self._returns is None or self._returns.shape != r.shape:
            self._returns = torch.zeros_like(r)
        returns = torch.where(flew, self._returns * self.gamma + r, self._returns)
        seen = returns[flew]
        if seen.numel() and not self.frozen:
            step = (float(seen.numel()), float(seen.mean()),
                    float(seen.var(correction=0)))
            self.stats.copy_(torch.tensor(combine(tuple(self.stats.tolist()), step),
                                          dtype=torch.float64))
        self._returns = torch.where(next_tensordict.get(self.done_key),
                                    torch.zeros_like(returns), returns)
        scaled = (r / torch.sqrt(self.stats[2] + self.epsilon)).clamp(-self.clip, self.clip)
        next_tensordict.set(self.reward_key, scaled.to(reward.dtype))
        return next_tensordict

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        raise RuntimeError("ReturnStdScaling needs the steps in order: append it to an env")

    def __repr__(self) -> str:
        count, _, var = self.stats.tolist()
        return (f"{type(self).__name__}(gamma={self.gamma}, clip={self.clip},"
                f" count={count:.0f}, std={math.sqrt(var):.4g})")
