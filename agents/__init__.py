"""agents: what flies in the uav_timewindow env, how it is trained and measured, and the
``uav-tw`` command.

- :mod:`agents.acting`: what acts: the :class:`Agent` protocol, the reference agents
  (:class:`StraightLineAgent`, :class:`RandomAgent`, :func:`run_episode`), the planners as
  agents, a trained PPO policy and its folder on disk, flying one held-out episode;
- :mod:`agents.training`: what trains: the SB3 PPO trainer, its settings and checkpoints,
  the batched SB3 ``VecEnv``, the SuperSuit route and RLlib's PPO;
- :mod:`agents.measuring`: what measures: ``uav-tw evaluate``, ``uav-tw bench``, the
  optimiser benchmark and the soak test;
- :mod:`agents.cli`: the ``uav-tw`` command.

Imports run downhill: acting <- training <- measuring <- cli. Importing this package never
imports torch or Stable-Baselines3.
"""

from .acting.base import Agent
from .acting.reference import RandomAgent, StraightLineAgent, run_episode

__all__ = ["Agent", "RandomAgent", "StraightLineAgent", "run_episode"]
