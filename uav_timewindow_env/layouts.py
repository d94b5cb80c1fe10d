"""The rows of the blocks the kernels share with their Python callers, each named once.

The fused step kernel (:func:`.kernels.step_env`) reads and writes a few 3-D blocks
instead of dozens of arrays (at ``B = 1`` every argument of a numba call costs). Each
block's rows are listed here, in order, one line a row: ``S_PSI = _state.row("psi")``
appends the row ``"psi"`` to the state block and names its index. Numba reads a module's
integers as compile-time constants (as it does the status codes), so a kernel indexing
``state[S_PSI]`` runs what ``state[0]`` ran. Every layer (the kernels, :mod:`.core`,
:mod:`.batched`, :mod:`.parallel`, the SB3 adapter) uses these names; no other module
writes a row number.

- state ``(len(STATE_ROWS), B, U)`` float: a UAV's float state (``S_*``).
- limits ``(len(LIMITS), B, 1)`` float: a scenario's limits (``L_*``); a row marked "the
  scenario's" is read from the scenario, every other one is the
  :class:`~uav_timewindow_env.UAVLimits` attribute of its name (:func:`.core.limit_column`).
- floats ``(len(FLOAT_ROWS), B, U)`` float: a step's output; the state rows after the
  step, then the step's own rows (``F_*``), then the reward parts from
  :data:`F_FIRST_PART` on, in :data:`REWARD_PARTS` order.
- flags ``(len(FLAG_ROWS), B, U)`` bool: a step's events (``E_*``).
- parts ``(len(REWARD_PARTS), B, U)`` float: the reward parts (``P_*``).
- weights ``(len(WEIGHTS),)`` float: the reward weights, each a
  :class:`~uav_timewindow_env.RewardWeights` field of that name; row ``P_x`` holds the
  weight of part ``x``, the settings after them (``W_*``).

To add a reward part: a ``P_`` row below, a :class:`~uav_timewindow_env.RewardWeights`
field of the same name (its weight), and the line of :func:`.kernels.reward_parts` that
computes it (the total, the info dicts and ``StepOutput.parts`` follow from the table).
To add a UAV limit: a :class:`~uav_timewindow_env.UAVLimits` field, an ``L_`` row of the
same name, and the kernel line that uses it.
"""

from __future__ import annotations

__all__ = [
    "FLAG_ROWS",
    "FLOAT_ROWS",
    "LIMITS",
    "REWARD_PARTS",
    "STATE_ROWS",
    "WEIGHTS",
    "Rows",
]


class Rows:
    """The row names of one block, in order, from row ``first`` on (also the planners'
    blocks, :mod:`baselines.planning.cost_kernels`)."""

    def __init__(self, first: int = 0) -> None:
        self.first = first
        self.names: list[str] = []

    def row(self, name: str) -> int:
        """Append row ``name``; its index."""
        if name in self.names:
            raise ValueError(f"row {name!r} is already in this block")
        self.names.append(name)
        return self.first + len(self.names) - 1

    def rows(self, names: tuple[str, ...]) -> int:
        """Append the rows ``names``; the index of the first."""
        first = self.first + len(self.names)
        for name in names:
            self.row(name)
        return first


# ---------------------------------------------------------------------- the state
_state = Rows()
S_PSI = _state.row("psi")  # heading
S_GAMMA = _state.row("gamma")  # climb angle
S_SPEED = _state.row("speed")
S_ARRIVAL_TIME = _state.row("arrival_time")  # NaN until arrival
S_PATH_LENGTH = _state.row("path_length")
S_CLEARANCE = _state.row("clearance")  # height above the terrain now
S_GOAL_DIST = _state.row("goal_dist")  # straight distance to the slot now
S_MIN_CLEARANCE = _state.row("min_clearance")
S_MIN_SEPARATION = _state.row("min_separation")
STATE_ROWS = tuple(_state.names)

# ---------------------------------------------------------------------- the limits
_limits = Rows()
L_DT = _limits.row("dt")  # the scenario's
L_V_MIN = _limits.row("v_min")
L_V_MAX = _limits.row("v_max")
L_MAX_TURN = _limits.row("max_turn")
L_MAX_CLIMB = _limits.row("max_climb")
L_MIN_TURN_RADIUS = _limits.row("min_turn_radius")
L_MIN_HEIGHT = _limits.row("min_height")
L_SAFE_DISTANCE = _limits.row("safe_distance")
L_COLLISION_DISTANCE = _limits.row("collision_distance")
L_ARRIVAL_RADIUS = _limits.row("arrival_radius")  # the scenario's
L_WAIVER_RADIUS = _limits.row("waiver_radius")  # the scenario's separation_waiver_radius
L_MAX_STEPS = _limits.row("max_steps")  # the scenario's
L_FITNESS_RATE = _limits.row("fitness_rate")  # the scenario's k + (1 - k) K (Eqs 10-11)
LIMITS = tuple(_limits.names)

# ---------------------------------------------------------------------- the reward parts
_parts = Rows()
P_PROGRESS = _parts.row("progress")
P_STEP_COST = _parts.row("step_cost")
P_CLEARANCE = _parts.row("clearance")
P_SEPARATION = _parts.row("separation")
P_CRASH = _parts.row("crash")
P_ARRIVAL = _parts.row("arrival")
P_WINDOW = _parts.row("window")
P_SYNC = _parts.row("sync")
REWARD_PARTS = tuple(_parts.names)
N_PARTS = len(REWARD_PARTS)

# ---------------------------------------------------------------------- the weights
_weights = Rows(first=N_PARTS)  # rows 0 ... N_PARTS - 1: each part's weight
W_WINDOW_BONUS = _weights.row("window_bonus")
W_TIME_SCALE = _weights.row("time_scale")
W_SHAPING_GAMMA = _weights.row("shaping_gamma")
W_SEPARATION_MARGIN = _weights.row("separation_margin")
WEIGHTS = (*REWARD_PARTS, *_weights.names)

# ---------------------------------------------------------------------- a step's output
_floats = Rows(first=len(STATE_ROWS))  # rows 0 ... : the state after the step
F_STEP_LENGTH = _floats.row("step_length")  # distance flown in the step
F_STEP_CLEARANCE = _floats.row("step_clearance")  # clearance at the step's end
F_STEP_SEPARATION = _floats.row("step_separation")  # closest approach in the step
CORE_FLOATS = len(STATE_ROWS) + len(_floats.names)  # what the world step writes
F_ETA = _floats.row("eta")  # estimated arrival time after the step
F_REWARD = _floats.row("reward")
F_FIRST_PART = _floats.rows(tuple(f"reward_{name}" for name in REWARD_PARTS))
F_END_PARTS = F_FIRST_PART + N_PARTS
FLOAT_ROWS = (*STATE_ROWS, *_floats.names)

_flags = Rows()
E_ACTIVE = _flags.row("active")  # flying at the start of the step
E_ARRIVED = _flags.row("arrived")
E_CRASHED = _flags.row("crashed")
E_COLLIDED = _flags.row("collided")
E_OUT_OF_BOUNDS = _flags.row("out_of_bounds")
CORE_FLAGS = len(_flags.names)  # what the world step writes
E_TERMINATED = _flags.row("terminated")
E_TRUNCATED = _flags.row("truncated")
FLAG_ROWS = tuple(_flags.names)
