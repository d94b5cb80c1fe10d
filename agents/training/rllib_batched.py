"""RLlib's PPO on the batched core: an env runner that steps many scenarios in one kernel
call (``uav-tw train --engine rllib``, the default ``--route batched``).

:class:`BatchedEnvRunner` is an RLlib ``SingleAgentEnvRunner`` whose env is
:class:`BatchedFlights`, ``B`` (``num_envs_per_env_runner``) scenarios of ``U`` UAVs in one
:class:`uav_timewindow_env.BatchedEnv`. Each **UAV flight is one single-agent episode** of
RLlib's (``SingleAgentEpisode``), so one module (``default_policy``) is shared by every UAV
slot, as in the SB3 trainer:

- per step, one module forward pass over the observations of the UAVs still flying, one
  ``BatchedEnv.step`` for all ``B`` scenarios (actions of UAVs that have ended are zeros
  and ignored by the kernel);
- **per-UAV ends exact**: a UAV's episode ends on the step the env says it terminated
  (arrival or failure: ``terminated=True``, no bootstrap) or was truncated (still flying at
  ``max_steps``: ``truncated=True``, RLlib's PPO bootstraps from its last observation); an
  episode cut at the end of a ``sample()`` call is an unfinished chunk, continued by the
  next call (RLlib bootstraps through the cut, as for any chunk);
- **no idle slots**: a UAV that has ended records nothing more; its scenario is reset to a
  newly drawn one when all its UAVs have ended, and the new flights start new episodes;
- **seeding**: scenario ``b`` of the env runner with index ``w`` draws its successive
  scenarios from ``numpy.random.default_rng(seed + w * B + b)``, which is exactly what the
  PettingZoo route's vectorised env gives its sub-env ``b`` of runner 0 (RLlib seeds it
  ``seed + w + b`` at the first reset and the env draws every later scenario from that
  generator), so both routes fly the same scenarios on the same seeds (tested; the
  batched route does not repeat the PettingZoo route's overlap of seeds across runners);
- **observation filter**: the same :class:`~agents.training.rllib_obs_filter.SharedMeanStdFilter`
  connector piece as the PettingZoo route, so RLlib saves, restores and merges its state
  across env runners as before; here it is applied to the whole ``(n, O)`` batch of new
  observations at once (:func:`push_batch`: the Welford statistics updated in one step by
  the parallel-variance formula, which RLlib's per-row ``push`` would reach in ``n``), and
  episodes hold the normalised observations the module acted on, as in the other route;
- **actions**: the module's sample is stored in the episode; the env gets it unsquashed
  into the action box (``normalize_actions``), else clipped (``clip_actions``), else raw,
  as RLlib's module-to-env connectors would (the step kernel clips into ``[-1, 1]`` in
  every case, so on our ``[-1, 1]`` box the three agree).

Per step the Python work is a few numpy operations over all slots; Python loops run only
over the UAVs that end and the scenarios that reset. Episodes are built from per-slot
buffers when they end or when ``sample()`` returns.

**Why a custom env runner, not RLlib's vectorised env support** (checked on Ray 2.61):
``SingleAgentEnvRunner`` over a gymnasium ``VectorEnv`` of ``B * U`` slots records every
slot at every step (auto-reset in the next step), so a UAV that has ended while the
others of its scenario fly on would be fed to the learner as idle experience, which item
"no idle slots" rules out. A ``MultiAgentEnv`` over the batch (one agent per slot, the
episode ending when every scenario has) keeps the ends exact but steps scenarios that
have ended until the slowest of the batch ends, and pays ``MultiAgentEpisode``'s per-agent
dictionaries at every step: measured 2026-12-22 on 2 shared cores (other jobs running),
``bench rl --engine rllib`` gives the rates in docs/cluster.md; the PettingZoo route
(RLlib's multi-agent runner) is the per-agent-dictionary baseline there.

Ray is imported here, so import this module only where RLlib is installed.
"""

from __future__ import annotations

import math
import time
import uuid
from typing import Any

import gymnasium as gym
import numpy as np
from ray.rllib.core.columns import Columns
from ray.rllib.env.single_agent_env_runner import SingleAgentEnvRunner
from ray.rllib.env.single_agent_episode import SingleAgentEpisode
from ray.rllib.env.utils.infinite_lookback_buffer import InfiniteLookbackBuffer
from ray.rllib.utils.metrics import WEIGHTS_SEQ_NO

from uav_timewindow_env import BatchedEnv, RewardWeights, make_config

from .rllib_obs_filter import FILTER_KEY, SharedMeanStdFilter
from .rllib_reward_norm import ReturnScaler

__all__ = ["BatchedEnvRunner", "BatchedFlights", "freeze_heap", "push_batch", "scenario_seed"]


def freeze_heap() -> None:
    """Collect garbage once, then move every object alive to the garbage collector's
    permanent generation (``gc.freeze``), so that its full collections stop walking
    them: the torch, Ray and RLlib objects of an env runner's process (about half a
    million in the driver) are alive for the whole run. Measured on 2026-12-24, the
    full collections that the per-flight episodes set off took about 30% of a
    64-scenario ``sample()`` of 16,384 agent-steps (0.213 s against 0.150 s frozen,
    docs/cluster.md). Cyclic garbage among the frozen objects is never collected."""
    import gc

    gc.collect()
    gc.freeze()


def scenario_seed(seed: int | None, worker_index: int, n_scenarios: int,
                  scenario: int) -> int | None:
    """The seed of scenario slot ``scenario`` of env runner ``worker_index`` (module
    docstring); ``None`` (unseeded) when ``seed`` is."""
    if seed is None:
        return None
    return int(seed) + int(worker_index) * int(n_scenarios) + int(scenario)


class BatchedFlights:
    """``B`` scenarios in one :class:`BatchedEnv`, each redrawn from its own generator when
    all its UAVs have ended; what :class:`BatchedEnvRunner` steps.

    :param n_scenarios: ``B``.
    :param env_config: RLlib's ``env_config``: ``preset`` (default ``"paper"``), ``reward``
        (a :class:`RewardWeights`) and any keyword of :func:`uav_timewindow_env.make_config`
        (``max_steps``...).
    :param seeds: one seed per scenario slot (``None``: unseeded).
    """

    def __init__(self, n_scenarios: int, env_config: dict[str, Any] | None = None,
                 seeds: list[int | None] | None = None) -> None:
        kwargs = dict(env_config or {})
        preset = kwargs.pop("preset", "paper")
        reward = kwargs.pop("reward", None) or RewardWeights()
        self.config = make_config(preset, **kwargs)
        seeds = [None] * n_scenarios if seeds is None else list(seeds)
        if len(seeds) != n_scenarios:
            raise ValueError(f"seeds: expected {n_scenarios}, got {len(seeds)}")
        self.rngs = [np.random.default_rng(s) for s in seeds]
        self.batch = BatchedEnv([self.config.sample(r) for r in self.rngs], reward)
        self.n_scenarios, self.n_uavs = self.batch.n_envs, self.batch.n_uavs
        self.n_slots = self.n_scenarios * self.n_uavs
        self.single_observation_space = gym.spaces.Box(-1.0, 1.0, (self.batch.obs_size,),
                                                       np.float32)
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.observation_space = self.single_observation_space
        self.action_space = self.single_action_space
        self.unwrapped = self
        self.flying = np.ones((self.n_scenarios, self.n_uavs), dtype=bool)
        self._fresh = True  # the scenarios drawn at construction are not flown yet

    def reset(self) -> np.ndarray:
        """Start every slot: ``(B * U, O)`` first observations (the scenarios drawn at
        construction first, then new draws)."""
        if self._fresh:
            obs = self.batch.reset()
            self._fresh = False
        else:
            obs = self.batch.reset(None, [self.config.sample(r) for r in self.rngs])
        self.flying[:] = True
        return obs.reshape(self.n_slots, -1)

    def step(self, actions: np.ndarray):
        """Step all scenarios with ``(B * U, 3)`` actions (rows of ended UAVs ignored):
        ``(obs, reward, terminated, truncated)`` per slot, flat ``(B * U, ...)``; a UAV that
        ends has its last observation there. ``flying`` is updated."""
        out = self.batch.step(actions.reshape(self.n_scenarios, self.n_uavs, 3))
        self.flying &= ~(out.terminated | out.truncated)
        n = self.n_slots
        return (out.obs.reshape(n, -1), out.reward.reshape(n), out.terminated.reshape(n),
                out.truncated.reshape(n))

    def reset_ended(self) -> tuple[np.ndarray, np.ndarray]:
        """Redraw every scenario none of whose UAVs flies: ``(slots, obs)``, the flat slot
        indices restarted and their ``(n, O)`` first observations."""
        over = np.flatnonzero(~self.flying.any(axis=1))
        if not over.size:
            return np.zeros(0, dtype=np.int64), np.zeros((0, self.batch.obs_size), np.float32)
        obs = self.batch.reset(over, [self.config.sample(self.rngs[b]) for b in over])
        self.flying[over] = True
        slots = (over[:, None] * self.n_uavs + np.arange(self.n_uavs)).reshape(-1)
        return slots, obs[over].reshape(len(slots), -1)

    def close(self) -> None:
        return None


def push_batch(running, x: np.ndarray) -> None:
    """Add the rows of ``x`` ``(n, O)`` to an RLlib ``MeanStdFilter``'s running statistics
    and its buffer (the statistics since the last merge), as ``n`` calls of its ``push``
    would, in one update: mean and sum of squared deviations combined by the
    parallel-variance formula (Chan et al.), the same increments added to the deltas."""
    x = np.asarray(x, dtype=np.float64)
    m = len(x)
    if not m:
        return
    mean_b = x.mean(axis=0)
    ssd_b = ((x - mean_b) ** 2).sum(axis=0)
    for rs in (running.running_stats, running.buffer):
        n = rs.num_pushes
        total = n + m
        delta = mean_b - rs.mean_array
        new_mean = rs.mean_array + delta * (m / total)
        new_ssd = rs.sum_sq_diff_array + ssd_b + delta * delta * (n * m / total)
        rs.mean_delta_array += new_mean - rs.mean_array
        rs.sum_sq_diff_delta_array += new_ssd - rs.sum_sq_diff_array
        rs.mean_array = new_mean
        rs.sum_sq_diff_array = new_ssd
        rs.num_pushes = total
        rs.num_pushes_delta += m


class BatchedEnvRunner(SingleAgentEnvRunner):
    """RLlib's ``SingleAgentEnvRunner`` on :class:`BatchedFlights` (module docstring):
    ``num_envs`` is the number of scenarios ``B``; RLlib's state handling (module weights,
    connector states, checkpoints) is the parent's. ``uav_steps_sampled`` counts the
    UAV-steps this runner has sampled."""

    def make_env(self) -> None:
        b = int(self.config.num_envs_per_env_runner)
        w = self.worker_index or 0
        seeds = [scenario_seed(self.config.seed, w, b, i) for i in range(b)]
        self.env = BatchedFlights(b, dict(self.config.env_config), seeds)
        self.num_envs = b
        self._flights_started = False
        self.uav_steps_sampled = 0  # by this env runner, over its life
        self._heap_frozen = False

    def _metrics_window(self) -> int:
        """The window of RLlib's per-episode metrics in this env runner (as
        ``SingleAgentEnvRunner._log_episode_metrics`` computes it)."""
        return max(1, math.ceil(self.config.metrics_num_episodes_for_smoothing
                                / (self.config.num_env_runners or 1)))

    # ---------------------------------------------------------------- the observation filter
    def _obs_filter(self):
        for piece in self._env_to_module.connectors:
            if isinstance(piece, SharedMeanStdFilter):
                if piece._filters is None:
                    piece._init_new_filters()
                return piece._filters[FILTER_KEY], piece._update_stats
        return None, False

    def _return_scaler(self) -> ReturnScaler | None:
        for piece in self._env_to_module.connectors:
            if isinstance(piece, ReturnScaler):
                return piece
        return None

    def _normalise(self, obs: np.ndarray) -> np.ndarray:
        running, update = self._obs_filter()
        if running is None:
            return obs.astype(np.float32)
        if update:
            push_batch(running, obs)
        return running(obs, update=False).astype(np.float32)

    # ---------------------------------------------------------------- acting
    def _act(self, obs: np.ndarray, explore: bool, random_actions: bool):
        """``(actions, logp, dist_inputs)`` for the ``(n, O)`` normalised observations."""
        import torch

        n = len(obs)
        if random_actions:
            actions = np.stack([self.env.single_action_space.sample() for _ in range(n)])
            return actions.astype(np.float32), None, None
        module = self.module
        if module.training:  # once: this runner's copy only acts, never trains
            module.eval()
        with torch.no_grad():
            batch = {Columns.OBS: torch.from_numpy(obs)}
            # the forward passes that forward_exploration/forward_inference wrap, without
            # their switching every submodule to eval mode and back at every step
            if explore:
                out = module._forward_exploration(batch)
                dist_cls = module.get_exploration_action_dist_cls()
            else:
                out = module._forward_inference(batch)
                dist_cls = module.get_inference_action_dist_cls()
            inputs = out[Columns.ACTION_DIST_INPUTS]
            dist = dist_cls.from_logits(inputs)
            if not explore:
                dist = dist.to_deterministic()
            actions = dist.sample()
            logp = dist.logp(actions) if explore else None
        return (actions.numpy().astype(np.float32),
                None if logp is None else logp.numpy().astype(np.float32),
                inputs.numpy().astype(np.float32))

    def _for_env(self, actions: np.ndarray) -> np.ndarray:
        space = self.env.single_action_space
        if self.config.normalize_actions:  # RLlib's unsquash_action, then into the box
            low, high = space.low, space.high
            return np.clip(low + (actions + 1.0) * (high - low) / 2.0, low, high)
        if self.config.clip_actions:
            return np.clip(actions, space.low, space.high)
        return actions

    # ---------------------------------------------------------------- episodes
    def _start_flights(self) -> None:
        e, n = self.env, self.env.n_slots
        size = e.single_observation_space.shape[0]
        self._obs_buf = np.zeros((n, 65, size), np.float32)  # grown as chunks get longer
        self._act_buf = np.zeros((n, 64, 3), np.float32)
        self._rew_buf = np.zeros((n, 64), np.float32)
        self._logp_buf = np.zeros((n, 64), np.float32)
        self._dist_buf = None
        self._k = np.zeros(n, dtype=np.int64)  # steps in the current chunk
        self._t0 = np.zeros(n, dtype=np.int64)  # the chunk's first timestep
        self._ret = np.zeros(n)  # the flight's return so far (all chunks)
        self._start = np.zeros(n)  # when the flight started (perf_counter)
        self._ids = [""] * n
        scaler = self._return_scaler()
        if scaler is not None:
            scaler.reset_returns()
        obs = self._normalise(e.reset())
        self._new_flights(np.arange(n), obs)
        self._flights_started = True

    def _grow(self) -> None:
        """Double the time axis of the per-slot buffers."""
        def doubled(a):
            if a is None:
                return None
            out = np.zeros((a.shape[0], 2 * a.shape[1] - (a is self._obs_buf),
                            *a.shape[2:]), a.dtype)
            out[:, :a.shape[1]] = a
            return out

        self._obs_buf, self._act_buf, self._rew_buf, self._logp_buf, self._dist_buf = (
            doubled(a) for a in (self._obs_buf, self._act_buf, self._rew_buf,
                                 self._logp_buf, self._dist_buf))

    def _new_flights(self, slots: np.ndarray, obs: np.ndarray) -> None:
        self._obs_buf[slots, 0] = obs
        self._k[slots] = 0
        self._t0[slots] = 0
        self._ret[slots] = 0.0
        self._start[slots] = time.perf_counter()
        for s in slots:
            self._ids[s] = uuid.uuid4().hex

    def _episode(self, s: int, terminated: bool, truncated: bool) -> SingleAgentEpisode:
        """Slot ``s``'s current chunk as a ``SingleAgentEpisode``: numpy-backed from the
        start (copies of the slot's buffers in RLlib's ``InfiniteLookbackBuffer``, no
        lookback), as ``to_numpy()`` would leave a list-built one, without building and
        stacking ``k`` per-step arrays; the list form when the runner keeps lists
        (``episodes_to_numpy=False``)."""
        k = int(self._k[s])
        extra = {WEIGHTS_SEQ_NO: np.full(k, self._weights_seq_no, dtype=np.int64)}
        if self._dist_buf is not None:
            if self._explored:  # log-probabilities of the sampled actions (PPO's ratio)
                extra[Columns.ACTION_LOGP] = self._logp_buf[s, :k].copy()
            extra[Columns.ACTION_DIST_INPUTS] = self._dist_buf[s, :k].copy()
        data = {"observations": self._obs_buf[s, :k + 1].copy(),
                "actions": self._act_buf[s, :k].copy(),
                "rewards": self._rew_buf[s, :k].copy()}
        if self.episodes_to_numpy:  # the episode sets the spaces of its buffers
            data = {name: InfiniteLookbackBuffer(a) for name, a in data.items()}
            extra = {name: InfiniteLookbackBuffer(a) for name, a in extra.items()}
        else:
            data = {name: list(a) for name, a in data.items()}
            extra = {name: list(a) for name, a in extra.items()}
        return SingleAgentEpisode(
            id_=self._ids[s], **data, infos=[{} for _ in range(k + 1)],
            extra_model_outputs=extra, terminated=terminated, truncated=truncated,
            t_started=int(self._t0[s]), len_lookback_buffer=0,
            observation_space=self.env.single_observation_space,
            action_space=self.env.single_action_space)

    def _sample(self, *, num_timesteps: int | None = None, num_episodes: int | None = None,
                explore: bool, random_actions: bool = False,
                force_reset: bool = False) -> list[SingleAgentEpisode]:
        """Step all scenarios until ``num_timesteps`` UAV-steps or ``num_episodes`` UAV
        flights; returns the finished flights and, when counting timesteps, a chunk of
        every unfinished one (continued by the next call)."""
        if force_reset or num_episodes is not None or not self._flights_started:
            self._start_flights()
        if not self._heap_frozen:
            freeze_heap()
            self._heap_frozen = True
        ts = eps = 0
        done: list[SingleAgentEpisode] = []
        ends: list[tuple[int, float, float]] = []  # (length, return, seconds) of each flight
        e = self.env
        self._explored = explore and not random_actions
        while (ts < num_timesteps) if num_timesteps is not None else (eps < num_episodes):
            fly = np.flatnonzero(e.flying.reshape(-1))
            k = self._k[fly]
            if k.size and k.max() >= self._act_buf.shape[1]:
                self._grow()
            actions, logp, inputs = self._act(self._obs_buf[fly, k], explore, random_actions)
            full = np.zeros((e.n_slots, 3), np.float64)
            full[fly] = self._for_env(actions)
            obs, reward, terminated, truncated = e.step(full)
            if inputs is not None:
                if self._dist_buf is None:
                    self._dist_buf = np.zeros((*self._rew_buf.shape, inputs.shape[1]),
                                              np.float32)
                self._dist_buf[fly, k] = inputs
                if logp is not None:
                    self._logp_buf[fly, k] = logp
            ended = terminated[fly] | truncated[fly]
            self._act_buf[fly, k] = actions
            scaler = self._return_scaler()
            self._rew_buf[fly, k] = (reward[fly] if scaler is None
                                     else scaler.scale(fly, reward[fly], ended, e.n_slots))
            self._ret[fly] += reward[fly]
            self._obs_buf[fly, k + 1] = self._normalise(obs[fly])
            self._k[fly] += 1
            ts += len(fly)
            for s in fly[ended]:
                done.append(self._episode(s, bool(terminated[s]), bool(truncated[s])))
                ends.append((int(self._t0[s] + self._k[s]), float(self._ret[s]),
                             time.perf_counter() - self._start[s]))
                eps += 1
            slots, first = e.reset_ended()
            if slots.size:
                self._new_flights(slots, self._normalise(first))
            if num_episodes is not None and eps >= num_episodes:
                break
        chunks = []
        if num_timesteps is not None:  # cut the unfinished flights; the next call goes on
            for s in np.flatnonzero(e.flying.reshape(-1) & (self._k > 0)):
                chunks.append(self._episode(s, False, False))
                k = self._k[s]
                self._obs_buf[s, 0] = self._obs_buf[s, k]
                self._t0[s] += k
                self._k[s] = 0
        # RLlib's episode metrics are means, minima and maxima over a window of the last
        # `window` episodes: logging only those gives the same values
        for length, ret, seconds in ends[-self._metrics_window():]:
            self._log_episode_metrics(length, ret, seconds)
        self._increase_sampled_metrics(ts, len(done))
        self.uav_steps_sampled += ts
        return done + chunks
