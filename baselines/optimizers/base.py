"""The shared machinery of the black-box optimisers: base class, result type, validation.

Every optimiser minimises a cost ``fun`` over a box ``[lower, upper]`` of dimension ``D``.
``fun`` maps an ``(N, D)`` array of candidates to an ``(N,)`` array of costs; it is always
called on whole batches (a population, or one phase of an iteration), never candidate by
candidate. Its output is checked on every call: a wrong shape, a complex result or a NaN
raises :class:`ValueError` (naming the first bad row); ``+inf`` is a legal cost (a penalty).

Iterations and batches
----------------------
An *iteration* is one generation of the algorithm. The first iteration of every optimiser
evaluates the random initial population (``pop_size`` points drawn uniformly in the box)
and nothing else, so ``history[0]`` is the best of the initial population. Later
iterations apply the algorithm's update: GWO, PSO and GA evaluate one batch per
iteration; WPA and AFSA evaluate several batches (one per phase or attempt), so one
iteration is several ``ask()``/``tell()`` pairs.

The stepping protocol (for an external driver, e.g. one iteration per UAV per generation):

* ``X = opt.ask()`` gives the next batch to evaluate (a copy; every row lies in the box);
* ``done = opt.tell(costs)`` gives its costs back; ``done`` is ``True`` when the iteration
  is complete (``n_iters`` and ``history`` have then advanced);
* ``opt.step(fun)`` runs ask/tell until the current iteration is complete; ``fun`` may be a
  different function on every call;
* ``opt.reevaluate(fun)`` re-scores the algorithm's memory (its population, and personal
  bests or leaders where it keeps them) and the best-so-far point under a new cost, in one
  batch, counting those evaluations; call it between iterations when the cost changes.

Truncation: ``tell`` accepts fewer costs than asked, ``k < N``; they belong to the first
``k`` rows of the batch. The remaining rows count as not evaluated (cost ``+inf``: never
accepted, never best), and the iteration ends there (it counts in ``n_iters`` and
``history``). This is how :func:`baselines.minimize` and ``step(fun, budget=...)`` stop at
an evaluation budget exactly: the last batch is cut to the evaluations left, even in the
middle of a WPA or AFSA iteration. The optimiser stays usable afterwards.

Randomness comes only from the optimiser's own :class:`numpy.random.Generator`
(``np.random.default_rng(seed)``, or a Generator passed as ``seed``); the same seed gives
the same run bit for bit.

``best_x``/``best_cost`` are the best point evaluated so far (every evaluated point is a
candidate). ``history`` holds ``best_cost`` after each iteration; it is non-increasing
while the cost stays the same (after :meth:`Optimizer.reevaluate` the best cost may rise).
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Generator, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from . import box_kernels

__all__ = [
    "DEFAULT_MAX_ITERS",
    "CostFunction",
    "OptimizeResult",
    "Optimizer",
    "as_bounds",
    "check_budget",
    "evaluate",
]

#: Iterations run when neither ``max_evals`` nor ``max_iters`` is given (and the planned
#: iteration count used by GWO's and PSO's schedules in that case).
DEFAULT_MAX_ITERS = 100

CostFunction = Callable[[np.ndarray], Any]
# One iteration: yields (k, D) batches, receives their (k,) costs.
Batches = Generator[np.ndarray, np.ndarray, None]


@dataclass(frozen=True)
class OptimizeResult:
    """The outcome of :func:`baselines.minimize`.

    :param x: best point found, shape ``(D,)``.
    :param fun: its cost.
    :param n_evals: number of points evaluated (equals ``max_evals`` when that budget
        ended the run).
    :param n_iters: number of iterations run (a truncated last iteration counts).
    :param history: best cost after each iteration, shape ``(n_iters,)``, non-increasing.
    :param algorithm: the registry name of the optimiser.
    :param message: why the run stopped (``"max_evals"``, ``"max_iters"`` or
        ``"callback"``).
    """

    x: np.ndarray
    fun: float
    n_evals: int
    n_iters: int
    history: np.ndarray
    algorithm: str
    message: str


# --------------------------------------------------------------------------- validation


def _as_int(name: str, value: Any) -> int:
    if isinstance(value, bool):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    try:
        return operator.index(value)
    except TypeError:
        raise ValueError(f"{name} must be an integer, got {value!r}") from None


def check_budget(name: str, value: Any) -> int | None:
    """``None`` or an integer >= 1 (``max_evals``, ``max_iters``, a step budget)."""
    if value is None:
        return None
    n = _as_int(name, value)
    if n < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return n


def check_pop_size(pop_size: Any, minimum: int, algorithm: str) -> int:
    n = _as_int("pop_size", pop_size)
    if n < minimum:
        raise ValueError(f"pop_size must be >= {minimum} for {algorithm}, got {pop_size!r}")
    return n


def as_bounds(lower: Any, upper: Any) -> tuple[np.ndarray, np.ndarray]:
    """Validated float64 bounds of shape ``(D,)``; a scalar broadcasts to the other's shape."""
    arrays = []
    for name, value in (("lower", lower), ("upper", upper)):
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be an array of numbers, got {value!r}") from None
        if arr.ndim > 1:
            raise ValueError(f"{name} must be 1-D (one entry per dimension), got shape "
                             f"{arr.shape}")
        arrays.append(arr)
    lo, hi = arrays
    if lo.ndim == 0 and hi.ndim == 0:
        lo, hi = lo.reshape(1), hi.reshape(1)
    elif lo.ndim == 0:
        lo = np.full(hi.shape, float(lo))
    elif hi.ndim == 0:
        hi = np.full(lo.shape, float(hi))
    if lo.shape != hi.shape:
        raise ValueError(f"lower and upper must have the same shape, got {lo.shape} and "
                         f"{hi.shape}")
    if lo.size == 0:
        raise ValueError("lower and upper must have at least one dimension, got shape (0,)")
    for name, arr in (("lower", lo), ("upper", hi)):
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise ValueError(f"{name} must be finite, got {name}[{bad[0]}] = "
                             f"{float(arr[bad[0]])!r}")
    bad = np.flatnonzero(lo >= hi)
    if bad.size:
        i = bad[0]
        raise ValueError(f"lower must be < upper in every dimension, got lower[{i}] = "
                         f"{float(lo[i])!r} >= upper[{i}] = {float(hi[i])!r}")
    lo = lo.copy()
    hi = hi.copy()
    lo.setflags(write=False)
    hi.setflags(write=False)
    return lo, hi


def _seeded_rng(seed: Any) -> np.random.Generator:
    """``numpy.random.default_rng(seed)``, its refusals raised as errors naming ``seed``."""
    if isinstance(seed, bool):
        raise ValueError(f"seed must be None, an integer >= 0 or a numpy Generator, got {seed!r}")
    try:
        return np.random.default_rng(seed)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"seed must be None, an integer >= 0 or a numpy Generator, got"
                         f" {seed!r} ({exc})") from None


def check_costs(costs: Any, x: np.ndarray, *, source: str, exact: bool) -> np.ndarray:
    """Costs as a float64 ``(k,)`` array for the batch ``x``: ``k == len(x)`` if ``exact``,
    else ``k <= len(x)`` (a truncated batch). NaN rows raise, naming the first."""
    n = x.shape[0]
    if type(costs) is np.ndarray and costs.dtype == np.float64:
        y = costs  # the usual case: no conversion to check
    elif np.iscomplexobj(costs):
        raise ValueError(f"{source} must be real, got dtype {np.asarray(costs).dtype}")
    else:
        try:
            y = np.asarray(costs, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{source} must be an array of numbers, got {costs!r}") from None
    ok = y.ndim == 1 and (y.shape[0] == n if exact else y.shape[0] <= n)
    if not ok:
        want = f"({n},)" if exact else f"(k,) with k <= {n}"
        raise ValueError(f"{source} must have shape {want} for a batch of shape {x.shape}, "
                         f"got shape {y.shape}")
    if box_kernels.first_nan(y) >= 0:
        bad = np.flatnonzero(np.isnan(y))
        i = bad[0]
        raise ValueError(f"{source} is NaN at row {i} (x = {x[i].tolist()}); "
                         f"{bad.size} NaN row(s) in all")
    return np.array(y, dtype=np.float64)  # own copy


def evaluate(fun: CostFunction, x: np.ndarray) -> np.ndarray:
    """``fun(x)`` checked: shape ``(len(x),)``, real, no NaN."""
    return check_costs(fun(x), x, source="fun's output", exact=True)


# --------------------------------------------------------------------------- base class


class Optimizer:
    """Base class: population state, evaluation count, best-so-far, the ask/tell loop.

    :param lower: the box's lower corner, shape ``(D,)`` (a scalar broadcasts), finite.
    :param upper: its upper corner, likewise, ``lower < upper`` everywhere.
    :param pop_size: population size (at least the algorithm's ``min_pop_size``).
    :param seed: ``None``, an int (or anything :func:`numpy.random.default_rng` takes), or
        a :class:`numpy.random.Generator`, used as is.
    :param max_iters: the planned run length in iterations. The optimiser never stops by
        itself; this and ``max_evals`` only set schedules that need the planned number of
        iterations (GWO's ``a``, PSO's inertia weight): ``max_iters``, or
        ``max_evals // pop_size``, the smaller if both are given, else
        :data:`DEFAULT_MAX_ITERS`.
    :param max_evals: the planned run length in evaluations (see ``max_iters``).
    :param params: the algorithm's parameters (see the subclass's ``defaults``); an
        unknown name raises :class:`ValueError`.

    Subclasses set ``name``, ``min_pop_size`` and ``defaults``, and implement
    :meth:`_iterate` (a generator: ``costs = yield batch``) and, where they keep state
    beyond the population, :meth:`_on_initialized`, :meth:`_rescore_points` and
    :meth:`_apply_rescore`. State must be committed only after the costs of a batch come
    back, so that the optimiser is consistent at every ``yield``.
    """

    name: ClassVar[str] = "optimizer"
    min_pop_size: ClassVar[int] = 1
    defaults: ClassVar[Mapping[str, Any]] = {}

    def __init__(
        self,
        lower: Any,
        upper: Any,
        pop_size: int = 100,
        *,
        seed: Any = None,
        max_iters: int | None = None,
        max_evals: int | None = None,
        **params: Any,
    ) -> None:
        self.lower, self.upper = as_bounds(lower, upper)
        self.dim = int(self.lower.shape[0])
        self.pop_size = check_pop_size(pop_size, self.min_pop_size, self.name)
        max_iters = check_budget("max_iters", max_iters)
        max_evals = check_budget("max_evals", max_evals)
        planned = [m for m in (max_iters,) if m is not None]
        if max_evals is not None:
            planned.append(max(1, max_evals // self.pop_size))
        self.planned_iters = min(planned) if planned else DEFAULT_MAX_ITERS
        unknown = [k for k in params if k not in self.defaults]
        if unknown:
            valid = ", ".join(self.defaults) if self.defaults else "none"
            raise ValueError(f"unknown parameter {unknown[0]!r} (= {params[unknown[0]]!r}) "
                             f"for algorithm {self.name!r}; valid parameters: {valid}")
        self.params: dict[str, Any] = {**self.defaults, **params}
        self.rng = seed if isinstance(seed, np.random.Generator) else _seeded_rng(seed)
        self.X = np.empty((0, self.dim))  # population, set by the first iteration
        self.f = np.empty(0)  # its costs
        self._n_evals = 0
        self._n_iters = 0
        self._history: list[float] = []
        self._best_x: np.ndarray | None = None
        self._best_cost = math.inf
        self._gen: Batches | None = None
        self._next: np.ndarray | None = None
        self._asked: np.ndarray | None = None
        self._setup()

    # ----------------------------------------------------------------- public state

    @property
    def n_evals(self) -> int:
        """Points evaluated so far (including re-evaluations)."""
        return self._n_evals

    @property
    def n_iters(self) -> int:
        """Iterations completed (a truncated iteration counts)."""
        return self._n_iters

    @property
    def history(self) -> np.ndarray:
        """Best cost after each iteration, shape ``(n_iters,)`` (a copy)."""
        return np.array(self._history, dtype=np.float64)

    @property
    def best_x(self) -> np.ndarray | None:
        """Best point evaluated so far (a copy), ``None`` before any evaluation."""
        return None if self._best_x is None else self._best_x.copy()

    @property
    def best_cost(self) -> float:
        """Cost of :attr:`best_x` (``inf`` before any evaluation)."""
        return self._best_cost

    @property
    def population(self) -> np.ndarray:
        """The current population, shape ``(pop_size, D)`` (a copy; empty before the first
        iteration)."""
        return self.X.copy()

    @property
    def population_costs(self) -> np.ndarray:
        """Costs of :attr:`population` (``inf`` for rows a truncated batch left out)."""
        return self.f.copy()

    @property
    def in_iteration(self) -> bool:
        """True between the first ``ask()`` of an iteration and the ``tell()`` ending it."""
        return self._gen is not None

    # ----------------------------------------------------------------- ask / tell

    def ask(self) -> np.ndarray:
        """The next batch of candidates to evaluate, shape ``(k, D)``, inside the box."""
        if self._asked is not None:
            raise RuntimeError("ask() called twice without tell() in between")
        if self._gen is None:
            self._gen = self._initialize() if self._n_iters == 0 else self._iterate()
            try:
                self._next = next(self._gen)
            except StopIteration:  # pragma: no cover - every iteration yields a batch
                self._gen = None
                raise RuntimeError(f"{self.name}: an iteration evaluated nothing") from None
        x = self._next
        assert x is not None and x.ndim == 2 and x.shape[1] == self.dim and x.shape[0] > 0
        self._clip(x)  # safety net; algorithms clip already
        self._asked = x
        return x.copy()

    def tell(self, costs: Any) -> bool:
        """Give back the costs of the last :meth:`ask` batch; ``True`` if the iteration ended.

        ``costs`` has shape ``(k,)`` with ``k <= len(batch)``; ``k < len(batch)`` truncates
        (see the module docstring).
        """
        x = self._asked
        if x is None:
            raise RuntimeError("tell() called without a pending ask()")
        return self._tell_checked(check_costs(costs, x, source="costs", exact=False))

    def _tell_checked(self, y: np.ndarray) -> bool:
        """:meth:`tell` of costs already checked against the pending batch (an own float64
        ``(k,)`` copy, ``k <= len(batch)``, no NaN)."""
        x = self._asked
        assert x is not None
        k = y.shape[0]
        self._n_evals += k
        if k:
            i = int(np.argmin(y))
            if self._best_x is None or y[i] < self._best_cost:
                self._best_x = x[i].copy()
                self._best_cost = float(y[i])
        truncated = k < x.shape[0]
        if truncated:
            full = np.full(x.shape[0], np.inf)
            full[:k] = y
            y = full
        self._asked = None
        assert self._gen is not None
        try:
            nxt = self._gen.send(y)
        except StopIteration:
            self._end_iteration()
            return True
        if truncated:
            self._gen.close()
            self._end_iteration()
            return True
        self._next = nxt
        return False

    def step(self, fun: CostFunction, budget: int | None = None) -> float:
        """Run (the rest of) one iteration on ``fun``; returns :attr:`best_cost`.

        ``budget``: at most this many evaluations in this call (the last batch is
        truncated to it, which ends the iteration).
        """
        budget = check_budget("budget", budget)
        if self._asked is not None:
            raise RuntimeError("step() called with an ask() pending; tell() first")
        used = 0
        while True:
            x = self.ask()
            k = x.shape[0] if budget is None else min(x.shape[0], budget - used)
            y = evaluate(fun, x[:k]) if k > 0 else np.empty(0)
            used += k
            if self._tell_checked(y):  # evaluate() checked y against x[:k]
                return self._best_cost

    @property
    def reevaluate_size(self) -> int:
        """Evaluations the next :meth:`reevaluate` would spend (0 before the first
        iteration), so a driver with a budget can tell whether it still fits."""
        if self._n_iters == 0 or self._best_x is None:
            return 0
        return sum(p.shape[0] for p in self._rescore_points()) + 1

    def reevaluate(self, fun: CostFunction) -> int:
        """Re-score the optimiser's memory and best-so-far point under ``fun``.

        One batch: the population (plus personal bests / leaders where the algorithm keeps
        them) and :attr:`best_x`. Their stored costs are replaced, :attr:`best_x` becomes
        the best of the re-scored points (its cost may rise). The evaluations count in
        :attr:`n_evals`; ``history`` is not touched. Returns the number of evaluations
        (0 before the first iteration). Not allowed in the middle of an iteration.
        ``reevaluate(fun)`` is ``apply_rescore(fun(rescore_batch()))``, with ``fun``'s
        output checked.
        """
        pts = self.rescore_batch()
        if pts.shape[0] == 0:
            return 0
        self.apply_rescore(evaluate(fun, pts))
        return int(pts.shape[0])

    def rescore_batch(self) -> np.ndarray:
        """The points :meth:`reevaluate` re-scores, ``(reevaluate_size, D)`` (a copy), for a
        driver that evaluates several optimisers' batches together; give their costs to
        :meth:`apply_rescore`. Empty before the first iteration."""
        if self._gen is not None:
            raise RuntimeError("re-scoring (reevaluate, rescore_batch, apply_rescore) in the "
                               "middle of an iteration; finish it first")
        if self._n_iters == 0 or self._best_x is None:
            return np.empty((0, self.dim))
        return np.concatenate([*self._rescore_points(), self._best_x[None, :]], axis=0)

    def apply_rescore(self, costs: Any) -> None:
        """Store the costs of :meth:`rescore_batch`'s points (same order, all of them)."""
        pts = self.rescore_batch()
        y = check_costs(costs, pts, source="costs", exact=True)
        if pts.shape[0] == 0:
            return
        sizes = [p.shape[0] for p in self._rescore_points()]
        self._n_evals += pts.shape[0]
        pieces = np.split(y[:-1], np.cumsum(sizes)[:-1])
        self._apply_rescore(pieces)
        i = int(np.argmin(y))
        self._best_x = pts[i].copy()
        self._best_cost = float(y[i])

    # ----------------------------------------------------------------- helpers / hooks

    def _end_iteration(self) -> None:
        self._gen = None
        self._next = None
        self._n_iters += 1
        self._history.append(self._best_cost)

    def _uniform(self, n: int) -> np.ndarray:
        """``n`` points uniform in the box."""
        x = self.lower + self.rng.random((n, self.dim)) * (self.upper - self.lower)
        return self._clip(x)

    def _clip(self, x: np.ndarray) -> np.ndarray:
        """``x`` clipped to the box, in place (NaN stays NaN, as with :func:`numpy.clip`)."""
        if x.ndim == 2 and x.dtype == np.float64:
            box_kernels.clip_rows(x, self.lower, self.upper)
            return x
        np.maximum(x, self.lower, out=x)
        return np.minimum(x, self.upper, out=x)

    def _setup(self) -> None:
        """Validate :attr:`params` and precompute constants (subclass hook)."""

    def _initialize(self) -> Batches:
        """The first iteration: evaluate a uniform random population."""
        x = self._uniform(self.pop_size)
        f = yield x
        self.X, self.f = x, f
        self._on_initialized()

    def _on_initialized(self) -> None:
        """Set up algorithm state after the initial population is scored (hook)."""

    def _iterate(self) -> Batches:  # pragma: no cover - abstract
        raise NotImplementedError
        yield self.X

    def _rescore_points(self) -> list[np.ndarray]:
        """Arrays of points that :meth:`reevaluate` re-scores (default: the population)."""
        return [self.X]

    def _apply_rescore(self, costs: list[np.ndarray]) -> None:
        """Store the new costs of :meth:`_rescore_points`'s arrays (same order)."""
        (self.f,) = costs

    # parameter checks for subclasses

    def _param_number(self, name: str, *, low: float | None = None, high: float | None = None,
                      low_open: bool = False, high_open: bool = False) -> float:
        """``params[name]`` as a finite float within the given limits, else ValueError."""
        value = self.params[name]
        numeric = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
            value, (bool, np.bool_))
        v = float(value) if numeric else math.nan
        ok = math.isfinite(v)
        conds = []
        if low is not None:
            conds.append(f"{'>' if low_open else '>='} {low}")
            ok = ok and (v > low if low_open else v >= low)
        if high is not None:
            conds.append(f"{'<' if high_open else '<='} {high}")
            ok = ok and (v < high if high_open else v <= high)
        if not ok:
            limits = (" " + " and ".join(conds)) if conds else ""
            raise ValueError(f"{name} must be a finite number{limits}, got {value!r}")
        return v

    def _param_int(self, name: str, *, low: int) -> int:
        value = self.params[name]
        n = _as_int(name, value)
        if n < low:
            raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
        return n

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(dim={self.dim}, pop_size={self.pop_size}, "
                f"n_iters={self._n_iters}, n_evals={self._n_evals}, "
                f"best_cost={self._best_cost!r})")
