"""A Stable-Baselines3 ``VecEnv`` on the batched core: one slot per UAV per scenario.

``UAVVecEnv(n_scenarios=B)`` steps ``B`` scenarios of ``U`` UAVs at once
(:class:`~uav_timewindow_env.BatchedEnv`) and shows SB3 ``num_envs = B * U`` slots, slot
``b * U + u`` being UAV ``u`` of scenario ``b``; every slot has the per-UAV observation and
action spaces of the PettingZoo env, so one policy is shared by all UAVs (parameter
sharing). All conversions between the batched world and SB3 live in this module.

**The contract, per slot.**

- A UAV's flight ends with ``done = True`` on the step it arrives, fails or is truncated.
  ``infos[i]["terminal_observation"]`` holds its last observation, and
  ``infos[i]["TimeLimit.truncated"]`` is ``True`` when it was still flying at
  ``max_steps`` (so PPO bootstraps from the terminal observation), ``False`` otherwise.
  ``infos[i]["episode"] = {"r", "l", "t"}`` (return, length, seconds since the adapter
  started) is the flight's summary, as SB3's ``Monitor`` writes it, plus ``status``,
  ``arrival_time``, ``window_violation`` and ``parts`` (the flight's sum of each reward
  part) for logging.
- **A finished UAV's slot** waits until the other UAVs of its scenario have ended too.
  From the step it ends on, it returns the all-zero observation (never a real one: a real
  observation has ``cos^2 + sin^2 = 1`` in its heading entries), reward 0 and
  ``done = True``, with ``infos[i]["idle"] = True`` and no ``episode`` entry, and its
  action is ignored. Each idle step is thus a one-step episode worth exactly 0: the value
  target of the idle observation is 0 and nothing bootstraps through it, so idle samples
  carry no return into real states. SB3's PPO has no per-sample mask, so they still
  enter its batches (they shrink the effective batch a little and take part in advantage
  normalisation); that is as far as SB3 allows without changing the algorithm.
- **Auto-reset.** When every UAV of a scenario has ended, that scenario is reset to a new
  one drawn from the adapter's ``Generator`` (``config.sample``), and its slots return the
  new episode's first observations in the same step (their ``terminal_observation`` in
  ``infos`` is the old one's).
- **Seeding.** ``seed(s)`` (what ``PPO(seed=...)`` calls) seeds the generator at the
  next ``reset()``; the same seed gives the same scenarios and, with the same actions, the
  same trajectories.
- **State.** ``get_state()`` returns everything the adapter's future depends on, as
  numpy arrays and JSON values (the batched core's arrays, the estimated arrival times,
  the scenario generator's state, the per-slot episode sums); ``set_state`` on an
  adapter built with the same ``n_scenarios`` and scenario config continues from it bit
  for bit (what the trainer's checkpoints restore, :mod:`agents.training.ppo_checkpoint`).

The hot path (``step_wait``) is numpy over all ``B * U`` slots; Python touches only the
slots that end (their ``infos``) and the scenarios that reset (drawing a new scenario is
rejection sampling, once per episode).
"""

from __future__ import annotations

import itertools
import time
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from uav_timewindow_env import BatchedEnv, RewardWeights, ScenarioConfig, make_config
from uav_timewindow_env.core import ARRIVED, STATUS_NAMES, start_block
from uav_timewindow_env.kernels import GRID_HEADER
from uav_timewindow_env.layouts import STATE_ROWS
from uav_timewindow_env.observations import estimated_arrival, observe
from uav_timewindow_env.rewards import window_distance
from uav_timewindow_env.scenario import preset_argument

__all__ = ["MixtureVecEnv", "UAVVecEnv"]


class _BatchedSlots(VecEnv):
    """What both adapters share: every slot lives in batched worlds, so attributes are the
    adapter's own, and no slot is a wrapped Gymnasium env."""

    def close(self) -> None:
        return None

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError(f"{type(self).__name__} slots share batched worlds; cannot set"
                             f" {attr_name!r} per slot")

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None,
                   **method_kwargs) -> list[Any]:
        method = getattr(self, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper],
                       indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]


class UAVVecEnv(_BatchedSlots):
    """``B`` scenarios x ``U`` UAVs as ``B * U`` SB3 slots (see the module docstring).

    :param n_scenarios: ``B``.
    :param preset: preset name or :class:`ScenarioConfig` the scenarios are drawn from
        (``config=``: its deprecated alias).
    :param reward: reward weights.
    :param seed: seed of the scenario generator (``seed()`` overrides it at reset).
    :param threads: numba threads of the batched kernels (``BatchedEnv(threads=...)``);
        ``None``: the process default, 1 unless asked otherwise (the trainer's own
        processes already use the cores).

    ``live_steps`` counts the slot-steps of UAVs still flying since construction (the
    agent-steps the PettingZoo env and RLlib count); SB3's ``num_timesteps`` also counts
    the idle slots, so it is ``live_steps`` plus the idle samples.
    """

    def __init__(
        self,
        n_scenarios: int = 16,
        preset: str | ScenarioConfig = "paper",
        reward: RewardWeights | None = None,
        seed: int | None = None,
        threads: int | None = None,
        *,
        config: str | ScenarioConfig | None = None,
    ) -> None:
        if isinstance(n_scenarios, bool) or not isinstance(n_scenarios, (int, np.integer)) or (
            n_scenarios < 1
        ):
            raise ValueError(f"n_scenarios must be an integer >= 1, got {n_scenarios!r}")
        self.config = make_config(preset_argument(preset, config))
        self.rng = np.random.default_rng(seed)
        self.batch = BatchedEnv(self._draw(int(n_scenarios)), reward, threads)
        self.n_scenarios = int(n_scenarios)
        self.n_uavs = self.batch.n_uavs
        obs_space = spaces.Box(-1.0, 1.0, (self.batch.obs_size,), np.float32)
        act_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.render_mode = None
        super().__init__(self.n_scenarios * self.n_uavs, obs_space, act_space)
        self._actions: np.ndarray | None = None
        n = self.num_envs
        self._returns = np.zeros(n)
        self._lengths = np.zeros(n, dtype=np.int64)
        self._parts = np.zeros((n, len(self.batch.reward_parts)))
        self._start = time.perf_counter()
        self.live_steps = 0

    def _draw(self, k: int):
        return [self.config.sample(self.rng) for _ in range(k)]

    # ------------------------------------------------------------------ state
    def get_state(self) -> dict[str, Any]:
        """``{"arrays": {name: ndarray}, "rng": dict, "any_waiver": bool}``: every array of
        the batched core (its dynamic state and the loaded scenarios' data), the estimated
        arrival times, the per-slot episode sums (copies) and the generator's state. The
        core's ``Scenario`` objects are not part of it: the adapter resets scenarios only
        to newly drawn ones."""
        core = self.batch.core
        arrays = {f"core.{k}": v.copy() for k, v in vars(core).items()
                  if isinstance(v, np.ndarray)}
        # the float state block: only its state rows (after a step the block also holds
        # that step's outputs, which no later step reads)
        arrays["core._state"] = core._state[: len(STATE_ROWS)].copy()
        arrays.update({"eta": self.batch.eta.copy(), "returns": self._returns.copy(),
                       "lengths": self._lengths.copy(), "parts": self._parts.copy()})
        return {"arrays": arrays, "rng": self.rng.bit_generator.state,
                "any_waiver": bool(core._any_waiver)}

    def set_state(self, state: dict[str, Any]) -> None:
        """Continue from :meth:`get_state` of an adapter with the same ``n_scenarios`` and
        scenario config.

        :raises ValueError: a state of another shape or generator, naming the entry.
        """
        core = self.batch.core
        arrays = dict(state["arrays"])
        if "core._start_state" not in arrays and "core.start_psi" in arrays:
            # saved before the core kept its start arrays as one block (before edff51e)
            arrays["core._start_state"] = start_block(*(
                arrays[f"core.start_{n}"] for n in ("psi", "speed", "clearance", "goal_dist")))
        if "core.grids" not in arrays:  # saved before elevation grids: every slot has none
            arrays["core.grids"] = np.zeros((self.n_scenarios, 1, GRID_HEADER))
        mine = self.get_state()["arrays"]
        if set(arrays) != set(mine):
            raise ValueError(f"state: arrays {sorted(set(arrays) ^ set(mine))} do not match"
                             " this adapter")
        for name, value in arrays.items():
            value = np.asarray(value)
            same_shape = value.shape == mine[name].shape or name in ("core.peaks", "core.grids")
            if not same_shape or value.dtype != mine[name].dtype:
                raise ValueError(f"state: {name} is {value.dtype}{list(value.shape)}, this"
                                 f" adapter has {mine[name].dtype}{list(mine[name].shape)}")
        if state["rng"].get("bit_generator") != type(self.rng.bit_generator).__name__:
            raise ValueError(f"state: rng is a {state['rng'].get('bit_generator')} state")
        for name, value in arrays.items():
            if name == "core._state":
                block = np.zeros((max(len(core._state), len(value)), *value.shape[1:]))
                block[: len(value)] = value
                core._state = block
            elif name.startswith("core."):
                setattr(core, name[5:], np.array(value))
        core._bind_views()  # the limit columns and start arrays: views of their blocks
        self.batch.eta = np.array(arrays["eta"])
        self._returns[:] = arrays["returns"]
        self._lengths[:] = arrays["lengths"]
        self._parts[:] = arrays["parts"]
        core._any_waiver = bool(state["any_waiver"])
        self.rng.bit_generator.state = state["rng"]
        self._reset_seeds()
        self._actions = None

    # ------------------------------------------------------------------ VecEnv API
    def reset(self) -> np.ndarray:
        if self._seeds[0] is not None:
            self.rng = np.random.default_rng(self._seeds[0])
        self._reset_seeds()
        self._reset_options()
        obs = self.batch.reset(None, self._draw(self.n_scenarios))
        self._returns[:] = 0.0
        self._lengths[:] = 0
        self._parts[:] = 0.0
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs.reshape(self.num_envs, -1)

    def step_async(self, actions: np.ndarray) -> None:
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, 3):
            raise ValueError(f"actions must have shape ({self.num_envs}, 3), got {a.shape}")
        if not np.isfinite(a).all():
            bad = int(np.flatnonzero(~np.isfinite(a).all(axis=1))[0])
            raise ValueError(f"actions must be finite; slot {bad} got {a[bad].tolist()}")
        self._actions = np.clip(a, -1.0, 1.0).reshape(self.n_scenarios, self.n_uavs, 3)

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async(actions)")
        core = self.batch.core
        out = self.batch.step(self._actions)
        self._actions = None
        n, obs_size = self.num_envs, self.batch.obs_size
        active = out.events.active.reshape(n)
        obs = out.obs.reshape(n, obs_size)
        terminal = obs.copy()
        obs[~core.flying.reshape(n)] = 0.0  # ended or idle: the idle observation
        rewards = out.reward.reshape(n).astype(np.float32)
        ended = (out.terminated | out.truncated).reshape(n)
        dones = ended | ~active
        self.live_steps += int(np.count_nonzero(active))
        self._returns += rewards
        self._lengths += active
        names = self.batch.reward_parts
        self._parts += np.stack([out.parts[k] for k in names], axis=-1).reshape(n, len(names))
        infos: list[dict[str, Any]] = [{} for _ in range(n)]
        for i in np.flatnonzero(~active):
            infos[i]["idle"] = True
            infos[i]["terminal_observation"] = obs[i]
            infos[i]["TimeLimit.truncated"] = False
        ended_idx = np.flatnonzero(ended)
        if ended_idx.size:
            truncated = out.truncated.reshape(n)
            status = core.status.reshape(n)
            arrival = core.arrival_time.reshape(n)
            windows = core.windows.reshape(n, 2)
            now = time.perf_counter() - self._start
            for i in ended_idx:
                code = int(status[i])
                arrived = code == ARRIVED
                infos[i]["terminal_observation"] = terminal[i]
                infos[i]["TimeLimit.truncated"] = bool(truncated[i])
                infos[i]["episode"] = {
                    "r": float(self._returns[i]), "l": int(self._lengths[i]), "t": now,
                    "status": STATUS_NAMES[code],
                    "arrival_time": float(arrival[i]) if arrived else None,
                    "window_violation": float(window_distance(arrival[i], windows[i]))
                    if arrived else None,
                    "parts": dict(zip(names, self._parts[i].tolist(), strict=True)),
                }
            self._returns[ended_idx] = 0.0
            self._lengths[ended_idx] = 0
            self._parts[ended_idx] = 0.0
        over = np.flatnonzero(~core.flying.any(axis=1))
        if over.size:
            self.batch.reset(over, self._draw(over.size), return_obs=False)
            rows = core.rows(over)
            fresh = observe(rows, estimated_arrival(rows))
            obs = obs.reshape(self.n_scenarios, self.n_uavs, obs_size)
            obs[over] = fresh
            obs = obs.reshape(n, obs_size)
        return obs, rewards, dones, infos


class MixtureVecEnv(_BatchedSlots):
    """One :class:`UAVVecEnv` per task of a mixture, side by side: their slots concatenated
    in the tasks' order, every observation padded with zeros to one size (the missing
    nearest-neighbour slots; :mod:`agents.training.mixture` says why), so that one
    shared policy acts for every UAV of every task. Each task's slots keep the
    :class:`UAVVecEnv` contract (idle slots, auto-reset, ``terminal_observation``, padded
    too); each info dict of a slot also names its ``task``.

    :param tasks: the tasks (:func:`agents.training.mixture.mixture_tasks`).
    :param n_scenarios: the mixture's size: task ``t`` steps
        :func:`~agents.training.mixture.scenarios_per_task` scenarios.
    :param reward: reward weights (the same for every task).
    :param seed: task ``i``'s generator is seeded from ``SeedSequence([seed, i])``.
    :param threads: as :class:`UAVVecEnv`'s.
    """

    def __init__(self, tasks, n_scenarios: int = 64, reward: RewardWeights | None = None,
                 seed: int | None = None, threads: int | None = None) -> None:
        from .mixture import mixture_observation_size, scenarios_per_task

        self.tasks = tuple(tasks)
        if len(self.tasks) < 2:
            raise ValueError(f"tasks: a mixture needs two or more, got {list(self.tasks)}")
        self.obs_size = mixture_observation_size(self.tasks)
        counts = scenarios_per_task(self.tasks, int(n_scenarios))
        self.parts = [UAVVecEnv(counts[t], preset=t, reward=reward,
                                seed=self._task_seed(seed, i), threads=threads)
                      for i, t in enumerate(self.tasks)]
        bounds = np.cumsum([0] + [p.num_envs for p in self.parts])
        self._slices = [slice(int(a), int(b)) for a, b in itertools.pairwise(bounds)]
        obs_space = spaces.Box(-1.0, 1.0, (self.obs_size,), np.float32)
        act_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.render_mode = None
        super().__init__(int(bounds[-1]), obs_space, act_space)
        self._actions: np.ndarray | None = None

    @staticmethod
    def _task_seed(seed: int | None, i: int) -> int | None:
        if seed is None:
            return None
        return int(np.random.SeedSequence([int(seed), i]).generate_state(1)[0])

    def _pad(self, obs: np.ndarray) -> np.ndarray:
        out = np.zeros((obs.shape[0], self.obs_size), dtype=np.float32)
        out[:, : obs.shape[1]] = obs
        return out

    # ------------------------------------------------------------------ state
    def get_state(self) -> dict[str, Any]:
        """Every task's :meth:`UAVVecEnv.get_state`, its arrays' names prefixed with
        ``<task>/``, the generators' states by task and ``any_waiver`` as a list."""
        states = [p.get_state() for p in self.parts]
        arrays = {f"{t}/{k}": v for t, s in zip(self.tasks, states, strict=True)
                  for k, v in s["arrays"].items()}
        return {"arrays": arrays,
                "rng": {t: s["rng"] for t, s in zip(self.tasks, states, strict=True)},
                "any_waiver": [s["any_waiver"] for s in states]}

    def set_state(self, state: dict[str, Any]) -> None:
        """Continue from :meth:`get_state` of a mixture of the same tasks and size.

        :raises ValueError: a state of other tasks, or one a task's adapter refuses.
        """
        if set(state["rng"]) != set(self.tasks):
            raise ValueError(f"state: tasks {sorted(state['rng'])} are not this mixture's"
                             f" {list(self.tasks)}")
        for i, (t, part) in enumerate(zip(self.tasks, self.parts, strict=True)):
            prefix = f"{t}/"
            part.set_state({"arrays": {k[len(prefix):]: v for k, v in state["arrays"].items()
                                       if k.startswith(prefix)},
                            "rng": state["rng"][t], "any_waiver": state["any_waiver"][i]})
        self._reset_seeds()
        self._actions = None

    # ------------------------------------------------------------------ VecEnv API
    def reset(self) -> np.ndarray:
        if self._seeds[0] is not None:
            for i, part in enumerate(self.parts):
                part.seed(self._task_seed(self._seeds[0], i))
        self._reset_seeds()
        self._reset_options()
        obs = np.concatenate([self._pad(p.reset()) for p in self.parts])
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        a = np.asarray(actions)
        if a.shape != (self.num_envs, 3):
            raise ValueError(f"actions must have shape ({self.num_envs}, 3), got {a.shape}")
        for part, s in zip(self.parts, self._slices, strict=True):
            part.step_async(a[s])  # each checks its actions
        self._actions = a

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async(actions)")
        obs, rewards, dones, infos = [], [], [], []
        for t, part in zip(self.tasks, self.parts, strict=True):
            o, r, d, info = part.step_wait()
            for i in info:
                i["task"] = t
                if "terminal_observation" in i:
                    i["terminal_observation"] = self._pad(i["terminal_observation"][None])[0]
            obs.append(self._pad(o))
            rewards.append(r)
            dones.append(d)
            infos.extend(info)
        self._actions = None
        return np.concatenate(obs), np.concatenate(rewards), np.concatenate(dones), infos
