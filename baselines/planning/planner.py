"""Planning all UAVs' paths for one scenario: the paper's protocol and a joint one.

**Paper protocol** (Section 3.3, Steps 1-7). One optimiser per UAV, each over that UAV's
own waypoints, all started with speed ``v_mid``. Each generation:

1. every UAV ``i`` (Steps 3-4): its cost is :meth:`PathProblem.cost` of its own path
   flown at its current speed ``v_i``, with separation against the other UAVs' best
   paths at their speeds, as they stood at the end of the last generation. Because that
   cost changes between generations (the others move, speeds change), the optimiser's
   memory is re-scored first (:meth:`Optimizer.reevaluate`, counted as evaluations), then
   it runs one iteration;
2. the interaction (Steps 5-6): flight times ``t_i = A_i / v_i`` of the best paths
   (``A_i = max(mile_i - R, 0)``, the length flown until the arrival sphere: one definition
   of flight time, :mod:`baselines.planning.time_sync`) and Eqs 18-20 with the neighbours on the
   communication graph (:func:`~baselines.planning.time_sync.generation_speeds`), speeds clipped to
   ``[v_min, v_max]``;
3. the best path's fitness (Eq 10), penalised cost and flight time of every UAV are
   recorded (Figures 3 and 4).

Decision (step 1): the paper's Step 3 loops over the UAVs and says nothing of what a UAV
sees of the others, whose paths only meet in the interaction of Step 5. We let every UAV
see the others' paths of the previous generation (a Jacobi sweep), not the paths of the
UAVs updated before it in the same generation (a Gauss-Seidel sweep): no UAV is favoured by
its index, and the UAVs' iterations are independent, so their batches are scored
together, one cost call for all UAVs (``ask`` of every optimiser, one
:meth:`PathProblem.evaluate` of the stacked batches, ``tell`` each its part), which
divides the number of cost calls by about ``U``. Each optimiser still draws from its own
generator and sees exactly the costs it would see alone.

The paper leaves open where the speeds of step 2 start and how often Eqs 18-20 run: two
options, ``speed_start`` (``"carry"``, ``"v_mid"``, ``"on_time"``) and ``sync_rounds``
(``"once"``, ``"fixed_point"``), each defined in :mod:`baselines.planning.time_sync`; ``sync``
names a preset of both, and ``speed_start`` / ``sync_rounds`` override its parts.
``sync="paper"`` (the default, ``carry`` + ``once``) reads Section 3.3 literally: speeds
persist from generation to generation and Eqs 18-20 run one round per generation. Since
Eq 18 can only slow a UAV down (``b <= 1``), and the paths shorten as the optimisers
improve them, the speeds drift down to ``v_min`` over 100 generations, after which no
UAV can wait any longer. ``sync="consensus"`` (``on_time`` + ``fixed_point``) restarts
every generation from each UAV's on-time speed (the speed that flies its current path to
its sphere in the time to its window's centre, clipped to the limits) and repeats Eqs
18-20 until no speed changes: the times then agree unless a speed limit binds, and they
lie in the window unless the path is too long or too short.

**Joint protocol** (for comparison): one optimiser over the stacked decision vector of all
UAVs; a candidate's cost is the sum of the UAVs' costs, each UAV flown at its on-time
speed (the speed that reaches its sphere at its window's centre, clipped to the limits),
with separation between the candidate's own paths. No time adjustment afterwards.

**Budgets.** ``"paper"``: Table 1, ``pop_size = 100`` and 100 generations (iterations)
whatever each iteration costs. An integer: every UAV's optimiser (the single optimiser in
the joint protocol: ``U`` times as much) gets exactly that many cost evaluations, and
generations run until it is spent: the equal-evaluations comparison.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from uav_timewindow_env.scenario import Scenario

from ..optimizers.minimize import OPTIMIZERS
from .problem import PathProblem, PenaltyWeights, path_positions
from .time_sync import (
    SYNC_PRESETS,
    flight_lengths,
    flight_time_error,
    flight_time_spread,
    generation_speeds,
    resolve_sync,
)

__all__ = ["PAPER_BUDGET", "PROTOCOLS", "SYNC_MODES", "PlanResult", "plan"]

PROTOCOLS = ("paper", "joint")
#: The ``sync`` presets (:data:`baselines.planning.time_sync.SYNC_PRESETS`).
SYNC_MODES = tuple(SYNC_PRESETS)
#: Table 1 of the paper: 100 individuals, 100 iterations.
PAPER_BUDGET = {"pop_size": 100, "iterations": 100}


@dataclass
class PlanResult:
    """The plan of every UAV for one scenario (arrays indexed by UAV).

    :param paths: ``(U, n_waypoints + 2, 3)`` polylines from start to slot.
    :param speeds: ``(U,)`` the constant speed each UAV flies.
    :param flight_times: ``(U,)`` ``max(mile - arrival_radius, 0) / speed``: when each
        reaches its arrival sphere (:mod:`baselines.planning.time_sync`).
    :param miles: ``(U,)`` path lengths (Eq 12).
    :param fitness: ``(U,)`` Eq 10.
    :param costs: ``(U,)`` penalised costs.
    :param violations: ``(U,)`` summed constraint violations (0: feasible).
    :param fitness_history: ``(G, U)`` best fitness per generation.
    :param cost_history: ``(G, U)`` best penalised cost per generation.
    :param time_history: ``(G, U)`` flight time per generation (after the adjustment).
    :param speed_history: ``(G, U)`` speed per generation (after the adjustment).
    :param n_evals: cost evaluations spent, all UAVs together.
    :param wall_time: seconds.
    """

    algorithm: str
    protocol: str
    paths: np.ndarray
    speeds: np.ndarray
    flight_times: np.ndarray
    miles: np.ndarray
    fitness: np.ndarray
    costs: np.ndarray
    violations: np.ndarray
    fitness_history: np.ndarray
    cost_history: np.ndarray
    time_history: np.ndarray
    speed_history: np.ndarray
    n_evals: int
    wall_time: float
    terms: list[dict[str, float]] = field(default_factory=list)

    @property
    def flight_time_error(self) -> float:
        """Mean over UAV pairs of ``|t_i - t_j|`` (the paper's Table 3 metric)."""
        return flight_time_error(self.flight_times)

    @property
    def arrival_spread(self) -> float:
        return flight_time_spread(self.flight_times)

    @property
    def feasible(self) -> bool:
        return bool(np.all(self.violations <= 1e-9))

    def positions(self, times: np.ndarray) -> np.ndarray:
        """``(U, K, 3)`` where each UAV is at ``times`` flying its plan."""
        return path_positions(self.paths, self.speeds, np.asarray(times, dtype=np.float64))


def _make_optimizer(algorithm: str, lower, upper, pop_size, rng, max_iters, max_evals, params):
    try:
        cls = OPTIMIZERS[algorithm]
    except KeyError:
        raise ValueError(
            f"unknown algorithm {algorithm!r}; choose one of {sorted(OPTIMIZERS)}"
        ) from None
    return cls(lower, upper, pop_size, seed=rng, max_iters=max_iters, max_evals=max_evals,
               **params)


def plan(
    scenario: Scenario,
    algorithm: str = "gwo",
    *,
    protocol: str = "paper",
    budget: str | int = "paper",
    pop_size: int | None = None,
    iterations: int | None = None,
    n_waypoints: int = 4,
    penalties: PenaltyWeights | None = None,
    sync: str = "paper",
    speed_start: str | None = None,
    sync_rounds: str | None = None,
    seed: int | np.random.SeedSequence | None = None,
    **params: Any,
) -> PlanResult:
    """Plan every UAV's path for ``scenario`` with one of the optimisers.

    :param algorithm: a name in :data:`baselines.OPTIMIZERS`.
    :param protocol: ``"paper"`` or ``"joint"`` (module docstring).
    :param budget: ``"paper"`` (Table 1) or evaluations per UAV (an int >= 1).
    :param pop_size: population size (default 100, Table 1).
    :param iterations: generations for the ``paper`` budget (default 100, Table 1).
    :param n_waypoints: free waypoints per UAV.
    :param penalties: the penalty weights of the cost.
    :param sync: how the paper protocol's speeds are adjusted, a preset of the two
        below: ``"paper"`` or ``"consensus"`` (module docstring).
    :param speed_start: overrides the preset's speeds each generation starts from:
        ``"carry"``, ``"v_mid"`` or ``"on_time"`` (:mod:`baselines.planning.time_sync`).
    :param sync_rounds: overrides the preset's rounds of Eqs 18-20 per generation:
        ``"once"`` or ``"fixed_point"``.
    :param seed: seeds the optimisers (``SeedSequence`` children, one per UAV).
    :param params: algorithm parameters (e.g. ``variant="constriction"`` for PSO).
    :raises ValueError: unknown algorithm, protocol, budget or time adjustment.
    """
    if protocol not in PROTOCOLS:
        raise ValueError(f"unknown protocol {protocol!r}; choose one of {PROTOCOLS}")
    reading = resolve_sync(sync, speed_start, sync_rounds)
    if algorithm not in OPTIMIZERS:
        raise ValueError(f"unknown algorithm {algorithm!r}; choose one of {sorted(OPTIMIZERS)}")
    pop_size = PAPER_BUDGET["pop_size"] if pop_size is None else pop_size
    if budget == "paper":
        iterations = PAPER_BUDGET["iterations"] if iterations is None else iterations
        if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) or (
            iterations < 1
        ):
            raise ValueError(f"iterations must be an integer >= 1, got {iterations!r}")
        max_evals = None
    elif isinstance(budget, (int, np.integer)) and not isinstance(budget, bool) and budget >= 1:
        iterations, max_evals = None, int(budget)
    else:
        raise ValueError(f"budget must be 'paper' or an integer >= 1, got {budget!r}")
    problem = PathProblem(scenario, n_waypoints=n_waypoints, penalties=penalties)
    seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    start = time.perf_counter()
    if protocol == "paper":
        result = _plan_paper(problem, algorithm, pop_size, iterations, max_evals, seq,
                             reading, params)
    else:
        result = _plan_joint(problem, algorithm, pop_size, iterations, max_evals, seq, params)
    result.wall_time = time.perf_counter() - start
    return result


def _plan_paper(problem, algorithm, pop_size, iterations, max_evals, seq, reading,
                params) -> PlanResult:
    s = problem.scenario
    n = s.n_uavs
    lim = s.limits
    rngs = [np.random.default_rng(child) for child in seq.spawn(n)]
    opts = [
        _make_optimizer(algorithm, problem.lower, problem.upper, pop_size, rngs[i],
                        iterations, max_evals, params)
        for i in range(n)
    ]
    speeds = np.full(n, lim.v_mid)
    best = [None] * n  # each UAV's current best path (points)
    fit_hist, cost_hist, time_hist, speed_hist = [], [], [], []

    def left(i: int) -> int | None:
        return None if max_evals is None else max_evals - opts[i].n_evals

    generation = 0
    while True:
        if iterations is not None and generation >= iterations:
            break
        if max_evals is not None and all(left(i) <= 0 for i in range(n)):
            break
        # every UAV's cost this generation: its path at its speed, against the others'
        # best paths of the last generation (one traffic of all of them, each candidate
        # skipping its own UAV's flight)
        have = [j for j in range(n) if best[j] is not None]
        traffic = problem.traffic([(best[j], speeds[j]) for j in have], owners=have)
        active = [i for i in range(n) if left(i) is None or left(i) > 0]
        rescore = [i for i in active if opts[i].n_iters > 0
                   and (left(i) is None or left(i) >= opts[i].reevaluate_size)]
        if rescore:
            batches = [opts[i].rescore_batch() for i in rescore]
            for i, c in zip(rescore, _group_costs(problem, rescore, batches, speeds, traffic),
                            strict=True):
                opts[i].apply_rescore(c)
        running = [i for i in active if left(i) is None or left(i) > 0]
        while running:  # one iteration of every UAV's optimiser, their batches together
            asked = [opts[i].ask() for i in running]
            batches = [x if left(i) is None else x[: left(i)] for i, x in zip(running, asked,
                                                                               strict=True)]
            costs = _group_costs(problem, running, batches, speeds, traffic)
            running = [i for i, c in zip(running, costs, strict=True) if not opts[i].tell(c)]
        best = [problem.decode(i, opts[i].best_x[None])[0] for i in range(n)]
        miles = np.array([_mile(p) for p in best])
        speeds, times = generation_speeds(
            flight_lengths(miles, s.arrival_radius), speeds,
            problem.on_time_speed(np.arange(n), miles), s.adjacency, lim.v_min, lim.v_max,
            speed_start=reading[0], sync_rounds=reading[1],
        )
        terms = _best_terms(problem, opts, best, speeds)
        fit_hist.append(terms.fitness)
        cost_hist.append(terms.total)
        time_hist.append(times)
        speed_hist.append(speeds)
        generation += 1
    return _result(algorithm, "paper", problem, np.stack(best), speeds,
                   [_one(terms, i) for i in range(n)], fit_hist, cost_hist, time_hist,
                   speed_hist, sum(o.n_evals for o in opts))


def _group_costs(problem, uavs, batches, speeds, traffic) -> list[np.ndarray]:
    """The costs of several UAVs' batches, scored in one :meth:`PathProblem.evaluate`."""
    sizes = [b.shape[0] for b in batches]
    idx = np.repeat(np.asarray(uavs, dtype=np.intp), sizes)
    total = problem.cost(idx, np.concatenate(batches), speeds[idx], traffic)
    ends = np.cumsum(sizes).tolist()
    return [total[e - k:e] for e, k in zip(ends, sizes, strict=True)]


def _best_terms(problem, opts, best, speeds):
    """Every UAV's best path at its (adjusted) speed, against the others' best paths."""
    n = len(opts)
    traffic = problem.traffic([(best[j], speeds[j]) for j in range(n)], owners=range(n))
    idx = np.arange(n)
    return problem.evaluate(idx, np.stack([o.best_x for o in opts]), speeds, traffic)


def _one(terms, i: int):
    """Row ``i`` of a :class:`PathCost` as a one-row PathCost."""
    return type(terms)(**{f: getattr(terms, f)[i : i + 1] for f in terms.__dataclass_fields__})


def _mile(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(points, axis=0), axis=-1).sum())


def _plan_joint(problem, algorithm, pop_size, iterations, max_evals, seq, params) -> PlanResult:
    s = problem.scenario
    n = s.n_uavs
    d = problem.dim
    lower = np.tile(problem.lower, n)
    upper = np.tile(problem.upper, n)
    total_evals = None if max_evals is None else max_evals * n
    rng = np.random.default_rng(seq.spawn(1)[0])
    opt = _make_optimizer(algorithm, lower, upper, pop_size, rng, iterations, total_evals,
                          params)

    fit_hist, cost_hist, time_hist, speed_hist = [], [], [], []
    radius = s.arrival_radius
    while True:
        if iterations is not None and opt.n_iters >= iterations:
            break
        if total_evals is not None and opt.n_evals >= total_evals:
            break
        left = None if total_evals is None else total_evals - opt.n_evals
        opt.step(problem.joint_cost, budget=left)
        x = opt.best_x
        terms = problem.joint_terms(x[None])
        fit_hist.append([t.fitness[0] for t in terms])
        cost_hist.append([t.total[0] for t in terms])
        v = np.array([problem.on_time_speed(i, t.mile)[0] for i, t in enumerate(terms)])
        time_hist.append(flight_lengths([t.mile[0] for t in terms], radius) / v)
        speed_hist.append(v)
    x = opt.best_x
    paths = np.stack([problem.decode(i, x[None, i * d:(i + 1) * d])[0] for i in range(n)])
    terms = problem.joint_terms(x[None])
    speeds = np.array([problem.on_time_speed(i, t.mile)[0] for i, t in enumerate(terms)])
    return _result(algorithm, "joint", problem, paths, speeds, terms, fit_hist, cost_hist,
                   time_hist, speed_hist, opt.n_evals)


def _result(algorithm, protocol, problem, paths, speeds, terms, fit_hist, cost_hist,
            time_hist, speed_hist, n_evals) -> PlanResult:
    miles = np.array([t.mile[0] for t in terms])
    lengths = flight_lengths(miles, problem.scenario.arrival_radius)
    return PlanResult(
        algorithm=algorithm,
        protocol=protocol,
        paths=paths,
        speeds=np.asarray(speeds, dtype=np.float64),
        flight_times=lengths / np.asarray(speeds, dtype=np.float64),
        miles=miles,
        fitness=np.array([t.fitness[0] for t in terms]),
        costs=np.array([t.total[0] for t in terms]),
        violations=np.array([t.violation[0] for t in terms]),
        fitness_history=np.array(fit_hist, dtype=np.float64),
        cost_history=np.array(cost_hist, dtype=np.float64),
        time_history=np.array(time_hist, dtype=np.float64),
        speed_history=np.array(speed_hist, dtype=np.float64),
        n_evals=int(n_evals),
        wall_time=0.0,
        terms=[t.row(0) for t in terms],
    )
