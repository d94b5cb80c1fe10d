"""The SuperSuit route to SB3 (``black_death_v3`` + ``pettingzoo_env_to_vec_env_v1`` +
``concat_vec_envs_v1``), for comparison with :mod:`agents.training.sb3_vec_env`.

SuperSuit 3.11's ``black_death_v3`` decides that an episode is over when every agent
returned in a step has ``terminations[a] and truncations[a]`` (both), and otherwise keeps
stepping the env after its last agents have ended. Our env ends UAVs by termination *or*
truncation, so on its own that route steps past the end (which the env refuses).
:class:`EndTogether` bridges it: on the step that ends the episode it reports both flags
``True`` for the agents of that step. The route's known limits, all SuperSuit's:

- per-agent termination is lost: ``black_death_v3`` reports every slot as not done until
  the whole episode ends, with a zero observation and reward 0 for UAVs that ended
  (so the learner never sees a UAV's own end, and crashes are not episode ends);
- termination and truncation are indistinguishable (``TimeLimit.truncated`` is never set),
  so PPO never bootstraps a truncated flight;
- the route cannot be seeded: ``PPO(seed=...)``, ``venv.seed(s)`` and
  ``venv.reset(seed=s)`` all fail (``'ConcatVecEnv' object has no attribute 'seed'``), so
  its scenarios come from unseeded generators and runs are not reproducible;
- ``num_cpus=0`` steps the copies one after another in Python.
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils.wrappers import BaseParallelWrapper

__all__ = ["EndTogether", "make_supersuit_vec_env"]


class EndTogether(BaseParallelWrapper):
    """Report ``termination = truncation = True`` for the agents of the step that ends the
    episode (see the module docstring); every other step passes through unchanged."""

    def step(self, actions: dict[str, Any]):
        obs, rewards, terms, truncs, infos = self.env.step(actions)
        if not self.env.agents:
            terms = dict.fromkeys(terms, True)
            truncs = dict.fromkeys(truncs, True)
        return obs, rewards, terms, truncs, infos

    @property
    def agents(self) -> list[str]:
        return self.env.agents

    @agents.setter
    def agents(self, value: list[str]) -> None:
        self.env.agents = value


def make_supersuit_vec_env(n_envs: int = 16, config: str = "paper"):
    """``n_envs`` PettingZoo envs through SuperSuit into one SB3 ``VecEnv`` of
    ``n_envs x U`` slots.

    :raises ImportError: SuperSuit is not installed (``pip install supersuit``).
    """
    try:
        import supersuit as ss
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise ImportError("the SuperSuit route needs supersuit: pip install supersuit") from exc
    from uav_timewindow_env import parallel_env

    env = ss.black_death_v3(EndTogether(parallel_env(preset=config)))
    venv = ss.pettingzoo_env_to_vec_env_v1(env)
    return ss.concat_vec_envs_v1(venv, n_envs, num_cpus=0, base_class="stable_baselines3")
