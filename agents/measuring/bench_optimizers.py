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
:class:`~baselines.problem.PathProblem` on it, and the cost of UAV 0's candidates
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

* pyswarms (batched): ``GlobalBestPSO(n_particles=pop_size)`` for
  ``iters = evals // pop_size`` iterations (its objective takes ``(n_particles, D)``
  arrays); options as our PSO's defaults: ``c1 = c2 = 2``, inertia linear 0.9 -> 0.4
  (``oh_strategy={"w": "lin_variation"}``), velocity clamp ``0.2 (upper - lower)``,
  positions clipped to the box (``bh_strategy="nearest"``).
* niapy (per candidate): ``Task(problem=..., max_evals=evals)`` with a niapy ``Problem``
  whose ``_evaluate(x)`` calls our batched cost on the one row; ``GreyWolfOptimizer`` with
  its defaults, ``ParticleSwarmAlgorithm`` with its defaults (``c1 = c2 = 2``,
  ``w = 0.7``) except the velocity limits, which are absolute (±1.5) in niapy and set
  here to ``±0.2 (upper - lower)`` like ours.
* pymoo (batched): ``minimize(problem, GA(pop_size=pop_size), termination=("n_eval",
  evals), seed=seed)`` with pymoo's defaults (SBX, polynomial mutation, tournament,
  duplicate elimination).

Seeds and RNG state
-------------------
Run ``s`` of every optimiser uses seed ``s`` (``s = 0 .. seeds - 1``): ours through
``seed=`` (their own :class:`numpy.random.Generator`; ours never touch NumPy's global
RNG), niapy and pymoo through their ``seed`` arguments. pyswarms draws from NumPy's global
RNG only, so its runs are seeded with ``np.random.seed(s)`` and the global RNG state is
restored afterwards (the same guard wraps pymoo, whose releases before 0.6.2 seeded
NumPy's and Python's global RNGs in ``Algorithm.setup``). Seed loops are outermost, so a
change in machine load hits every optimiser alike.

The peers are imported lazily, inside functions; a peer that is not installed gets a row
saying so, never an exception. Their side effects on the :mod:`logging` configuration are
undone or avoided: niapy calls ``logging.basicConfig()`` at import; pyswarms' ``Reporter``
(made at import and by every optimiser) applies a ``dictConfig`` that replaces the root
logger's handlers and opens ``report.log`` in the working directory, so it is pointed at a
no-op config through its ``LOG_CFG`` variable.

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

import contextlib
import logging
import os
import random
import statistics
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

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

#: Note of a peer whose library is not installed.
NOT_INSTALLED = "not installed (pip install 'uav-timewindow[bench]')"

#: Names of the benchmark problems.
PROBLEMS = ("path", "rastrigin30")

#: Peer row names, in report order, with the library each needs.
PEERS = {
    "pyswarms GlobalBestPSO": "pyswarms",
    "niapy GreyWolfOptimizer": "niapy",
    "niapy ParticleSwarmAlgorithm": "niapy",
    "pymoo GA": "pymoo",
}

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

    def one(self, x: np.ndarray) -> float:
        """Cost of one point ``(D,)``."""
        return float(self(x[None, :])[0])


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


@contextlib.contextmanager
def _keep_root_logging() -> Iterator[None]:
    """Undo changes to the root logger's handlers and level (niapy's ``basicConfig``)."""
    root = logging.getLogger()
    handlers, level = root.handlers[:], root.level
    try:
        yield
    finally:
        for h in root.handlers[:]:
            if h not in handlers:
                root.removeHandler(h)
        for h in handlers:
            if h not in root.handlers:
                root.addHandler(h)
        root.setLevel(level)


def _import_peer(library: str) -> Any | None:
    """The peer's entry points, or ``None`` when it cannot be imported."""
    try:
        with _keep_root_logging(), _pyswarms_quiet_logging():
            if library == "pyswarms":
                from pyswarms.single.global_best import GlobalBestPSO

                return GlobalBestPSO
            if library == "niapy":
                from niapy.algorithms.basic import GreyWolfOptimizer, ParticleSwarmAlgorithm
                from niapy.problems import Problem
                from niapy.task import Task

                return GreyWolfOptimizer, ParticleSwarmAlgorithm, Problem, Task
            if library == "pymoo":
                from pymoo.algorithms.soo.nonconvex.ga import GA
                from pymoo.config import Config
                from pymoo.core.problem import Problem
                from pymoo.optimize import minimize

                # the "compiled modules unavailable" hint would be printed mid-table
                Config.warnings["not_compiled"] = False
                return GA, Problem, minimize
    except Exception:  # ImportError, or a broken install failing at import time
        return None
    raise ValueError(f"unknown peer library {library!r}")


@contextlib.contextmanager
def _global_numpy_seed(seed: int) -> Iterator[None]:
    """Seed NumPy's global RNG (pyswarms uses only that one); restore it, and the
    :mod:`random` module's state (pymoo < 0.6.2 seeds both), afterwards."""
    # the legacy global-RNG calls are the point here (pyswarms knows no Generator)
    state = np.random.get_state()  # noqa: NPY002
    py_state = random.getstate()
    np.random.seed(seed)  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(state)  # noqa: NPY002
        random.setstate(py_state)


@contextlib.contextmanager
def _pyswarms_quiet_logging() -> Iterator[None]:
    """Make pyswarms' ``Reporter`` (made at import and in every optimiser) load a no-op
    logging config through its ``LOG_CFG`` variable instead of its default one, which
    replaces the root logger's handlers and writes ``report.log`` in the working dir."""
    old = os.environ.get("LOG_CFG")
    with tempfile.TemporaryDirectory(prefix="bench_optimizers_") as tmp:
        path = os.path.join(tmp, "pyswarms_logging.yml")
        with open(path, "w", encoding="utf8") as f:
            f.write("version: 1\nincremental: true\n")
        os.environ["LOG_CFG"] = path
        try:
            yield
        finally:
            if old is None:
                os.environ.pop("LOG_CFG", None)
            else:
                os.environ["LOG_CFG"] = old


def _finish(fun: _Budget, seconds: float, reported: float) -> _Run:
    note = ""
    if fun.n_refused:
        note = f"asked for {fun.n_refused} evaluation(s) past the budget (cost +inf)"
    if not np.isclose(reported, fun.best, rtol=1e-9, atol=1e-12):
        note = "; ".join(filter(None, [note, f"library reports best {reported:.6g}"]))
    return _Run(seconds, fun.best, fun.n_evals, fun.seconds, note)


def _run_pyswarms(entry: Any, prob: _Problem, evals: int, pop_size: int, seed: int) -> _Run:
    global_best_pso = entry
    fun = _Budget(prob.fun, evals)
    vmax = 0.2 * (prob.upper - prob.lower)
    t0 = time.perf_counter()
    with _global_numpy_seed(seed), _pyswarms_quiet_logging():
        opt = global_best_pso(
            n_particles=pop_size, dimensions=prob.dim,
            options={"c1": 2.0, "c2": 2.0, "w": 0.9}, bounds=(prob.lower, prob.upper),
            oh_strategy={"w": "lin_variation"}, bh_strategy="nearest",
            velocity_clamp=(-vmax, vmax),
        )
        cost, _ = opt.optimize(fun, iters=evals // pop_size, verbose=False)
    return _finish(fun, time.perf_counter() - t0, float(cost))


def _run_niapy(entry: Any, which: str, prob: _Problem, evals: int, pop_size: int,
               seed: int) -> _Run:
    gwo_cls, pso_cls, problem_base, task_cls = entry
    fun = _Budget(prob.fun, evals)

    class _NiapyProblem(problem_base):
        def __init__(self) -> None:
            super().__init__(dimension=prob.dim, lower=prob.lower, upper=prob.upper)

        def _evaluate(self, x: np.ndarray) -> float:
            return fun.one(x)

    t0 = time.perf_counter()
    with _keep_root_logging():
        task = task_cls(problem=_NiapyProblem(), max_evals=evals)
        if which == "gwo":
            algo = gwo_cls(population_size=pop_size, seed=seed)
        else:
            vmax = 0.2 * (prob.upper - prob.lower)
            algo = pso_cls(population_size=pop_size, min_velocity=-vmax, max_velocity=vmax,
                           seed=seed)
        _, cost = algo.run(task)
    return _finish(fun, time.perf_counter() - t0, float(cost))


def _run_pymoo(entry: Any, prob: _Problem, evals: int, pop_size: int, seed: int) -> _Run:
    ga_cls, problem_base, pymoo_minimize = entry
    fun = _Budget(prob.fun, evals)

    class _PymooProblem(problem_base):
        def __init__(self) -> None:
            super().__init__(n_var=prob.dim, n_obj=1, xl=prob.lower, xu=prob.upper)

        def _evaluate(self, x, out, *args, **kwargs):
            out["F"] = fun(x)

    t0 = time.perf_counter()
    # pymoo 0.6.2 draws from its own Generator(seed); older releases seeded NumPy's and
    # Python's global RNGs in ``Algorithm.setup``: keep both unchanged either way
    with _global_numpy_seed(seed):
        res = pymoo_minimize(_PymooProblem(), ga_cls(pop_size=pop_size),
                             termination=("n_eval", evals), seed=seed, verbose=False)
    seconds = time.perf_counter() - t0
    return _finish(fun, seconds, float(np.min(res.F)))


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
        entries = {lib: _import_peer(lib) for lib in sorted(set(PEERS.values()))}
        e = entries["pyswarms"]
        runners["pyswarms GlobalBestPSO"] = None if e is None else (
            lambda prob, seed, e=e: _run_pyswarms(e, prob, evals, pop_size, seed))
        e = entries["niapy"]
        runners["niapy GreyWolfOptimizer"] = None if e is None else (
            lambda prob, seed, e=e: _run_niapy(e, "gwo", prob, evals, pop_size, seed))
        runners["niapy ParticleSwarmAlgorithm"] = None if e is None else (
            lambda prob, seed, e=e: _run_niapy(e, "pso", prob, evals, pop_size, seed))
        e = entries["pymoo"]
        runners["pymoo GA"] = None if e is None else (
            lambda prob, seed, e=e: _run_pymoo(e, prob, evals, pop_size, seed))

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
