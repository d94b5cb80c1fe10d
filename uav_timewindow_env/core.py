"""The batched world: ``B`` scenarios of ``U`` UAVs stepped together.

This is the single source of truth for the physics: its state lives here as numpy arrays
and one compiled kernel (:func:`.kernels.step_world`, inside the step of
:class:`~uav_timewindow_env.BatchedEnv`) advances it, in the order below.
Every array has a leading batch dimension: positions are ``(B, U, 3)``, per-UAV scalars
``(B, U)``. The PettingZoo env is this core at ``B = 1``; the fast RL adapter steps it at
``B > 1``. The core knows nothing of rewards or observations (see :mod:`.observations`,
:mod:`.rewards`, :mod:`.batched`).

Per step, for every UAV flying at the start of the step (in this order):

1. kinematics (:func:`.kinematics.integrate`) gives the segment ``p -> p'``;
2. arrival: the first point of the segment within ``arrival_radius`` of the UAV's goal
   slot ends its flight there; its arrival time is interpolated inside the step
   (``t + s * dt``), so arrival times are not quantised to ``dt``;
3. leaving the box (``p'`` outside ``[lower, upper]``) terminates as ``out_of_bounds``;
4. terrain: clearance ``z' - terrain(x', y')`` at the segment's end; ``<= 0`` terminates as
   ``crashed``; below ``min_height`` is a violation (recorded, not terminal);
5. separation (Eqs 7-9 read as a minimum distance in space *and time*): for every pair of
   UAVs flying at the start of the step, the closest approach of the two linear motions
   during the step. Below ``collision_distance`` both terminate as ``collided``; below
   ``safe_distance`` it is a violation (recorded). Pairs where both UAVs are within
   ``separation_waiver_radius`` of their own slots are exempt;
6. the clock advances; UAVs still flying at ``max_steps`` are truncated (``timeout``).

A terminated UAV stays frozen where its flight ended and takes no further part.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .graph import shared_neighbour_table
from .kernels import (
    ARRIVED,
    COLLIDED,
    CRASHED,
    FLYING,
    GRID_HEADER,
    NEAREST,
    OUT_OF_BOUNDS,
    TIMEOUT,
)
from .layouts import (
    CORE_FLAGS,
    CORE_FLOATS,
    E_ACTIVE,
    E_ARRIVED,
    E_COLLIDED,
    E_CRASHED,
    E_OUT_OF_BOUNDS,
    F_STEP_CLEARANCE,
    F_STEP_LENGTH,
    F_STEP_SEPARATION,
    LIMITS,
    S_ARRIVAL_TIME,
    S_CLEARANCE,
    S_GAMMA,
    S_GOAL_DIST,
    S_MIN_CLEARANCE,
    S_MIN_SEPARATION,
    S_PATH_LENGTH,
    S_PSI,
    S_SPEED,
    STATE_ROWS,
)
from .scenario import Scenario
from .terrain import terrain_height
from .threads import check_threads

__all__ = [
    "ARRIVED",
    "COLLIDED",
    "CRASHED",
    "FLYING",
    "OUT_OF_BOUNDS",
    "STATE_ROWS",
    "STATUS_NAMES",
    "TIMEOUT",
    "BatchedCore",
    "CoreRows",
    "StepEvents",
    "limit_column",
    "start_block",
]

# status codes FLYING, ARRIVED, CRASHED, COLLIDED, OUT_OF_BOUNDS, TIMEOUT = 0 ... 5
STATUS_NAMES = ("flying", "arrived", "crashed", "collided", "out_of_bounds", "timeout")


def start_block(psi: np.ndarray, speed: np.ndarray, clearance: np.ndarray,
                goal_dist: np.ndarray) -> np.ndarray:
    """A reset's float state in the layout of the state block (rows :data:`STATE_ROWS`)
    from its four varying parts, each ``(B, U)``: heading, speed, clearance (also the
    lowest clearance so far) and distance to the slot; level, nothing flown, not arrived
    (NaN), no approach yet (inf). What :class:`BatchedCore` keeps as ``_start_state``."""
    psi = np.asarray(psi, dtype=np.float64)
    block = np.zeros((len(STATE_ROWS), *psi.shape))
    block[S_PSI] = psi
    block[S_SPEED] = speed
    block[S_ARRIVAL_TIME] = np.nan
    block[S_CLEARANCE] = clearance
    block[S_GOAL_DIST] = goal_dist
    block[S_MIN_CLEARANCE] = clearance
    block[S_MIN_SEPARATION] = np.inf
    return block


def limit_column(s: Scenario) -> list[float]:
    """Scenario ``s``'s values of the limit rows (:data:`.layouts.LIMITS`, in order): the
    scenario's own (time step, arrival and waiver radius, episode length, Eqs 10-11's
    fitness rate), and for every other row the attribute of that name of ``s.limits``."""
    own = {"dt": s.dt, "arrival_radius": s.arrival_radius,
           "waiver_radius": s.separation_waiver_radius, "max_steps": s.max_steps,
           "fitness_rate": s.fitness_rate}
    return [own[name] if name in own else getattr(s.limits, name) for name in LIMITS]


def _state_row(row: int, doc: str) -> property:
    """A ``(B, U)`` float state array of :class:`BatchedCore`: row ``row`` of its state
    block. Assigning one replaces the block by a copy with that row set, so arrays held
    from before keep their values (as after a step)."""

    def get(self: BatchedCore) -> np.ndarray:
        return self._state[row]

    def set_(self: BatchedCore, value: np.ndarray) -> None:
        state = self._state.copy()
        state[row] = value
        self._state = state

    return property(get, set_, doc=doc)


@dataclass
class StepEvents:
    """What happened in one core step; all arrays ``(B, U)`` unless noted.

    :param active: the UAV was flying at the start of the step (it acted).
    :param prev_pos: ``(B, U, 3)`` positions before the step.
    :param step_length: distance flown this step (to the arrival point when arriving).
    :param clearance: height above the terrain at the end of the step.
    :param min_separation: closest approach to any other UAV during the step (``inf`` when
        no other UAV was flying or all pairs are exempt).
    :param arrived, crashed, collided, out_of_bounds: terminations this step.
    :param truncated: ``(B,)`` the scenario hit ``max_steps`` this step.
    """

    active: np.ndarray
    prev_pos: np.ndarray
    step_length: np.ndarray
    clearance: np.ndarray
    min_separation: np.ndarray
    arrived: np.ndarray
    crashed: np.ndarray
    collided: np.ndarray
    out_of_bounds: np.ndarray
    truncated: np.ndarray

    @property
    def terminated(self) -> np.ndarray:
        return self.arrived | self.crashed | self.collided | self.out_of_bounds

    @property
    def failed(self) -> np.ndarray:
        return self.crashed | self.collided | self.out_of_bounds


class BatchedCore:
    """State and dynamics of ``B`` scenarios with ``U`` UAVs each.

    :param scenarios: one scenario per batch slot; all must have the same number of UAVs
        and the same largest out-degree of their communication graph.
    :param threads: numba threads for the step (:mod:`.threads`); ``None``: the process
        default (1, the serial kernel, unless asked otherwise).

    State (``(B, U)`` unless noted): ``pos`` ``(B, U, 3)``, ``psi``, ``gamma``, ``speed``,
    ``status`` (int8, see ``STATUS_NAMES``), ``arrival_time`` (NaN until arrival),
    ``clearance`` (height above the terrain now), ``goal_dist`` (straight distance to the
    slot now), ``path_length``, ``min_clearance``, ``min_separation``, ``time`` ``(B,)``,
    ``steps`` ``(B,)``. Scenario data are stored as arrays too (``goals``, ``windows``, the
    terrain ``peaks`` padded with flat peaks and the elevation ``grids`` (``(B, 1 + ny, C)``
    grid blocks, :func:`~.kernels.grid_height`; a slot without one says ``nx = 0``), the
    limits as ``(B, 1)`` columns, ``fitness_rate``
    ``k + (1 - k) K`` of Eqs 10-11, the neighbour table: the graph's neighbours, then
    ``n_nearest`` entries :data:`~.kernels.NEAREST` that the observation fills with the
    nearest UAVs in flight). Each step replaces the state
    arrays by new ones; the ``(B, U)`` float ones are rows of one block, which the fused
    step kernel reads (assigning one copies the block).
    """

    def __init__(self, scenarios: Sequence[Scenario], threads: int | None = None) -> None:
        if len(scenarios) < 1:
            raise ValueError("scenarios must hold at least one Scenario")
        self._check_scenarios(scenarios, "scenarios", scenarios[0])
        self.threads = None if threads is None else check_threads(threads)
        self.n_envs = len(scenarios)
        self.n_uavs = scenarios[0].n_uavs
        self.n_nearest = scenarios[0].nearest
        self.n_neighbours = (shared_neighbour_table(scenarios[0].adjacency)[0].shape[1]
                             + self.n_nearest)
        b, u = self.n_envs, self.n_uavs
        self.scenarios: list[Scenario] = list(scenarios)
        self._alloc_peaks(max(1, max(s.terrain.n_peaks for s in scenarios)))
        self.grids = np.zeros((b, 1, GRID_HEADER))  # grown by _load where a grid needs it
        self.base_height = np.zeros(b)
        self.lower = np.zeros((b, 1, 3))
        self.upper = np.zeros((b, 1, 3))
        self.goals = np.zeros((b, u, 3))
        self.windows = np.zeros((b, u, 2))
        # the limit columns are views of one block, which the fused step kernel reads
        self._limits = np.zeros((len(LIMITS), b, 1))
        self._loaded: list[Scenario | None] = [None] * b
        self.starts = np.zeros((b, u, 3))
        # each slot's float state at a reset, in the layout of the state block (one copy
        # resets it); the start_* arrays are rows of it
        zeros = np.zeros((b, u))
        self._start_state = start_block(zeros, zeros, zeros, zeros)
        self._bind_views()
        self.neighbours = np.zeros((b, u, self.n_neighbours), dtype=np.intp)
        self.neighbour_valid = np.zeros((b, u, self.n_neighbours), dtype=bool)
        self.pos = np.zeros((b, u, 3))
        self.status = np.zeros((b, u), dtype=np.int8)
        self._state = np.zeros((CORE_FLOATS, b, u))  # the (B, U) float state (STATE_ROWS)
        self.time = np.zeros(b)
        self.steps = np.zeros(b, dtype=np.int64)
        self.reset()

    # the attributes that are views of a block (a pickle would copy them apart)
    _VIEWS = (*LIMITS, "start_psi", "start_speed", "start_clearance",
              "start_goal_dist")

    def _bind_views(self) -> None:
        """The limit columns as views of ``_limits``, the ``start_*`` arrays as rows of
        ``_start_state`` (made at construction and again after unpickling)."""
        for name, column in zip(LIMITS, self._limits, strict=True):
            setattr(self, name, column)
        start = self._start_state
        self.start_psi, self.start_speed = start[S_PSI], start[S_SPEED]
        self.start_clearance, self.start_goal_dist = start[S_CLEARANCE], start[S_GOAL_DIST]

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        for name in self._VIEWS:
            state.pop(name, None)
        return state

    def __setstate__(self, state: dict) -> None:
        if "_start_state" not in state:  # pickled before the start block (edff51e)
            state = {**state, "_start_state": start_block(
                state["start_psi"], state["start_speed"], state["start_clearance"],
                state["start_goal_dist"])}
        state.setdefault("n_nearest", 0)  # pickled before nearest-neighbour sensing
        if "grids" not in state:  # pickled before elevation grids: none in any slot
            state["grids"] = np.zeros((len(state["scenarios"]), 1, GRID_HEADER))
        self.__dict__.update(state)
        self._bind_views()

    @staticmethod
    def _check_scenarios(scenarios: Sequence[Scenario], name: str, like: Scenario) -> None:
        """Every entry a :class:`Scenario` with ``like``'s number of UAVs and graph degree."""
        if not isinstance(like, Scenario):
            raise TypeError(f"{name}[0] must be a Scenario, got {type(like).__name__}")
        degree = shared_neighbour_table(like.adjacency)[0].shape[1]
        for k, s in enumerate(scenarios):
            if not isinstance(s, Scenario):
                raise TypeError(f"{name}[{k}] must be a Scenario, got {type(s).__name__}")
            if s.n_uavs != like.n_uavs:
                raise ValueError(f"{name}[{k}] has n_uavs={s.n_uavs}, the batch has"
                                 f" n_uavs={like.n_uavs}; every slot needs the same count")
            if s.nearest != like.nearest:
                raise ValueError(f"{name}[{k}] has nearest={s.nearest}, the batch has"
                                 f" nearest={like.nearest}; every slot needs the same count")
            if s.adjacency is not like.adjacency:
                d = shared_neighbour_table(s.adjacency)[0].shape[1]
                if d != degree:
                    raise ValueError(f"{name}[{k}] has a communication graph of largest"
                                     f" out-degree {d}, the batch has {degree}")

    def _check_index(self, index: Sequence[int] | np.ndarray) -> np.ndarray:
        idx = np.asarray(index)
        if idx.size == 0:
            return idx.astype(np.intp).reshape(-1)
        if idx.ndim != 1 or idx.dtype.kind not in "iu":
            raise ValueError(f"index must be a 1-D sequence of integer slot numbers, got"
                             f" {index!r}")
        if idx.min() < 0 or idx.max() >= self.n_envs:
            raise ValueError(f"index must hold slots in [0, {self.n_envs - 1}] (n_envs="
                             f"{self.n_envs}), got {idx.tolist()}")
        return idx.astype(np.intp, copy=False)

    def _alloc_peaks(self, n_peaks: int) -> None:
        old = getattr(self, "peaks", None)
        self.peaks = np.zeros((self.n_envs, n_peaks, 5))
        self.peaks[..., 3:] = 1.0  # flat padding peaks: height 0, spread 1
        if old is not None:
            self.peaks[:, : old.shape[1]] = old

    # ------------------------------------------------------------------ reset
    def reset(
        self, index: Sequence[int] | np.ndarray | None = None,
        scenarios: Sequence[Scenario] | None = None,
    ) -> None:
        """Reset all slots (``index=None``) or the given ones, optionally to new scenarios.

        :param index: slots to reset; ``None`` means all.
        :param scenarios: one new scenario per reset slot; ``None`` keeps each slot's own.
        """
        idx = np.arange(self.n_envs) if index is None else self._check_index(index)
        if scenarios is not None:
            if len(scenarios) != idx.size:
                raise ValueError(
                    f"scenarios has {len(scenarios)} entries for {idx.size} reset slots"
                )
            if idx.size:
                self._check_scenarios(scenarios, "scenarios", self.scenarios[0])
            for i, s in zip(idx, scenarios, strict=True):
                self.scenarios[int(i)] = s
        for i in idx:
            s = self.scenarios[int(i)]
            if self._loaded[int(i)] is not s:
                self._load(int(i), s)
        self._any_waiver = bool((self.waiver_radius > 0).any())
        # the dynamic state, for all reset slots at once (a slice when all: no gather)
        sel = slice(None) if index is None else idx
        self.pos[sel] = self.starts[sel]
        self._state[: len(STATE_ROWS), sel] = self._start_state[:, sel]
        self.status[sel] = FLYING
        self.time[sel] = 0.0
        self.steps[sel] = 0

    def _load(self, i: int, s: Scenario) -> None:
        """Copy scenario ``s``'s static data into slot ``i``."""
        p = s.terrain.n_peaks
        if p > self.peaks.shape[1]:
            self._alloc_peaks(p)
        self.peaks[i] = 0.0
        self.peaks[i, :, 3:] = 1.0
        self.peaks[i, :p] = s.terrain.peaks
        self.base_height[i] = s.terrain.base_height
        block = s.terrain._kernel_grid[0]
        rows, cols = block.shape
        if rows > self.grids.shape[1] or cols > self.grids.shape[2]:
            old = self.grids
            self.grids = np.zeros((self.n_envs, max(rows, old.shape[1]),
                                   max(cols, old.shape[2])))
            self.grids[:, : old.shape[1], : old.shape[2]] = old
        self.grids[i] = 0.0
        self.grids[i, :rows, :cols] = block
        self.lower[i, 0] = s.lower
        self.upper[i, 0] = s.upper
        self.goals[i] = s.goals
        self.windows[i] = s.windows
        self._limits[:, i, 0] = limit_column(s)
        nbr, valid = shared_neighbour_table(s.adjacency)
        degree = self.n_neighbours - self.n_nearest
        if nbr.shape[1] != degree or s.nearest != self.n_nearest:
            raise ValueError(
                f"scenario graph has largest out-degree {nbr.shape[1]} and nearest="
                f"{s.nearest}, this core was built for {degree} and {self.n_nearest}"
            )
        self.neighbours[i, :, :degree] = nbr
        self.neighbour_valid[i, :, :degree] = valid
        self.neighbours[i, :, degree:] = NEAREST  # filled by the observation kernel
        self.neighbour_valid[i, :, degree:] = True
        self.starts[i] = s.starts
        start = self._start_state[:, i]
        start[S_PSI] = s.start_headings
        start[S_SPEED] = s.start_speeds
        start[S_CLEARANCE] = start[S_MIN_CLEARANCE] = s.starts[:, 2] - s.terrain.height(
            s.starts[:, 0], s.starts[:, 1])
        start[S_GOAL_DIST] = np.linalg.norm(s.goals - s.starts, axis=-1)
        self._loaded[i] = s

    # ------------------------------------------------------------------ queries
    def rows(self, index: Sequence[int] | np.ndarray) -> CoreRows:
        """A read-only view of some batch rows (to observe only the slots just reset)."""
        return CoreRows(self, np.asarray(index, dtype=np.intp))

    @property
    def flying(self) -> np.ndarray:
        """``(B, U)`` bool: still flying."""
        return self.status == FLYING

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Terrain height of each slot's terrain at points ``(B, ...)``."""
        shape = x.shape
        xf = x.reshape(self.n_envs, -1)
        yf = y.reshape(self.n_envs, -1)
        return terrain_height(xf, yf, self.base_height, self.peaks, self.grids).reshape(shape)

    @property
    def fitness(self) -> np.ndarray:
        """``(B, U)`` Eq 10 so far: ``k mile + (1 - k) oil`` with ``oil = K mile`` (Eq 11)."""
        return self.fitness_rate * self.path_length

    def distance_to_go(self) -> np.ndarray:
        """``(B, U)`` straight distance still to fly before the arrival sphere."""
        return np.maximum(self.goal_dist - self.arrival_radius, 0.0)

    @property
    def state_block(self) -> np.ndarray:
        """The ``(B, U)`` float state as one block, rows :data:`.layouts.STATE_ROWS` first
        (after a step, the step's output block, :func:`.kernels.step_env`)."""
        return self._state

    @property
    def limit_block(self) -> np.ndarray:
        """``(len(LIMITS), B, 1)`` the limits as one block, rows :data:`.layouts.LIMITS`."""
        return self._limits

    # ------------------------------------------------------------------ step
    def _next_arrays(self, n_floats: int = CORE_FLOATS, n_flags: int = CORE_FLAGS,
                     fresh_events: bool = True) -> tuple[np.ndarray, ...]:
        """Arrays for the state after a step and for its events (see
        :func:`.kernels.step_env` for the blocks): ``new_pos``, ``floats``
        ``(n_floats, B, U)``, ``flags`` ``(n_flags, B, U)``, ``status``, ``time``,
        ``steps``, ``truncated``. The state's are fresh (arrays held from before keep the
        old state); ``fresh_events=False`` reuses one ``flags`` and ``truncated`` from
        step to step, for a caller that reads them before the next step and keeps
        nothing (the PettingZoo env). Few allocations: at ``B = 1`` they add up."""
        b, u = self.n_envs, self.n_uavs
        if fresh_events:
            flags, truncated = np.empty((n_flags, b, u), dtype=bool), np.empty(b, dtype=bool)
        else:
            scratch = getattr(self, "_event_scratch", None)
            if scratch is None or scratch[0].shape[0] != n_flags:
                scratch = self._event_scratch = (np.empty((n_flags, b, u), dtype=bool),
                                                 np.empty(b, dtype=bool))
            flags, truncated = scratch
        return (np.empty((b, u, 3)), np.empty((n_floats, b, u)), flags,
                np.empty((b, u), dtype=np.int8), np.empty(b), np.empty(b, dtype=np.int64),
                truncated)

    def _commit(self, prev: np.ndarray, new_pos: np.ndarray, floats: np.ndarray,
                flags: np.ndarray, status: np.ndarray, time: np.ndarray, steps: np.ndarray,
                truncated: np.ndarray, events: bool = True) -> StepEvents | None:
        """Make the arrays of :meth:`_next_arrays`, written by a step kernel, the state;
        the step's events (``None`` with ``events=False``). The float state arrays are
        rows of ``floats`` (:data:`STATE_ROWS`), which the fused step kernel reads as one
        block."""
        self._state = floats
        self.pos, self.status, self.time, self.steps = new_pos, status, time, steps
        if not events:
            return None
        return StepEvents(
            active=flags[E_ACTIVE],
            prev_pos=prev,
            step_length=floats[F_STEP_LENGTH],
            clearance=floats[F_STEP_CLEARANCE],
            min_separation=floats[F_STEP_SEPARATION],
            arrived=flags[E_ARRIVED],
            crashed=flags[E_CRASHED],
            collided=flags[E_COLLIDED],
            out_of_bounds=flags[E_OUT_OF_BOUNDS],
            truncated=truncated,
        )

    # the (B, U) float state: rows of the state block (a new block after every step)
    psi = _state_row(S_PSI, "``(B, U)`` headings.")
    gamma = _state_row(S_GAMMA, "``(B, U)`` climb angles.")
    speed = _state_row(S_SPEED, "``(B, U)`` speeds.")
    arrival_time = _state_row(S_ARRIVAL_TIME, "``(B, U)`` arrival times (NaN until arrival).")
    path_length = _state_row(S_PATH_LENGTH, "``(B, U)`` distance flown.")
    clearance = _state_row(S_CLEARANCE, "``(B, U)`` height above the terrain now.")
    goal_dist = _state_row(S_GOAL_DIST, "``(B, U)`` straight distance to the slot now.")
    min_clearance = _state_row(S_MIN_CLEARANCE, "``(B, U)`` lowest clearance so far.")
    min_separation = _state_row(S_MIN_SEPARATION,
                                "``(B, U)`` closest approach to another UAV so far.")


class CoreRows:
    """Some batch rows of a :class:`BatchedCore`, read-only: every per-slot array comes
    back sliced to those rows (a copy), and ``height``/``distance_to_go`` work on them.
    It serves what :func:`~uav_timewindow_env.observations.observe` reads."""

    def __init__(self, core: BatchedCore, rows: np.ndarray) -> None:
        self._core = core
        self._rows = rows
        self.n_envs = int(rows.size)
        self.n_uavs = core.n_uavs
        self.n_neighbours = core.n_neighbours
        self.n_nearest = core.n_nearest
        self.threads = core.threads

    def __getattr__(self, name: str):
        value = getattr(self._core, name)
        if isinstance(value, np.ndarray) and value.shape[:1] == (self._core.n_envs,):
            return value[self._rows]
        raise AttributeError(f"CoreRows has no per-slot array {name!r}")

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        shape = x.shape
        core = self._core
        return terrain_height(
            x.reshape(self.n_envs, -1), y.reshape(self.n_envs, -1),
            core.base_height[self._rows], core.peaks[self._rows], core.grids[self._rows],
        ).reshape(shape)

    def distance_to_go(self) -> np.ndarray:
        core = self._core
        return np.maximum(core.goal_dist[self._rows] - core.arrival_radius[self._rows], 0.0)

    @property
    def state_block(self) -> np.ndarray:
        """The state block's columns of these rows (a copy)."""
        return self._core._state[:, self._rows]

    @property
    def limit_block(self) -> np.ndarray:
        """The limit block's columns of these rows (a copy)."""
        return self._core._limits[:, self._rows]
