"""The generic black-box optimisers of ``baselines``: convergence, budgets, bounds,
determinism, stepping, re-evaluation and input validation.

Budgets are small so the file runs in seconds. The convergence thresholds are ones each
algorithm reaches with margin (checked over 10 seeds when they were chosen; the tests use
one fixed seed, so they are deterministic).
"""

from __future__ import annotations

import re
from collections.abc import Callable

import numpy as np
import pytest

import baselines
from baselines import AFSA, GA, GWO, OPTIMIZERS, PSO, WPA, OptimizeResult, minimize

ALGS = ["gwo", "wpa", "pso", "afsa", "ga"]
D = 10
SHIFT = 1.234
LO = np.full(D, -5.0)
HI = np.full(D, 5.0)


def sphere(x: np.ndarray) -> np.ndarray:
    return ((x - SHIFT) ** 2).sum(axis=1)


def rastrigin(x: np.ndarray) -> np.ndarray:
    z = x - SHIFT
    return 10.0 * z.shape[1] + (z * z - 10.0 * np.cos(2.0 * np.pi * z)).sum(axis=1)


class Recorder:
    """Wraps a cost: records every batch it is called with and counts evaluations."""

    def __init__(self, fun: Callable[[np.ndarray], np.ndarray]) -> None:
        self.fun = fun
        self.batches: list[np.ndarray] = []
        self.outputs: list[np.ndarray] = []

    def __call__(self, x: np.ndarray) -> np.ndarray:
        assert isinstance(x, np.ndarray) and x.ndim == 2, x
        self.batches.append(x.copy())
        y = self.fun(x)
        self.outputs.append(np.array(y, dtype=np.float64))
        return y

    @property
    def n_evals(self) -> int:
        return sum(b.shape[0] for b in self.batches)

    @property
    def points(self) -> np.ndarray:
        return np.concatenate(self.batches, axis=0)

    @property
    def values(self) -> np.ndarray:
        return np.concatenate(self.outputs)


def same(a: np.ndarray, b: np.ndarray) -> bool:
    """Bit-for-bit equality of two float arrays."""
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


# ------------------------------------------------------------------------- convergence

# algorithm -> (sphere budget, sphere threshold, Rastrigin budget, extra params)
CONVERGENCE = {
    "gwo": (20_000, 1e-3, 5_000, {}),
    "pso": (20_000, 1e-5, 5_000, {}),
    "ga": (20_000, 1e-2, 5_000, {}),
    # Table 1 preset: ~1100 evaluations per iteration, so a larger budget
    "wpa": (100_000, 5e-2, 20_000, {}),
    # fixed visual/step (the original) stalls at about their scale: shrink them
    "afsa": (100_000, 1e-2, 50_000, {"shrink": 0.98}),
}


@pytest.mark.parametrize("alg", ALGS)
def test_sphere_reaches_optimum(alg: str) -> None:
    budget, threshold, _, params = CONVERGENCE[alg]
    rec = Recorder(sphere)
    res = minimize(rec, LO, HI, algorithm=alg, max_evals=budget, seed=0, **params)
    assert isinstance(res, OptimizeResult)
    assert res.fun < threshold, (alg, res.fun)
    assert np.max(np.abs(res.x - SHIFT)) < 10 * np.sqrt(threshold)
    assert res.fun == pytest.approx(float(sphere(res.x[None])[0]), rel=1e-12)
    assert res.n_evals == budget == rec.n_evals
    # whole batches, never candidate by candidate
    assert rec.batches[0].shape == (100, D)
    assert len(rec.batches) * 5 <= rec.n_evals


@pytest.mark.parametrize("alg", ALGS)
def test_rastrigin_progress(alg: str) -> None:
    _, _, budget, params = CONVERGENCE[alg]
    res = minimize(rastrigin, LO, HI, algorithm=alg, max_evals=budget, seed=0, **params)
    initial_best = res.history[0]  # iteration 1 evaluates the initial population only
    assert res.fun < 0.5 * initial_best, (alg, res.fun, initial_best)


def test_pso_constriction_variant() -> None:
    res = minimize(sphere, LO, HI, algorithm="pso", variant="constriction", max_evals=20_000,
                   seed=0)
    assert res.fun < 1e-8
    opt = PSO(LO, HI, seed=0, variant="constriction")
    assert opt.c1 == opt.c2 == 2.05 and opt.chi == 0.7298
    assert PSO(LO, HI).c1 == 2.0


# ------------------------------------------------------------------------- bounds, budgets

# an asymmetric box whose cost minimum lies outside it in half the dimensions, so the
# algorithms press against the bounds
BOX_LO = np.array([-1.0, 0.0, 2.0, -10.0, 0.5, -3.0])
BOX_HI = np.array([1.0, 0.1, 7.0, -9.0, 0.75, 3.0])
TARGET = np.array([3.0, -1.0, 4.0, -20.0, 0.6, 10.0])


def outside_cost(x: np.ndarray) -> np.ndarray:
    return np.abs(x - TARGET).sum(axis=1)


@pytest.mark.parametrize("alg", ALGS)
@pytest.mark.parametrize("budget", [1, 57, 1234, 3001])
def test_bounds_and_exact_eval_count(alg: str, budget: int) -> None:
    rec = Recorder(outside_cost)
    res = minimize(rec, BOX_LO, BOX_HI, algorithm=alg, pop_size=20, max_evals=budget, seed=1)
    pts = rec.points
    assert pts.shape == (budget, BOX_LO.size)
    assert np.all(pts >= BOX_LO) and np.all(pts <= BOX_HI)
    assert np.all(res.x >= BOX_LO) and np.all(res.x <= BOX_HI)
    assert res.n_evals == rec.n_evals == budget
    assert res.message == "max_evals"
    assert res.history.shape == (res.n_iters,)
    # x is the best evaluated point
    costs = rec.values
    assert res.fun == costs.min()
    assert same(res.x, pts[int(np.argmin(costs))])


@pytest.mark.parametrize("alg", ALGS)
def test_max_iters(alg: str) -> None:
    rec = Recorder(sphere)
    res = minimize(rec, LO, HI, algorithm=alg, pop_size=30, max_iters=7, seed=2)
    assert res.n_iters == 7 and res.history.shape == (7,)
    assert res.message == "max_iters"
    assert res.n_evals == rec.n_evals
    per_iter = {"gwo": 30, "pso": 30, "ga": 30}  # GA: pop_size offspring ("plus")
    if alg in per_iter:
        assert res.n_evals == 30 + 6 * per_iter[alg]
    else:  # several batches per iteration
        assert res.n_evals > 7 * 30


def test_default_budget_is_documented_max_iters() -> None:
    res = minimize(sphere, LO, HI, algorithm="gwo", pop_size=10, seed=0)
    assert res.n_iters == baselines.DEFAULT_MAX_ITERS == 100
    assert res.n_evals == 100 * 10


@pytest.mark.parametrize("alg", ALGS)
def test_both_budgets_first_reached_stops(alg: str) -> None:
    res = minimize(sphere, LO, HI, algorithm=alg, pop_size=10, max_iters=3, max_evals=10**6,
                   seed=0)
    assert res.n_iters == 3 and res.message == "max_iters"
    res = minimize(sphere, LO, HI, algorithm=alg, pop_size=10, max_iters=10**6, max_evals=95,
                   seed=0)
    assert res.n_evals == 95 and res.message == "max_evals"


# ------------------------------------------------------------------------- determinism


@pytest.mark.parametrize("alg", ALGS)
def test_determinism_per_seed(alg: str) -> None:
    runs = []
    for seed in (11, 11, 12):
        rec = Recorder(rastrigin)
        res = minimize(rec, LO, HI, algorithm=alg, pop_size=25, max_evals=2500, seed=seed)
        runs.append((res, rec.points))
    (a, pa), (b, pb), (c, pc) = runs
    assert same(a.x, b.x) and a.fun == b.fun and same(a.history, b.history)
    assert a.n_iters == b.n_iters and same(pa, pb)
    assert not same(a.x, c.x) and not same(pa, pc)


@pytest.mark.parametrize("alg", ALGS)
def test_generator_seed_equals_int_seed(alg: str) -> None:
    a = minimize(sphere, LO, HI, algorithm=alg, pop_size=12, max_iters=5, seed=7)
    b = minimize(sphere, LO, HI, algorithm=alg, pop_size=12, max_iters=5,
                 seed=np.random.default_rng(7))
    assert same(a.x, b.x) and same(a.history, b.history)


def test_ga_survival_modes() -> None:
    """``plus``: parents and offspring compete, so the population's sorted costs never get
    worse; ``generational``: pop_size - n_elite offspring
    and the elites kept."""
    from baselines.optimizers.ga import GA

    ga = GA(LO, HI, pop_size=20, max_iters=30, seed=4)
    ga.step(sphere)
    for _ in range(29):
        before = np.sort(ga.f)
        ga.step(sphere)
        assert np.all(np.sort(ga.f) <= before)
    rec = Recorder(sphere)
    res = minimize(rec, LO, HI, algorithm="ga", pop_size=30, max_iters=7, seed=2,
                   survival="generational", n_elite=3)
    assert res.n_evals == 30 + 6 * 27


def test_ga_children_do_not_copy_their_parents() -> None:
    from baselines.optimizers.ga import GA

    ga = GA(LO, HI, pop_size=40, max_iters=5, seed=1, p_c=0.0, p_m=0.0)  # copies only
    ga.step(sphere)
    gen = ga._iterate()
    children = next(gen)
    parents = {tuple(r) for r in ga.X}
    assert not any(tuple(r) in parents for r in children)


def test_no_global_random_state() -> None:
    # the legacy global generator is neither read nor advanced
    np.random.seed(0)  # noqa: NPY002
    a = minimize(sphere, LO, HI, algorithm="ga", pop_size=12, max_iters=5, seed=3)
    np.random.seed(1)  # noqa: NPY002
    state = np.random.get_state()[1].copy()  # noqa: NPY002
    b = minimize(sphere, LO, HI, algorithm="ga", pop_size=12, max_iters=5, seed=3)
    assert same(a.x, b.x)
    assert same(np.random.get_state()[1], state)  # noqa: NPY002


# ------------------------------------------------------------------------- history


@pytest.mark.parametrize("alg", ALGS)
def test_history_non_increasing(alg: str) -> None:
    res = minimize(rastrigin, LO, HI, algorithm=alg, pop_size=20, max_evals=3000, seed=5)
    h = res.history
    assert h.dtype == np.float64 and h.shape == (res.n_iters,) and res.n_iters >= 2
    assert np.all(np.diff(h) <= 0)
    assert h[-1] == res.fun
    assert h[-1] < h[0]


# ------------------------------------------------------------------------- stepping


@pytest.mark.parametrize("alg", ALGS)
def test_ask_tell_reproduces_minimize(alg: str) -> None:
    n_iters = 8
    res = minimize(sphere, LO, HI, algorithm=alg, pop_size=15, max_iters=n_iters, seed=4)
    opt = OPTIMIZERS[alg](LO, HI, 15, seed=4, max_iters=n_iters)
    for it in range(n_iters):
        done = False
        while not done:
            done = opt.tell(sphere(opt.ask()))
        assert opt.n_iters == it + 1 and not opt.in_iteration
    assert same(opt.best_x, res.x) and opt.best_cost == res.fun
    assert same(opt.history, res.history) and opt.n_evals == res.n_evals
    # and step() does the same
    opt2 = OPTIMIZERS[alg](LO, HI, 15, seed=4, max_iters=n_iters)
    for _ in range(n_iters):
        opt2.step(sphere)
    assert same(opt2.best_x, res.x) and same(opt2.history, res.history)


@pytest.mark.parametrize("alg", ALGS)
def test_step_budget_truncates_like_minimize(alg: str) -> None:
    budget = 777
    res = minimize(sphere, LO, HI, algorithm=alg, pop_size=40, max_evals=budget, seed=9)
    opt = OPTIMIZERS[alg](LO, HI, 40, seed=9, max_evals=budget)
    while opt.n_evals < budget:
        opt.step(sphere, budget=budget - opt.n_evals)
    assert opt.n_evals == budget
    assert same(opt.best_x, res.x) and same(opt.history, res.history)


def test_gwo_a_schedule_uses_planned_iterations() -> None:
    # same seed, different planned length: moves differ only through `a`, which is 2 for
    # the first move whatever the plan, and 2 - 2/T for the second
    def moves(**kw: int) -> tuple[np.ndarray, np.ndarray]:
        opt = GWO(LO, HI, 10, seed=0, **kw)
        opt.step(sphere)
        first = opt.ask()
        opt.tell(sphere(first))
        return first, opt.ask()

    (a1, a2), (b1, b2), (c1, c2) = moves(max_iters=50), moves(max_evals=500), moves(max_iters=5)
    assert same(a1, b1) and same(a2, b2)
    assert same(a1, c1) and not same(a2, c2)


def test_ask_tell_protocol_errors() -> None:
    opt = GWO(LO, HI, 5, seed=0)
    with pytest.raises(RuntimeError, match="tell"):
        opt.tell(np.zeros(5))
    x = opt.ask()
    with pytest.raises(RuntimeError, match="ask"):
        opt.ask()
    with pytest.raises(ValueError, match="costs"):
        opt.tell(np.zeros(6))
    with pytest.raises(ValueError, match="row 2"):
        opt.tell(np.array([1.0, 2.0, np.nan, 4.0, 5.0]))
    assert opt.tell(sphere(x)) is True


@pytest.mark.parametrize("alg", ALGS)
def test_step_accepts_a_new_fun_each_call(alg: str) -> None:
    opt = OPTIMIZERS[alg](LO, HI, 20, seed=0)
    for k in range(5):
        target = SHIFT + 0.1 * k

        def cost(x: np.ndarray, t: float = target) -> np.ndarray:
            return ((x - t) ** 2).sum(axis=1)

        opt.step(cost)
    assert opt.n_iters == 5


@pytest.mark.parametrize("alg", ALGS)
def test_reevaluate_rescores_under_new_cost(alg: str) -> None:
    opt = OPTIMIZERS[alg](LO, HI, 20, seed=0)
    assert opt.reevaluate(sphere) == 0  # nothing to re-score yet
    for _ in range(4):
        opt.step(sphere)
    old_best = opt.best_x

    def moved(x: np.ndarray) -> np.ndarray:  # the cost changes between generations
        return ((x + 2.0) ** 2).sum(axis=1)

    rec = Recorder(moved)
    before = opt.n_evals
    n = opt.reevaluate(rec)
    assert n == rec.n_evals == opt.n_evals - before and len(rec.batches) == 1
    assert n >= opt.pop_size + 1
    # the old best was re-scored, and the best is now the best re-scored point
    assert any(same(p, old_best) for p in rec.points)
    assert opt.best_cost == rec.values.min()
    assert same(opt.best_x, rec.points[int(np.argmin(rec.values))])
    # the population comes first in the batch
    assert same(opt.population, rec.points[: opt.pop_size])
    assert same(opt.population_costs, rec.values[: opt.pop_size])
    assert opt.history.shape == (4,)
    with pytest.raises(ValueError, match="row 0"):
        opt.reevaluate(lambda x: np.full(x.shape[0], np.nan))
    for _ in range(3):
        opt.step(moved)
    assert np.all(np.diff(opt.history[4:]) <= 0)
    assert opt.history[-1] <= rec.values.min()


@pytest.mark.parametrize("alg", ALGS)
def test_rescore_batch_and_apply_rescore_are_reevaluate_in_two_halves(alg: str) -> None:
    a = OPTIMIZERS[alg](LO, HI, 20, seed=3)
    b = OPTIMIZERS[alg](LO, HI, 20, seed=3)
    assert b.rescore_batch().shape == (0, a.dim)  # nothing to re-score yet
    for _ in range(3):
        a.step(sphere)
        b.step(sphere)

    def moved(x: np.ndarray) -> np.ndarray:
        return ((x - 1.5) ** 2).sum(axis=1)

    a.reevaluate(moved)
    pts = b.rescore_batch()
    assert pts.shape == (b.reevaluate_size, b.dim)
    b.apply_rescore(moved(pts))
    for _ in range(3):
        a.step(moved)
        b.step(moved)
    assert a.n_evals == b.n_evals
    np.testing.assert_array_equal(a.population, b.population)
    np.testing.assert_array_equal(a.history, b.history)
    with pytest.raises(ValueError, match="costs must have shape"):
        b.apply_rescore(np.zeros(3))


def test_reevaluate_keeps_memories_consistent() -> None:
    pso = PSO(LO, HI, 10, seed=0)
    gwo = GWO(LO, HI, 10, seed=0)
    for opt in (pso, gwo):
        for _ in range(3):
            opt.step(sphere)
        opt.reevaluate(rastrigin)
    assert np.allclose(pso.pbest_f, rastrigin(pso.pbest_x), rtol=1e-12, atol=0)
    assert np.all(pso.pbest_f <= pso.population_costs)
    assert np.allclose(gwo.leaders_f, rastrigin(gwo.leaders_x), rtol=1e-12, atol=0)
    assert np.all(np.diff(gwo.leaders_f) >= 0)


def test_reevaluate_mid_iteration_refused() -> None:
    opt = WPA(LO, HI, 10, seed=0)
    opt.step(sphere)
    opt.tell(sphere(opt.ask()))  # first batch of a multi-batch iteration
    assert opt.in_iteration
    with pytest.raises(RuntimeError, match="middle"):
        opt.reevaluate(sphere)
    with pytest.raises(RuntimeError, match="middle"):
        opt.rescore_batch()
    with pytest.raises(RuntimeError, match="middle"):
        opt.apply_rescore(np.zeros(11))


def test_callback_stops() -> None:
    seen: list[int] = []

    def cb(opt: baselines.Optimizer) -> bool:
        seen.append(opt.n_iters)
        return opt.n_iters == 3

    res = minimize(sphere, LO, HI, algorithm="pso", pop_size=10, max_iters=50, callback=cb,
                   seed=0)
    assert seen == [1, 2, 3] and res.n_iters == 3 and res.message == "callback"


# ------------------------------------------------------------------------- registry, params


def test_registry() -> None:
    assert OPTIMIZERS == {"gwo": GWO, "wpa": WPA, "pso": PSO, "afsa": AFSA, "ga": GA}
    for name, cls in OPTIMIZERS.items():
        assert cls.name == name
        doc = cls.__doc__ or ""
        assert "Reference" in doc and "Parameters" in doc


def test_wpa_scouting_interpretation() -> None:
    opt = WPA(LO, HI, 100, seed=0)
    assert opt.offsets.size == 10  # distinct non-zero sin(2 pi p / 20)
    counts = {opt._scout_count() for _ in range(300)}
    assert min(counts) >= 33 and max(counts) <= 50  # alpha = 0.5: a third to half scouts
    wu = WPA(LO, HI, 100, seed=0, alpha=4)
    counts = {wu._scout_count() for _ in range(300)}
    assert min(counts) >= 20 and max(counts) <= 25  # Wu & Zhang's n/(alpha+1)..n/alpha
    assert np.allclose(opt.step_a, 0.5) and np.allclose(opt.step_b, 1.0)
    assert np.allclose(opt.step_c, 0.25) and opt.d_near == pytest.approx(1.0)


def _nan_from_row(k: int) -> Callable[[np.ndarray], np.ndarray]:
    def fun(x: np.ndarray) -> np.ndarray:
        y = sphere(x)
        y[k:] = np.nan
        return y

    return fun


INVALID = [
    (dict(pop_size=0), r"pop_size.*0"),
    (dict(pop_size=-4), r"pop_size.*-4"),
    (dict(pop_size=2), r"pop_size must be >= 3 for gwo, got 2"),
    (dict(pop_size=2.5), r"pop_size.*2\.5"),
    (dict(lower=[0.0, 1.0, 0.0], upper=[1.0, 1.0, 1.0]), r"lower\[1\] = 1\.0 >= upper\[1\]"),
    (dict(lower=[0.0, 2.0], upper=[1.0, 1.0]), r"lower\[1\] = 2\.0 >= upper\[1\] = 1\.0"),
    (dict(lower=[0.0, 0.0, 0.0], upper=[1.0, 1.0]), r"same shape.*\(3,\).*\(2,\)"),
    (dict(lower=[[0.0, 0.0]], upper=[[1.0, 1.0]]), r"lower must be 1-D"),
    (dict(lower=[0.0, np.nan], upper=[1.0, 1.0]), r"lower.*finite.*lower\[1\] = nan"),
    (dict(lower=[0.0, 0.0], upper=[1.0, np.inf]), r"upper.*finite.*upper\[1\] = inf"),
    (dict(max_evals=0), r"max_evals.*0"),
    (dict(max_iters=0), r"max_iters.*0"),
    (dict(max_evals=-10), r"max_evals.*-10"),
    (dict(max_iters=2.5), r"max_iters.*2\.5"),
    (dict(algorithm="cmaes"), r"unknown algorithm 'cmaes'.*gwo, wpa, pso, afsa, ga"),
    (dict(algorithm="pso", inertia=0.5), r"unknown parameter 'inertia'.*pso.*w_max"),
    (dict(algorithm="gwo", a=2.0), r"unknown parameter 'a'.*gwo"),
    (dict(algorithm="pso", variant="ring"), r"variant.*'ring'"),
    (dict(algorithm="pso", vmax=-1.0), r"vmax.*-1\.0"),
    (dict(algorithm="ga", p_c=1.5), r"p_c.*1\.5"),
    (dict(algorithm="ga", survival="generational", n_elite=100), r"n_elite.*100"),
    (dict(algorithm="ga", survival="comma"), r"survival must be 'plus' or 'generational'"),
    (dict(algorithm="ga", eta_m=-1), r"eta_m.*-1"),
    (dict(algorithm="wpa", step_factor=0), r"step_factor.*0"),
    (dict(algorithm="wpa", h="4"), r"h must be an integer.*'4'"),
    (dict(algorithm="afsa", visual=float("nan")), r"visual.*nan"),
    (dict(algorithm="afsa", try_number=-1), r"try_number.*-1"),
    (dict(fun=lambda x: x.sum(axis=1)[:, None]), r"shape \(100,\).*got shape \(100, 1\)"),
    (dict(fun=lambda x: x.sum(axis=1)[:-1]), r"shape \(100,\).*got shape \(99,\)"),
    (dict(fun=lambda x: np.float64(1.0)), r"shape \(100,\).*got shape \(\)"),
    (dict(fun=_nan_from_row(7)), r"NaN at row 7 "),
    (dict(fun=_nan_from_row(0)), r"NaN at row 0 "),
    (dict(fun=lambda x: x.sum(axis=1) * 1j), r"real"),
]


@pytest.mark.parametrize(("kwargs", "match"), INVALID, ids=[m for _, m in INVALID])
def test_invalid_input_raises_naming_it(kwargs: dict, match: str) -> None:
    kw = {"fun": sphere, "lower": LO, "upper": HI, "max_iters": 3, **kwargs}
    fun, lower, upper = kw.pop("fun"), kw.pop("lower"), kw.pop("upper")
    with pytest.raises(ValueError, match=match):
        minimize(fun, lower, upper, **kw)


def test_fun_checked_on_every_call() -> None:
    calls = []

    def late_nan(x: np.ndarray) -> np.ndarray:
        calls.append(x.shape[0])
        y = sphere(x)
        if len(calls) == 4:
            y[3] = np.nan
        return y

    with pytest.raises(ValueError, match=re.escape("NaN at row 3")):
        minimize(late_nan, LO, HI, algorithm="gwo", pop_size=10, max_iters=20, seed=0)
    assert len(calls) == 4


def test_inf_costs_are_allowed() -> None:
    def penalised(x: np.ndarray) -> np.ndarray:
        y = sphere(x)
        y[x[:, 0] > 0] = np.inf
        return y

    for alg in ALGS:
        res = minimize(penalised, LO, HI, algorithm=alg, pop_size=20, max_evals=2000, seed=0)
        assert np.isfinite(res.fun) and res.x[0] <= 0


def test_scalar_bounds_broadcast() -> None:
    res = minimize(sphere, -5.0, HI, algorithm="pso", pop_size=10, max_iters=3, seed=0)
    assert res.x.shape == (D,)
    res = minimize(lambda x: (x**2).sum(axis=1), -1.0, 2.0, algorithm="gwo", pop_size=5,
                   max_iters=3, seed=0)
    assert res.x.shape == (1,)
