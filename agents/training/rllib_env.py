"""The PettingZoo env as an RLlib ``MultiAgentEnv`` (``uav-tw train --engine rllib``).

:class:`RLlibUAVEnv` is RLlib's own ``ParallelPettingZooEnv`` around
:func:`uav_timewindow_env.parallel_env`, with one fix: the episode's end.

**The ``__all__`` edge.** Ray's wrapper (checked on Ray 2.60 and 2.61) sets
``terminateds["__all__"] = all(terminateds.values())`` and
``truncateds["__all__"] = all(truncateds.values())`` over the agents of that step's dicts
only. When the last UAVs end in the same step, some terminated (arrived or crashed) and
some truncated (``max_steps``), both are ``False``: a loop that follows the
``MultiAgentEnv`` contract (step until ``__all__``) steps once more with no agent left, and
our env rightly refuses a step after the episode ended. (RLlib's own new-API-stack
sampler happens to recover: its ``MultiAgentEpisode`` also ends an episode whose agents
are all done, calling it terminated; 2.61 calls it truncated when no agent terminated.)
Here the episode is over exactly when the PettingZoo env has no agent left
(``not env.agents``); it then counts as truncated if any agent of the last step was
truncated (a time limit ended it, so its state has a value to bootstrap), else as
terminated. While agents remain, both ``__all__`` are ``False``. Each agent's own flags
are the env's, unchanged.

**The agents' ends.** RLlib's ``MultiAgentEpisode`` (checked on Ray 2.61) also spreads the
episode's end onto the agents of its last step: once every agent is done it declares the
episode terminated if any agent ever terminated, and then gives every agent of that step
``terminated = own flag or episode terminated`` (and likewise ``truncated``). A UAV truncated
at ``max_steps`` after another UAV of its scenario had crashed or arrived (most episodes)
was thus stored as terminated, and PPO did not bootstrap its value. :func:`exact_agent_ends`
(an ``on_episode_end`` callback, run before the episode is handed to the learner) puts back
each such agent's own end, read from its last ``info["status"]`` (the code of
``"timeout"``: truncated; anything else: terminated), so that this route's per-UAV ends,
and so its bootstrapping, are the env's, as on the batched route (tested: both routes give
the same episodes).

Ray is imported here, so import this module only where RLlib is installed
(``pip install 'uav-timewindow[rllib]'``).
"""

from __future__ import annotations

from typing import Any

from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

from uav_timewindow_env.core import TIMEOUT

__all__ = ["ENV_NAME", "RLlibUAVEnv", "episode_end", "exact_agent_ends", "register"]

ENV_NAME = "uav_timewindow_v0"


def episode_end(agents_left: int, truncateds: dict[str, bool]) -> tuple[bool, bool]:
    """``(terminated, truncated)`` of the whole episode after a step: ended when no agent
    is left; truncated if any agent of that step was truncated, else terminated."""
    if agents_left:
        return False, False
    truncated = any(v for k, v in truncateds.items() if k != "__all__")
    return not truncated, truncated


class RLlibUAVEnv(ParallelPettingZooEnv):
    """``ParallelPettingZooEnv`` over our env with the episode end fixed (module docstring).

    :param config: RLlib's ``env_config``: ``{"preset": name}`` plus any keyword of
        :func:`uav_timewindow_env.parallel_env`.
    """

    def __init__(self, config: dict[str, Any] | None = None) -> None:
        from uav_timewindow_env import parallel_env

        kwargs = dict(config or {})
        preset = kwargs.pop("preset", "paper")
        super().__init__(parallel_env(preset=preset, **kwargs))

    def step(self, action_dict):
        obs, rewards, terminateds, truncateds, infos = self.par_env.step(action_dict)
        terminateds["__all__"], truncateds["__all__"] = episode_end(
            len(self.par_env.agents), truncateds)
        return obs, rewards, terminateds, truncateds, infos


def exact_agent_ends(*, episode, **kwargs) -> None:
    """``config.callbacks(on_episode_end=...)``: every agent of ``episode`` (a
    ``MultiAgentEpisode``) that RLlib marked both terminated and truncated gets its own end
    back, from its last info's ``status`` (module docstring)."""
    for agent in episode.agent_episodes.values():
        if agent.is_terminated and agent.is_truncated:
            timed_out = agent.get_infos(-1).get("status") == TIMEOUT
            agent.is_terminated, agent.is_truncated = not timed_out, timed_out


def register() -> str:
    """Register the env with Ray Tune's registry under :data:`ENV_NAME`; returns the name."""
    from ray.tune.registry import register_env

    register_env(ENV_NAME, RLlibUAVEnv)
    return ENV_NAME
