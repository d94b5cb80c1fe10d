"""PettingZoo-style version module: ``from uav_timewindow_env import uav_timewindow_v0``.

``parallel_env(preset, **kwargs)`` is the native parallel env, ``env(preset, **kwargs)``
its AEC form (through ``parallel_to_aec``), ``raw_env`` the class; ``task=`` names a task
of :data:`~uav_timewindow_env.tasks.TASKS` instead of ``preset``. The arguments are those
of :class:`~uav_timewindow_env.parallel.UAVTimeWindowParallelEnv`: the preset (a name or a
``ScenarioConfig``, positional or ``preset=``), then keywords.
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils.conversions import parallel_to_aec

from .parallel import UAVTimeWindowParallelEnv
from .scenario import ScenarioConfig
from .tasks import TASKS

__all__ = ["env", "parallel_env", "raw_env"]

raw_env = UAVTimeWindowParallelEnv


def parallel_env(preset: str | ScenarioConfig = "paper", *, task: str | None = None,
                 **kwargs: Any) -> UAVTimeWindowParallelEnv:
    """The native ``ParallelEnv``, e.g. ``parallel_env("random", n_uavs=6)`` or
    ``parallel_env(task="swarm16")``.

    :param task: a task name of :data:`~uav_timewindow_env.tasks.TASKS`, the same as giving
        it as ``preset`` (every task is a preset); not both.
    """
    return UAVTimeWindowParallelEnv(_task_or_preset(preset, task), **kwargs)


def env(preset: str | ScenarioConfig = "paper", *, task: str | None = None, **kwargs: Any):
    """The AEC form of the env (``parallel_to_aec`` of :func:`parallel_env`)."""
    return parallel_to_aec(parallel_env(preset, task=task, **kwargs))


def _task_or_preset(preset: str | ScenarioConfig, task: str | None) -> str | ScenarioConfig:
    if task is None:
        return preset
    if preset != "paper":
        raise TypeError(f"give preset= or task=, not both (preset={preset!r}, task={task!r})")
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; choose one of {tuple(TASKS)}")
    return task
