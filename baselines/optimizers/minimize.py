"""``minimize``: run any registered optimiser on a batched cost function."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from .afsa import AFSA
from .base import DEFAULT_MAX_ITERS, CostFunction, Optimizer, OptimizeResult, check_budget
from .ga import GA
from .gwo import GWO
from .pso import PSO
from .wpa import WPA

__all__ = ["OPTIMIZERS", "minimize"]

#: Registry: algorithm name -> optimiser class.
OPTIMIZERS: dict[str, type[Optimizer]] = {
    "gwo": GWO,
    "wpa": WPA,
    "pso": PSO,
    "afsa": AFSA,
    "ga": GA,
}


def minimize(
    fun: CostFunction,
    lower: Any,
    upper: Any,
    *,
    algorithm: str = "gwo",
    pop_size: int = 100,
    max_evals: int | None = None,
    max_iters: int | None = None,
    seed: Any = None,
    callback: Callable[[Optimizer], Any] | None = None,
    **params: Any,
) -> OptimizeResult:
    """Minimise ``fun`` over the box ``[lower, upper]`` with one of :data:`OPTIMIZERS`.

    :param fun: maps an ``(N, D)`` array to ``(N,)`` costs; called on whole batches only,
        and only with points inside the box. Its output is checked on every call (shape,
        NaN: :class:`ValueError` naming the first bad row).
    :param lower: lower bounds, shape ``(D,)`` (a scalar broadcasts).
    :param upper: upper bounds, likewise, ``lower < upper``.
    :param algorithm: ``"gwo"``, ``"wpa"``, ``"pso"``, ``"afsa"`` or ``"ga"``.
    :param pop_size: population size.
    :param max_evals: evaluation budget. The run stops exactly there: the last batch is
        cut to the evaluations left (only its first ``k`` candidates are evaluated; the
        iteration ends with it), so ``n_evals == max_evals`` unless ``max_iters`` or the
        callback stopped the run first.
    :param max_iters: iteration budget. With neither budget, ``max_iters =``
        :data:`~baselines.optimizers.base.DEFAULT_MAX_ITERS` (100). With both, the first
        reached stops the run. Iteration 1 evaluates the random initial population.
    :param seed: ``None``, an int, or a :class:`numpy.random.Generator`; same seed, same
        result bit for bit.
    :param callback: ``callback(optimizer)`` after every iteration; a true return stops.
    :param params: the algorithm's parameters (see its class docstring); an unknown name
        raises :class:`ValueError`.
    :returns: :class:`OptimizeResult` with ``x``, ``fun``, ``n_evals``, ``n_iters``,
        ``history``.
    """
    if not isinstance(algorithm, str) or algorithm not in OPTIMIZERS:
        raise ValueError(f"unknown algorithm {algorithm!r}; valid algorithms: "
                         f"{', '.join(OPTIMIZERS)}")
    if not callable(fun):
        raise ValueError(f"fun must be callable, got {fun!r}")
    max_evals = check_budget("max_evals", max_evals)
    max_iters = check_budget("max_iters", max_iters)
    if max_evals is None and max_iters is None:
        max_iters = DEFAULT_MAX_ITERS
    opt = OPTIMIZERS[algorithm](lower, upper, pop_size, seed=seed, max_iters=max_iters,
                                max_evals=max_evals, **params)
    message = ""
    while True:
        if max_iters is not None and opt.n_iters >= max_iters:
            message = "max_iters"
            break
        if max_evals is not None and opt.n_evals >= max_evals:
            message = "max_evals"
            break
        budget = None if max_evals is None else max_evals - opt.n_evals
        opt.step(fun, budget=budget)
        if callback is not None and callback(opt):
            message = "callback"
            break
    best_x = opt.best_x
    assert best_x is not None
    return OptimizeResult(
        x=best_x,
        fun=opt.best_cost,
        n_evals=opt.n_evals,
        n_iters=opt.n_iters,
        history=opt.history,
        algorithm=algorithm,
        message=message,
    )
