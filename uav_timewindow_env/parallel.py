"""The PettingZoo ``ParallelEnv``: the batched task at ``B = 1`` behind the dict API."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from .batched import BatchedEnv, check_actions
from .core import ARRIVED, FLYING
from .graph import make_adjacency, shared_neighbour_table
from .infos import PART_KEYS
from .kernels import timing_error
from .layouts import (
    E_TERMINATED,
    E_TRUNCATED,
    F_FIRST_PART,
    F_REWARD,
    FLOAT_ROWS,
    S_ARRIVAL_TIME,
    S_MIN_CLEARANCE,
    S_MIN_SEPARATION,
    S_PATH_LENGTH,
    STATE_ROWS,
)
from .observations import observation_size
from .rewards import RewardWeights
from .scenario import Scenario, ScenarioConfig, make_config, preset_argument
from .validation import check_seed

__all__ = ["UAVTimeWindowParallelEnv"]

# the action given to the kernel for a UAV no longer flying (the kernel ignores it)
_NO_ACTION = np.zeros(3)
_NOT_ARRIVED = float("inf")  # the arrival time of a UAV that has not arrived



def _info_display():
    """``(v, when, rate, violation, code) -> info`` (the layout of :mod:`.infos`), ``v`` a
    UAV's column of the step's float block: written out as one dict display (a third of
    the time of building it key by key, a UAV and step), made from the tables so that it
    lists every reward part."""
    parts = "".join(f", {key!r}: v[{F_FIRST_PART + k}]"
                    for k, key in enumerate(PART_KEYS.values()))
    body = (f"{{'arrival_time': when, 'path_length': v[{S_PATH_LENGTH}],"
            f" 'fitness': rate * v[{S_PATH_LENGTH}], 'min_clearance': v[{S_MIN_CLEARANCE}],"
            f" 'min_separation': v[{S_MIN_SEPARATION}], 'window_violation': violation,"
            f" 'status': code{parts}}}")
    return eval(f"lambda v, when, rate, violation, code: {body}")  # the rows above only


_info_of = _info_display()


class UAVTimeWindowParallelEnv(ParallelEnv):
    """Multi-UAV flight to a common goal over mountains, arriving inside a time window.

    ## Description
    ``U`` UAVs (4 in the ``paper`` preset) start at fixed or random points in a
    ``100^3`` box and fly to their own slot on a small circle around a common goal, over
    random Gaussian mountains (Eq 1 of Biomimetics 2022, 7(4), 225). Each must arrive
    inside its arrival window ``[lo, hi]`` (one common window around ``T*`` by default:
    simultaneous arrival), without crashing into the terrain, flying lower than ``H_min``
    above it, leaving the box, or coming closer than the safe distance to another UAV.
    The physics lives in :class:`~uav_timewindow_env.core.BatchedCore`; this class is that
    core with one scenario behind the PettingZoo parallel API.

    ## Action Space
    ``Box(-1, 1, (3,), float32)`` per UAV: ``(turn, climb, speed)``. ``turn`` scales the
    largest heading change allowed this step (max turn angle and min turn radius),
    ``climb`` scales the max climb/dive angle, and ``speed`` maps linearly to
    ``[v_min, v_max]`` (see :mod:`~uav_timewindow_env.kinematics`): the kinematic limits
    hold by construction. Finite values outside the box are clipped; NaN/inf are errors.

    ## Observation Space
    ``Box(-1, 1, (22 + 8K,), float32)`` per UAV, ``K`` the largest out-degree of the
    communication graph plus the scenario's ``nearest`` (30 for the default ring). See the
    table in
    :mod:`~uav_timewindow_env.observations` (own state, goal, window timing and on-time
    speed, terrain clearance below and ahead, neighbours with their estimated arrival
    times). ``state()`` is the concatenation of all UAVs' observations.

    ## Rewards
    Named parts (``progress``, ``step_cost``, ``clearance``, ``separation``, ``crash``,
    ``arrival``, ``window``, ``sync``), weighted by :class:`RewardWeights`; see
    :mod:`~uav_timewindow_env.rewards` for the formulas and why they make arriving inside
    the window learnable (the timing terms are potentials paid as ``g Phi' - Phi`` with
    ``g = RewardWeights.shaping_gamma``, 0.99 by default: set it to your learner's
    discount). Each part is reported in ``infos[agent]["reward_<part>"]``.

    ## Starting State
    Each UAV at its start, heading horizontally toward its slot, level, at
    ``(v_min + v_max) / 2``. A new scenario (terrain; starts and goal in ``random``) is drawn
    from ``self.np_random`` at every reset unless ``options={"scenario": s}`` is given.

    ## Episode End
    Per UAV: *termination* on arrival within ``arrival_radius`` of its slot (``arrived``),
    on a terrain crash (``crashed``), a collision closer than ``collision_distance``
    (``collided``) or leaving the box (``out_of_bounds``); *truncation* when the episode
    reaches ``max_steps`` (``timeout``). ``agents`` shrinks as UAVs end; the episode is over
    when it is empty.

    ## Infos
    ``infos[agent]`` is a flat dict of numbers (the table in :mod:`~uav_timewindow_env.infos`):
    ``arrival_time`` (inf until arrival, interpolated inside the step), ``path_length``
    (Eq 12), ``fitness`` (Eq 10), ``min_clearance``, ``min_separation``,
    ``window_violation`` (distance of the arrival time from the window; before arrival the
    lateness so far, ``max(0, t - hi)``), ``status`` (the code; ``STATUS_NAMES[code]``, or
    :func:`~uav_timewindow_env.infos.status_name`, is its name) and one ``reward_<part>``
    per reward part (:func:`~uav_timewindow_env.infos.reward_parts` regroups them). Every
    value is a number, so TorchRL's ``PettingZooWrapper`` reads them as tensors.

    ## Arguments
    :param preset: a preset name (``"paper"``, ``"random"``) or a :class:`ScenarioConfig`
        to start from (as :func:`make_config`'s); ``config=`` is its deprecated alias.
    :param reward: :class:`RewardWeights`; default weights when ``None``.
    :param render_mode: ``None``, ``"rgb_array"`` or ``"human"``.
    :param overrides: fields of :class:`ScenarioConfig` (and ``n_uavs``, ``n_peaks``)
        applied to the preset, e.g. ``parallel_env("random", n_uavs=6)``.

    ## Version History
    * v0: initial version. Infos made flat and numeric (``arrival_time`` inf, not None,
      before arrival; ``status`` a code; ``reward_<part>`` keys for the ``reward_parts``
      dict).
    """

    metadata: ClassVar[dict[str, Any]] = {
        "name": "uav_timewindow_v0",
        "render_modes": ["human", "rgb_array"],
        "is_parallelizable": True,
        "render_fps": 10,
    }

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
        if not isinstance(preset, (str, ScenarioConfig)):
            raise TypeError(
                f"preset must be a preset name or a ScenarioConfig, got {type(preset).__name__}"
            )
        config = make_config(preset, **overrides)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']},"
                f" got {render_mode!r}"
            )
        self.config = config
        self.reward_weights = RewardWeights() if reward is None else reward
        self.render_mode = render_mode
        self.possible_agents = [f"uav_{i}" for i in range(config.n_uavs)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._n_neighbours = shared_neighbour_table(make_adjacency(config.graph, config.n_uavs))[
            0
        ].shape[1] + config.nearest
        obs_size = observation_size(self._n_neighbours)
        self.observation_spaces = {
            a: spaces.Box(-1.0, 1.0, (obs_size,), np.float32) for a in self.possible_agents
        }
        self.action_spaces = {
            a: spaces.Box(-1.0, 1.0, (3,), np.float32) for a in self.possible_agents
        }
        self.state_space = spaces.Box(
            -1.0, 1.0, (obs_size * config.n_uavs,), np.float32
        )
        self.np_random, self.np_random_seed = seeding.np_random(None)
        self._batch: BatchedEnv | None = None
        self._obs: np.ndarray | None = None
        self._live_rows: list[tuple[str, int]] = []  # (agent, core row) of self.agents
        self._slots: list[str | None] = []  # per core row: its agent, None once ended
        self._episode: tuple[list[list[float]], float] = ([], 0.0)  # windows, fitness rate
        self._trails: list[np.ndarray] = []
        self._renderer = None

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

    @property
    def scenario(self) -> Scenario:
        """The current episode's scenario (terrain, starts, slots, windows, limits, graph)."""
        if self._batch is None:
            raise RuntimeError("no scenario before the first reset(); call reset() first")
        return self._batch.core.scenarios[0]

    @property
    def core(self):
        """The underlying :class:`BatchedCore` (``B = 1``)."""
        if self._batch is None:
            raise RuntimeError("no core before the first reset(); call reset() first")
        return self._batch.core

    # ------------------------------------------------------------------ API
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start an episode. ``options={"scenario": s}`` flies the given scenario; other
        option keys are ignored."""
        seed = check_seed(seed)
        if options is not None and not isinstance(options, dict):
            raise TypeError(f"options must be a dict or None, got {options!r}")
        if seed is not None:
            self.np_random, self.np_random_seed = seeding.np_random(seed)
        scenario = (options or {}).get("scenario")
        if scenario is None:  # drawn from this env's config: its size and graph by construction
            scenario = self.config.sample(self.np_random)
        else:
            self._check_given(scenario)
        if self._batch is None:
            self._batch = BatchedEnv([scenario], self.reward_weights)
        obs = self._batch.reset(None, [scenario])[0]
        self.agents = self.possible_agents[:]
        self._live_rows = [(a, i) for i, a in enumerate(self.agents)]
        self._slots = self.possible_agents[:]
        core = self._batch.core
        self._episode = (core.windows[0].tolist(), float(core.fitness_rate[0, 0]))
        self._obs = obs
        self._trails = [self._batch.core.pos[0].copy()]
        if self.render_mode == "human":  # Gymnasium's convention: human mode draws on reset
            self.render()
        return dict(zip(self.agents, obs, strict=True)), self._reset_infos()

    def _check_given(self, scenario: Any) -> None:
        """``options["scenario"]`` as it enters: a :class:`Scenario` of this env's size
        and graph degree."""
        if not isinstance(scenario, Scenario):
            raise TypeError(
                f"options['scenario'] must be a Scenario, got {type(scenario).__name__}"
            )
        elif scenario.n_uavs != self.config.n_uavs:
            raise ValueError(
                f"options['scenario'] has n_uavs={scenario.n_uavs}, this env has"
                f" {self.config.n_uavs}"
            )
        degree = shared_neighbour_table(scenario.adjacency)[0].shape[1]
        if degree + scenario.nearest != self._n_neighbours:
            raise ValueError(
                f"options['scenario'] has a communication graph of largest out-degree {degree}"
                f" and nearest={scenario.nearest}; this env's observation space was built for"
                f" {self._n_neighbours} neighbour slots"
            )

    def step(self, actions: dict[str, Any]):
        if self._batch is None:
            raise RuntimeError("step() called before reset(); call reset() first")
        live = self.agents
        if not live:
            raise RuntimeError("step() called after the episode ended; call reset() first")
        if not isinstance(actions, dict):
            raise TypeError(f"actions must be a dict keyed by agent, got {type(actions).__name__}")
        # every UAV's action in core order, a placeholder for those no longer flying
        # (their actions are ignored): one array, no scatter
        n = len(self.possible_agents)
        try:
            given = (list(map(actions.__getitem__, live)) if len(live) == n
                     else [_NO_ACTION if a is None else actions[a] for a in self._slots])
        except KeyError:
            given = None
        if given is None or len(actions) != len(live):  # keys of ended agents are ignored
            unknown = [a for a in actions if a not in self._index]
            if unknown:
                raise KeyError(
                    f"unknown agent(s) {unknown} in actions; agents are {self.agents}")
            missing = [a for a in live if a not in actions]
            if missing:
                raise KeyError(f"actions are missing live agent(s) {missing}")
        batch = self._batch
        core = batch.core
        try:
            stacked = np.array([given])  # its dtype tells complex or string actions apart
        except (TypeError, ValueError):
            stacked = None
        stepped = None
        if stacked is not None and stacked.dtype.kind in "biuf" and stacked.shape == (1, n, 3):
            # float32 (the action space's dtype) goes to the kernel as it is: it reads each
            # value as a double, the same number a cast gives, without the cast's copy
            joint = (stacked if stacked.dtype == np.float32
                     else stacked.astype(np.float64, copy=False))
            stepped = batch._advance(joint, events=False)  # None: not all finite
        if stepped is None:
            for a in live:  # find the culprit and raise its error
                check_actions(actions[a], (3,), f"actions[{a!r}]")
            raise AssertionError(f"actions {actions!r} failed a check check_actions passed")
        obs, floats, flags, _ = stepped  # clipped in the kernel
        pairs = self._live_rows
        self._obs = obs = obs[0]
        if self.render_mode is not None:
            self._trails.append(core.pos[0].copy())
        values = floats[:, 0].T.tolist()  # per UAV, the rows of the layout (.batched)
        status = core.status[0].tolist()
        infos = self._info_dicts(pairs, values, status)
        if len(pairs) == n:  # all flew: the core's order is the agents' (zip, no lookups)
            obs_out = dict(zip(live, obs, strict=True))
            rewards = dict(zip(live, floats[F_REWARD, 0].tolist(), strict=True))
            terms = dict(zip(live, flags[E_TERMINATED, 0].tolist(), strict=True))
            truncs = dict(zip(live, flags[E_TRUNCATED, 0].tolist(), strict=True))
        else:
            term, trunc = flags[E_TERMINATED, 0].tolist(), flags[E_TRUNCATED, 0].tolist()
            obs_out = {a: obs[i] for a, i in pairs}
            rewards = {a: values[i][F_REWARD] for a, i in pairs}
            terms = {a: term[i] for a, i in pairs}
            truncs = {a: trunc[i] for a, i in pairs}
        if status.count(FLYING) < len(pairs):  # some ended: fewer agents from now on
            self._live_rows = [(a, i) for a, i in pairs if status[i] == FLYING]
            self.agents = [a for a, _ in self._live_rows]
            self._slots = [a if code == FLYING else None
                           for a, code in zip(self.possible_agents, status, strict=True)]
        if self.render_mode == "human":
            self.render()
        return obs_out, rewards, terms, truncs, infos

    def _reset_infos(self) -> dict[str, dict[str, Any]]:
        """Every UAV's info dict at a reset (see the class docstring): the core's state,
        every reward part 0."""
        core = self._batch.core
        values = np.zeros((len(FLOAT_ROWS), core.n_uavs))
        values[: len(STATE_ROWS)] = core._state[: len(STATE_ROWS), 0]
        pairs = list(self._index.items())
        return self._info_dicts(pairs, values.T.tolist(), core.status[0].tolist())

    def _info_dicts(self, pairs: list[tuple[str, int]], values: list[list[float]],
                    status: list[int]) -> dict[str, dict[str, Any]]:
        """The info dicts of the UAVs ``pairs`` ``[(agent, core row), ...]`` (see the class
        docstring); ``values[row]`` the UAV's column of the step's float block (the layout
        of :meth:`BatchedEnv._advance`), ``status[row]`` its status code."""
        windows, rate = self._episode
        now = self._batch.core.time.item()
        info_of = _info_of
        infos = {}
        for a, i in pairs:  # as little Python as a dict per UAV allows
            v = values[i]
            lo, hi = windows[i]
            code = status[i]
            if code == ARRIVED:
                when = v[S_ARRIVAL_TIME]
                violation = timing_error(when, when, lo, hi, False)  # from the window
            else:  # not arrived (yet): the lateness so far
                when = _NOT_ARRIVED
                violation = now - hi if now > hi else 0.0
            infos[a] = info_of(v, when, rate, violation, code)
        return infos

    def state(self) -> np.ndarray:
        """All UAVs' current observations, concatenated (for centralised critics)."""
        if self._obs is None:
            raise RuntimeError("state() called before reset(); call reset() first")
        return self._obs.reshape(-1).copy()

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            import gymnasium

            gymnasium.logger.warn("render() called without a render_mode; pass render_mode=")
            return None
        if self._batch is None:
            raise RuntimeError("render() called before reset(); call reset() first")
        from .rendering import Renderer

        if self._renderer is None:
            self._renderer = Renderer(interactive=self.render_mode == "human")
        core = self._batch.core
        frame = self._renderer.draw(self.scenario, np.array(self._trails), core.status[0],
                                    self.possible_agents, core.arrival_time[0])
        return frame if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_renderer"] = None  # matplotlib figures do not pickle; rebuilt on demand
        return state

