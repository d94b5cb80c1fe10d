"""PettingZoo-style version module: ``from uav_timewindow_env import uav_timewindow_v0``.

``parallel_env(preset, **kwargs)`` is the native parallel env, ``env(preset, **kwargs)``
its AEC form (through ``parallel_to_aec``), ``raw_env`` the class. The arguments are those
of :class:`~uav_timewindow_env.parallel.UAVTimeWindowParallelEnv`: the preset (a name or a
``ScenarioConfig``, positional or ``preset=``), then keywords.
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils.conversions import parallel_to_aec

from .parallel import UAVTimeWindowParallelEnv
from .scenario import ScenarioConfig

__all__ = ["env", "parallel_env", "raw_env"]

raw_env = UAVTimeWindowParallelEnv


def parallel_env(preset: str | ScenarioConfig = "paper", **kwargs: Any
                 ) -> UAVTimeWindowParallelEnv:
    """The native ``ParallelEnv``, e.g. ``parallel_env("random", n_uavs=6)``."""
    return UAVTimeWindowParallelEnv(preset, **kwargs)


def env(preset: str | ScenarioConfig = "paper", **kwargs: Any):
    """The AEC form of the env (``parallel_to_aec`` of :func:`parallel_env`)."""
    return parallel_to_aec(parallel_env(preset, **kwargs))
