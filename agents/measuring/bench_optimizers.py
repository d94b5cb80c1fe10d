"""Optimiser benchmark: our five optimisers next to their peers, at equal evaluations.

:func:`bench_optimizers` runs, side by side in one run, each optimiser of
:data:`baselines.OPTIMIZERS` (GWO, WPA, PSO, AFSA, GA) and, when the ``bench`` extra is
installed, the peers pyswarms ``GlobalBestPSO``, niapy ``GreyWolfOptimizer`` and
``ParticleSwarmAlgorithm`` and pymoo ``GA``, on the same problems with the same budget
(default 10,000 evaluations, population 100), and reports wall time and final cost, each
the median over ``seeds`` seeded runs. :func:`format_optimizer_report` makes the Markdown
table. A measurement, never a timed test.

Problems
--------
``"path"``: the paper's 4-UAV path cost, as the cost of **one UAV's path**, the unit every
algorithm optimises in the paper protocol (one population per UAV, the others held
fixed). Precisely: the scenario ``make_config("paper").sample(np.random.default_rng(0))``,
:class:`~baselines.planning.problem.PathProblem` on it, and the cost of UAV 0's candidates
``problem.cost(0, X, v_mid, others)`` flown at ``v_mid = scenario.limits.v_mid``, with
separation against UAVs 1-3 flying their straight-line paths at ``v_mid``
(``others = [(problem.decode(j, problem.straight_line(j)[None])[0], v_mid) for j in
1..3]``). Dimension ``problem.dim`` (12: four free waypoints), box ``problem.lower`` to
``problem.upper``.

``"rastrigin30"``: the 30-D shifted Rastrigin function on ``[-5.12, 5.12]^30``,
``f(x) = 10 D + sum(z^2 - 10 cos(2 pi z))``, ``z = x - s``, with the optimum
``s = 1.234`` in every dimension (clipped into the box); ``f(s) = 0``.

Equal budgets
-------------
Every run sees the cost through a counting wrapper that evaluates at most ``evals``
points: points asked for beyond the budget get cost ``+inf`` without being evaluated (none
of the peers does ask for more with the settings below). The final cost of every run is
the best cost among the evaluated points (what each library reports as its best; a
mismatch is flagged in the row's note). Ours run through :func:`baselines.minimize` with
``max_evals=evals`` and must use exactly ``evals`` evaluations (checked).

The peers run with the settings :mod:`agents.measuring.optimizer_peers` gives (our
optimisers' defaults where the library has them), through the same counting wrapper.

Seeds and RNG state
-------------------
Run ``s`` of every optimiser uses seed ``s`` (``s = 0 .. seeds - 1``): ours through
``seed=`` (their own :class:`numpy.random.Generator`; ours never touch NumPy's global
RNG), the peers through theirs (pyswarms, which knows only NumPy's global RNG, with that
RNG's state and :mod:`random`'s restored afterwards). Seed loops are outermost, so a
change in machine load hits every optimiser alike. A peer that is not installed gets a
row saying so, never an exception; the peers' side effects on :mod:`logging` are undone.

Columns
-------
Wall time covers the whole run (construction, the optimiser's own work and the cost
evaluations); "time in cost fn" is the part spent inside the cost function, so the
difference is the optimiser's overhead. Per-candidate libraries (niapy) pay NumPy's
per-call overhead on every single-row evaluation, which shows in that column. "x pyswarms
time" is the wall time over pyswarms' on the same problem.

Ours against the peers
----------------------
:func:`peer_comparison` sets each of ours next to the peers that implement the same
algorithm (:data:`PEER_PAIRS`: GWO and niapy's; PSO and pyswarms' and niapy's; GA and
pymoo's) and tests "ours no worse" on the seeds' final costs with a one-sided
Mann-Whitney U test; ``uav-tw bench optimizers`` prints it under the main table. Two
implementations of one algorithm draw their medians from the same distribution, so
which median of 5 seeds is lower is a coin flip; the test says whether ours is worse
beyond that.

Run it with ``uav-tw bench optimizers`` (``--help`` for the options).
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import optimizer_peers
from .optimizer_peers import NOT_INSTALLED, PEERS

__all__ = [
    "NOT_INSTALLED",
    "PEERS",
    "PEER_PAIRS",
    "PROBLEMS",
    "bench_optimizers",
    "format_optimizer_report",
    "format_peer_comparison",
    "peer_comparison",
]

#: Names of the benchmark problems.
PROBLEMS = ("path", "rastrigin30")

#: Each of ours next to the peers that implement the same algorithm.
PEER_PAIRS = (
    ("gwo (ours)", "niapy GreyWolfOptimizer"),
    ("pso (ours)", "pyswarms GlobalBestPSO"),
    ("pso (ours)", "niapy ParticleSwarmAlgorithm"),
    ("ga (ours)", "pymoo GA"),
)

RASTRIGIN_DIM = 30
RASTRIGIN_BOUND = 5.12
RASTRIGIN_SHIFT = 1.234


# --------------------------------------------------------------------------- problems


@dataclass(frozen=True)
class _Problem:
    name: str
    fun: Callable[[np.ndarray], np.ndarray]  # (N, D) -> (N,)
    lower: np.ndarray
    upper: np.ndarray

    @property
    def dim(self) -> int:
        return int(self.lower.shape[0])


def _path_problem() -> _Problem:
    from baselines.planning.problem import PathProblem
    from uav_timewindow_env import make_config

    scenario = make_config("paper").sample(np.random.default_rng(0))
    problem = PathProblem(scenario)
    v_mid = float(scenario.limits.v_mid)
    others = [(problem.decode(j, problem.straight_line(j)[None])[0], v_mid)
              for j in range(1, scenario.n_uavs)]

    def fun(x: np.ndarray) -> np.ndarray:
        return problem.cost(0, x, v_mid, others)

    return _Problem("path", fun, np.array(problem.lower, dtype=np.float64),
                    np.array(problem.upper, dtype=np.float64))


def _rastrigin_problem() -> _Problem:
    lower = np.full(RASTRIGIN_DIM, -RASTRIGIN_BOUND)
    upper = np.full(RASTRIGIN_DIM, RASTRIGIN_BOUND)
    shift = np.clip(np.full(RASTRIGIN_DIM, RASTRIGIN_SHIFT), lower, upper)

    def fun(x: np.ndarray) -> np.ndarray:
        z = np.asarray(x, dtype=np.float64) - shift
        return 10.0 * RASTRIGIN_DIM + (z * z - 10.0 * np.cos(2.0 * np.pi * z)).sum(axis=-1)

    return _Problem("rastrigin30", fun, lower, upper)


_PROBLEM_FACTORIES: dict[str, Callable[[], _Problem]] = {
    "path": _path_problem,
    "rastrigin30": _rastrigin_problem,
}


class _Budget:
    """Counting cost wrapper: at most ``budget`` points evaluated, the rest ``+inf``."""

    def __init__(self, fun: Callable[[np.ndarray], np.ndarray], budget: int) -> None:
        self.fun = fun
        self.budget = budget
        self.n_evals = 0
        self.n_refused = 0
        self.best = np.inf
        self.seconds = 0.0  # time spent inside ``fun``

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        k = min(x.shape[0], self.budget - self.n_evals)
        out = np.full(x.shape[0], np.inf)
        if k > 0:
            t0 = time.perf_counter()
            y = np.asarray(self.fun(x[:k]), dtype=np.float64)
            self.seconds += time.perf_counter() - t0
            out[:k] = y
            self.n_evals += k
            self.best = min(self.best, float(y.min()))
        self.n_refused += x.shape[0] - max(k, 0)
        return out


@dataclass
class _Run:
    seconds: float
    cost: float
    evals: int
    fun_seconds: float
    note: str = ""


# --------------------------------------------------------------------------- ours


def _run_ours(algorithm: str, prob: _Problem, evals: int, pop_size: int, seed: int) -> _Run:
    from baselines import minimize

    fun = _Budget(prob.fun, evals)
    t0 = time.perf_counter()
    res = minimize(fun, prob.lower, prob.upper, algorithm=algorithm, pop_size=pop_size,
                   max_evals=evals, seed=seed)
    seconds = time.perf_counter() - t0
    if res.n_evals != evals or fun.n_evals != evals:
        raise RuntimeError(f"{algorithm} used {res.n_evals} evaluations ({fun.n_evals} "
                           f"counted), not the budget {evals}")
    if res.fun != fun.best:
        raise RuntimeError(f"{algorithm} reports best cost {res.fun!r}, but the best cost "
                           f"evaluated is {fun.best!r}")
    return _Run(seconds, float(res.fun), res.n_evals, fun.seconds)


# --------------------------------------------------------------------------- peers


def _finish(fun: _Budget, seconds: float, reported: float) -> _Run:
    note = ""
    if fun.n_refused:
        note = f"asked for {fun.n_refused} evaluation(s) past the budget (cost +inf)"
    if not np.isclose(reported, fun.best, rtol=1e-9, atol=1e-12):
        note = "; ".join(filter(None, [note, f"library reports best {reported:.6g}"]))
    return _Run(seconds, fun.best, fun.n_evals, fun.seconds, note)


def _run_peer(run: Callable[..., float], entry: Any, prob: _Problem, evals: int,
              pop_size: int, seed: int) -> _Run:
    """One run of a peer's adapter (:data:`~agents.measuring.optimizer_peers.PEER_RUNS`)
    on ``prob`` through the counting wrapper."""
    fun = _Budget(prob.fun, evals)
    t0 = time.perf_counter()
    reported = run(entry, fun, prob.lower, prob.upper, evals, pop_size, seed)
    return _finish(fun, time.perf_counter() - t0, reported)


# --------------------------------------------------------------------------- driver


def _median(values: list[float]) -> float:
    return float(statistics.median(values))


def bench_optimizers(
    evals: int = 10_000,
    pop_size: int = 100,
    seeds: int = 5,
    problems: tuple[str, ...] = PROBLEMS,
    include_peers: bool = True,
) -> list[dict[str, Any]]:
    """Run the optimiser benchmark (see the module docstring); one row per problem and
    optimiser, ours first.

    Each row: ``problem``, ``optimizer``, ``ours`` (bool), ``wall_s`` and ``cost`` (medians
    over the seeds; ``None`` for a peer not installed), ``fun_s`` (median time inside the
    cost function), ``evals`` (evaluations used: the budget for ours; for a peer, the
    value of its run when all seeds agree, else the smallest), ``budget``, ``seeds``,
    ``x_pyswarms`` (``wall_s`` over pyswarms' on the same problem, ``None`` without it),
    ``costs`` and ``walls`` (the per-seed values) and ``note``.
    """
    from baselines import OPTIMIZERS

    if isinstance(problems, str):
        problems = (problems,)
    unknown = [p for p in problems if p not in _PROBLEM_FACTORIES]
    if unknown:
        raise ValueError(f"unknown problem {unknown[0]!r}; valid problems: {', '.join(PROBLEMS)}")
    for name, value in (("evals", evals), ("pop_size", pop_size), ("seeds", seeds)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    evals, pop_size, seeds = int(evals), int(pop_size), int(seeds)

    # runners: row name -> run(problem, seed) or None (peer not installed)
    runners: dict[str, Callable[[_Problem, int], _Run] | None] = {}
    for algorithm in OPTIMIZERS:
        runners[f"{algorithm} (ours)"] = (
            lambda prob, seed, a=algorithm: _run_ours(a, prob, evals, pop_size, seed))
    if include_peers:
        entries = {lib: optimizer_peers.import_peer(lib) for lib in sorted(set(PEERS.values()))}
        for name, (library, run) in optimizer_peers.PEER_RUNS.items():
            e = entries[library]
            runners[name] = None if e is None else (
                lambda prob, seed, e=e, run=run: _run_peer(run, e, prob, evals, pop_size, seed))

    rows: list[dict[str, Any]] = []
    for pname in problems:
        prob = _PROBLEM_FACTORIES[pname]()
        runs: dict[str, list[_Run]] = {n: [] for n, r in runners.items() if r is not None}
        for seed in range(seeds):  # seeds outermost: load changes hit everyone alike
            for name, runner in runners.items():
                if runner is not None:
                    runs[name].append(runner(prob, seed))
        ref = runs.get("pyswarms GlobalBestPSO")
        ref_wall = _median([r.seconds for r in ref]) if ref else None
        for name, runner in runners.items():
            row: dict[str, Any] = {
                "problem": pname, "optimizer": name, "ours": name.endswith("(ours)"),
                "wall_s": None, "cost": None, "fun_s": None, "evals": None,
                "budget": evals, "seeds": seeds, "x_pyswarms": None, "note": "",
                "costs": [], "walls": [],
            }
            if runner is None:
                row["note"] = NOT_INSTALLED
                rows.append(row)
                continue
            rs = runs[name]
            wall = _median([r.seconds for r in rs])
            used = sorted({r.evals for r in rs})
            notes = sorted({r.note for r in rs if r.note})
            if len(used) > 1:
                notes.append(f"evaluations used vary over seeds: {used[0]}..{used[-1]}")
            row.update(
                wall_s=wall,
                cost=_median([r.cost for r in rs]),
                fun_s=_median([r.fun_seconds for r in rs]),
                evals=used[0],
                x_pyswarms=None if not ref_wall else wall / ref_wall,
                note="; ".join(notes),
                costs=[r.cost for r in rs],
                walls=[r.seconds for r in rs],
            )
            rows.append(row)
    return rows


def format_optimizer_report(rows: list[dict[str, Any]]) -> str:
    """A Markdown table of :func:`bench_optimizers`' rows."""
    if rows:
        r0 = rows[0]
        head = (f"Medians over {r0['seeds']} seed(s); budget {r0['budget']:,} evaluations "
                f"each.\n\n")
    else:
        head = ""
    lines = [
        "| problem | optimiser | wall time (s) | final cost | evaluations | "
        "x pyswarms time | time in cost fn (s) | note |",
        "|---|---|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        if r["wall_s"] is None:
            lines.append(f"| {r['problem']} | {r['optimizer']} | | | | | | {r['note']} |")
            continue
        ratio = "n/a" if r["x_pyswarms"] is None else f"{r['x_pyswarms']:.2f}"
        lines.append(
            f"| {r['problem']} | {r['optimizer']} | {r['wall_s']:.3f} | {r['cost']:.6g} | "
            f"{r['evals']:,} | {ratio} | {r['fun_s']:.3f} | {r['note']} |"
        )
    return head + "\n".join(lines)


def peer_comparison(rows: list[dict[str, Any]], alpha: float = 0.05) -> list[dict[str, Any]]:
    """Each of ours against each peer of the same algorithm (:data:`PEER_PAIRS`), per
    problem, from :func:`bench_optimizers`' rows.

    The final costs of the seeds are two independent samples (the seeds do not share
    random streams across libraries), so "ours no worse" is tested with a one-sided
    Mann-Whitney U test of "ours has the larger costs" (scipy; exact for small samples):
    ``p_worse`` below ``alpha`` means ours is worse. With 5 seeds the smallest possible
    p is 1/252, so a median difference alone (a coin flip between two equal algorithms)
    never decides it. Each entry: ``problem``, ``ours``, ``peer``, ``ours_cost`` and
    ``peer_cost`` (medians), ``p_worse`` (``None`` without scipy or with one seed),
    ``verdict`` (``"no worse"``, ``"worse"`` or ``"n/a"``) and ``x_wall`` (ours' median
    wall time over the peer's).
    """
    try:
        from scipy.stats import mannwhitneyu
    except ImportError:  # pragma: no cover - scipy comes with the bench and test extras
        mannwhitneyu = None
    by = {(r["problem"], r["optimizer"]): r for r in rows}
    out = []
    for problem in dict.fromkeys(r["problem"] for r in rows):
        for ours, peer in PEER_PAIRS:
            a, b = by.get((problem, ours)), by.get((problem, peer))
            if a is None or b is None or not a["costs"] or not b["costs"]:
                continue
            p = None
            if mannwhitneyu is not None and len(a["costs"]) > 1 and len(b["costs"]) > 1:
                p = float(mannwhitneyu(a["costs"], b["costs"], alternative="greater").pvalue)
            verdict = "n/a" if p is None else ("worse" if p < alpha else "no worse")
            out.append({"problem": problem, "ours": ours, "peer": peer,
                        "ours_cost": a["cost"], "peer_cost": b["cost"], "p_worse": p,
                        "verdict": verdict, "x_wall": a["wall_s"] / b["wall_s"]})
    return out


def format_peer_comparison(entries: list[dict[str, Any]]) -> str:
    """A Markdown table of :func:`peer_comparison`'s entries."""
    lines = [
        "| problem | ours | peer | ours' final cost | peer's final cost | p (ours worse) | "
        "verdict | x peer's time |",
        "|---|---|---|---:|---:|---:|---|---:|",
    ]
    for e in entries:
        p = "n/a" if e["p_worse"] is None else f"{e['p_worse']:.3g}"
        lines.append(f"| {e['problem']} | {e['ours']} | {e['peer']} | {e['ours_cost']:.6g} | "
                     f"{e['peer_cost']:.6g} | {p} | {e['verdict']} | {e['x_wall']:.2f} |")
    return "\n".join(lines)
