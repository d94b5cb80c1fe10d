"""The agent that flies a trained SB3 PPO policy (``uav-tw evaluate --agents ppo=DIR``).

:class:`PPOAgent` holds the policy and its ``VecNormalize`` observation statistics, read
from a policy folder (:mod:`agents.acting.policy_folder`, written by
:func:`agents.training.ppo.train`), and flies every live UAV with deterministic actions.
Importing this module never imports torch or SB3 (loading a folder does).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .base import PolicyAgent

__all__ = ["PPOAgent"]


class PPOAgent(PolicyAgent):
    """A trained policy flying every live UAV, with its normalisation statistics;
    deterministic actions. Use :meth:`load`. A generalist trained on a mixture of tasks
    (``pads_neighbour_slots``) also flies a task of smaller observations, padded with
    unused neighbour slots (:mod:`agents.training.mixture`)."""

    def __init__(self, model, obs_rms, clip_obs: float, epsilon: float,
                 pads_neighbour_slots: bool = False) -> None:
        self.model = model
        self.obs_rms = obs_rms
        self.clip_obs = clip_obs
        self.epsilon = epsilon
        self.obs_size = int(model.observation_space.shape[0])
        self.pads_neighbour_slots = bool(pads_neighbour_slots)

    @classmethod
    def load(cls, path: str | Path, trust_pickle: bool = False) -> PPOAgent:
        """Load a policy folder (a training ``--out`` or its ``best/``) without
        unpickling anything (:func:`agents.acting.policy_folder.load_policy`).

        :param trust_pickle: also load a folder of the older pickled format
            (``vecnormalize.pkl``), which runs whatever code its files carry: only for
            folders from a source you trust.
        :raises FileNotFoundError: a missing model or statistics file, naming it.
        :raises UnsafePolicyError: (a ``ValueError``) a folder that would need
            unpickling, without ``trust_pickle``.
        """
        from .policy_folder import load_policy, pads_neighbour_slots

        return cls(*load_policy(path, trust_pickle), pads_neighbour_slots(path))

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        o = (obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon)
        return np.clip(o, -self.clip_obs, self.clip_obs).astype(np.float32)

    def act_array(self, obs: np.ndarray) -> np.ndarray:
        """``(n, O)`` observations -> ``(n, 3)`` deterministic actions."""
        obs = self.fit_size(obs)
        actions, _ = self.model.predict(self.normalize(obs), deterministic=True)
        return np.clip(actions, -1.0, 1.0)
