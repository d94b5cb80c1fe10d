"""The peer libraries of ``uav-tw bench optimizers`` (the ``bench`` extra), each behind
one call.

Each adapter of :data:`PEER_RUNS` is ``run(entry, fun, lower, upper, evals, pop_size,
seed) -> cost``: it minimises ``fun`` (a batched cost, ``(N, D) -> (N,)``; the benchmark
passes its counting wrapper, which evaluates at most ``evals`` points) over the box
``[lower, upper]`` with ``pop_size`` candidates and ``seed``, and returns the best cost
the library reports. ``entry`` is what :func:`import_peer` returned for its library. The
settings, chosen so that each peer runs at our budget and, where it has them, with our
optimisers' defaults:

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

pyswarms draws from NumPy's global RNG only, so its runs are seeded with
``np.random.seed(seed)`` and the global RNG state is restored afterwards
(:func:`global_numpy_seed`; the same guard wraps pymoo, whose releases before 0.6.2
seeded NumPy's and Python's global RNGs in ``Algorithm.setup``).

The peers are imported lazily (:func:`import_peer`); a library that is not installed, or
fails at import, gives ``None``, never an exception. Their side effects on the
:mod:`logging` configuration are undone or avoided: niapy calls ``logging.basicConfig()``
at import (:func:`keep_root_logging`); pyswarms' ``Reporter`` (made at import and by
every optimiser) applies a ``dictConfig`` that replaces the root logger's handlers and
opens ``report.log`` in the working directory, so it is pointed at a no-op config through
its ``LOG_CFG`` variable (:func:`pyswarms_quiet_logging`).
"""

from __future__ import annotations

import contextlib
import logging
import os
import random
import tempfile
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

__all__ = ["NOT_INSTALLED", "PEERS", "PEER_RUNS", "global_numpy_seed", "import_peer",
           "keep_root_logging", "pyswarms_quiet_logging"]

#: Note of a peer whose library is not installed.
NOT_INSTALLED = "not installed (pip install 'uav-timewindow[bench]')"

#: ``fun((N, D)) -> (N,)``: the cost a peer minimises.
Cost = Callable[[np.ndarray], np.ndarray]


@contextlib.contextmanager
def keep_root_logging() -> Iterator[None]:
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


def import_peer(library: str) -> Any | None:
    """The peer's entry points, or ``None`` when it cannot be imported."""
    try:
        with keep_root_logging(), pyswarms_quiet_logging():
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
def global_numpy_seed(seed: int) -> Iterator[None]:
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
def pyswarms_quiet_logging() -> Iterator[None]:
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



def run_pyswarms(entry: Any, fun: Cost, lower: np.ndarray, upper: np.ndarray, evals: int,
                 pop_size: int, seed: int) -> float:
    """pyswarms ``GlobalBestPSO`` (see the module docstring); its reported best cost."""
    global_best_pso = entry
    vmax = 0.2 * (upper - lower)
    with global_numpy_seed(seed), pyswarms_quiet_logging():
        opt = global_best_pso(
            n_particles=pop_size, dimensions=int(lower.shape[0]),
            options={"c1": 2.0, "c2": 2.0, "w": 0.9}, bounds=(lower, upper),
            oh_strategy={"w": "lin_variation"}, bh_strategy="nearest",
            velocity_clamp=(-vmax, vmax),
        )
        cost, _ = opt.optimize(fun, iters=evals // pop_size, verbose=False)
    return float(cost)


def _run_niapy(entry: Any, which: str, fun: Cost, lower: np.ndarray, upper: np.ndarray,
               evals: int, pop_size: int, seed: int) -> float:
    """niapy's ``GreyWolfOptimizer`` (``which="gwo"``) or ``ParticleSwarmAlgorithm``
    (``"pso"``), each candidate evaluated alone; the reported best cost."""
    gwo_cls, pso_cls, problem_base, task_cls = entry

    class _NiapyProblem(problem_base):
        def __init__(self) -> None:
            super().__init__(dimension=int(lower.shape[0]), lower=lower, upper=upper)

        def _evaluate(self, x: np.ndarray) -> float:
            return float(fun(x[None, :])[0])

    with keep_root_logging():
        task = task_cls(problem=_NiapyProblem(), max_evals=evals)
        if which == "gwo":
            algo = gwo_cls(population_size=pop_size, seed=seed)
        else:
            vmax = 0.2 * (upper - lower)
            algo = pso_cls(population_size=pop_size, min_velocity=-vmax, max_velocity=vmax,
                           seed=seed)
        _, cost = algo.run(task)
    return float(cost)


def run_niapy_gwo(entry: Any, fun: Cost, lower: np.ndarray, upper: np.ndarray, evals: int,
                  pop_size: int, seed: int) -> float:
    """niapy ``GreyWolfOptimizer`` with its defaults; its reported best cost."""
    return _run_niapy(entry, "gwo", fun, lower, upper, evals, pop_size, seed)


def run_niapy_pso(entry: Any, fun: Cost, lower: np.ndarray, upper: np.ndarray, evals: int,
                  pop_size: int, seed: int) -> float:
    """niapy ``ParticleSwarmAlgorithm``, velocity limits ``±0.2 (upper - lower)``; its
    reported best cost."""
    return _run_niapy(entry, "pso", fun, lower, upper, evals, pop_size, seed)


def run_pymoo(entry: Any, fun: Cost, lower: np.ndarray, upper: np.ndarray, evals: int,
              pop_size: int, seed: int) -> float:
    """pymoo ``GA`` with its defaults; its reported best cost."""
    ga_cls, problem_base, pymoo_minimize = entry

    class _PymooProblem(problem_base):
        def __init__(self) -> None:
            super().__init__(n_var=int(lower.shape[0]), n_obj=1, xl=lower, xu=upper)

        def _evaluate(self, x, out, *args, **kwargs):
            out["F"] = fun(x)

    # pymoo 0.6.2 draws from its own Generator(seed); older releases seeded NumPy's and
    # Python's global RNGs in ``Algorithm.setup``: keep both unchanged either way
    with global_numpy_seed(seed):
        res = pymoo_minimize(_PymooProblem(), ga_cls(pop_size=pop_size),
                             termination=("n_eval", evals), seed=seed, verbose=False)
    return float(np.min(res.F))


#: Peer row names, in report order: the library each needs and its adapter.
PEER_RUNS: dict[str, tuple[str, Callable[..., float]]] = {
    "pyswarms GlobalBestPSO": ("pyswarms", run_pyswarms),
    "niapy GreyWolfOptimizer": ("niapy", run_niapy_gwo),
    "niapy ParticleSwarmAlgorithm": ("niapy", run_niapy_pso),
    "pymoo GA": ("pymoo", run_pymoo),
}
#: Peer row names, in report order, with the library each needs.
PEERS = {name: library for name, (library, _) in PEER_RUNS.items()}
