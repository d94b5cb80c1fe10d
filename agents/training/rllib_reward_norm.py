"""Reward normalisation for the RLlib engine, as the SB3 trainer's ``VecNormalize`` does it.

``VecNormalize(norm_reward=True)`` keeps, per slot, the discounted return so far
(``R <- gamma * R + r``, reset to 0 when the slot's episode ends), a running mean and
variance of those returns over every slot and step (starting from count ``1e-4``, mean 0,
variance 1), and hands the learner ``clip(r / sqrt(var + 1e-8), -10, 10)``. RLlib's new
API stack has no such connector; :class:`ReturnScaler` is one, with the statistics as its
state, so that RLlib saves them in every checkpoint (``env_runner/env_to_module_connector/
ReturnScaler``), restores them on ``--resume`` and merges them across env runners after
each iteration like the observation filter's (each runner reports the statistics of the
returns it saw since the last merge; the merged state goes back to every runner).

It sits in the env-to-module pipeline only to be part of that state: RLlib's own
pipeline passes data through it unchanged; the batched env runner
(:class:`agents.training.rllib_batched.BatchedEnvRunner`) calls :meth:`scale` on each
step's rewards of the UAVs that flew, before they enter the episodes. Episode returns
in the logs stay the raw ones.

Ray is imported here, so import this module only where RLlib is installed.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from ray.rllib.connectors.connector_v2 import ConnectorV2

from .running_moments import EMPTY as _EMPTY
from .running_moments import START as _START
from .running_moments import combine

__all__ = ["ReturnScaler", "combine"]


class ReturnScaler(ConnectorV2):
    """The running statistics of the discounted return and the reward scaling (module
    docstring).

    :param gamma: the discount of the returns (the learner's).
    :param clip: rewards are clipped to ``[-clip, clip]`` after scaling.
    :param epsilon: added to the variance.
    """

    def __init__(self, input_observation_space=None, input_action_space=None, *,
                 gamma: float = 0.99, clip: float = 10.0, epsilon: float = 1e-8,
                 **kwargs) -> None:
        super().__init__(input_observation_space, input_action_space, **kwargs)
        self.gamma, self.clip, self.epsilon = float(gamma), float(clip), float(epsilon)
        self.stats = _START
        self.delta = _EMPTY  # the returns seen since the last merge
        self.returns = np.zeros(0)

    def __call__(self, *, rl_module, batch, episodes, explore=None, shared_data=None,
                 **kwargs) -> Any:
        return batch

    def scale(self, slots: np.ndarray, rewards: np.ndarray, ended: np.ndarray,
              n_slots: int) -> np.ndarray:
        """The scaled rewards of one step.

        :param slots: ``(n,)`` the slots that flew this step.
        :param rewards: ``(n,)`` their raw rewards.
        :param ended: ``(n,)`` whether their flight ended in this step (its return is
            reset after this step).
        :param n_slots: how many slots the env runner has.
        :returns: ``(n,)`` float32 ``clip(r / sqrt(var + epsilon), -clip, clip)`` with the
            statistics updated by this step's returns first (as VecNormalize).
        """
        if len(self.returns) != n_slots:
            self.returns = np.zeros(n_slots)
        r = np.asarray(rewards, dtype=np.float64)
        self.returns[slots] = self.returns[slots] * self.gamma + r
        seen = self.returns[slots]
        if len(seen):
            step = (float(len(seen)), float(seen.mean()), float(seen.var()))
            self.stats = combine(self.stats, step)
            self.delta = combine(self.delta, step)
        self.returns[slots[ended]] = 0.0
        scaled = r / np.sqrt(self.stats[2] + self.epsilon)
        return np.clip(scaled, -self.clip, self.clip).astype(np.float32)

    def reset_returns(self) -> None:
        """Forget every slot's running return (all flights start anew)."""
        self.returns = np.zeros(0)

    def get_state(self, components=None, *, not_components=None, **kwargs) -> dict:
        return {"stats": list(self.stats), "delta": list(self.delta),
                "gamma": self.gamma, "clip": self.clip, "epsilon": self.epsilon}

    def set_state(self, state: dict) -> None:
        self.stats = tuple(float(v) for v in state["stats"])
        self.delta = _EMPTY
        self.gamma, self.clip = float(state["gamma"]), float(state["clip"])
        self.epsilon = float(state["epsilon"])

    def merge_states(self, states: list[dict]) -> dict:
        """This scaler's statistics combined with what each state saw since the last
        merge (the merged state has nothing pending)."""
        merged = self.stats
        for state in states:
            merged = combine(merged, tuple(float(v) for v in state["delta"]))
        return {**self.get_state(), "stats": list(merged), "delta": list(_EMPTY)}
