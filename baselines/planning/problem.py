"""The path-planning problem: path encoding and a batched cost over whole populations.

**Encoding.** UAV ``i``'s path is the polyline ``start_i, w_1, ..., w_n, slot_i`` through
``n = n_waypoints`` free waypoints; its decision vector holds the waypoints' coordinates
``(x_1, y_1, z_1, ..., x_n, y_n, z_n)``, bounded by the flight box. The joint decision
vector stacks all UAVs' vectors in UAV order. A UAV flies its path at one constant speed
``v_i``, so its position at time ``t`` is the point at arc length ``min(v_i t, L_i)``.

**Cost** of a path (per candidate, every array ``(N,)``; ``P_k`` the polyline's points,
``a_k`` the horizontal part of segment ``k``):

- ``mile`` (Eq 12): ``sum_k |P_{k+1} - P_k|``; ``oil = K mile`` (Eq 11);
  ``fitness = k mile + (1 - k) oil`` (Eq 10), with ``k``, ``K`` from the scenario;
- ``terrain``: each segment is sampled at ``m = samples_per_segment`` evenly spaced points
  (its end included); ``sum max(0, H_min - clearance) / m`` (Eq 6);
- ``turn`` (Eq 2): at each waypoint, ``max(0, phi - phi_max)`` (radians), ``phi`` the
  angle between ``a_k`` and ``a_{k+1}``;
- ``climb`` (Eq 3): per segment ``max(0, |dz| - tan(theta_max) |a_k|)``;
- ``radius`` (Eq 4, fillet reading): a turn of ``phi`` flown at radius ``r_min`` needs
  ``r_min tan(phi / 2)`` of each adjacent segment; per waypoint
  ``max(0, r_min tan(phi/2) - min(|a_k|, |a_{k+1}|) / 2)``;
- ``bounds``: distance of waypoints outside the box (0 when the optimiser keeps bounds);
- ``window``: UAV ``i`` can arrive only within ``[A_i / v_max, A_i / v_min]`` with
  ``A_i = max(L_i - R, 0)`` the length flown before the env's arrival sphere of radius
  ``R = arrival_radius`` (where the env records the arrival); the distance in seconds
  between that interval and its window ``[lo_i, hi_i]`` (0 when they meet);
- ``separation`` (Eqs 7-9 in space and time): at times ``t = j * dt / 2`` while both fly,
  ``sum max(0, d_safe - |p_i(t) - p_j(t)|)`` over the other UAVs ``j`` (their paths and
  speeds given), pairs near their own slots exempt as in the env.

**Computation**: one compiled kernel per :meth:`PathProblem.evaluate` call scores every
row (:func:`baselines.planning.cost_kernels.path_costs`; the numpy version it replaced is the
oracle of ``tests/test_cost_kernels.py``). Every term equals the plain computation above,
bit for bit: the same floating-point operations run for every sample that can contribute.
Terrain: each sample is first compared with an upper bound on the ground (per cell of a
50 x 50 grid over the box, see ``_GroundBound``); one that clears the bound by ``H_min``
contributes exactly 0 and skips the terrain model. Turn and fillet: a waypoint where an
upper bound on ``phi`` (``pi sqrt((1 - cos phi) / 2)``) is below ``max_turn`` and puts
``r_min tan(phi / 2)`` (at most ``r_min (4 / pi) (phi / 2)`` there) below half of both
legs contributes exactly 0 to both without ``acos`` and ``tan``. Separation, three exact filters and
then the samples that remain: (1) per call, a block of 5 samples where UAV ``j`` is
farther from this UAV's start than ``d_safe`` plus what its fastest candidate can have
flown is skipped for every candidate (one pass over the traffic per call); (2) each
remaining block is tested at its middle sample against every other UAV: a (candidate,
UAV ``j``, block) whose distance there exceeds ``d_safe`` plus what both can move in 2
samples (plus 1e-6) has no sample closer than ``d_safe`` and is skipped. Before it, two
cheaper tests on an approximate position (within ``slack`` = 1e-9 (segments + 1) (the
coordinates' scale + the length) of the exact one, far above the rounding of either):
a group of 5 blocks whose middle sample is farther than ``d_safe`` plus what both can
move in 12 samples (widened by the slack) is skipped whole, and a block whose middle
sample is farther than the reach of (2) plus the slack is skipped; every block they do
not skip goes through the exact test (2), so the blocks left are those (2) alone leaves;
(3) the samples of the triples left
are computed and their deficits summed in the plain order (per candidate: other UAV, then
time). The other UAVs' sampled flights are cached per path and speed, and the last few
traffics whole (:meth:`PathProblem.traffic`).

**Joint candidates** (:meth:`PathProblem.joint_terms`, the ``joint`` protocol): each UAV
flies at its on-time speed and its traffic is the other UAVs' paths of the same
candidate; one kernel call scores all rows
(:func:`baselines.planning.cost_kernels.joint_separations`) with the same filters (2)
and (3) and summation order (filter 1 is not used), so a pair's deficits count for both.

**Several UAVs in one call.** ``evaluate`` takes one UAV index per row and a
:class:`Traffic` whose flights name their owners; each row is then scored exactly as a
call of its own UAV against the flights it does not own (test:
``test_rows_of_several_uavs_in_one_call_match_their_own_calls``). The paper protocol
scores all UAVs' batches so (:mod:`baselines.planning.planner`), which divides the number of calls
(each with a fixed cost: ~0.1 ms for a call of 4 rows on the loaded 2-core machine,
against ~1.3 ms for the numpy cost measured alongside) by about the number of UAVs.

**Penalty scheme** (one, the same for every algorithm): ``cost = fitness + sum_c w_c *
violation_c`` with the static weights of :class:`PenaltyWeights` (default 100 for every
term: one unit of any violation outweighs any detour a feasible path needs inside the
box). A feasible path costs exactly its fitness.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np

from uav_timewindow_env.scenario import Scenario
from uav_timewindow_env.validation import check_non_negative_fields
from uav_timewindow_env.value_cache import ValueCache

from . import cost_kernels

__all__ = [
    "CONSTRAINT_TERMS",
    "PathCost",
    "PathProblem",
    "PenaltyWeights",
    "Traffic",
    "path_positions",
]

#: Samples per block of the separation term's coarse test (odd).
_BLOCK = cost_kernels.BLOCK
#: Sampled flights a problem keeps (:meth:`PathProblem.traffic`).
_FLIGHT_CACHE = 64
#: Whole traffics a problem keeps (:meth:`PathProblem.traffic`).
_TRAFFIC_CACHE = 8
#: Widening of the conservative tests against rounding (see :mod:`.cost_kernels`).
_MARGIN = cost_kernels.MARGIN

#: The terms a penalty weight multiplies (:data:`.cost_kernels.CONSTRAINT_TERMS`).
CONSTRAINT_TERMS = cost_kernels.CONSTRAINT_TERMS


@dataclass(frozen=True)
class PenaltyWeights:
    """Static penalty weight of each constraint term (see the module docstring)."""

    terrain: float = 100.0
    turn: float = 100.0
    climb: float = 100.0
    radius: float = 100.0
    bounds: float = 100.0
    window: float = 100.0
    separation: float = 100.0

    def __post_init__(self) -> None:
        check_non_negative_fields(self, "penalty weight")


@dataclass
class PathCost:
    """Cost terms of ``N`` candidate paths of one UAV (every field ``(N,)``)."""

    mile: np.ndarray
    fitness: np.ndarray
    terrain: np.ndarray
    turn: np.ndarray
    climb: np.ndarray
    radius: np.ndarray
    bounds: np.ndarray
    window: np.ndarray
    separation: np.ndarray
    total: np.ndarray

    @property
    def violation(self) -> np.ndarray:
        """Sum of the unweighted constraint violations."""
        return sum(getattr(self, t) for t in CONSTRAINT_TERMS)

    @property
    def feasible(self) -> np.ndarray:
        return self.violation <= 1e-9

    def row(self, n: int) -> dict[str, float]:
        """The terms of candidate ``n`` as plain floats."""
        return {f.name: float(getattr(self, f.name)[n]) for f in fields(self)}


def path_positions(points: np.ndarray, speed: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Positions along polylines flown at constant speeds.

    :param points: ``(N, S + 1, 3)`` polylines.
    :param speed: ``(N,)`` speeds.
    :param times: ``(K,)`` sample times.
    :returns: ``(N, K, 3)``; a UAV stays at its last point after arriving
        (:func:`.cost_kernels.path_positions`, the positions the separation term uses).
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    out = np.empty((points.shape[0], np.shape(times)[0], 3))
    cost_kernels.path_positions(points, np.ascontiguousarray(speed, dtype=np.float64),
                                np.ascontiguousarray(times, dtype=np.float64), out)
    return out


@dataclass(frozen=True)
class Traffic:
    """Other UAVs flying fixed paths at fixed speeds, sampled at the problem's time grid.

    :param times: ``(K,)`` sample times up to the latest arrival (``k * time_step``).
    :param positions: ``(J, K, 3)`` where each is at those times.
    :param ends: ``(J,)`` their arrival times.
    :param goals: ``(J, 3)`` their slots.
    :param step_move: ``(J,)`` the largest distance each moves between two consecutive
        samples (bounds how fast a distance to it can shrink; see :meth:`PathProblem.evaluate`).
    :param owners: ``(J,)`` the UAV index each flight belongs to, ``-1`` for none: a
        candidate path of UAV ``i`` is not separated from a flight owned by ``i`` (so one
        traffic of every UAV's flight serves the candidates of all of them).
    """

    times: np.ndarray
    positions: np.ndarray
    ends: np.ndarray
    goals: np.ndarray
    step_move: np.ndarray
    owners: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.owners is None:
            object.__setattr__(self, "owners", np.full(self.ends.size, -1, dtype=np.intp))


class PathProblem:
    """The planning problem of one scenario, evaluated for whole populations.

    :param scenario: the world (terrain, starts, slots, windows, limits) from the env.
    :param n_waypoints: free waypoints per UAV.
    :param samples_per_segment: terrain samples per segment.
    :param penalties: the penalty weights.
    """

    def __init__(
        self,
        scenario: Scenario,
        n_waypoints: int = 4,
        samples_per_segment: int = 10,
        penalties: PenaltyWeights | None = None,
    ) -> None:
        if not isinstance(scenario, Scenario):
            raise TypeError(f"scenario must be a Scenario, got {type(scenario).__name__}")
        if not isinstance(n_waypoints, (int, np.integer)) or n_waypoints < 1:
            raise ValueError(f"n_waypoints must be an integer >= 1, got {n_waypoints!r}")
        if not isinstance(samples_per_segment, (int, np.integer)) or samples_per_segment < 1:
            raise ValueError(
                f"samples_per_segment must be an integer >= 1, got {samples_per_segment!r}"
            )
        self.scenario = scenario
        self.n_waypoints = int(n_waypoints)
        self.samples = int(samples_per_segment)
        self.penalties = PenaltyWeights() if penalties is None else penalties
        self.n_uavs = scenario.n_uavs
        self.dim = 3 * self.n_waypoints
        self.lower = np.tile(scenario.lower, self.n_waypoints)
        self.upper = np.tile(scenario.upper, self.n_waypoints)
        lim = scenario.limits
        self._tan_climb = np.tan(lim.max_climb)
        self._fractions = np.arange(1, self.samples + 1) / self.samples
        self.time_step = scenario.dt / 2.0
        self._ground_bound = _GroundBound(scenario.terrain, scenario.lower, scenario.upper)
        # the kernel's limit rows: the derived ones here, every other one a UAV limit
        derived = {"tan_climb": self._tan_climb, "arrival_radius": scenario.arrival_radius,
                   "waiver_radius": scenario.separation_waiver_radius,
                   "fitness_rate": scenario.fitness_rate, "time_step": self.time_step}
        self._limits = np.array([derived[k] if k in derived else getattr(lim, k)
                                 for k in cost_kernels.LIMITS], dtype=np.float64)
        self._weights = np.array([getattr(self.penalties, t) for t in CONSTRAINT_TERMS],
                                 dtype=np.float64)
        self._flights = ValueCache(_FLIGHT_CACHE)  # (path bytes, speed) -> flight
        self._traffics = ValueCache(_TRAFFIC_CACHE)

    # ------------------------------------------------------------------ encoding
    def decode(self, uav: int | np.ndarray, x: np.ndarray) -> np.ndarray:
        """``(N, dim)`` decision vectors of UAV ``uav`` (an int, or ``(N,)`` UAV indices,
        one per row) -> ``(N, n_waypoints + 2, 3)`` paths."""
        x = self._rows(x)
        n = x.shape[0]
        s = self.scenario
        pts = np.empty((n, self.n_waypoints + 2, 3))
        pts[:, 0] = s.starts[uav]
        pts[:, 1:-1] = x.reshape(n, self.n_waypoints, 3)
        pts[:, -1] = s.goals[uav]
        return pts

    def straight_line(self, uav: int) -> np.ndarray:
        """The decision vector of evenly spaced waypoints on the straight start-slot line."""
        s = self.scenario
        f = np.arange(1, self.n_waypoints + 1)[:, None] / (self.n_waypoints + 1)
        return (s.starts[uav] + f * (s.goals[uav] - s.starts[uav])).reshape(-1)

    # ------------------------------------------------------------------ cost
    def evaluate(
        self,
        uav: int | np.ndarray,
        x: np.ndarray,
        speed: np.ndarray | float | None = None,
        others: Sequence[tuple[np.ndarray, float]] | Traffic = (),
    ) -> PathCost:
        """All cost terms of ``N`` candidate paths.

        :param uav: the UAV the candidates belong to, or ``(N,)`` UAV indices (one per
            row: candidates of several UAVs scored in one call, each term exactly as in a
            call of its own UAV with the same speed and traffic).
        :param x: ``(N, dim)`` decision vectors.
        :param speed: the speed each candidate is flown at (for the separation term);
            ``None`` flies each at the speed that arrives at its window's centre, clipped
            to the limits.
        :param others: the other UAVs as ``(points (S + 1, 3), speed)`` pairs, or as a
            :class:`Traffic` prepared once by :meth:`traffic`, for separation (a row is not
            separated from a flight its own UAV owns).
        """
        n = np.shape(x)[0] if np.ndim(x) == 2 else 1
        uav = self._check_uav(uav, n)
        x = self._rows(x)
        n = x.shape[0]
        if isinstance(uav, int):
            rows = np.full(n, uav, dtype=np.intp)
        else:
            rows = np.ascontiguousarray(uav)
            rows = rows if rows.flags.writeable else rows.copy()
        on_time = speed is None
        if on_time:
            speed = np.zeros(n)
        else:
            speed = np.asarray(speed, dtype=np.float64)
            if speed.ndim == 0:
                speed = np.full(n, speed)
            elif not (speed.shape == (n,) and speed.flags.c_contiguous):
                speed = np.ascontiguousarray(np.broadcast_to(speed, (n,)))
        if not speed.flags.writeable:
            speed = speed.copy()
        traffic = others if isinstance(others, Traffic) else self.traffic(others)
        # one compiled specialisation: the traffic's arrays C-contiguous and read-only (as
        # traffic() makes them), the rest C-contiguous and writable
        flights = [_read_only(a, t) for a, t in (
            (traffic.times, np.float64), (traffic.positions, np.float64),
            (traffic.ends, np.float64), (traffic.goals, np.float64),
            (traffic.step_move, np.float64), (traffic.owners, np.intp))]
        out = np.empty((len(cost_kernels.TERMS), n))
        b = self._ground_bound
        s = self.scenario
        cost_kernels.path_costs(
            x, rows, speed, on_time, s.starts, s.goals, s.windows, s.lower, s.upper,
            self._fractions, b.bound, b.slope, b.shift, b.cells, s.terrain.base_height,
            s.terrain.peaks, s.terrain._kernel_grid, self._limits, self._weights, *flights,
            out,
        )
        return PathCost(*out)

    def _rows(self, x) -> np.ndarray:
        """``x`` as a C-contiguous float64 ``(N, dim)`` array."""
        if not (type(x) is np.ndarray and x.ndim == 2 and x.dtype == np.float64):
            x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        if x.shape[1] != self.dim:
            raise ValueError(f"decision vectors must have {self.dim} entries, got {x.shape}")
        x = np.ascontiguousarray(x)
        return x if x.flags.writeable else x.copy()

    def _check_uav(self, uav, n: int) -> int | np.ndarray:
        """An int UAV index, or ``(n,)`` indices, each in ``[0, n_uavs)``."""
        if isinstance(uav, (int, np.integer)) and not isinstance(uav, bool):
            if not 0 <= uav < self.n_uavs:
                raise ValueError(f"uav must be in [0, {self.n_uavs}), got {uav!r}")
            return int(uav)
        idx = np.asarray(uav)
        if idx.shape != (n,) or idx.dtype.kind not in "iu":
            raise ValueError(f"uav must be an int or an integer array of shape ({n},), got "
                             f"{uav!r}")
        if idx.size and (idx.min() < 0 or idx.max() >= self.n_uavs):
            raise ValueError(f"uav indices must be in [0, {self.n_uavs}), got {idx.tolist()}")
        return idx.astype(np.intp, copy=False)

    def cost(self, uav: int, x: np.ndarray, speed=None, others=()) -> np.ndarray:
        """``(N,)`` penalised cost of UAV ``uav``'s candidates (see :meth:`evaluate`)."""
        return self.evaluate(uav, x, speed, others).total

    def joint_terms(self, x: np.ndarray) -> list[PathCost]:
        """Cost terms of every UAV for ``N`` joint candidates ``(N, U * dim)``.

        Each UAV flies at its on-time speed; separation is between the candidate's own
        paths, each pair's deficit counted for both UAVs of the pair: each row's other
        paths are that row's traffic (:func:`.cost_kernels.joint_separations`, the same
        stages as the separation term of :meth:`evaluate`; its numpy oracle is
        ``tests/numpy_cost_oracle.py``). Every other term is :meth:`evaluate`'s.

        :param x: ``(N, U * dim)`` joint decision vectors (UAV ``i``'s in columns
            ``i * dim`` to ``(i + 1) * dim``), finite.
        """
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        d = self.dim
        if x.shape[1] != d * self.n_uavs:
            raise ValueError(
                f"joint decision vectors must have {d * self.n_uavs} entries, got {x.shape}"
            )
        if not np.isfinite(x).all():
            raise ValueError("joint decision vectors must be finite, got "
                             f"{x[~np.isfinite(x).all(axis=1)][0].tolist()!r}")
        terms = [self.evaluate(i, x[:, i * d:(i + 1) * d]) for i in range(self.n_uavs)]
        if self.n_uavs < 2:
            return terms
        scen = self.scenario
        sep = np.empty((self.n_uavs, x.shape[0]))
        cost_kernels.joint_separations(np.ascontiguousarray(x), scen.starts, scen.goals,
                                       scen.windows, self._limits, sep)
        w = self.penalties.separation
        for t, extra in zip(terms, sep, strict=True):
            t.separation = extra
            t.total = t.total + w * extra
        return terms

    def joint_cost(self, x: np.ndarray) -> np.ndarray:
        """``(N,)`` sum over UAVs of the penalised costs of joint candidates."""
        return sum(t.total for t in self.joint_terms(x))

    def on_time_speed(self, uav: int, mile: np.ndarray) -> np.ndarray:
        """Speed that reaches the arrival sphere of a path of length ``mile`` at the
        window's centre (the env records arrival ``arrival_radius`` before the slot),
        clipped to the limits (:func:`.cost_kernels.on_time_speed`, the kernel's on-time
        speed); ``uav`` an index or indices broadcast against ``mile``."""
        s = self.scenario
        lo, hi = s.windows[uav].T
        mile, lo, hi = np.broadcast_arrays(np.asarray(mile, dtype=np.float64), lo, hi)
        # copies: numba warns on reading the flags of a broadcast view
        flat = [np.array(a, dtype=np.float64).reshape(-1) for a in (mile, lo, hi)]
        out = np.empty(flat[0].shape)
        cost_kernels.on_time_speeds(*flat, float(s.arrival_radius), float(s.limits.v_min),
                                    float(s.limits.v_max), out)
        return out.reshape(mile.shape)

    def traffic(self, others: Sequence[tuple[np.ndarray, float]],
                owners: Sequence[int] | None = None) -> Traffic:
        """The other UAVs, sampled once, for many :meth:`evaluate` calls against them.

        ``owners``: the UAV index of each flight (see :class:`Traffic`); ``None``: none.

        Each ``(path, speed)`` is sampled once per problem and kept (a small cache keyed by
        the path's bytes and the speed), so rebuilding the traffic every generation from
        mostly unchanged paths only samples the paths that changed; the last few traffics
        are kept whole (so calls that pass the same pairs share one, read-only).
        """
        pts = [np.asarray(p, dtype=np.float64) for p, _ in others]
        speeds = np.array([float(v) for _, v in others], dtype=np.float64)
        key = (tuple(p.tobytes() for p in pts), speeds.tobytes(),
               None if owners is None else tuple(int(o) for o in owners))
        return self._traffics.get(key, lambda: self._build_traffic(pts, speeds, owners))

    def _build_traffic(self, pts, speeds, owners) -> Traffic:
        ends = np.array([_length(p) for p in pts]) / speeds if pts else np.zeros(0)
        t_end = float(ends.max()) if pts else 0.0
        times = np.arange(0.0, t_end + self.time_step, self.time_step)
        positions = np.empty((len(pts), times.size, 3))
        step_move = np.zeros(len(pts))
        for j, (p, v, e) in enumerate(zip(pts, speeds, ends, strict=True)):
            flight, step_move[j] = self._flight(p, v, e)
            m = min(times.size, flight.shape[0])
            positions[j, :m] = flight[:m]
            positions[j, m:] = flight[-1]  # arrived: every later sample is this one
        goals = np.stack([p[-1] for p in pts]) if pts else np.zeros((0, 3))
        if owners is None:
            owner_ids = np.full(len(pts), -1, dtype=np.intp)
        else:
            owner_ids = np.array(owners, dtype=np.intp)
            if owner_ids.shape != (len(pts),):
                raise ValueError(f"owners must give one UAV index per flight ({len(pts)}), "
                                 f"got {list(owners)!r}")
        for a in (times, positions, ends, goals, step_move, owner_ids):
            a.setflags(write=False)
        return Traffic(times=times, positions=positions, ends=ends, goals=goals,
                       step_move=step_move, owners=owner_ids)

    def _flight(self, points: np.ndarray, speed: float, end: float) -> tuple[np.ndarray, float]:
        """``path_positions`` of one path at ``k * time_step`` until one sample after its
        arrival's sample (from there on every sample is the same point), and the largest
        move between consecutive samples; cached."""
        return self._flights.get((points.tobytes(), float(speed)),
                                 lambda: self._sample_flight(points, speed, end))

    def _sample_flight(self, points: np.ndarray, speed: float, end: float
                       ) -> tuple[np.ndarray, float]:
        """:meth:`_flight`, computed."""
        n = np.arange(0.0, end + self.time_step, self.time_step).size + 1
        times = np.arange(n) * self.time_step  # the same values as any longer grid's
        flight = path_positions(points[None], np.array([speed]), times)[0]
        step = np.diff(flight, axis=0)
        return flight, float(np.sqrt((step * step).sum(-1)).max())


class _GroundBound:
    """An upper bound on the terrain height: the box's xy split into cells, each bounded
    by the sum of every peak's height at its nearest point of the cell, plus the highest
    node of the elevation grid (if any) among those around the cell (a bilinear surface
    lies below its nodes; the grid's edge nodes bound it outside), slightly enlarged,
    plus 1e-6; ``+inf`` outside the box."""

    def __init__(self, terrain, lower: np.ndarray, upper: np.ndarray, cells: int = 50) -> None:
        self.lo = np.asarray(lower[:2], dtype=np.float64)
        self.scale = cells / (np.asarray(upper[:2], dtype=np.float64) - self.lo)
        self.cells = cells
        edges = [lo + (hi - lo) * np.arange(cells + 1) / cells
                 for lo, hi in zip(self.lo, upper[:2], strict=True)]
        pk = terrain.peaks
        bound = np.full((cells + 2, cells + 2), np.inf)
        gaps = []
        for axis, e in enumerate(edges):
            a = e[:-1, None] - 1e-6 * (1.0 + abs(e[:-1, None]))
            b = e[1:, None] + 1e-6 * (1.0 + abs(e[1:, None]))
            c = pk[None, :, axis]
            gap = np.maximum(np.maximum(a - c, c - b), 0.0) / pk[None, :, 3 + axis]
            gaps.append(gap * gap)  # (cells, P)
        inner = np.exp(-(gaps[0][:, None, :] + gaps[1][None, :, :])) * pk[None, None, :, 2]
        top = terrain.base_height + inner.sum(-1)
        if terrain.has_grid:
            top = top + _grid_cell_max(terrain, edges)
        bound[1:-1, 1:-1] = top + 1e-6 * (1.0 + np.abs(top))
        self.bound = bound.reshape(-1)
        # cell index + 1 = (x - lo) * scale + 1 = x * slope + shift
        self.slope = self.scale.copy()
        self.shift = 1.0 - self.lo * self.scale


def _grid_cell_max(terrain, edges: list[np.ndarray]) -> np.ndarray:
    """``(cells, cells)``: the highest grid node of ``terrain`` among the nodes around
    each cell (edges ``edges[0]`` along x, ``edges[1]`` along y): those from the node at
    or below the cell's low edge to the one at or above its high edge, clamped into the
    grid."""
    grid = terrain.grid
    spans = []
    for axis, e in enumerate(edges):
        n = grid.shape[1 - axis]
        u = (e - terrain.grid_origin[axis]) / terrain.grid_spacing[axis]
        lo = np.clip(np.floor(u[:-1] - 1e-9), 0, n - 1).astype(int)
        hi = np.clip(np.ceil(u[1:] + 1e-9), 0, n - 1).astype(int)
        spans.append((lo, hi))
    (xlo, xhi), (ylo, yhi) = spans
    out = np.empty((xlo.size, ylo.size))
    for a in range(xlo.size):
        column = grid[:, xlo[a]:xhi[a] + 1].max(axis=1)  # (ny,) over the cell's x nodes
        for c in range(ylo.size):
            out[a, c] = column[ylo[c]:yhi[c] + 1].max()
    return out


def _read_only(a: np.ndarray, dtype) -> np.ndarray:
    """``a`` as a C-contiguous read-only array of ``dtype`` (a view where it can be)."""
    a = np.ascontiguousarray(a, dtype=dtype)
    if a.flags.writeable:
        a = a.view()
        a.setflags(write=False)
    return a


def _length(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(points, axis=0), axis=-1).sum())
