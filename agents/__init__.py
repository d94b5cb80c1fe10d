"""agents: things that act in the uav_timewindow env, and the ``uav-tw`` command.

Reference agents (:class:`StraightLineAgent`, :class:`RandomAgent`) live here now; the
planner agents, the PPO trainer and the evaluation arrive with the agents issue. Importing
this package never imports torch or Stable-Baselines3.
"""

from .acting.base import Agent
from .acting.reference import RandomAgent, StraightLineAgent, run_episode

__all__ = ["Agent", "RandomAgent", "StraightLineAgent", "run_episode"]
