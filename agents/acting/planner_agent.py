"""A planner in the loop: plan every UAV's path at reset, then track it with a guidance law.

:class:`PlannerAgent` calls :func:`baselines.planner.plan` on the episode's scenario at
``reset`` and flies each UAV along its planned polyline ``P_0 = start, ..., P_S = slot``
(arc length ``sigma``, total length ``L``) at a constant speed ``v_p`` (the plan's, or with
``timing="window"`` the one that reaches the arrival sphere at the window's centre), so
that it is where the schedule puts it at every time: ``q(t) = P(min(v_p t, L))``
(:meth:`~baselines.planner.PlanResult.positions`). ``separation_margin`` plans with a
safe distance larger than the env's, to leave room for the tracking error, and
``repair_rounds`` re-plans, before take-off, the UAVs whose plan breaks a constraint as it
will be flown (:mod:`agents.acting.plan_repair`): the optimisers' best paths are not always
feasible, and flying such a plan caused 49 of the 51 failed planner episodes measured
(GWO, PSO, GA; 100 episodes of seed 2024).

**Guidance law** (a carrot / pure pursuit on the polyline with schedule keeping; per live UAV
and step, vectorised over the UAVs; ``p`` the position, ``psi`` the heading, ``t`` the clock,
``dt`` the step, ``v_min, v_max, phi_max, theta_max, r_min`` the scenario's limits):

1. *Progress.* ``s = sigma(closest point to p)`` over the stretch
   ``sigma in [s_prev, s_prev + 3 v_max dt]``, with ``s_prev`` the UAV's previous progress
   (0 at reset): progress is monotonic and cannot jump to a later part of the path that
   passes nearby.
2. *Speed* (schedule keeping). The plan's progress after this step is
   ``s_ref = min(v_p (t + dt), L)``; the command is
   ``v = clip(v_p + k ((s_ref - s) / dt - v_p), v_min, v_max)``. ``k = 1`` (default) is
   dead-beat: the speed that puts the UAV back on schedule in one step; a smaller ``k`` is
   gentler. Once the plan is at its slot (``s_ref = L``) this closes the remaining ``L - s``.
3. *Carrot.* ``c = P(min(s + lambda, L))`` with ``lambda = max(l v dt, lambda_min)``: a
   look-ahead of ``l`` (default 1.5) steps at the commanded speed, so one step never
   reaches the carrot, and at least ``lambda_min = r_min tan(phi_max / 2) + v_min dt``
   (default), the fillet that a turn of ``phi_max`` at radius ``r_min`` needs plus one step,
   so the turn into a corner starts early enough not to overshoot it (this keeps UAVs inside
   the box when a waypoint lies on its face).
4. *Heading and climb* toward the carrot, ``d = c - p``: ``psi_d = atan2(d_y, d_x)``,
   ``gamma_d = clip(atan2(d_z, |d_xy|), -theta_max, theta_max)``.
5. *Actions*: ``turn = clip(wrap(psi_d - psi) / dpsi_max, -1, 1)`` with
   ``dpsi_max = kinematics.turn_limit(v, gamma_d, dt, phi_max, r_min)`` (the env scales the
   turn by the limit at the *new* speed and climb angle, which are ``v`` and ``gamma_d``),
   ``climb = gamma_d / theta_max``, ``speed = kinematics.speed_to_action(v, v_min, v_max)``.
   The turn and climb limits hold by construction.

**What the agent reads.** The scenario, once, at ``reset`` (``env.unwrapped.scenario``: box,
slots, windows, horizon, limits), and from each live UAV's observation, through
:func:`~uav_timewindow_env.observations.feature_slice`: its position
(``lower + (o + 1) E / 2``), its heading (``atan2`` of ``sin psi, cos psi``) and the clock,
``t = lo - H * time_to_window[0]`` (from ``time_to_window[1]`` and ``hi`` should the first
saturate; ``n dt`` after ``n`` calls of :meth:`act` only if both do). It never reads
``env.unwrapped.core``. The float32 observation costs ~1e-5 in position and in time.

**Limits.** The plan is flown open loop with respect to the world: no re-planning, no look
at the terrain or the other UAVs once in the air; a plan that violates a constraint
(``self.plan.violations``) is flown as planned (after the repair rounds, if any, as they
left it), into the mountain if need be. Tracking is
not exact: the first segment need not point where the env starts the UAV heading (at its
slot), and the planner does not know that heading, so the UAV swings wide over its first
few steps (up to ~2 units for a 90 deg initial turn at ``v ~ 2``, more for a U-turn);
corners are cut by up to ~``lambda sin(phi / 2) / 2``; corners sharper than the turn rate
allows (infeasible plans) are overshot; and a UAV whose ``v_p`` sits at ``v_min`` or
``v_max`` has nothing to wait or catch up with, so cutting corners then makes it early.
The env ends a flight within ``arrival_radius`` of the slot, so a UAV that tracks its plan
arrives at :attr:`PlannerAgent.planned_arrival_times` (where the plan enters that sphere:
``plan.flight_times``, which end there too, whenever the plan's last segment is at least
``arrival_radius`` long and no earlier point comes that close to the slot).
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from baselines import OPTIMIZERS
from baselines.planner import PAPER_BUDGET, SYNC_MODES, PlanResult
from baselines.planner import plan as plan_paths
from baselines.planning.problem import PathProblem
from uav_timewindow_env.kinematics import speed_to_action, turn_limit, wrap_angle
from uav_timewindow_env.observations import feature_slice
from uav_timewindow_env.validation import non_negative

from .plan_repair import RepairResult, repair_plan
from .plan_timing import sphere_entry_times, window_speeds

__all__ = [
    "REPAIR_ROUNDS",
    "SEPARATION_MARGIN",
    "SYNC",
    "TIMING",
    "TIMINGS",
    "PlannerAgent",
    "sphere_entry_times",
    "window_speeds",
]

TIMINGS = ("plan", "window")
# The settings that fly: PlannerAgent's defaults, and uav-tw evaluate's (one source).
#: Time adjustment: Eqs 18-20 repeated to agreement from the on-time speeds; with the
#: paper's literal rule the speeds drift to ``v_min`` and the UAVs arrive late or time out.
SYNC = "consensus"
#: Planning's extra safe distance: the plans' closest approaches sit right at the safe
#: distance (the penalty starts there) and tracking deviates from the plan.
SEPARATION_MARGIN = 1.5
#: Re-timed to the window's centre: the time adjustment only slows UAVs down and can
#: leave a synchronised plan late.
TIMING = "window"
#: Repair rounds: the optimisers' best paths can break a constraint (too long for the
#: window, a turn too sharp, too close to another UAV), and flown so they fail.
REPAIR_ROUNDS = 2

_POS = feature_slice("position")
_HEADING = feature_slice("heading")
_TIME = feature_slice("time_to_window")


class PlannerAgent:
    """Plans with :func:`baselines.planner.plan` at reset, then tracks the plan.

    The defaults are the settings that fly, those of ``uav-tw evaluate``
    (:data:`SYNC`, :data:`SEPARATION_MARGIN`, :data:`TIMING`, :data:`REPAIR_ROUNDS`, each
    with its reason), so ``PlannerAgent("ga")`` flies as the comparison's GA does with the
    Table 1 budget. ``sync="paper", separation_margin=0, timing="plan", repair_rounds=0``
    flies the paper's plan exactly as the optimiser left it.

    :param algorithm: a name in :data:`baselines.OPTIMIZERS`.
    :param lookahead: ``l``, the carrot's distance along the path in steps at the commanded
        speed (module docstring), > 0.
    :param min_lookahead: ``lambda_min``, the carrot's least distance; ``None`` derives it
        from the limits (module docstring).
    :param schedule_gain: ``k`` of the speed law, in ``(0, 1]``.
    :param separation_margin: added to the scenario's safe distance *for planning only*
        (finite, >= 0): the plan keeps ``safe_distance + margin`` between the UAVs at its
        half-step samples, so that the tracking error (up to ~2-3 units, module
        docstring) and the samples between them do not bring the flown paths closer than
        the safe distance the env judges. 0 plans with the env's own safe distance.
    :param sync: the plan's time adjustment, a ``sync`` preset of
        :func:`~baselines.planner.plan` (``"consensus"`` or the literal ``"paper"``);
        ``speed_start`` / ``sync_rounds`` in ``planner_options`` override its parts.
    :param timing: the speed each UAV flies its planned path at: ``"plan"`` the plan's
        (synchronised) speed; ``"window"`` re-timed by :func:`window_speeds` to reach the
        arrival spheres at the window centre (or, when the longest path cannot, at one
        common time as close to it as it allows). When the time adjustment has
        synchronised the plan, this is close to a uniform scaling of time: every UAV is
        about where the plan puts it, only earlier or later, so the planned separations
        roughly hold at the scaled instants. It corrects a synchronised arrival that the
        speed rule left outside the window (Eqs 18-20 only slow UAVs down, so one UAV at
        ``v_min`` makes all of them late).
    :param repair_rounds: rounds of :func:`~agents.acting.plan_repair.repair_plan` (an integer
        >= 0; 0 flies the plan as the optimiser left it): the UAVs whose
        path, flown at the speeds of ``timing``, breaks a constraint of the planning
        problem (terrain, turn, climb, radius, window, separation with the margin) are
        re-planned with the same algorithm and budget, the others fixed, aiming at the
        window centre (``timing="window"``) or, with ``timing="plan"``, at the time its
        UAV's plan reached its arrival sphere.
    :param planner_options: passed to :func:`~baselines.planner.plan` (``protocol``,
        ``budget``, ``pop_size``, ``iterations``, the algorithm's parameters, ...);
        ``seed`` comes from :meth:`reset`.

    After :meth:`reset`: ``plan`` (the :class:`~baselines.planner.PlanResult`),
    ``repair`` (the :class:`~agents.acting.plan_repair.RepairResult`, ``None`` without repair
    rounds), ``paths`` and ``speeds`` (what is flown: the plan's, or the repair's),
    ``planning_time`` (wall seconds of the ``plan`` call and the repair), ``planned_arrival_times``
    (``(U,)``, see :func:`sphere_entry_times`) and ``progress`` (``(U,)`` arc length reached
    along each path).
    """

    def __init__(
        self,
        algorithm: str = "gwo",
        *,
        lookahead: float = 1.5,
        min_lookahead: float | None = None,
        schedule_gain: float = 1.0,
        separation_margin: float = SEPARATION_MARGIN,
        sync: str = SYNC,
        timing: str = TIMING,
        repair_rounds: int = REPAIR_ROUNDS,
        **planner_options: Any,
    ) -> None:
        if algorithm not in OPTIMIZERS:
            raise ValueError(
                f"unknown algorithm {algorithm!r}; choose one of {sorted(OPTIMIZERS)}"
            )
        if not (np.isfinite(lookahead) and lookahead > 0):
            raise ValueError(f"lookahead must be a finite number > 0, got {lookahead!r}")
        if min_lookahead is not None and not (np.isfinite(min_lookahead) and min_lookahead >= 0):
            raise ValueError(
                f"min_lookahead must be None or a finite number >= 0, got {min_lookahead!r}"
            )
        if not (0 < schedule_gain <= 1):
            raise ValueError(f"schedule_gain must be in (0, 1], got {schedule_gain!r}")
        non_negative("separation_margin", separation_margin)
        if sync not in SYNC_MODES:
            raise ValueError(f"sync must be one of {SYNC_MODES}, got {sync!r}")
        if timing not in TIMINGS:
            raise ValueError(f"timing must be one of {TIMINGS}, got {timing!r}")
        if isinstance(repair_rounds, bool) or not isinstance(repair_rounds, int) or (
            repair_rounds < 0
        ):
            raise ValueError(f"repair_rounds must be an integer >= 0, got {repair_rounds!r}")
        if "seed" in planner_options:
            raise TypeError("pass the planner's seed to reset(env, seed), not to PlannerAgent")
        self.algorithm = algorithm
        self.lookahead = float(lookahead)
        self.min_lookahead = None if min_lookahead is None else float(min_lookahead)
        self.schedule_gain = float(schedule_gain)
        self.separation_margin = float(separation_margin)
        self.sync = sync
        self.timing = timing
        self.repair_rounds = repair_rounds
        self.planner_options = dict(planner_options)
        self.plan: PlanResult | None = None
        self.repair: RepairResult | None = None
        self.paths: np.ndarray | None = None
        self.speeds: np.ndarray | None = None
        self.planning_time: float | None = None
        self.planned_arrival_times: np.ndarray | None = None
        self.progress: np.ndarray | None = None
        self._scenario = None

    # ------------------------------------------------------------------ reset
    def planning_scenario(self, scenario: Any) -> Any:
        """The scenario the optimiser plans: ``scenario`` with the safe distance widened
        by ``separation_margin``.

        :raises ValueError: the widened safe distance makes the scenario impossible (its
            starts or goal slots closer than that), naming ``separation_margin``.
        """
        if self.separation_margin == 0:
            return scenario
        safe = scenario.limits.safe_distance + self.separation_margin
        try:
            return dataclasses.replace(scenario, limits=dataclasses.replace(
                scenario.limits, safe_distance=safe))
        except ValueError as exc:
            raise ValueError(f"separation_margin={self.separation_margin:g} plans with a safe"
                             f" distance of {safe:g}, which this scenario cannot keep: {exc}"
                             ) from None

    def reset(self, env: Any, seed: int | None = None) -> None:
        base = env.unwrapped
        s = base.scenario
        start = time.perf_counter()
        planned = self.planning_scenario(s)
        result = plan_paths(planned, self.algorithm, seed=seed, sync=self.sync,
                            **self.planner_options)
        paths = np.asarray(result.paths, dtype=np.float64)
        speeds_of = self._speeds_of(result, s)
        self.repair = None
        if self.repair_rounds > 0:
            self.repair = self._repair(planned, paths, speeds_of, seed)
            paths = self.repair.paths
        self.planning_time = time.perf_counter() - start
        self.plan = result
        self._scenario = s
        self._index = {a: i for i, a in enumerate(base.possible_agents)}
        seg = np.diff(paths, axis=1)  # (U, S, 3)
        seg_len = np.sqrt((seg * seg).sum(-1))
        self._paths = paths
        self._seg = seg
        self._seg_len = seg_len
        self._seg_len2 = np.maximum(seg_len * seg_len, 1e-300)
        self._cum = np.cumsum(seg_len, axis=1) - seg_len  # arc length at each segment start
        self._length = seg_len.sum(axis=1)
        self._speeds = (self.repair.speeds if self.repair is not None
                        else np.asarray(speeds_of(paths), dtype=np.float64))
        self.paths, self.speeds = paths, self._speeds
        self.planned_arrival_times = sphere_entry_times(
            paths, self._speeds, s.goals, s.arrival_radius
        )
        self.progress = np.zeros(s.n_uavs)
        lim = s.limits
        self._min_reach = (
            lim.min_turn_radius * np.tan(0.5 * lim.max_turn) + lim.v_min * s.dt
            if self.min_lookahead is None else self.min_lookahead
        )
        self._steps = 0

    # ------------------------------------------------------------------ act
    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        if self._scenario is None:
            raise RuntimeError("PlannerAgent.act() before reset(env)")
        if not observations:
            self._steps += 1
            return {}
        s = self._scenario
        lim = s.limits
        dt = s.dt
        names = list(observations)
        rows = np.array([self._index[a] for a in names], dtype=np.intp)
        obs = np.stack([observations[a] for a in names]).astype(np.float64)
        pos = s.lower + 0.5 * (obs[:, _POS] + 1.0) * s.extent
        heading = np.arctan2(obs[:, _HEADING.start + 1], obs[:, _HEADING.start])
        now = self._clock(obs[:, _TIME], rows)

        # 1. progress: closest point on the allowed stretch [s_prev, s_prev + reach]
        s_prev = self.progress[rows]
        s_hi = s_prev + 3.0 * lim.v_max * dt
        cum = self._cum[rows]  # (n, S)
        seg_len = self._seg_len[rows]
        seg = self._seg[rows]
        start = self._paths[rows, :-1]  # (n, S, 3)
        safe_len = np.maximum(seg_len, 1e-300)
        u_lo = (np.maximum(cum, s_prev[:, None]) - cum) / safe_len
        u_hi = (np.minimum(cum + seg_len, s_hi[:, None]) - cum) / safe_len
        allowed = (u_lo <= u_hi) & (seg_len > 0)
        u = ((pos[:, None, :] - start) * seg).sum(-1) / self._seg_len2[rows]
        u = np.clip(u, u_lo, u_hi)
        gap = start + u[..., None] * seg - pos[:, None, :]
        dist2 = np.where(allowed, (gap * gap).sum(-1), np.inf)
        k = np.argmin(dist2, axis=1)
        pick = np.arange(rows.size)
        length = self._length[rows]
        s_now = np.where(
            np.isfinite(dist2[pick, k]), cum[pick, k] + u[pick, k] * seg_len[pick, k], s_prev
        )
        s_now = np.minimum(np.maximum(s_now, s_prev), length)
        self.progress[rows] = s_now

        # 2. speed: on schedule after this step (closing the rest once the plan is at its slot)
        v_p = self._speeds[rows]
        s_ref = np.minimum(v_p * (now + dt), length)
        v = np.clip(
            v_p + self.schedule_gain * ((s_ref - s_now) / dt - v_p), lim.v_min, lim.v_max
        )

        # 3. carrot, further along than this step reaches
        reach = np.maximum(self.lookahead * v * dt, self._min_reach)
        carrot = self._point_at(rows, np.minimum(s_now + reach, length))
        d = carrot - pos
        horiz = np.hypot(d[:, 0], d[:, 1])

        # 4.-5. heading and climb toward the carrot, within the env's limits
        gamma = np.clip(np.arctan2(d[:, 2], horiz), -lim.max_climb, lim.max_climb)
        want = np.where(horiz > 1e-9, wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - heading), 0.0)
        limit = turn_limit(v, gamma, dt, lim.max_turn, lim.min_turn_radius)
        turn = np.clip(want / np.maximum(limit, 1e-12), -1.0, 1.0)
        actions = np.stack(
            [turn, gamma / lim.max_climb, speed_to_action(v, lim.v_min, lim.v_max)], axis=1
        ).astype(np.float32)
        self._steps += 1
        return {a: actions[i] for i, a in enumerate(names)}

    # ------------------------------------------------------------------ helpers
    def _speeds_of(self, result: PlanResult, s):
        """The flown speeds of ``(U, P, 3)`` paths under ``timing`` (for the plan's own
        paths: its speeds, or :func:`window_speeds`; a path the repair changed, with
        ``timing="plan"``: the speed that reaches its sphere when the plan's did)."""
        plan_speeds = np.asarray(result.speeds, dtype=np.float64)
        if self.timing == "window":
            return lambda paths: window_speeds(paths, plan_speeds, s)
        planned = np.asarray(result.paths, dtype=np.float64)
        at = sphere_entry_times(planned, plan_speeds, s.goals, s.arrival_radius)
        lim = s.limits

        def keep_arrival(paths):
            arc = sphere_entry_times(paths, np.ones(len(paths)), s.goals, s.arrival_radius)
            same = np.all(paths == planned, axis=(1, 2)) | ~np.isfinite(arc * at)
            return np.where(same, plan_speeds,
                            np.clip(arc / np.where(same, 1.0, at), lim.v_min, lim.v_max))

        return keep_arrival

    def _repair(self, planned, paths, speeds_of, seed) -> RepairResult:
        """:func:`repair_plan` with the plan's problem, algorithm and per-UAV budget."""
        opts = dict(self.planner_options)
        problem = PathProblem(planned, n_waypoints=opts.pop("n_waypoints", 4),
                              penalties=opts.pop("penalties", None))
        budget = opts.pop("budget", "paper")
        pop_size = opts.pop("pop_size", None) or PAPER_BUDGET["pop_size"]
        iterations = opts.pop("iterations", None)
        # the plan's own options; what is left are the algorithm's parameters
        for name in ("protocol", "speed_start", "sync_rounds"):
            opts.pop(name, None)
        if budget == "paper":
            iterations, max_evals = iterations or PAPER_BUDGET["iterations"], None
        else:
            iterations, max_evals = None, int(budget)
        targets = planned.windows.mean(axis=1) if self.timing == "window" else None
        return repair_plan(problem, paths, speeds_of, self.algorithm,
                           rounds=self.repair_rounds, seed=seed, pop_size=pop_size,
                           iterations=iterations, max_evals=max_evals, targets=targets,
                           **opts)

    def _clock(self, to_window: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """``(n,)`` the time decoded from ``time_to_window`` (module docstring)."""
        s = self._scenario
        horizon = s.horizon
        lo, hi = s.windows[rows, 0], s.windows[rows, 1]
        from_lo = lo - horizon * to_window[:, 0]
        from_hi = hi - horizon * to_window[:, 1]
        ok_lo = np.abs(to_window[:, 0]) < 1.0
        ok_hi = np.abs(to_window[:, 1]) < 1.0
        counted = np.full(rows.size, self._steps * s.dt)
        return np.where(ok_lo, from_lo, np.where(ok_hi, from_hi, counted))

    def _point_at(self, rows: np.ndarray, arc: np.ndarray) -> np.ndarray:
        """``(n, 3)`` the points at arc lengths ``arc`` along the paths of ``rows``."""
        cum = self._cum[rows]
        k = np.clip((cum <= arc[:, None]).sum(axis=1) - 1, 0, cum.shape[1] - 1)
        pick = np.arange(rows.size)
        seg_len = self._seg_len[rows, k]
        frac = np.clip((arc - cum[pick, k]) / np.maximum(seg_len, 1e-300), 0.0, 1.0)
        return self._paths[rows, k] + frac[:, None] * self._seg[rows, k]
