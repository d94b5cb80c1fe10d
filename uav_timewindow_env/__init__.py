"""uav_timewindow_env: multi-UAV path planning with arrival time windows.

A native PettingZoo ``ParallelEnv`` (:func:`parallel_env`), a centralised Gymnasium view
registered as ``uav_timewindow_env/UAVTimeWindow-v0`` (the ``paper`` task; each task of
:data:`TASKS` also as :func:`gym_id`, e.g. ``uav_timewindow_env/UAVTimeWindow-swarm16-v0``),
and the batched numpy core both stand on (:class:`BatchedEnv`). Implements the problem of
"Path Planning with Time Windows for Multiple UAVs Based on Gray Wolf Algorithm"
(Biomimetics 2022, 7(4), 225).

This package imports neither torch, Stable-Baselines3 nor matplotlib at import time. Its
compiled kernels run on one thread unless asked otherwise (:func:`set_num_threads`,
``UAV_TW_NUM_THREADS``, ``BatchedEnv(threads=...)``; see :mod:`.threads`).
"""

from __future__ import annotations

import gymnasium

from . import uav_timewindow_v0
from .batched import BatchedEnv, StepOutput, check_actions
from .core import STATUS_NAMES, BatchedCore, StepEvents
from .infos import INFO_KEYS, status_name
from .observations import FEATURES, estimated_arrival, feature_slice, observation_size
from .parallel import UAVTimeWindowParallelEnv
from .rewards import REWARD_PARTS, RewardWeights
from .scenario import PRESETS, Scenario, ScenarioConfig, UAVLimits, make_config
from .tasks import TASKS, Task, gym_id
from .terrain import Terrain, TerrainConfig
from .threads import get_num_threads, set_num_threads
from .uav_timewindow_v0 import env, parallel_env, raw_env

__all__ = [
    "FEATURES",
    "GYM_ID",
    "INFO_KEYS",
    "PRESETS",
    "REWARD_PARTS",
    "STATUS_NAMES",
    "TASKS",
    "BatchedCore",
    "BatchedEnv",
    "RewardWeights",
    "Scenario",
    "ScenarioConfig",
    "StepEvents",
    "StepOutput",
    "Task",
    "Terrain",
    "TerrainConfig",
    "UAVLimits",
    "UAVTimeWindowParallelEnv",
    "check_actions",
    "env",
    "estimated_arrival",
    "feature_slice",
    "get_num_threads",
    "gym_id",
    "make_config",
    "observation_size",
    "parallel_env",
    "raw_env",
    "set_num_threads",
    "status_name",
    "uav_timewindow_v0",
]

__version__ = "0.1.0"

GYM_ID = "uav_timewindow_env/UAVTimeWindow-v0"

if GYM_ID not in gymnasium.registry:
    gymnasium.register(id=GYM_ID, entry_point="uav_timewindow_env.single_agent:UAVTimeWindowEnv")
for _task in TASKS:
    if gym_id(_task) not in gymnasium.registry:
        gymnasium.register(id=gym_id(_task), kwargs={"preset": _task},
                           entry_point="uav_timewindow_env.single_agent:UAVTimeWindowEnv")
del _task
