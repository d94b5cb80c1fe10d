"""The batched task: core + observations + rewards for ``B`` scenarios at once.

This is the layer every front end stands on: the PettingZoo env drives it with ``B = 1``
and the RL adapter with ``B > 1``. It draws no random numbers: callers pass the scenarios
(drawn from their own ``Generator``) to :meth:`BatchedEnv.reset`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from . import kernels
from .core import BatchedCore, StepEvents
from .layouts import (
    E_TERMINATED,
    E_TRUNCATED,
    F_END_PARTS,
    F_ETA,
    F_FIRST_PART,
    F_REWARD,
    FLAG_ROWS,
    FLOAT_ROWS,
    REWARD_PARTS,
)
from .observations import LOOKAHEAD, ROUTE, estimated_arrival, observation_size, observe
from .rewards import RewardWeights, _weight_vector
from .scenario import Scenario
from .threads import use_parallel

__all__ = ["BatchedEnv", "StepOutput", "check_actions"]

def check_actions(actions: object, shape: tuple[int, ...], name: str = "actions") -> np.ndarray:
    """Validate actions as they enter: right shape, finite; then clip into ``[-1, 1]``.

    Finite values outside the action box are clipped (as SB3 and Gymnasium wrappers do);
    NaN and infinity are errors, never clipped. Only real numbers (floats, integers) are
    actions (booleans count as 0 and 1): strings, complex numbers and other objects are
    refused, never parsed or cast.

    :raises ValueError: not real numbers, the wrong shape or a non-finite entry, naming
        ``name`` and the value.
    """
    try:
        raw = np.asarray(actions)
    except (TypeError, ValueError) as exc:
        shown = " ".join(repr(actions).split())  # one line, whatever the object's repr
        raise ValueError(f"{name} must be numeric, got {shown[:200]}") from exc
    if raw.dtype.kind not in "biuf":
        shown = f": {raw.tolist()!r}" if raw.size <= 12 else f" of shape {raw.shape}"
        raise ValueError(f"{name} must be numeric (real floats or integers), got dtype"
                         f" {raw.dtype}{shown}")
    a = raw.astype(np.float64, copy=False)
    if a.shape != shape:
        shown = f": {a.tolist()}" if a.size <= 12 else ""  # one line, never an array's repr
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}{shown}")
    finite = np.isfinite(a)
    if not finite.all():
        where = tuple(int(i) for i in np.argwhere(~finite)[0])
        got = a.tolist() if a.size <= 12 else f"{a[where]} at index {list(where)}"
        raise ValueError(f"{name} must be finite, got {got}")
    return np.clip(a, -1.0, 1.0)


@dataclass
class StepOutput:
    """Result of one batched step (``(B, U)`` arrays unless noted).

    :param obs: ``(B, U, O)`` float32 observations after the step; zeros (the idle
        observation) for the UAVs that had ended before it (those that end in it get
        their last observation).
    :param reward: total reward of each UAV (0 for UAVs that did not fly).
    :param parts: the named reward parts.
    :param terminated: the UAV's flight ended this step (arrival or failure).
    :param truncated: the UAV was still flying at ``max_steps``.
    :param events: the core's step events.
    """

    obs: np.ndarray
    reward: np.ndarray
    parts: dict[str, np.ndarray]
    terminated: np.ndarray
    truncated: np.ndarray
    events: StepEvents


class BatchedEnv:
    """``B`` scenarios stepped together, with observations and rewards.

    :param scenarios: the initial scenario of each slot (same ``n_uavs`` and graph degree).
    :param reward: reward weights; default :class:`RewardWeights()`.
    :param threads: numba threads for the step, observation and reward kernels
        (:mod:`.threads`); ``None``: the process default (1, the serial kernels, unless
        ``UAV_TW_NUM_THREADS`` or :func:`~uav_timewindow_env.set_num_threads` say
        otherwise). Only batches of at least ``threads.PARALLEL_MIN_BATCH`` scenarios run
        the parallel kernels; the numbers are the same with any thread count.
    """

    reward_parts = REWARD_PARTS

    def __init__(self, scenarios: Sequence[Scenario], reward: RewardWeights | None = None,
                 threads: int | None = None):
        self.core = BatchedCore(scenarios, threads)
        self.reward_weights = RewardWeights() if reward is None else reward
        if not isinstance(self.reward_weights, RewardWeights):
            raise TypeError(f"reward must be a RewardWeights, got {type(reward).__name__}")
        self.obs_size = observation_size(self.core.n_neighbours)
        self._refresh()

    @property
    def n_envs(self) -> int:
        return self.core.n_envs

    @property
    def n_uavs(self) -> int:
        return self.core.n_uavs

    def _refresh(self) -> None:
        # derived from the state the core is in now; recomputed after every reset and step
        self.eta = estimated_arrival(self.core)

    def reset(
        self, index: Sequence[int] | np.ndarray | None = None,
        scenarios: Sequence[Scenario] | None = None,
        return_obs: bool = True,
    ) -> np.ndarray | None:
        """Reset all slots or ``index`` (optionally to new scenarios).

        :returns: all slots' observations, or ``None`` with ``return_obs=False`` (saves
            the work when the caller observes after a step anyway).
        """
        self.core.reset(index, scenarios)
        self._refresh()
        return self.observe() if return_obs else None

    def observe(self) -> np.ndarray:
        """``(B, U, O)`` observations of the current state."""
        return observe(self.core, self.eta)

    def step(self, actions: np.ndarray) -> StepOutput:
        """Step every slot with ``actions`` ``(B, U, 3)``: checked (the shape, all finite,
        with the errors of :func:`check_actions`) and clipped into ``[-1, 1]`` (by the
        step kernel, as :func:`check_actions` would).

        :raises ValueError: wrong shape or a non-finite action, naming ``actions``.
        """
        stepped = self._advance(self._checked(actions))
        if stepped is None:  # a non-finite action: nothing advanced
            check_actions(actions, (self.core.n_envs, self.core.n_uavs, 3))  # raises
            raise AssertionError("the step kernel saw a non-finite action check_actions missed")
        obs, floats, flags, events = stepped
        return StepOutput(
            obs=obs,
            reward=floats[F_REWARD],
            parts=dict(zip(REWARD_PARTS, floats[F_FIRST_PART:F_END_PARTS], strict=True)),
            terminated=flags[E_TERMINATED],
            truncated=flags[E_TRUNCATED],
            events=events,
        )

    def _checked(self, actions: object) -> np.ndarray:
        """``actions`` as C-contiguous float64 of shape ``(B, U, 3)``, or the error of
        :func:`check_actions`; whether they are finite, :meth:`_advance` checks (in the
        step kernel), and the kernels clip them into ``[-1, 1]``."""
        shape = (self.core.n_envs, self.core.n_uavs, 3)
        # fast path: a real-valued array (a cast would silently take strings' numbers and
        # drop complex parts, so anything else goes through check_actions)
        if isinstance(actions, np.ndarray) and actions.dtype.kind in "biuf":
            a = np.ascontiguousarray(actions, dtype=np.float64)
            if a.shape == shape:
                return a
        return np.ascontiguousarray(check_actions(actions, shape))  # raises, naming the value

    def _kernel_settings(self) -> tuple[np.ndarray, bool, bool]:
        """The reward weights as the kernels read them (kept while ``reward_weights`` is
        the same object)."""
        w = self.reward_weights
        if getattr(self, "_settings_of", None) is not w:
            self._settings = (_weight_vector(w), w.window_target == "centre",
                              w.window_estimate == "speed")
            self._settings_of = w
        return self._settings

    def _advance(self, actions: np.ndarray, events: bool = True):
        """Step checked actions (:meth:`_checked`): ``(obs, floats, flags, events)``,
        ``floats`` ``(len(FLOAT_ROWS), B, U)`` and ``flags`` ``(len(FLAG_ROWS), B, U)``,
        the blocks of :func:`.kernels.step_env` (rows named in :mod:`.layouts`). One
        kernel call: :func:`.kernels.step_env`, or
        :func:`.kernels.step_env_parallel` where the batch runs on threads (the same
        steps, each on its parallel twin). ``events=False``: no
        :class:`StepEvents` (``None``; the PettingZoo env needs none), and ``flags``
        is a buffer the next such step overwrites (read it before).

        Returns ``None``, with nothing advanced, when an action is not finite (the step
        kernel checks; the caller then finds the culprit and raises)."""
        core = self.core
        b, u = core.n_envs, core.n_uavs
        prev, eta_prev = core.pos, self.eta
        weights, centre, speed_estimate = self._kernel_settings()
        step = (kernels.step_env_parallel if use_parallel(b, core.threads)
                else kernels.step_env)
        new = core._next_arrays(len(FLOAT_ROWS), len(FLAG_ROWS), fresh_events=events)
        floats, flags = new[1], new[2]
        obs = np.empty((b, u, self.obs_size), dtype=np.float32)
        finite = step(
            actions, core.goals, core.windows, core.lower, core.upper, core.base_height,
            core.peaks, core.grids, core._limits, core.neighbours, core.neighbour_valid,
            LOOKAHEAD, ROUTE,
            weights, core._any_waiver, centre, speed_estimate,
            prev, core._state, core.status, core.time, core.steps, eta_prev, *new, obs,
        )
        if not finite:
            return None
        self.eta = floats[F_ETA]
        return obs, floats, flags, core._commit(prev, *new, events=events)
