"""The agent interface: something that acts for every live UAV of a PettingZoo env."""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["Agent", "PolicyAgent"]


@runtime_checkable
class Agent(Protocol):
    """Acts in a :class:`~uav_timewindow_env.UAVTimeWindowParallelEnv`.

    ``reset(env, seed)`` is called after ``env.reset()`` and may read
    ``env.unwrapped.scenario``; ``act(observations)`` maps the dict of the live agents'
    observations to a dict of actions with the same keys.
    """

    def reset(self, env: Any, seed: int | None = None) -> None: ...

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]: ...


class PolicyAgent:
    """Base of a trained policy that acts for every live UAV at once: subclasses set
    :attr:`obs_size` (the observation size the policy was trained on) and implement
    :meth:`act_array` (``(n, O)`` observations -> ``(n, 3)`` actions)."""

    obs_size: int
    #: trained on observations padded with unused neighbour slots (a mixture of tasks,
    #: :mod:`agents.training.mixture`): a smaller observation is padded the same way
    pads_neighbour_slots: bool = False

    def check_size(self, size: int) -> None:
        """:raises ValueError: ``size`` is not the policy's observation size (nor, for a
        padding policy, smaller by whole neighbour slots)."""
        from uav_timewindow_env.observations import NEIGHBOUR_FEATURES, observation_size

        if size == self.obs_size or (
                self.pads_neighbour_slots and observation_size(0) <= size < self.obs_size
                and (self.obs_size - size) % NEIGHBOUR_FEATURES == 0):
            return
        raise ValueError(
            f"this policy was trained on observations of size {self.obs_size}, the env"
            f" gives {size} (another graph or preset?)"
        )

    def fit_size(self, obs: np.ndarray) -> np.ndarray:
        """``obs`` ``(n, O)`` checked (:meth:`check_size`) and, for a padding policy,
        padded with zeros (unused neighbour slots) to :attr:`obs_size`."""
        self.check_size(obs.shape[-1])
        if obs.shape[-1] == self.obs_size:
            return obs
        out = np.zeros((*obs.shape[:-1], self.obs_size), dtype=obs.dtype)
        out[..., : obs.shape[-1]] = obs
        return out

    def act_array(self, obs: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def reset(self, env: Any, seed: int | None = None) -> None:
        self.check_size(env.observation_space(env.possible_agents[0]).shape[0])

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        if not observations:
            return {}
        names = list(observations)
        actions = self.act_array(np.stack([observations[a] for a in names]))
        return {a: actions[i].astype(np.float32) for i, a in enumerate(names)}
