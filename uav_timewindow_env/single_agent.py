"""A centralised single-agent Gymnasium view of the PettingZoo env.

One controller observes all UAVs and acts for all of them: observation ``(U * O,)``
(each UAV's observation in agent order; a UAV whose flight has ended keeps its last
observation), action ``(U * 3,)`` (the slice of a UAV that has ended is ignored), reward
the sum of the flying UAVs' rewards. ``terminated`` when every UAV's flight has ended by
arrival or failure, ``truncated`` when the episode hits ``max_steps`` with UAVs still
flying. ``info["agents"]`` holds the per-UAV infos of the PettingZoo env.

Registered on ``import uav_timewindow_env`` as ``uav_timewindow_env/UAVTimeWindow-v0``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .batched import check_actions
from .parallel import UAVTimeWindowParallelEnv
from .rewards import RewardWeights
from .scenario import ScenarioConfig, preset_argument
from .validation import check_seed

__all__ = ["UAVTimeWindowEnv"]


class UAVTimeWindowEnv(gym.Env):
    """Joint observation and action over all UAVs; arguments as the PettingZoo env's.

    :param preset: a preset name or a :class:`ScenarioConfig` (``config=``: deprecated alias).
    :param reward: :class:`RewardWeights`.
    :param render_mode: ``None``, ``"rgb_array"`` (:meth:`render` returns the frame) or
        ``"human"`` (a window, drawn on every ``reset`` and ``step``).
    :param overrides: :class:`ScenarioConfig` fields (and ``n_uavs``, ``n_peaks``).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(
        self,
        preset: str | ScenarioConfig = "paper",
        reward: RewardWeights | None = None,
        render_mode: str | None = None,
        *,
        config: str | ScenarioConfig | None = None,
        **overrides: Any,
    ) -> None:
        preset = preset_argument(preset, config)
        self.multi = UAVTimeWindowParallelEnv(preset, reward, render_mode, **overrides)
        self.render_mode = render_mode
        agents = self.multi.possible_agents
        obs_size = self.multi.observation_space(agents[0]).shape[0]
        self.n_uavs = len(agents)
        self.observation_space = spaces.Box(-1.0, 1.0, (self.n_uavs * obs_size,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (self.n_uavs * 3,), np.float32)
        self._obs = np.zeros((self.n_uavs, obs_size), dtype=np.float32)
        self._index = {a: i for i, a in enumerate(agents)}

    @property
    def scenario(self):
        return self.multi.scenario

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        seed = check_seed(seed)  # numpy integers too, which Gymnasium's seeding refuses
        if options is not None and not isinstance(options, dict):
            raise TypeError(f"options must be a dict or None, got {options!r}")
        super().reset(seed=seed)
        obs, infos = self.multi.reset(seed=seed, options=options)
        for i, a in enumerate(self.multi.possible_agents):
            self._obs[i] = obs[a]
        # human mode: the PettingZoo env below draws on reset and on every step
        return self._obs.reshape(-1).copy(), {"agents": infos}

    def step(self, action: np.ndarray):
        joint = check_actions(action, (self.n_uavs * 3,), "action").reshape(self.n_uavs, 3)
        if self.multi._batch is None:
            raise RuntimeError("step() called before reset(); call reset() first")
        live = self.multi.agents
        if not live:
            raise RuntimeError("step() called after the episode ended; call reset() first")
        index = self._index
        obs, rewards, _, truncs, infos = self.multi.step(
            {a: joint[index[a]] for a in live}
        )
        for a, o in obs.items():
            self._obs[index[a]] = o
        reward = float(sum(rewards.values()))
        over = not self.multi.agents
        truncated = over and any(truncs.values())
        terminated = over and not truncated
        return self._obs.reshape(-1).copy(), reward, terminated, truncated, {"agents": infos}

    def render(self):
        return self.multi.render()

    def close(self) -> None:
        self.multi.close()
