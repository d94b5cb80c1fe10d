"""Observation normalisation for the BenchMARL engine, as the SB3 trainer's
``VecNormalize`` does it, as a TorchRL transform.

:class:`ObservationMeanStd` keeps one running mean and variance per observation entry,
shared by all UAVs (the policy is shared), over the observations of the UAVs in the air
(an ended UAV's idle all-zero observation is left out: the trained policy never sees
one), and hands the policy ``clip((obs - mean) / sqrt(var + epsilon), -clip, clip)``
(``VecNormalize``'s formula: clip 10, epsilon 1e-8, counts from ``1e-4``). The
statistics are updated with each step's observations and with those of the scenarios a
reset starts, before they are normalised.

**State.** ``count``, ``mean`` and ``var`` are registered float64 buffers, so they are in
the transform's ``state_dict`` and, through the collector's ``env_state_dict``, in every
BenchMARL checkpoint (``--resume`` restores them). ``uav-tw train --engine benchmarl``
writes them, as numbers in ``benchmarl_policy.json``, into the policy folder, and the
agent that flies it applies them frozen (:mod:`agents.acting.benchmarl_folder`).
``frozen = True`` stops the updates.

BenchMARL's task adds it with ``get_env_transforms``
(:class:`~agents.training.benchmarl_task.UAVTaskClass`, ``normalize_observations``); the
observation spec becomes ``Unbounded`` of the same shape.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import Transform

from ..acting.benchmarl_folder import normalise
from .running_moments import START
from .torchrl_env import GROUP

__all__ = ["ObservationMeanStd"]


class ObservationMeanStd(Transform):
    """Normalise the UAVs' observations by a running mean and std (module docstring).

    :param size: entries of one UAV's observation.
    :param clip: normalised observations are clipped to ``[-clip, clip]``, ``> 0``.
    :param epsilon: added to the variance, a finite number ``>= 0``.
    :param group: the agent group whose ``observation`` it normalises.
    """

    def __init__(self, size: int, clip: float = 10.0, epsilon: float = 1e-8,
                 group: str = GROUP) -> None:
        if isinstance(size, bool) or not isinstance(size, int) or size < 1:
            raise ValueError(f"size must be an integer >= 1, got {size!r}")
        for name, value, ok, want in (
                ("clip", clip, lambda v: v > 0, "> 0"),
                ("epsilon", epsilon, lambda v: 0 <= v < math.inf, "a finite number >= 0")):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not ok(value):
                raise ValueError(f"{name} must be {want}, got {value!r}")
        self.key = (group, "observation")
        super().__init__(in_keys=[self.key], out_keys=[self.key])
        self.clip, self.epsilon = float(clip), float(epsilon)
        count, mean, var = START
        self.register_buffer("count", torch.tensor(count, dtype=torch.float64))
        self.register_buffer("mean", torch.full((size,), mean, dtype=torch.float64))
        self.register_buffer("var", torch.full((size,), var, dtype=torch.float64))
        self.frozen = False

    def _update(self, obs: torch.Tensor) -> None:
        """Merge the observations ``obs`` ``(..., O)`` of UAVs in the air (rows not all
        zero) into the statistics (the parallel-variance formula)."""
        flat = obs.reshape(-1, obs.shape[-1]).to(torch.float64)
        live = flat[flat.abs().sum(-1) > 0]
        if self.frozen or not len(live):
            return
        n = float(len(live))
        mean, var = live.mean(0), live.var(0, correction=0)
        total = self.count + n
        delta = mean - self.mean
        m2 = self.var * self.count + var * n + delta**2 * self.count * n / total
        self.mean.add_(delta * n / total)
        self.var.copy_(m2 / total)
        self.count.copy_(total)

    def normalised(self, obs: torch.Tensor) -> torch.Tensor:
        """``obs`` normalised with the current statistics (no update)."""
        return normalise(obs.to(torch.float64), self.mean, self.var, self.clip,
                         self.epsilon).to(obs.dtype)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        obs = next_tensordict.get(self.key)
        self._update(obs)
        next_tensordict.set(self.key, self.normalised(obs))
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
               ) -> TensorDictBase:
        obs = tensordict_reset.get(self.key)
        reset = None if tensordict is None else tensordict.get("_reset", None)
        if reset is None:
            self._update(obs)
        else:  # only the scenarios this reset starts: the others' rows are not new
            self._update(obs[reset.reshape(obs.shape[0]).to(obs.device)])
        tensordict_reset.set(self.key, self.normalised(obs))
        return tensordict_reset

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        spec = observation_spec[self.key]
        observation_spec[self.key] = Unbounded(spec.shape, dtype=spec.dtype,
                                               device=spec.device)
        return observation_spec

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        raise RuntimeError("ObservationMeanStd updates on the env's steps: append it to an"
                           " env")

    def state(self) -> dict:
        """The statistics as JSON numbers (what the policy folder stores)."""
        return {"count": float(self.count), "mean": self.mean.tolist(),
                "var": self.var.tolist(), "clip": self.clip, "epsilon": self.epsilon}
