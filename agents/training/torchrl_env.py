"""A TorchRL ``EnvBase`` on the batched core: ``B`` scenarios of ``U`` UAVs per step.

``UAVTorchRLEnv(n_scenarios=B)`` has ``batch_size=[B]``; one step is one
:meth:`uav_timewindow_env.BatchedEnv.step` of all ``B`` scenarios (one kernel call). Its
keys follow TorchRL's multi-agent conventions (those of ``VmasEnv``): one agent group,
``"uavs"`` (``group_map = {"uavs": ["uav_0", ...]}``), holding per UAV

- ``("uavs", "observation")``: ``(B, U, O)`` float32 in ``[-1, 1]``, the observation of
  the PettingZoo env (:mod:`uav_timewindow_env.observations`);
- ``("uavs", "action")``: ``(B, U, 3)`` float32 in ``[-1, 1]`` (turn, climb, speed);
- ``("uavs", "reward")``, ``("uavs", "done")``, ``("uavs", "terminated")``,
  ``("uavs", "truncated")``: ``(B, U, 1)``;

and, per scenario, the root ``"done"``, ``"terminated"`` and ``"truncated"``, ``(B, 1)``.

**Per-UAV ends (termination and truncation kept apart).** A UAV's flight ends on the step
it arrives or fails (``terminated``) or is still flying at ``max_steps`` (``truncated``);
``done = terminated | truncated``. On that step it has its last observation and reward.
**An ended UAV appears zero and done**, as in the SB3 adapter
(:mod:`agents.training.sb3_vec_env`): from the next step until its scenario resets it has
the all-zero observation (never a real one: a real observation has
``cos^2 + sin^2 = 1`` in its heading entries), reward 0, ``done = terminated = True`` and
``truncated = False``, and its action is ignored. Each such step is a one-step episode
worth exactly 0, so its value target is 0 and nothing bootstraps through it.

**The scenario's end.** The root ``done`` of a scenario is set on the step its last UAV
ends; its ``truncated`` then says that some UAV of the episode reached ``max_steps``,
``terminated`` that none did.

**Auto-reset.** As every TorchRL env, it resets on ``reset()``: a collector (or
``rollout(..., break_when_any_done=False)``) calls it with ``"_reset"`` where the root
``done`` is set, and exactly those scenarios are redrawn (``config.sample``); a call
whose ``"_reset"`` marks no scenario (only ended UAVs, through the group's ``_reset``)
changes nothing. The env is built with ``allow_done_after_reset=True`` since an ended UAV
of a scenario that flies on stays done across such a call.

**Seeding.** The scenarios come from one ``numpy.random.Generator``, drawn in slot order:
``UAVTorchRLEnv(seed=s)`` and ``set_seed(s)`` both make the next full ``reset()`` fly the
first ``B`` scenarios of ``default_rng(s)``, and every later one is the next draw; with
the same actions, the same trajectories, bit for bit (the kernels are deterministic).

The step path is numpy and torch over all ``B * U`` slots: no Python loop over scenarios
or UAVs (drawing a new scenario, once per episode, is the only per-scenario Python).
The env package never imports torch; this module lives with the trainers.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from uav_timewindow_env import BatchedEnv, RewardWeights, Scenario, ScenarioConfig, make_config
from uav_timewindow_env.observations import estimated_arrival, observe

__all__ = ["GROUP", "UAVTorchRLEnv"]

GROUP = "uavs"
"""The name of the one agent group."""


class UAVTorchRLEnv(EnvBase):
    """``B`` scenarios x ``U`` UAVs as a batched multi-agent TorchRL env (module docstring).

    ``fast_reset`` (a class attribute, ``True``): :meth:`maybe_reset` writes the reset rows
    itself; ``False``: TorchRL's generic partial reset (the same tensordicts, slower).

    :param n_scenarios: ``B``, the env's ``batch_size``.
    :param preset: preset name or :class:`ScenarioConfig` the scenarios are drawn from.
    :param reward: reward weights.
    :param seed: seed of the scenario generator (``set_seed`` overrides it).
    :param threads: numba threads of the batched kernels (``BatchedEnv(threads=...)``).
    :param device: where the tensors live (the world steps on the CPU).
    :param scenarios: the ``B`` scenarios of the first full reset (default: the first
        ``B`` draws); every later one is drawn from ``preset``.
    :param redraw: ``False``: a reset restarts each scenario it resets instead of drawing
        a new one (no draws after the first ``B``; what ``bench env``'s ``BatchedEnv``
        rows do, so that a row beside them measures the tensordict layer alone).
    """

    fast_reset = True

    def __init__(self, n_scenarios: int = 16, preset: str | ScenarioConfig = "paper",
                 reward: RewardWeights | None = None, seed: int | None = None,
                 threads: int | None = None, device: str | torch.device = "cpu",
                 scenarios: Sequence[Scenario] | None = None, redraw: bool = True) -> None:
        if isinstance(n_scenarios, bool) or not isinstance(n_scenarios, (int, np.integer)) or (
                n_scenarios < 1):
            raise ValueError(f"n_scenarios must be an integer >= 1, got {n_scenarios!r}")
        b = int(n_scenarios)
        super().__init__(batch_size=torch.Size([b]), device=device,
                         allow_done_after_reset=True)
        self.config = make_config(preset)
        self.rng = np.random.default_rng(seed)
        if scenarios is not None and len(scenarios) != b:
            raise ValueError(f"scenarios: expected {b} (n_scenarios), got {len(scenarios)}")
        if scenarios is not None and any(sc.n_uavs != self.config.n_uavs for sc in scenarios):
            raise ValueError(f"scenarios: each must have the {self.config.n_uavs} UAVs of"
                             f" preset {self.config.name!r}, got"
                             f" {sorted({sc.n_uavs for sc in scenarios})}")
        self.batch = BatchedEnv(self._draw(b) if scenarios is None else list(scenarios),
                                reward, threads)
        self.n_scenarios, self.n_uavs = b, self.batch.n_uavs
        self.group_map = {GROUP: [f"uav_{i}" for i in range(self.n_uavs)]}
        self._make_specs()
        self._fresh = True  # the scenarios drawn at construction are not flown yet
        self.redraw = bool(redraw)
        u = self.n_uavs
        self._ended = np.zeros((b, u), dtype=bool)  # ended on an earlier step
        self._timed_out = np.zeros(b, dtype=bool)  # some UAV of the episode truncated
        self._obs = np.zeros((b, u, self.batch.obs_size), dtype=np.float32)
        self._own_keys = {"done", "terminated", "truncated", *(
            (GROUP, k) for k in ("observation", "done", "terminated", "truncated",
                                 "action"))}

    def _draw(self, k: int):
        return [self.config.sample(self.rng) for _ in range(k)]

    def _make_specs(self) -> None:
        b, u, o = self.n_scenarios, self.n_uavs, self.batch.obs_size
        dev = self.device

        def flags(*shape):
            return Categorical(n=2, shape=torch.Size(shape), dtype=torch.bool, device=dev)

        self.full_observation_spec = Composite(
            {GROUP: Composite({"observation": Bounded(-1.0, 1.0, (b, u, o), dtype=torch.float32,
                                                      device=dev)}, shape=(b, u))},
            shape=(b,), device=dev)
        self.full_action_spec = Composite(
            {GROUP: Composite({"action": Bounded(-1.0, 1.0, (b, u, 3), dtype=torch.float32,
                                                 device=dev)}, shape=(b, u))},
            shape=(b,), device=dev)
        self.full_reward_spec = Composite(
            {GROUP: Composite({"reward": Unbounded((b, u, 1), dtype=torch.float32, device=dev)},
                              shape=(b, u))},
            shape=(b,), device=dev)
        self.full_done_spec = Composite(
            {"done": flags(b, 1), "terminated": flags(b, 1), "truncated": flags(b, 1),
             GROUP: Composite({"done": flags(b, u, 1), "terminated": flags(b, u, 1),
                               "truncated": flags(b, u, 1)}, shape=(b, u))},
            shape=(b,), device=dev)

    # ------------------------------------------------------------------ TorchRL API
    def _set_seed(self, seed: int | None) -> None:
        self.rng = np.random.default_rng(seed)
        self._fresh = False

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        b = self.n_scenarios
        reset = None if tensordict is None else tensordict.get("_reset", None)
        if reset is None:  # everything
            if self._fresh or not self.redraw:
                self.batch.reset(None, None, return_obs=False)
                self._fresh = False
            else:
                self.batch.reset(None, self._draw(b), return_obs=False)
            which = np.arange(b)
            self._restarted(which, reset_done=False)
        else:
            which = np.flatnonzero(reset.reshape(b).cpu().numpy())
            self._restarted(which)
        idle = torch.from_numpy(self._ended[..., None].copy())
        none = torch.zeros_like(idle)
        root = torch.zeros((b, 1), dtype=torch.bool)
        return self._out(self._obs, None, idle, idle, none, root, root, root)

    def _restarted(self, which: np.ndarray, reset_done: bool = True) -> np.ndarray:
        """Reset the scenarios ``which`` (already reset in the core unless ``reset_done``:
        redrawn, or restarted without ``redraw``); their ``(n, U, O)`` first observations,
        also written into ``self._obs`` (a new array: one a returned tensordict holds is
        never changed)."""
        if not which.size:
            return self._obs[which]
        if reset_done:
            self.batch.reset(which, self._draw(which.size) if self.redraw else None,
                             return_obs=False)
        rows = self.batch.core.rows(which)
        fresh = observe(rows, estimated_arrival(rows))
        self._obs = self._obs.copy()
        self._obs[which] = fresh
        self._ended[which] = False
        self._timed_out[which] = False
        return fresh

    def maybe_reset(self, tensordict: TensorDictBase) -> TensorDictBase:
        """TorchRL's ``maybe_reset`` (what ``step_and_maybe_reset``, and so every collector,
        calls after a step) on the scenarios whose root ``done`` is set, written straight
        into their rows: the same tensordict as the generic partial reset (``reset`` with
        ``"_reset"``, then a masked merge of every entry) gives, in a few indexed writes
        (tested equal). A tensordict holding other entries than this env's and the action
        (a recurrent policy's state, say) takes the generic path."""
        keys = set(tensordict.keys(True, True))
        if not self.fast_reset or not keys <= self._own_keys:
            return super().maybe_reset(tensordict)
        over = tensordict.get("done").reshape(self.n_scenarios).cpu().numpy()
        which = np.flatnonzero(over)
        if not which.size:  # no scenario over: a reset would change nothing
            return tensordict
        fresh = self._restarted(which)
        idx = torch.from_numpy(which).to(self.device)
        out = tensordict.copy()  # new entries below; the step's own tensors stay as they are

        def rows_set(key, value) -> None:
            new = tensordict.get(key).clone()
            new[idx] = value
            out.set(key, new)

        rows_set((GROUP, "observation"), torch.from_numpy(fresh).to(self.device))
        for key in ("done", "terminated", "truncated"):
            rows_set(key, False)
            rows_set((GROUP, key), False)
        if (GROUP, "action") in keys:  # the generic merge pads it with 0 where it resets
            rows_set((GROUP, "action"), 0.0)
        return out

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        actions = tensordict.get((GROUP, "action")).detach().cpu().numpy()
        out = self.batch.step(actions)
        idle = self._ended
        terminated = out.terminated | idle
        truncated = out.truncated
        self._ended = ended = idle | out.terminated | out.truncated
        self._timed_out |= out.truncated.any(axis=1)
        over = ended.all(axis=1)
        self._obs = out.obs  # zeros for the UAVs that had ended before the step
        root_trunc = over & self._timed_out
        return self._out(
            out.obs, out.reward, torch.from_numpy(terminated | truncated)[..., None],
            torch.from_numpy(terminated)[..., None], torch.from_numpy(truncated)[..., None],
            torch.from_numpy(over)[:, None], torch.from_numpy(over & ~root_trunc)[:, None],
            torch.from_numpy(root_trunc)[:, None])

    def _out(self, obs: np.ndarray, reward: np.ndarray | None, done, terminated, truncated,
             root_done, root_terminated, root_truncated) -> TensorDict:
        b, u = self.n_scenarios, self.n_uavs
        group = {"observation": torch.from_numpy(obs), "done": done,
                 "terminated": terminated, "truncated": truncated}
        if reward is not None:
            group["reward"] = torch.from_numpy(reward.astype(np.float32))[..., None]
        td = TensorDict({GROUP: TensorDict(group, batch_size=(b, u)), "done": root_done,
                         "terminated": root_terminated, "truncated": root_truncated},
                        batch_size=(b,))
        return td if self.device == torch.device("cpu") else td.to(self.device)
