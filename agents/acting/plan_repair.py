"""The repair pass: re-plan the UAVs whose plan, flown as the agent will fly it, breaks a
constraint.

An optimiser's best path need not be feasible: in 100 held-out episodes of seed 2024
(consensus sync, ``separation_margin`` 1.5, window timing, Table 1's budget) 49 of the 51
failed episodes of GWO, PSO and GA had a UAV whose plan itself broke a constraint of
:class:`~baselines.planning.problem.PathProblem`: a path too long to reach its window at ``v_max``
(GWO's late arrivals, up to ~18 s), a turn sharper than ``phi_max`` next to the box (flown
wide, out of the box), a pass below the terrain (crashed), or two planned paths closer
than the safe distance (PSO's separation violations; flown, they are as close as planned).
Tracking then did what the plan said. The repair treats that cause: it does not fly such a
plan.

**Check.** A plan is checked *as it will be flown*: every path at the speed the agent
flies it (``speeds_of(paths)``, e.g. :func:`~agents.acting.plan_timing.window_speeds`), against
the other UAVs' paths at their flown speeds, with every term of
:meth:`~baselines.planning.problem.PathProblem.evaluate` (the problem is built on the scenario the
agent plans with, so the separation term uses the planning safe distance, margin
included). UAV ``i``'s violation ``g_i`` is the sum of its unweighted constraint terms.

**Round** ``r = 0, 1, ..., rounds - 1``, while some ``g_i > tol``: the UAVs with
``g_i > tol``, largest first; each is checked again against the others' current paths (a
repair earlier in the round may have cleared it: of two UAVs too close, one moving is
enough) and, if it still violates, its path is re-optimised with the same algorithm and
budget as the plan (one UAV's optimiser, ``pop_size`` and ``iterations`` or
``max_evals``), the others fixed at their flown speeds, until the budget is spent or,
checked every :data:`CHECK_EVERY` iterations, its best path breaks nothing. A candidate
is flown at ``clip(E / T_i, v_min, v_max)``, with ``E`` its arc length to the arrival
sphere and ``T_i`` the UAV's target time (``targets``: the window centres with the window
timing; by default when the UAV's current plan reaches its sphere), and pays
``w_window * dist(T_i, [E / v_max, E / v_min])`` on top of its cost where that speed is
clipped, so that a repaired path makes its target and does not shift the team's timing
(with the window timing, one path too long to make its centre makes every UAV late). The
path found replaces the current one if it breaks less (smaller weighted violation, cost
minus fitness, under the same traffic), or as much and costs less: feasibility first,
since a slightly longer path that breaks nothing flies, and one that breaks something may
not. After the round the speeds are
recomputed with ``speeds_of`` (the window timing's common offset may move) and the plan
is checked again. The result is the plan of the round (the plan itself included) with the
least summed violation: a repair never leaves the plan worse by this check than it was.

**Randomness.** Re-optimisation ``(r, i)`` draws from
``SeedSequence(seed, spawn_key=(1000 + r, i))``: reproducible for a given seed, and
independent of the plan's own streams (the children ``spawn_key=(i,)`` of
:func:`baselines.planner.plan`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from baselines import minimize
from baselines.planning.problem import CONSTRAINT_TERMS, PathProblem

from .plan_timing import sphere_entry_times

__all__ = ["RepairResult", "flown_violations", "repair_plan"]

#: A violation at most this large counts as none (as ``PlanResult.feasible``).
TOLERANCE = 1e-9
#: A re-optimisation stops at the first multiple of this many iterations at which its
#: best path breaks no constraint (its penalised cost is its fitness).
CHECK_EVERY = 10


@dataclass
class RepairResult:
    """What :func:`repair_plan` did.

    :param paths: ``(U, P, 3)`` the paths to fly.
    :param speeds: ``(U,)`` their flown speeds (``speeds_of(paths)``).
    :param violations_before: ``(U,)`` each UAV's violation as planned (flown speeds).
    :param violations: ``(U,)`` each UAV's violation after the repair.
    :param repaired: ``(round, uav)`` of every path replaced, up to the round returned.
    :param n_evals: cost evaluations spent by the re-optimisations.
    """

    paths: np.ndarray
    speeds: np.ndarray
    violations_before: np.ndarray
    violations: np.ndarray
    repaired: list[tuple[int, int]] = field(default_factory=list)
    n_evals: int = 0


def _traffic(problem: PathProblem, paths: np.ndarray, speeds: np.ndarray, skip: int | None):
    keep = [j for j in range(len(paths)) if j != skip]
    return problem.traffic([(paths[j], speeds[j]) for j in keep], owners=keep)


def _waypoints(paths: np.ndarray) -> np.ndarray:
    """``(U, dim)`` decision vectors of ``(U, P, 3)`` paths (their free waypoints)."""
    return paths[:, 1:-1].reshape(len(paths), -1)


def flown_violations(problem: PathProblem, paths: np.ndarray, speeds: np.ndarray) -> np.ndarray:
    """``(U,)`` each UAV's summed constraint violation with every path flown at its speed,
    against the others' flights (the module docstring's check)."""
    n = len(paths)
    terms = problem.evaluate(np.arange(n), _waypoints(paths), speeds,
                             _traffic(problem, paths, speeds, None))
    return sum(getattr(terms, t) for t in CONSTRAINT_TERMS)


def _entry_arcs(problem: PathProblem, uav: int, pts: np.ndarray) -> np.ndarray:
    """``(N,)`` arc length of each of UAV ``uav``'s ``(N, P, 3)`` paths to its arrival
    sphere (``inf`` where it never comes that close)."""
    s = problem.scenario
    return sphere_entry_times(pts, np.ones(len(pts)),
                              np.repeat(s.goals[uav:uav + 1], len(pts), axis=0),
                              s.arrival_radius)


class _RepairCost:
    """The cost of UAV ``uav``'s candidates in a repair: each flown at
    ``clip(E / T, v_min, v_max)`` against ``traffic``, plus the lateness penalty
    ``w_window * dist(T, [E / v_max, E / v_min])`` (module docstring)."""

    def __init__(self, problem: PathProblem, uav: int, target: float, traffic) -> None:
        self.problem, self.uav, self.target, self.traffic = problem, uav, target, traffic

    def terms(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(cost, fitness)``, each ``(N,)``."""
        p = self.problem
        lim = p.scenario.limits
        arcs = _entry_arcs(p, self.uav, p.decode(self.uav, x))
        finite = np.isfinite(arcs)
        arcs = np.where(finite, arcs, 0.0)
        v = np.clip(arcs / self.target, lim.v_min, lim.v_max)
        terms = p.evaluate(self.uav, x, v, self.traffic)
        late = (np.maximum(arcs / lim.v_max - self.target, 0.0)
                + np.maximum(self.target - arcs / lim.v_min, 0.0))
        late = np.where(finite, late, np.inf)
        return terms.total + p.penalties.window * late, terms.fitness

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self.terms(x)[0]

    def breaks_nothing(self, opt) -> bool:
        """The early stop: every :data:`CHECK_EVERY` iterations, is the best path's cost
        its fitness?"""
        if opt.n_iters % CHECK_EVERY:
            return False
        total, fitness = self.terms(opt.best_x[None])
        return bool(total[0] <= fitness[0] + TOLERANCE)


def repair_plan(
    problem: PathProblem,
    paths: np.ndarray,
    speeds_of: Callable[[np.ndarray], np.ndarray],
    algorithm: str,
    *,
    rounds: int,
    seed: int | None,
    pop_size: int,
    iterations: int | None = None,
    max_evals: int | None = None,
    targets: np.ndarray | None = None,
    **params: Any,
) -> RepairResult:
    """Re-plan the UAVs whose flown plan breaks a constraint (module docstring).

    :param problem: the planning problem (the scenario the agent plans with).
    :param paths: ``(U, P, 3)`` the plan's paths (not modified).
    :param speeds_of: the flown speeds ``(U,)`` of ``(U, P, 3)`` paths.
    :param algorithm: a name in :data:`baselines.OPTIMIZERS`.
    :param rounds: repair rounds (>= 0; 0 only checks).
    :param seed: the plan's seed (``None``: fresh entropy).
    :param pop_size, iterations, max_evals: one UAV's budget (as in the plan).
    :param targets: ``(U,)`` the time at which a repaired path of each UAV should reach
        its arrival sphere; ``None``: when its current path does, flown at its speed.
    :param params: the algorithm's parameters.
    """
    paths = np.array(paths, dtype=np.float64)
    speeds = np.array(speeds_of(paths), dtype=np.float64)
    before = flown_violations(problem, paths, speeds)
    violations = before
    best = (float(before.sum()), paths.copy(), speeds.copy(), before, [])
    repaired: list[tuple[int, int]] = []
    n_evals = 0
    entropy = np.random.SeedSequence(seed).entropy
    for r in range(rounds):
        bad = np.flatnonzero(violations > TOLERANCE)
        if bad.size == 0:
            break
        for i in (int(j) for j in bad[np.argsort(-violations[bad], kind="stable")]):
            if targets is not None:
                target = float(targets[i])
            else:
                target = float(_entry_arcs(problem, i, paths[i:i + 1])[0] / speeds[i])
            if not (np.isfinite(target) and target > 0):
                continue
            cost = _RepairCost(problem, i, target, _traffic(problem, paths, speeds, i))
            now, now_fit = cost.terms(_waypoints(paths[i:i + 1]))
            if now[0] <= now_fit[0] + TOLERANCE:
                continue  # cleared by a repair earlier in the round
            rng = np.random.default_rng(np.random.SeedSequence(entropy,
                                                               spawn_key=(1000 + r, i)))
            found = minimize(cost, problem.lower, problem.upper, algorithm=algorithm,
                             pop_size=pop_size, max_iters=iterations, max_evals=max_evals,
                             seed=rng, callback=cost.breaks_nothing, **params)
            n_evals += found.n_evals
            x = found.x[None]
            total, fit = cost.terms(x)
            breaks, breaks_now = total[0] - fit[0], now[0] - now_fit[0]  # weighted violations
            if breaks < breaks_now - TOLERANCE or (breaks <= breaks_now + TOLERANCE
                                                   and total[0] < now[0]):
                paths[i] = problem.decode(i, x)[0]
                arc = _entry_arcs(problem, i, paths[i:i + 1])[0]
                lim = problem.scenario.limits
                speeds[i] = np.clip(arc / target, lim.v_min, lim.v_max)  # for the next UAVs
                repaired.append((r, i))
        speeds = np.array(speeds_of(paths), dtype=np.float64)
        violations = flown_violations(problem, paths, speeds)
        if violations.sum() < best[0]:
            best = (float(violations.sum()), paths.copy(), speeds.copy(), violations,
                    list(repaired))
    _, paths, speeds, violations, repaired = best
    return RepairResult(paths=paths, speeds=speeds, violations_before=before,
                        violations=violations, repaired=repaired, n_evals=n_evals)
