"""Observation normalisation for the RLlib engine: one running mean/std shared by all UAVs.

The SB3 trainer normalises observations with ``VecNormalize``: one running mean and
variance over every slot (every UAV of every scenario), ``(obs - mean) / std`` clipped to
+-10, the statistics frozen when the trained policy flies. :class:`SharedMeanStdFilter` does
the same in RLlib, as an env-to-module connector piece on every env runner:

- it is RLlib's own ``MeanStdFilter`` connector, with **one** filter (keyed
  :data:`~agents.training.rllib_ppo.MODULE_ID`, ``"shared"``) for all agents instead of one
  per agent id (``multi_agent=True`` keeps a filter per UAV name, which would tie the
  shared policy to the names ``uav_0``...); RLlib's state handling (``get_state``,
  ``set_state``, ``merge_states`` across env runners after each iteration) is unchanged;
- it rewrites each episode's newest observation in place, so the learner trains on the
  normalised observations the module acted on;
- its state is saved by RLlib with the algorithm checkpoint (``env_runner/``, restored on
  ``--resume``); :func:`frozen_filter` rebuilds the running filter from that state, which
  :class:`~agents.training.rllib_ppo.RLlibAgent` applies with ``update=False`` (frozen).

Ray is imported here, so import this module only where RLlib is installed.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from ray.rllib.connectors.env_to_module.mean_std_filter import MeanStdFilter
from ray.rllib.utils.filter import MeanStdFilter as _RunningFilter
from ray.rllib.utils.filter import RunningStat
from ray.rllib.utils.spaces.space_utils import get_base_struct_from_space

__all__ = ["FILTER_KEY", "SharedMeanStdFilter", "frozen_filter", "make_obs_filter"]

FILTER_KEY = "shared"


class SharedMeanStdFilter(MeanStdFilter):
    """RLlib's ``MeanStdFilter`` connector with one running mean/std for every agent
    (module docstring). All agents must have observation spaces of one shape."""

    def __call__(self, *, rl_module, batch, episodes, explore=None, persistent_data=None,
                 **kwargs) -> Any:
        if self._filters is None:
            self._init_new_filters()
        running = self._filters[FILTER_KEY]
        for sa_episode in self.single_agent_episode_iterator(episodes):
            obs = sa_episode.get_observations(indices=-1)
            sa_episode.set_observations(at_indices=-1,
                                        new_data=running(obs, update=self._update_stats))
            sa_episode.observation_space = self.observation_space
        return batch

    def _init_new_filters(self) -> None:
        spaces = get_base_struct_from_space(self.input_observation_space)
        shapes = {tuple(s.shape) for s in
                  (spaces.values() if isinstance(spaces, dict) else [spaces])}
        if len(shapes) != 1:
            raise ValueError(f"one shared observation filter needs one observation shape,"
                             f" got {sorted(shapes)}")
        self._filters = {FILTER_KEY: _RunningFilter(np.array(shapes.pop()),
                                                    demean=self.de_mean_to_zero,
                                                    destd=self.de_std_to_one,
                                                    clip=self.clip_by_value)}


def make_obs_filter(env=None, spaces=None, device=None) -> SharedMeanStdFilter:
    """``config.env_runners(env_to_module_connector=...)``: the filter of one env runner."""
    return SharedMeanStdFilter(multi_agent=True, clip_by_value=10.0)


def frozen_filter(state: dict[str, Any]) -> _RunningFilter:
    """The running filter of a :class:`SharedMeanStdFilter` state (its ``get_state()``, as
    RLlib saves it), to be called with ``update=False``: ``(n, O)`` observations ->
    ``clip((obs - mean) / (std + 1e-8), -10, 10)`` with the stored statistics, by RLlib's
    own code (so inference sees what the module saw in training).

    :raises ValueError: the state is not that of one shared filter.
    """
    if set(state) != {FILTER_KEY}:
        raise ValueError(f"expected the state of one shared observation filter"
                         f" ({FILTER_KEY!r}), got keys {sorted(map(str, state))}")
    s = state[FILTER_KEY]
    running = _RunningFilter(np.array(s["shape"]), demean=s["de_mean_to_zero"],
                             destd=s["de_std_to_one"], clip=s["clip_by_value"])
    running.running_stats = RunningStat.from_state(s["running_stats"][0])
    return running
