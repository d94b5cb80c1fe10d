"""Scenarios: the UAVs' limits, the concrete episode world, and the recipes that draw it.

Three frozen, validated dataclasses:

- :class:`UAVLimits`: the kinematic and safety limits of every UAV (Eqs 2-9).
- :class:`Scenario`: one concrete world (box, terrain, starts, goal slots, arrival windows,
  limits, communication graph, time step). The env exposes it as ``env.unwrapped.scenario``
  and ``reset(options={"scenario": s})`` runs a given one.
- :class:`ScenarioConfig`: the recipe that draws a :class:`Scenario` from a
  ``numpy.random.Generator`` (random terrain every episode; random starts and goal for the
  ``random`` preset).

Presets (:func:`make_config`): ``paper`` (Section 4 of the paper) and ``random``.

Limits on what a recipe may build (each refused with a ``ValueError`` naming the field):
an episode is at most :data:`MAX_STEPS` steps (a tiny ``dt`` or a huge window end would
otherwise build billions), and adjacent goal slots lie at least ``safe_distance`` apart,
with a margin of :data:`SLOT_MARGIN` (the default slot radius widens with ``n_uavs`` to
keep them so, see :func:`min_slot_radius`).

Separation (Eqs 7-9) holds between UAVs in flight; a UAV that has arrived has left the
airspace (it is frozen at its arrival point and no longer checked against any UAV, as
the planners' cost stops checking a path at its arrival). Two arrived UAVs may therefore
sit closer than ``safe_distance``: each stops on its slot's arrival sphere, up to
``arrival_radius`` from the slot, and that is no violation. The slots' spacing keeps
UAVs that aim at neighbouring slots apart while they fly there.

Our reading of the paper's Table 2, which is garbled (a minimum velocity of 100 above a
maximum velocity of 3, a maximum turning angle of 100 and a "downthrust" angle of 0.5):

=====================  ==============  ==========  ===========================================
quantity               paper prints    we use      why
=====================  ==============  ==========  ===========================================
minimum velocity       100             1           must be below the maximum; 1/3 of v_max
maximum velocity       3               3           kept
maximum turning angle  100             60 deg      100 deg per waypoint is no constraint for a
                                                   fixed-wing UAV; 60 deg is the usual choice
max climb/dive angle   0.5             45 deg      0.5 rad = 29 deg or 0.5 deg are both odd;
                                                   45 deg lets UAVs clear 60 m peaks
min turn radius        (not given)     3           Eq 4 needs one; 1 step at v_max
min height (terrain)   20              5           20 in a 100 m box with 10 m starts makes
                                                   every start infeasible
safe distance          20              4           20 m between 4 UAVs converging on one goal
                                                   is infeasible near the goal
=====================  ==============  ==========  ===========================================
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace
from types import MappingProxyType
from typing import Any

import numpy as np

from . import kernels
from .dem import DEMConfig
from .graph import make_adjacency, validate_adjacency
from .terrain import MAX_TRIES, PeakPlacementError, Terrain, TerrainConfig
from .validation import finite_range, integer, non_negative, numbers, positive
from .value_cache import ValueCache

__all__ = [
    "DEFAULT_SLOT_RADIUS",
    "MAX_STEPS",
    "MAX_UAVS",
    "PRESETS",
    "PRESET_CONFIGS",
    "SCENARIO_REDRAWS",
    "SLOT_MARGIN",
    "Scenario",
    "ScenarioConfig",
    "UAVLimits",
    "goal_slots",
    "make_config",
    "min_slot_radius",
    "preset_argument",
]

#: Whole draws of a scenario (goal, starts, terrain) :meth:`ScenarioConfig.sample` makes
#: before it gives up on placing the terrain's peaks clear of the starts and goals.
SCENARIO_REDRAWS = 20

#: How drawn starts are placed (``ScenarioConfig.start_layout``).
START_LAYOUTS = ("box", "edge")

PAPER_STARTS = ((10.0, 10.0, 10.0), (10.0, 90.0, 10.0), (90.0, 10.0, 10.0), (90.0, 90.0, 10.0))
PAPER_GOAL = (50.0, 50.0, 50.0)

#: The longest episode a scenario may have, in steps (``max_steps``, given or derived).
MAX_STEPS = 1_000_000
#: The most UAVs a scenario holds: the communication graph is ``n x n`` and separation is
#: checked per pair, so a bound keeps a typo of a few digits an error, not gigabytes.
MAX_UAVS = 1024

#: The goal-slot radius when ``ScenarioConfig.goal_slot_radius`` is ``None`` and
#: ``n_uavs`` is small enough (up to 7 UAVs at the default ``safe_distance`` of 4).
DEFAULT_SLOT_RADIUS = 5.0

#: Adjacent goal slots are placed ``(1 + SLOT_MARGIN) * safe_distance`` apart or more: 4.04
#: at the default safe distance of 4 (4.0399... as computed), so that they lie at least
#: ``safe_distance`` apart after rounding too (12 slots on the radius that puts them
#: exactly 4 apart came out 3.9999... apart).
SLOT_MARGIN = 0.01


def _check_max_steps(max_steps: float, why: str) -> None:
    if max_steps > MAX_STEPS:  # a derived count may be a float too large to round (inf)
        shown = f"{math.ceil(max_steps):,}" if math.isfinite(max_steps) else "inf"
        raise ValueError(
            f"max_steps={shown} ({why}) exceeds MAX_STEPS={MAX_STEPS:,}; use a larger"
            " dt, an earlier window or an explicit max_steps"
        )


def min_slot_radius(n_uavs: int, safe_distance: float, margin: float = SLOT_MARGIN) -> float:
    """The smallest radius at which ``n_uavs`` slots evenly spaced on a circle lie at
    least ``(1 + margin) * safe_distance`` apart: ``(1 + margin) * safe_distance / (2
    sin(pi / n_uavs))`` (0 for one UAV). Below it (``margin = 0``), UAVs arriving at
    neighbouring slots break separation by construction.

    :param margin: the slots' margin over ``safe_distance``, a fraction of it
        (:data:`SLOT_MARGIN`; 0: exactly ``safe_distance`` apart).
    """
    if n_uavs < 2:
        return 0.0
    return (1.0 + margin) * safe_distance / (2.0 * math.sin(math.pi / n_uavs))


def _check_nearest(nearest: int, n_uavs: int) -> None:
    integer("nearest", nearest, 0)
    if nearest > max(n_uavs - 1, 0):
        raise ValueError(f"nearest must be <= n_uavs - 1 = {n_uavs - 1} (the other UAVs),"
                         f" got {nearest}")


def _check_fitness_weights(mile_weight: float, oil_per_mile: float) -> None:
    if not (isinstance(mile_weight, (int, float, np.number)) and 0 <= mile_weight <= 1):
        raise ValueError(f"mile_weight (k of Eq 10) must be in [0, 1], got {mile_weight!r}")
    non_negative("oil_per_mile", oil_per_mile)


@dataclass(frozen=True)
class UAVLimits:
    """Kinematic and safety limits shared by all UAVs.

    :param v_min: minimum speed (Eq 5).
    :param v_max: maximum speed (Eq 5).
    :param max_turn_deg: largest heading change between consecutive steps (Eq 2).
    :param max_climb_deg: largest climb/dive angle (Eq 3).
    :param min_turn_radius: smallest horizontal turn radius (Eq 4): the heading may change
        by at most ``v * cos(gamma) * dt / min_turn_radius`` radians in one step.
    :param min_height: minimum height above the terrain (Eq 6); below it is a violation.
    :param safe_distance: minimum separation between two flying UAVs (Eqs 7-9); below it is
        a violation.
    :param collision_distance: two UAVs closer than this collide (both terminate).
    """

    v_min: float = 1.0
    v_max: float = 3.0
    max_turn_deg: float = 60.0
    max_climb_deg: float = 45.0
    min_turn_radius: float = 3.0
    min_height: float = 5.0
    safe_distance: float = 4.0
    collision_distance: float = 1.0

    def __post_init__(self) -> None:
        positive("v_min", self.v_min)
        positive("v_max", self.v_max)
        if self.v_min > self.v_max:
            raise ValueError(f"v_min={self.v_min} must be <= v_max={self.v_max}")
        positive("max_turn_deg", self.max_turn_deg)
        if self.max_turn_deg > 180:
            raise ValueError(f"max_turn_deg must be <= 180, got {self.max_turn_deg}")
        positive("max_climb_deg", self.max_climb_deg)
        if self.max_climb_deg >= 90:
            raise ValueError(f"max_climb_deg must be < 90, got {self.max_climb_deg}")
        non_negative("min_turn_radius", self.min_turn_radius)
        non_negative("min_height", self.min_height)
        non_negative("safe_distance", self.safe_distance)
        non_negative("collision_distance", self.collision_distance)
        if self.collision_distance > self.safe_distance:
            raise ValueError(
                f"collision_distance={self.collision_distance} must be <= safe_distance="
                f"{self.safe_distance}"
            )

    @property
    def v_mid(self) -> float:
        return 0.5 * (self.v_min + self.v_max)

    @property
    def max_turn(self) -> float:
        """Max turn per step in radians."""
        return math.radians(self.max_turn_deg)

    @property
    def max_climb(self) -> float:
        """Max climb/dive angle in radians."""
        return math.radians(self.max_climb_deg)


def _array(value: Any, name: str, shape: tuple[int, ...]) -> np.ndarray:
    arr = numbers(name, value)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Scenario:
    """One concrete episode world. All arrays are read-only ``float64``.

    :param lower: ``(3,)`` lower corner of the flight box.
    :param upper: ``(3,)`` upper corner.
    :param terrain: the mountains (Eq 1).
    :param starts: ``(U, 3)`` start positions.
    :param goals: ``(U, 3)`` each UAV's goal slot.
    :param windows: ``(U, 2)`` arrival windows ``[lo, hi]`` in seconds.
    :param start_headings: ``(U,)`` initial headings (radians, from +x toward +y).
    :param start_speeds: ``(U,)`` initial speeds.
    :param limits: the UAVs' limits.
    :param adjacency: ``(U, U)`` communication graph (balanced, zero diagonal).
    :param dt: time step in seconds.
    :param max_steps: episode length before truncation.
    :param arrival_radius: a UAV arrives when it comes within this distance of its slot.
    :param separation_waiver_radius: a pair of UAVs both within this distance of their own
        slots is exempt from the separation check (used when all slots coincide, as in the
        paper's literal setting; 0 otherwise).
    :param common_goal: ``(3,)`` the common goal point the slots surround.
    :param mile_weight: ``k`` of Eq 10, in ``[0, 1]``.
    :param oil_per_mile: ``K`` of Eq 11 (fuel per unit of distance).
    :param nearest: each UAV also observes its ``nearest`` closest UAVs still flying, by
        their current distance (nearest-neighbour sensing, :mod:`.observations`), after
        its neighbours on the communication graph; 0 (the default): the graph alone.
    """

    lower: np.ndarray
    upper: np.ndarray
    terrain: Terrain
    starts: np.ndarray
    goals: np.ndarray
    windows: np.ndarray
    start_headings: np.ndarray
    start_speeds: np.ndarray
    limits: UAVLimits = field(default_factory=UAVLimits)
    adjacency: np.ndarray | None = None
    dt: float = 1.0
    max_steps: int = 100
    arrival_radius: float = 2.0
    separation_waiver_radius: float = 0.0
    common_goal: np.ndarray | None = None
    mile_weight: float = 0.5
    oil_per_mile: float = 1.0
    nearest: int = 0

    @property
    def fitness_rate(self) -> float:
        """Eq 10's fitness per unit of distance flown, ``k + (1 - k) K`` (``oil = K mile``,
        Eq 11)."""
        return self.mile_weight + (1.0 - self.mile_weight) * self.oil_per_mile

    def __post_init__(self) -> None:
        # a reset draws and validates a new scenario: one kernel pass answers whether all
        # is well; only when not do the checks run one by one, in their order, to raise
        # the first that fails (the same errors as ever)
        if not self._fast_init():
            self._checked_init()

    def _fast_init(self) -> bool:
        """Convert and check every field in one pass (:func:`.kernels.scenario_fits`);
        ``False``, with nothing set, when any conversion or check fails."""
        terrain, lim = self.terrain, self.limits
        if not (isinstance(terrain, Terrain) and isinstance(lim, UAVLimits)):
            return False
        f64 = np.float64
        try:
            lower, upper = np.array(self.lower, dtype=f64), np.array(self.upper, dtype=f64)
            starts, goals = np.array(self.starts, dtype=f64), np.array(self.goals, dtype=f64)
            windows = np.array(self.windows, dtype=f64)
            headings = np.array(self.start_headings, dtype=f64)
            speeds = np.array(self.start_speeds, dtype=f64)
            n = starts.shape[0] if starts.ndim == 2 else 0
            if not (n >= 1 and lower.shape == upper.shape == (3,) and starts.shape
                    == goals.shape == (n, 3) and windows.shape == (n, 2)
                    and headings.shape == speeds.shape == (n,)):
                return False
            common = (goals.mean(axis=0) if self.common_goal is None
                      else np.array(self.common_goal, dtype=f64))
            adj = make_adjacency("ring", n) if self.adjacency is None else np.array(
                self.adjacency, dtype=f64)
            validate_adjacency(adj, n)
            positive("dt", self.dt)
            integer("max_steps", self.max_steps, 1)
            _check_max_steps(int(self.max_steps), "given")
            positive("arrival_radius", self.arrival_radius)
            non_negative("separation_waiver_radius", self.separation_waiver_radius)
            _check_fitness_weights(self.mile_weight, self.oil_per_mile)
            _check_nearest(self.nearest, n)
        except (TypeError, ValueError, OverflowError):
            return False
        if common.shape != (3,) or not kernels.scenario_fits(
                lower, upper, starts, goals, windows, headings, speeds, common,
                terrain.base_height, terrain._kernel_peaks[0], terrain._kernel_grid,
                lim.min_height, lim.v_min,
                lim.v_max, lim.safe_distance):
            return False
        set_ = object.__setattr__
        for name, value in (("lower", lower), ("upper", upper), ("starts", starts),
                            ("goals", goals), ("windows", windows),
                            ("start_headings", headings), ("start_speeds", speeds),
                            ("adjacency", adj), ("common_goal", common)):
            value.setflags(write=False)
            set_(self, name, value)
        set_(self, "dt", float(self.dt))
        set_(self, "max_steps", int(self.max_steps))
        set_(self, "nearest", int(self.nearest))
        return True

    def _checked_init(self) -> None:
        """Every check in its order, raising the first that fails (what
        :meth:`_fast_init` falls back to)."""
        set_ = object.__setattr__
        set_(self, "lower", _array(self.lower, "lower", (3,)))
        set_(self, "upper", _array(self.upper, "upper", (3,)))
        if (self.lower >= self.upper).any():
            raise ValueError(f"lower={self.lower.tolist()} must be < upper={self.upper.tolist()}")
        if not isinstance(self.terrain, Terrain):
            raise TypeError(f"terrain must be a Terrain, got {type(self.terrain).__name__}")
        starts = np.array(self.starts, dtype=np.float64)
        if starts.ndim != 2 or starts.shape[1] != 3 or starts.shape[0] < 1:
            raise ValueError(f"starts must have shape (n_uavs, 3), got {starts.shape}")
        n = starts.shape[0]
        set_(self, "starts", _array(starts, "starts", (n, 3)))
        set_(self, "goals", _array(self.goals, "goals", (n, 3)))
        set_(self, "windows", _array(self.windows, "windows", (n, 2)))
        set_(self, "start_headings", _array(self.start_headings, "start_headings", (n,)))
        set_(self, "start_speeds", _array(self.start_speeds, "start_speeds", (n,)))
        if not isinstance(self.limits, UAVLimits):
            raise TypeError(f"limits must be a UAVLimits, got {type(self.limits).__name__}")
        adj = make_adjacency("ring", n) if self.adjacency is None else np.array(
            self.adjacency, dtype=np.float64
        )
        validate_adjacency(adj, n)
        adj.setflags(write=False)
        set_(self, "adjacency", adj)
        positive("dt", self.dt)
        set_(self, "dt", float(self.dt))
        integer("max_steps", self.max_steps, 1)
        _check_max_steps(int(self.max_steps), "given")
        set_(self, "max_steps", int(self.max_steps))
        positive("arrival_radius", self.arrival_radius)
        non_negative("separation_waiver_radius", self.separation_waiver_radius)
        _check_fitness_weights(self.mile_weight, self.oil_per_mile)
        _check_nearest(self.nearest, n)
        set_(self, "nearest", int(self.nearest))
        common = self.goals.mean(axis=0) if self.common_goal is None else self.common_goal
        set_(self, "common_goal", _array(common, "common_goal", (3,)))
        self._validate_geometry()

    def _validate_geometry(self) -> None:
        # one cheap pass asks whether all is well (a reset draws and checks a new scenario:
        # these add up); only when not does _geometry_error look for the culprit, in the
        # order of the checks, and raise its error
        lim = self.limits
        both = np.concatenate([self.starts, self.goals])
        grounds = self.terrain.height(both[:, 0], both[:, 1])
        w = self.windows
        v = self.start_speeds
        if not ((both >= self.lower).all() and (both <= self.upper).all()
                and not (both[:, 2] - grounds <= max(lim.min_height, 0.0)).any()
                and (w[:, 0] >= 0).all() and (w[:, 0] <= w[:, 1]).all()
                and (v >= lim.v_min).all() and (v <= lim.v_max).all()):
            self._geometry_error(grounds)
        if self.n_uavs > 1:
            diff = self.starts[:, None] - self.starts[None]
            d = np.sqrt((diff * diff).sum(axis=-1))  # np.linalg.norm(diff, axis=-1)
            d[np.diag_indices(self.n_uavs)] = np.inf
            if d.min() < lim.safe_distance:
                i, j = np.unravel_index(np.argmin(d), d.shape)
                raise ValueError(
                    f"starts[{i}] and starts[{j}] are {d[i, j]:.3f} apart, below safe_distance="
                    f"{lim.safe_distance}"
                )

    def _geometry_error(self, grounds: np.ndarray) -> None:
        """Raise the error of the first check of :meth:`_validate_geometry` that fails
        (``grounds``: the terrain height under the starts, then under the goals)."""
        lim = self.limits
        n = self.n_uavs
        for name, pts, ground in (("starts", self.starts, grounds[:n]),
                                  ("goals", self.goals, grounds[n:])):
            inside = np.all((pts >= self.lower) & (pts <= self.upper), axis=1)
            for i in np.flatnonzero(~inside):
                raise ValueError(f"{name}[{i}]={pts[i].tolist()} lies outside the box")
            for i in np.flatnonzero(pts[:, 2] - ground <= max(lim.min_height, 0.0)):
                if pts[i, 2] <= ground[i]:
                    raise ValueError(
                        f"{name}[{i}]={pts[i].tolist()} is inside a mountain (terrain height"
                        f" {ground[i]:.3f} there)"
                    )
                if pts[i, 2] - ground[i] < lim.min_height:
                    raise ValueError(
                        f"{name}[{i}]={pts[i].tolist()} is {pts[i, 2] - ground[i]:.3f} above the"
                        f" terrain, below min_height={lim.min_height}"
                    )
        w = self.windows
        for i in np.flatnonzero(~((0 <= w[:, 0]) & (w[:, 0] <= w[:, 1]))):
            if not (0 <= w[i, 0] <= w[i, 1]):
                raise ValueError(f"windows[{i}]={w[i].tolist()} must satisfy 0 <= lo <= hi")
        bad = (self.start_speeds < lim.v_min) | (self.start_speeds > lim.v_max)
        for i in np.flatnonzero(bad):
            raise ValueError(
                f"start_speeds[{i}]={self.start_speeds[i]} outside [v_min, v_max]="
                f"[{lim.v_min}, {lim.v_max}]"
            )

    @property
    def n_uavs(self) -> int:
        return int(self.starts.shape[0])

    @property
    def extent(self) -> np.ndarray:
        """``upper - lower``."""
        return self.upper - self.lower

    @property
    def horizon(self) -> float:
        """Episode duration ``max_steps * dt`` in seconds."""
        return self.max_steps * self.dt

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Scenario):
            return NotImplemented
        for f in self.__dataclass_fields__:
            a, b = getattr(self, f), getattr(other, f)
            if isinstance(a, np.ndarray):
                if not np.array_equal(a, b):
                    return False
            elif a != b:
                return False
        return True

    __hash__ = None  # type: ignore[assignment]


def _check_inside(name: str, point: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
    if np.any(point < lower) or np.any(point > upper):
        raise ValueError(
            f"{name}={point.tolist()} lies outside the box lower={lower.tolist()},"
            f" upper={upper.tolist()}"
        )


def goal_slots(goal: np.ndarray, starts: np.ndarray, radius: float) -> np.ndarray:
    """Goal slots: ``U`` points evenly spaced on a horizontal circle around ``goal``.

    Slots are assigned in the angular order of the starts around the goal, and the circle
    is rotated so that the slots line up with the starts' directions as well as possible
    (the paper preset's starts sit exactly on the slots' directions). Paths toward the
    slots therefore do not cross near the goal. ``radius = 0`` puts every slot on the goal.
    """
    n = starts.shape[0]
    if radius == 0 or n == 1:
        return np.repeat(goal[None, :], n, axis=0).astype(np.float64)
    rel = starts[:, :2] - goal[:2]
    angles = np.arctan2(rel[:, 1], rel[:, 0])
    order = np.argsort(angles, kind="stable")
    base = 2.0 * np.pi * np.arange(n) / n
    # rotation that best aligns the sorted start angles with the evenly spaced slots
    offset = np.angle(np.mean(np.exp(1j * (angles[order] - base))))
    slot_angles = np.empty(n)
    slot_angles[order] = base + offset
    slots = np.repeat(goal[None, :], n, axis=0).astype(np.float64)
    slots[:, 0] += radius * np.cos(slot_angles)
    slots[:, 1] += radius * np.sin(slot_angles)
    return slots


_SLOTS = ValueCache()  # the last 64 distinct (goal, starts, radius)


def _shared_goal_slots(goal: np.ndarray, starts: np.ndarray, radius: float) -> np.ndarray:
    """:func:`goal_slots`, read-only and shared: computed once per distinct ``(goal,
    starts, radius)`` (by value; the last 64 are kept). With a fixed goal and starts (the
    paper preset) every draw asks for the same slots; the caller copies what it keeps."""
    def make() -> np.ndarray:
        slots = goal_slots(goal, starts, radius)
        slots.setflags(write=False)
        return slots

    return _SLOTS.get((goal.tobytes(), starts.shape, starts.tobytes(), float(radius)), make)


@dataclass(frozen=True)
class ScenarioConfig:
    """The recipe that draws a :class:`Scenario` each episode.

    :param name: preset name, for display.
    :param n_uavs: number of UAVs.
    :param starts: fixed start positions ``(n_uavs, 3)``; ``None`` draws them (see
        ``start_z_range``) at least ``2 * safe_distance`` apart.
    :param goal: fixed common goal; ``None`` draws one in the central half of the box.
    :param goal_slot_radius: radius of the circle of goal slots around the common goal;
        0 puts every UAV on the goal (the paper, literally) and waives separation there.
        ``None`` (the default): :data:`DEFAULT_SLOT_RADIUS` (5), widened for many UAVs to
        :func:`min_slot_radius` so that adjacent slots lie ``safe_distance`` apart with the
        margin :data:`SLOT_MARGIN` (4.04 apart on a radius of 5.28 for 8 UAVs, 7.81 for
        12). A radius > 0 that puts adjacent slots closer than that is refused, and so is
        a slot circle that leaves the box (for a drawn goal: wider than a quarter of the
        box).
    :param lower: lower box corner.
    :param upper: upper box corner.
    :param terrain: how the terrain is drawn: random Gaussian peaks
        (:class:`~uav_timewindow_env.TerrainConfig`) or a sub-window of a real elevation
        grid (:class:`~uav_timewindow_env.dem.DEMConfig`).
    :param limits: the UAVs' limits.
    :param graph: ``"ring"`` (balanced directed ring), ``"complete"``, or an adjacency
        matrix as nested tuples.
    :param dt: time step in seconds.
    :param max_steps: truncation; ``None`` gives ``ceil(2 * latest window end / dt)``. At
        most :data:`MAX_STEPS`, given or derived.
    :param arrival_radius: arrival distance to the slot.
    :param window_center: ``T*`` of the common window; ``None`` derives it as
        ``window_margin * d_max / v_mid`` with ``d_max`` the longest straight distance from a
        start to its arrival sphere, then clipped into ``[d_max / v_max, d_min / v_min]``
        (the times at which every UAV can arrive flying straight) when that is not empty.
    :param window_tolerance: half-width ``tol`` of the common window ``[T* - tol, T* + tol]``.
    :param window_margin: see ``window_center``.
    :param windows: per-UAV windows ``((lo, hi), ...)``, overriding the common window.
    :param start_z_range: altitude range of drawn starts.
    :param min_start_goal_distance: drawn starts lie at least this far (horizontally) from
        the goal.
    :param max_tries: draws allowed for random starts and goal.
    :param mile_weight: ``k`` of Eq 10.
    :param oil_per_mile: ``K`` of Eq 11.
    :param window_gap: a landing schedule: UAV ``k``'s window opens ``k * window_gap``
        seconds after UAV 0's (the derived or given common window shifted; with
        ``windows`` given, added to them), so the UAVs must not arrive together. 0 (the
        default): no shift.
    :param nearest: nearest-neighbour sensing: each UAV also observes its ``nearest``
        closest UAVs still flying (:class:`Scenario` ``nearest``); 0: the graph alone.
    :param start_layout: how drawn starts (``starts=None``) are placed: ``"box"``
        anywhere in the box shrunk by half the terrain margin, at least
        ``min_start_goal_distance`` from the goal; ``"edge"`` around the edge of that
        box, ``n_uavs`` points evenly spaced along its perimeter from a random phase,
        each moved by up to a fifth of the spacing along it; a drawn goal then keeps its
        slots at least ``min_start_goal_distance / 2`` inside that rectangle (x and y).
    """

    name: str = "custom"
    n_uavs: int = 4
    starts: tuple[tuple[float, float, float], ...] | None = PAPER_STARTS
    goal: tuple[float, float, float] | None = PAPER_GOAL
    goal_slot_radius: float | None = None
    lower: tuple[float, float, float] = (0.0, 0.0, 0.0)
    upper: tuple[float, float, float] = (100.0, 100.0, 100.0)
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    limits: UAVLimits = field(default_factory=UAVLimits)
    graph: str | tuple[tuple[float, ...], ...] = "ring"
    dt: float = 1.0
    max_steps: int | None = None
    arrival_radius: float = 2.0
    window_center: float | None = None
    window_tolerance: float = 1.0
    window_margin: float = 1.25
    windows: tuple[tuple[float, float], ...] | None = None
    start_z_range: tuple[float, float] = (10.0, 30.0)
    min_start_goal_distance: float = 30.0
    max_tries: int = 1000
    mile_weight: float = 0.5
    oil_per_mile: float = 1.0
    window_gap: float = 0.0
    nearest: int = 0
    start_layout: str = "box"

    def __post_init__(self) -> None:
        integer("n_uavs", self.n_uavs, 1)
        if self.n_uavs > MAX_UAVS:
            raise ValueError(f"n_uavs must be <= {MAX_UAVS}, got {self.n_uavs}")
        lower = _array(self.lower, "lower", (3,))
        upper = _array(self.upper, "upper", (3,))
        if np.any(lower >= upper):
            raise ValueError(f"lower={lower.tolist()} must be < upper={upper.tolist()}")
        if self.starts is not None:
            starts = numbers("starts", self.starts)
            if starts.shape != (self.n_uavs, 3):
                raise ValueError(
                    f"starts must have shape (n_uavs, 3) = ({self.n_uavs}, 3), got {starts.shape}"
                )
            for i, p in enumerate(_array(starts, "starts", starts.shape)):
                _check_inside(f"starts[{i}]", p, lower, upper)
        if self.goal is not None:
            _check_inside("goal", _array(self.goal, "goal", (3,)), lower, upper)
        if not isinstance(self.terrain, (TerrainConfig, DEMConfig)):
            raise TypeError(f"terrain must be a TerrainConfig or a DEMConfig, got"
                            f" {type(self.terrain).__name__}")
        if not isinstance(self.limits, UAVLimits):
            raise TypeError(f"limits must be a UAVLimits, got {type(self.limits).__name__}")
        self._check_slot_radius(lower, upper)
        make_adjacency(self.graph, self.n_uavs)
        positive("dt", self.dt)
        integer("max_steps", self.max_steps, 1, allow_none=True)
        if self.max_steps is not None:
            _check_max_steps(int(self.max_steps), "given")
        positive("arrival_radius", self.arrival_radius)
        if self.window_center is not None:
            positive("window_center", self.window_center)
        non_negative("window_tolerance", self.window_tolerance)
        positive("window_margin", self.window_margin)
        if self.windows is not None:
            w = numbers("windows", self.windows)
            if w.shape != (self.n_uavs, 2):
                raise ValueError(f"windows must have shape ({self.n_uavs}, 2), got {w.shape}")
            if not np.all(np.isfinite(w)) or np.any(w[:, 0] < 0) or np.any(w[:, 0] > w[:, 1]):
                raise ValueError(f"windows must satisfy 0 <= lo <= hi, got {w.tolist()}")
        finite_range("start_z_range", self.start_z_range)
        non_negative("min_start_goal_distance", self.min_start_goal_distance)
        integer("max_tries", self.max_tries, 1)
        if self.max_tries > MAX_TRIES:
            raise ValueError(f"max_tries must be <= {MAX_TRIES}, got {self.max_tries}")
        _check_fitness_weights(self.mile_weight, self.oil_per_mile)
        non_negative("window_gap", self.window_gap)
        _check_nearest(self.nearest, self.n_uavs)
        if self.start_layout not in START_LAYOUTS:
            raise ValueError(f"start_layout must be one of {START_LAYOUTS}, got"
                             f" {self.start_layout!r}")
        if self.max_steps is None:  # the derived max_steps, where the window is known now
            if self.windows is not None:
                hi = float(np.max(np.array(self.windows, dtype=np.float64)[:, 1]))
            else:  # a derived T* is unknown before sampling, but hi >= tol
                hi = (self.window_center or 0.0) + self.window_tolerance
            hi += (self.n_uavs - 1) * self.window_gap
            at_least = "" if self.windows is not None or self.window_center else "at least "
            fields = ("the windows" if self.windows is not None else "window_center +"
                      " window_tolerance" if self.window_center else "window_tolerance")
            _check_max_steps(2.0 * hi / self.dt, f"derived: 2 * latest window end"
                             f" {at_least}{hi:g} ({fields}) / dt={self.dt:g}")

    @property
    def slot_radius(self) -> float:
        """The goal-slot radius this recipe uses (see ``goal_slot_radius``)."""
        if self.goal_slot_radius is None:
            return max(DEFAULT_SLOT_RADIUS,
                       min_slot_radius(self.n_uavs, self.limits.safe_distance))
        return float(self.goal_slot_radius)

    def _check_slot_radius(self, lower: np.ndarray, upper: np.ndarray) -> None:
        if self.goal_slot_radius is not None:
            non_negative("goal_slot_radius", self.goal_slot_radius)
        radius = self.slot_radius
        if radius == 0 or self.n_uavs < 2:
            return
        need = min_slot_radius(self.n_uavs, self.limits.safe_distance)
        if radius < need:
            gap = 2.0 * radius * math.sin(math.pi / self.n_uavs)
            safe = self.limits.safe_distance
            raise ValueError(
                f"goal_slot_radius={radius:g} puts the n_uavs={self.n_uavs} goal slots"
                f" {gap:.3f} apart, below safe_distance={safe:g} plus the slots' margin"
                f" SLOT_MARGIN={SLOT_MARGIN:.0%} ({(1.0 + SLOT_MARGIN) * safe:.3f}); use"
                f" goal_slot_radius >= {math.ceil(need * 1000) / 1000:.3f}, None (widened as"
                " needed) or 0 (all slots on the goal, separation waived there)"
            )
        if self.goal is not None:
            g = np.array(self.goal, dtype=np.float64)
            fits = np.all(g[:2] - radius >= lower[:2]) and np.all(g[:2] + radius <= upper[:2])
        elif self.start_layout == "edge":  # the goal's square of draws must not be empty
            fits = bool(np.all(2.0 * self._edge_goal_inset(lower, upper)
                               <= upper[:2] - lower[:2]))
        else:  # a drawn goal lies in the box's central half
            fits = radius <= 0.25 * float(np.min(upper[:2] - lower[:2]))
        if not fits:
            raise ValueError(
                f"goal slot radius {radius:.3f} (n_uavs={self.n_uavs}, safe_distance="
                f"{self.limits.safe_distance:g}) puts goal slots outside the box; use"
                + (" a smaller goal_slot_radius," if self.goal_slot_radius else "")
                + " fewer UAVs, a smaller safe_distance or a larger box"
            )

    def sample(self, rng: np.random.Generator) -> Scenario:
        """Draw one scenario; every random number comes from ``rng``.

        When the terrain cannot place a peak clear of the drawn starts and goal slots
        (:class:`~uav_timewindow_env.terrain.PeakPlacementError`; about one draw in
        10,000 of ``swarm16``), the goal, the starts and the terrain are drawn again from
        where ``rng`` stands, up to :data:`SCENARIO_REDRAWS` draws in all, so one unlucky
        draw never stops a training or an evaluation; a draw that succeeds the first
        time is the draw it always was.

        :raises PeakPlacementError: no draw of :data:`SCENARIO_REDRAWS` placed the peaks.
        """
        lower = np.array(self.lower, dtype=np.float64)
        upper = np.array(self.upper, dtype=np.float64)
        for attempt in range(1, SCENARIO_REDRAWS + 1):
            goal = self._draw_goal(rng, lower, upper)
            starts = self._draw_starts(rng, lower, upper, goal)
            if self.goal is not None and self.starts is not None:  # the same every draw
                key = (goal.tobytes(), starts.tobytes())
                kept = self.__dict__.get("_kept_parts")  # not a field: this config's last
                if kept is None or kept[0] != key:
                    kept = (key, self._parts(goal, starts))
                    object.__setattr__(self, "_kept_parts", kept)
                parts = kept[1]
            else:
                parts = self._parts(goal, starts)
            slots, windows, headings, adjacency, max_steps = parts
            try:
                terrain = self.terrain.sample(
                    rng, lower, upper, np.concatenate([starts, slots]), self.limits.min_height
                )
                break
            except PeakPlacementError as exc:
                if attempt == SCENARIO_REDRAWS:
                    raise PeakPlacementError(f"{exc} (in each of {SCENARIO_REDRAWS} draws of"
                                             " the scenario)") from None
        return Scenario(
            lower=lower,
            upper=upper,
            terrain=terrain,
            starts=starts,
            goals=slots,
            windows=windows,
            start_headings=headings,
            start_speeds=np.full(self.n_uavs, self.limits.v_mid),
            limits=self.limits,
            adjacency=adjacency,
            dt=self.dt,
            max_steps=max_steps,
            arrival_radius=self.arrival_radius,
            separation_waiver_radius=self.limits.safe_distance if self.slot_radius == 0
            else 0.0,
            common_goal=goal,
            mile_weight=self.mile_weight,
            oil_per_mile=self.oil_per_mile,
            nearest=self.nearest,
        )

    def _parts(self, goal: np.ndarray, starts: np.ndarray) -> tuple[Any, ...]:
        """What a draw derives from its goal and starts before the terrain: the slots,
        windows, start headings, adjacency and ``max_steps`` (the caller copies the
        arrays it keeps: with a fixed goal and fixed starts every draw of this config
        shares one result, kept on the instance; not by hashing the config, whose fields
        may be lists or arrays)."""
        slots = _shared_goal_slots(goal, starts, self.slot_radius)
        windows = self._windows(starts, slots)
        rel = slots - starts
        max_steps = self.max_steps
        if max_steps is None:
            hi = float(windows[:, 1].max())
            max_steps = math.ceil(2.0 * hi / self.dt)
            _check_max_steps(max_steps, f"derived: 2 * latest window end {hi:g} / dt={self.dt:g}")
        return (slots, windows, np.arctan2(rel[:, 1], rel[:, 0]),
                make_adjacency(self.graph, self.n_uavs), max(1, max_steps))

    def _windows(self, starts: np.ndarray, slots: np.ndarray) -> np.ndarray:
        windows = self._common_windows(starts, slots)
        if self.window_gap:
            windows += (self.window_gap * np.arange(self.n_uavs))[:, None]
        return windows

    def _common_windows(self, starts: np.ndarray, slots: np.ndarray) -> np.ndarray:
        if self.windows is not None:
            return np.array(self.windows, dtype=np.float64)
        t_star = self.window_center
        if t_star is None:
            dist = np.linalg.norm(slots - starts, axis=1) - self.arrival_radius
            if dist.min() <= 0:  # the derived window would end before it starts
                raise ValueError(
                    f"arrival_radius={self.arrival_radius:g} reaches from start"
                    f" {int(dist.argmin())} to its goal slot, so no arrival window follows;"
                    " use a smaller arrival_radius or give window_center")
            t_star = self.window_margin * float(dist.max()) / self.limits.v_mid
            # keep T* where every UAV can make it flying straight, when such a time exists
            earliest = float(dist.max()) / self.limits.v_max
            latest = float(dist.min()) / self.limits.v_min
            if earliest <= latest:
                t_star = min(max(t_star, earliest), latest)
        lo = max(0.0, t_star - self.window_tolerance)
        return np.array([[lo, t_star + self.window_tolerance]] * self.n_uavs)

    def _draw_goal(self, rng: np.random.Generator, lower: np.ndarray, upper: np.ndarray):
        if self.goal is not None:
            return np.array(self.goal, dtype=np.float64)
        quarter = 0.25 * (upper - lower)
        lo = lower + quarter
        hi = upper - quarter
        if self.start_layout == "edge":  # x, y: the slots keep clear of the edge starts
            inset = self._edge_goal_inset(lower, upper)
            lo[:2] = lower[:2] + inset
            hi[:2] = upper[:2] - inset
        return rng.uniform(lo, hi)

    def _edge_goal_inset(self, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
        """How far a drawn goal keeps from the box's sides in x and y with edge starts:
        half the terrain margin (the starts' rectangle), the slot radius and half of
        ``min_start_goal_distance``, so that every slot lies at least that half inside
        the rectangle the starts are placed around."""
        return np.full(2, 0.5 * self.terrain.margin + self.slot_radius
                       + 0.5 * self.min_start_goal_distance)

    def _draw_starts(self, rng, lower, upper, goal) -> np.ndarray:
        if self.starts is not None:
            return np.array(self.starts, dtype=np.float64)
        margin = self.terrain.margin * 0.5
        lo_xy, hi_xy = lower[:2] + margin, upper[:2] - margin
        zlo, zhi = self.start_z_range
        if self.start_layout == "edge":
            return _edge_starts(rng, self.n_uavs, lo_xy, hi_xy, (zlo, zhi),
                                self.limits.safe_distance)
        min_gap = 2.0 * self.limits.safe_distance
        starts: list[np.ndarray] = []
        for _ in range(self.max_tries):
            if len(starts) == self.n_uavs:
                break
            p = np.concatenate([rng.uniform(lo_xy, hi_xy), [rng.uniform(zlo, zhi)]])
            if np.linalg.norm(p[:2] - goal[:2]) < self.min_start_goal_distance:
                continue
            if any(np.linalg.norm(p - q) < min_gap for q in starts):
                continue
            starts.append(p)
        if len(starts) < self.n_uavs:
            raise RuntimeError(
                f"could not draw n_uavs={self.n_uavs} starts at least {min_gap} apart and"
                f" min_start_goal_distance={self.min_start_goal_distance} from the goal in"
                f" max_tries={self.max_tries} draws"
            )
        return np.array(starts)


    def to_json(self) -> dict[str, Any]:
        """The config as plain JSON values (nested dicts, lists); the fields added with
        the task suite (``window_gap``, ``nearest``, ``start_layout``) only where they
        differ from their defaults, so that a stored identity written before they
        existed (an evaluation's ``scenario_config``) still matches.
        :meth:`from_json` reads it back."""
        d = json.loads(json.dumps(asdict(self)))
        for name in _TASK_FIELDS:
            if d[name] == ScenarioConfig.__dataclass_fields__[name].default:
                del d[name]
        return d

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> ScenarioConfig:
        """The config :meth:`to_json` wrote (lists back to tuples).

        :raises ValueError: an unknown field, or any value the config refuses.
        """
        if not isinstance(data, dict):
            raise TypeError(f"data must be a dict, got {type(data).__name__}")
        unknown = set(data) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"unknown ScenarioConfig field(s) {sorted(unknown)}")
        values = {k: _tuples(v) for k, v in data.items()}
        if isinstance(data.get("terrain"), dict):
            kind = DEMConfig if "source" in values["terrain"] else TerrainConfig
            values["terrain"] = kind(**values["terrain"])
        if isinstance(data.get("limits"), dict):
            values["limits"] = UAVLimits(**values["limits"])
        return cls(**values)


#: :meth:`ScenarioConfig.to_json` leaves these out at their defaults.
_TASK_FIELDS = ("window_gap", "nearest", "start_layout")


def _tuples(value: Any) -> Any:
    """Lists, nested too, as tuples (the config's fields are tuples)."""
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    if isinstance(value, dict):
        return {k: _tuples(v) for k, v in value.items()}
    return value


_EDGE_SHIFT = 0.2  # edge starts move by up to this fraction of their spacing


def _edge_starts(rng: np.random.Generator, n: int, lo_xy: np.ndarray, hi_xy: np.ndarray,
                 z_range: tuple[float, float], min_gap: float) -> np.ndarray:
    """``n`` starts around the edge of the rectangle ``[lo_xy, hi_xy]``: evenly spaced
    along its perimeter from a random phase, each moved by up to a fifth of the spacing
    along it, at a uniform altitude in ``z_range`` (draws: the phase, then the shifts,
    then the altitudes).

    :raises ValueError: the spacing can leave two adjacent starts closer than
        ``min_gap`` (across a corner: ``0.6 spacing / sqrt 2`` at worst).
    """
    w, h = hi_xy - lo_xy
    perimeter = 2.0 * (w + h)
    spacing = perimeter / n
    if n > 1 and (1.0 - 2.0 * _EDGE_SHIFT) * spacing / math.sqrt(2.0) < min_gap:
        raise ValueError(
            f"n_uavs={n} edge starts {spacing:.2f} apart along a perimeter of"
            f" {perimeter:g} can come closer than safe_distance={min_gap:g}; use fewer"
            " UAVs, a smaller safe_distance or a larger box")
    phase = rng.uniform(0.0, perimeter)
    shift = rng.uniform(-_EDGE_SHIFT * spacing, _EDGE_SHIFT * spacing, n)
    z = rng.uniform(z_range[0], z_range[1], n)
    s = (phase + spacing * np.arange(n) + shift) % perimeter
    x = np.where(s < w, lo_xy[0] + s, np.where(s < w + h, hi_xy[0], np.where(
        s < 2 * w + h, hi_xy[0] - (s - w - h), lo_xy[0])))
    y = np.where(s < w, lo_xy[1], np.where(s < w + h, lo_xy[1] + (s - w), np.where(
        s < 2 * w + h, hi_xy[1], hi_xy[1] - (s - 2 * w - h))))
    return np.stack([x, y, z], axis=1)


def _swarm(n_uavs: int, nearest: int, slot_radius: float, **fields: Any) -> ScenarioConfig:
    return ScenarioConfig(name=f"swarm{n_uavs}", n_uavs=n_uavs, starts=None, goal=None,
                          start_layout="edge", nearest=nearest,
                          goal_slot_radius=slot_radius, **fields)


#: The presets by name: the recipes of the task suite (:data:`uav_timewindow_env.TASKS`
#: gives each its description and held-out seed). ``paper`` and ``random`` are the
#: presets as they were before the suite.
PRESET_CONFIGS: Mapping[str, ScenarioConfig] = MappingProxyType({
    # Section 4 of the paper
    "paper": ScenarioConfig(name="paper"),
    # 4 random starts, a random goal
    "random": ScenarioConfig(name="random", n_uavs=4, starts=None, goal=None),
    # a landing schedule: UAV k's window opens 4 k seconds after UAV 0's
    "staggered": ScenarioConfig(name="staggered", n_uavs=6, starts=None, goal=None,
                                window_gap=4.0),
    # starts around the box's edge; ring neighbour and the nearest UAVs observed; adjacent
    # slots about 2 * safe_distance apart (8.4, 8.2, 8.2), so that neighbours converging
    # on them can keep the planners' margin; 32 slots need a wider box to fit
    "swarm8": _swarm(8, 3, 11.0),
    "swarm16": _swarm(16, 4, 21.0),
    "swarm32": _swarm(32, 4, 42.0, upper=(170.0, 170.0, 100.0),
                      terrain=TerrainConfig(n_peaks=17)),
    # fourteen taller, narrower peaks
    "dense": ScenarioConfig(name="dense", n_uavs=4, starts=None, goal=None,
                            terrain=TerrainConfig(n_peaks=14, height_range=(40.0, 75.0),
                                                  spread_range=(5.0, 9.0))),
    # a random sub-window of a real elevation grid (matplotlib's sample DEM); the starts
    # higher than elsewhere (25-45), since a valley floor rises under them
    "dem": ScenarioConfig(name="dem", n_uavs=6, starts=None, goal=None, terrain=DEMConfig(),
                          start_z_range=(25.0, 45.0)),
})
#: The preset (task) names, in order.
PRESETS = tuple(PRESET_CONFIGS)


def make_config(
    preset: str | ScenarioConfig = "paper",
    *,
    n_uavs: int | None = None,
    n_peaks: int | None = None,
    **overrides: Any,
) -> ScenarioConfig:
    """Build a :class:`ScenarioConfig` from a preset (or from another config).

    :param preset: a preset (task) name of :data:`PRESETS` (its config
        :data:`PRESET_CONFIGS`). ``"paper"``: the paper's 4 UAVs at
        ``(10,10,10)``, ``(10,90,10)``, ``(90,10,10)``, ``(90,90,10)``, common goal
        ``(50,50,50)``, random mountains. ``"random"``: ``n_uavs`` (default 4) random
        starts and a random goal. A :class:`ScenarioConfig` is taken as the base to
        override.
    :param n_uavs: number of UAVs (not for ``paper``, which has 4).
    :param n_peaks: number of mountains (default 6).
    :param overrides: any other :class:`ScenarioConfig` field.
    :raises ValueError: unknown preset or field, or an invalid value.
    """
    if isinstance(preset, ScenarioConfig):
        cfg = preset
    elif preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose one of {PRESETS}")
    elif preset == "paper":
        if n_uavs not in (None, 4) and "starts" not in overrides:
            raise ValueError(f"the paper preset has 4 UAVs, got n_uavs={n_uavs}; use 'random'")
        cfg = PRESET_CONFIGS["paper"]
    else:
        cfg = PRESET_CONFIGS[preset]
    unknown = set(overrides) - set(ScenarioConfig.__dataclass_fields__)
    if unknown:
        raise ValueError(
            f"unknown ScenarioConfig field(s) {sorted(unknown)}; valid: "
            f"{sorted(ScenarioConfig.__dataclass_fields__)}"
        )
    if n_uavs is not None:
        overrides.setdefault("n_uavs", n_uavs)
    if n_peaks is not None:
        terrain = overrides.get("terrain", cfg.terrain)
        if not isinstance(terrain, TerrainConfig):
            raise ValueError(f"n_peaks={n_peaks} needs a TerrainConfig terrain; {cfg.name!r}"
                             f" draws a {type(terrain).__name__}")
        overrides["terrain"] = replace(terrain, n_peaks=n_peaks)
    return replace(cfg, **overrides) if overrides else cfg


def preset_argument(preset: Any, config: Any = None, stacklevel: int = 3) -> Any:
    """The env constructors' ``preset`` argument, with ``config=`` as its deprecated
    spelling (the env's keyword before 0.2; the CLI, ``make_config`` and the trainers
    always said ``preset``). ``config`` given: a ``DeprecationWarning``, and its value."""
    if config is None:
        return preset
    if preset != "paper":
        raise TypeError(f"give preset= or its deprecated alias config=, not both (preset="
                        f"{preset!r}, config={config!r})")
    warnings.warn("config= is deprecated; use preset= (a preset name or a ScenarioConfig)",
                  DeprecationWarning, stacklevel=stacklevel)
    return config
