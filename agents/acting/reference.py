"""Reference agents: the straight-line floor and uniform random actions.

:class:`StraightLineAgent` flies each UAV straight at its goal slot (heading and climb
angle toward it, within the turn and climb limits) at the speed that reaches the slot at
the centre of its window, ``|g - p| / (t_c - t)``, read from the observation. It ignores
the terrain and the other UAVs, so it crashes into any mountain on its line: it is the
floor every planner and learned policy must beat.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from uav_timewindow_env.kinematics import turn_limit, wrap_angle
from uav_timewindow_env.observations import feature_slice

__all__ = ["RandomAgent", "StraightLineAgent", "run_episode"]

_GOAL = feature_slice("goal_vector")
_HEADING = feature_slice("heading")
_ON_TIME = feature_slice("on_time_speed")


class StraightLineAgent:
    """Straight at the slot, at the on-time speed (see the module docstring)."""

    def __init__(self) -> None:
        self._scenario = None

    def reset(self, env: Any, seed: int | None = None) -> None:
        self._scenario = env.unwrapped.scenario

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        if self._scenario is None:
            raise RuntimeError("StraightLineAgent.act() before reset(env)")
        if not observations:
            return {}
        s = self._scenario
        lim = s.limits
        names = list(observations)
        obs = np.stack([observations[a] for a in names]).astype(np.float64)
        to_goal = obs[:, _GOAL] * s.extent
        heading = np.arctan2(obs[:, _HEADING.start + 1], obs[:, _HEADING.start])
        speed_cmd = obs[:, _ON_TIME.start]
        speed = lim.v_min + 0.5 * (speed_cmd + 1.0) * (lim.v_max - lim.v_min)
        horiz = np.hypot(to_goal[:, 0], to_goal[:, 1])
        gamma = np.clip(np.arctan2(to_goal[:, 2], horiz), -lim.max_climb, lim.max_climb)
        want = wrap_angle(np.arctan2(to_goal[:, 1], to_goal[:, 0]) - heading)
        limit = turn_limit(speed, gamma, s.dt, lim.max_turn, lim.min_turn_radius)
        turn = np.clip(want / np.maximum(limit, 1e-12), -1.0, 1.0)
        actions = np.stack([turn, gamma / lim.max_climb, speed_cmd], axis=1)
        return {a: actions[i].astype(np.float32) for i, a in enumerate(names)}


class RandomAgent:
    """Uniform random actions from its own ``Generator`` (seeded by ``reset``)."""

    def __init__(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def reset(self, env: Any, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        acts = self.rng.uniform(-1.0, 1.0, size=(len(observations), 3)).astype(np.float32)
        return {a: acts[i] for i, a in enumerate(observations)}


def run_episode(env: Any, agent: Any, seed: int | None = None, options=None, on_step=None):
    """Fly one episode of ``agent`` in a PettingZoo parallel ``env``.

    :param on_step: called after reset and after every step with the env (e.g. to render).
    :returns: the last info of every UAV, keyed by agent.
    """
    obs, infos = env.reset(seed=seed, options=options)
    agent.reset(env, seed=seed)
    last = dict(infos)
    if on_step is not None:
        on_step(env)
    while env.agents:
        obs, _, _, _, infos = env.step(agent.act(obs))
        last.update(infos)
        if on_step is not None:
            on_step(env)
    return last
