"""The optimiser benchmark (agents.measuring.bench_optimizers) at a tiny budget: rows,
budgets, report.

The peers (pyswarms, niapy, pymoo: the ``bench`` extra) are exercised only where installed.
"""

from __future__ import annotations

import logging
import math
import random
import sys

import numpy as np
import pytest
from optional_deps import require

from agents.measuring import bench_optimizers as bo
from agents.measuring import optimizer_peers
from baselines import OPTIMIZERS

EVALS, POP, SEEDS = 500, 20, 1


@pytest.fixture(scope="module")
def our_rows():
    return bo.bench_optimizers(evals=EVALS, pop_size=POP, seeds=SEEDS, include_peers=False)


def _row_line(row) -> str:
    return f"| {row['problem']} | {row['optimizer']} |"


def test_ours_every_problem_at_budget(our_rows):
    names = [f"{a} (ours)" for a in OPTIMIZERS]
    assert len(names) == 5
    assert [(r["problem"], r["optimizer"]) for r in our_rows] == [
        (p, n) for p in bo.PROBLEMS for n in names
    ]
    for r in our_rows:
        assert r["ours"]
        assert r["evals"] == r["budget"] == EVALS
        assert r["seeds"] == SEEDS
        assert math.isfinite(r["cost"]) and r["cost"] >= 0.0
        assert r["wall_s"] > 0.0 and 0.0 <= r["fun_s"] <= r["wall_s"]
        assert r["x_pyswarms"] is None  # no pyswarms reference without peers
        assert r["note"] == ""


def test_report_contains_every_row(our_rows):
    report = bo.format_optimizer_report(our_rows)
    lines = report.splitlines()
    for r in our_rows:
        matching = [ln for ln in lines if ln.startswith(_row_line(r))]
        assert len(matching) == 1
        assert f"{r['evals']:,}" in matching[0]
        assert f"{r['cost']:.6g}" in matching[0]
        assert "| n/a |" in matching[0]
    assert "| problem | optimiser | wall time (s) | final cost |" in report


def test_ours_deterministic():
    kw = dict(evals=200, pop_size=POP, seeds=2, problems=("rastrigin30",), include_peers=False)
    state = np.random.get_state()  # noqa: NPY002 - checking ours leave it alone
    a = bo.bench_optimizers(**kw)
    b = bo.bench_optimizers(**kw)
    assert [r["cost"] for r in a] == [r["cost"] for r in b]
    after = np.random.get_state()  # noqa: NPY002
    assert all(np.array_equal(x, y) for x, y in zip(state, after, strict=True))


def test_problem_definitions():
    rast = bo._rastrigin_problem()
    assert rast.dim == 30
    assert np.all(rast.lower == -5.12) and np.all(rast.upper == 5.12)
    assert rast.fun(np.full((1, 30), 1.234))[0] == pytest.approx(0.0, abs=1e-9)
    assert rast.fun(np.zeros((1, 30)))[0] > 0.0

    path = bo._path_problem()
    assert path.dim == 12
    x = np.random.default_rng(0).uniform(path.lower, path.upper, (7, path.dim))
    y = path.fun(x)
    assert y.shape == (7,) and np.all(np.isfinite(y))


def test_missing_peers_are_rows_not_errors(monkeypatch):
    monkeypatch.setattr(optimizer_peers, "import_peer", lambda library: None)
    rows = bo.bench_optimizers(evals=100, pop_size=POP, seeds=1, problems=("rastrigin30",))
    peers = [r for r in rows if not r["ours"]]
    assert [r["optimizer"] for r in peers] == list(bo.PEERS)
    for r in peers:
        assert r["note"] == bo.NOT_INSTALLED
        assert r["wall_s"] is None and r["cost"] is None
    report = bo.format_optimizer_report(rows)
    assert report.count(bo.NOT_INSTALLED) == len(bo.PEERS)
    for r in rows:
        assert _row_line(r) in report


@pytest.mark.parametrize("library", sorted(set(bo.PEERS.values())))
def test_import_peer_blocked_is_none(library, monkeypatch):
    # a library that cannot be imported (here: blocked, cached submodules included)
    for key in [k for k in sys.modules if k == library or k.startswith(library + ".")]:
        monkeypatch.setitem(sys.modules, key, None)
    monkeypatch.setitem(sys.modules, library, None)
    assert optimizer_peers.import_peer(library) is None


def test_bad_arguments():
    with pytest.raises(ValueError, match="unknown problem"):
        bo.bench_optimizers(problems=("sphere",), include_peers=False)
    with pytest.raises(ValueError, match="evals"):
        bo.bench_optimizers(evals=0, include_peers=False)


@pytest.mark.parametrize("library", ["pyswarms", "niapy", "pymoo"])
def test_peer_at_budget(library, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)  # pyswarms' default logging would write report.log here
    root = logging.getLogger()
    handlers = root.handlers[:]
    # as the benchmark imports
    with optimizer_peers.keep_root_logging(), optimizer_peers.pyswarms_quiet_logging():
        require(library, "bench")
    state = np.random.get_state()  # noqa: NPY002 - pyswarms seeds it; must be restored
    py_state = random.getstate()
    rows = bo.bench_optimizers(evals=EVALS, pop_size=POP, seeds=SEEDS)
    after = np.random.get_state()  # noqa: NPY002
    assert all(np.array_equal(x, y) for x, y in zip(state, after, strict=True))
    assert random.getstate() == py_state
    assert root.handlers == handlers
    assert list(tmp_path.iterdir()) == []

    names = [n for n, lib in bo.PEERS.items() if lib == library]
    report = bo.format_optimizer_report(rows)
    for problem in bo.PROBLEMS:
        for name in names:
            (r,) = [r for r in rows if r["problem"] == problem and r["optimizer"] == name]
            assert not r["ours"]
            assert r["evals"] == EVALS  # every peer can use the whole budget here
            assert math.isfinite(r["cost"])
            assert r["note"] == ""
            assert _row_line(r) in report
        if library == "pyswarms":
            (ref,) = [r for r in rows if r["problem"] == problem
                      and r["optimizer"] == "pyswarms GlobalBestPSO"]
            assert ref["x_pyswarms"] == pytest.approx(1.0)


def _row(problem, name, costs, wall=1.0):
    return {"problem": problem, "optimizer": name, "costs": list(costs),
            "cost": float(np.median(costs)), "wall_s": wall}


def test_peer_comparison_is_a_one_sided_rank_test():
    rows = [
        _row("p", "gwo (ours)", [6, 7, 8, 9, 10], wall=2.0),
        _row("p", "niapy GreyWolfOptimizer", [1, 2, 3, 4, 5], wall=4.0),
        _row("p", "ga (ours)", [1, 2, 3, 4, 5]),
        _row("p", "pymoo GA", [6, 7, 8, 9, 10]),
        _row("p", "pso (ours)", [3.0]),
        _row("p", "pyswarms GlobalBestPSO", [2.0]),
    ]
    got = {(e["ours"], e["peer"]): e for e in bo.peer_comparison(rows)}
    assert set(got) == {("gwo (ours)", "niapy GreyWolfOptimizer"), ("ga (ours)", "pymoo GA"),
                        ("pso (ours)", "pyswarms GlobalBestPSO")}
    gwo = got["gwo (ours)", "niapy GreyWolfOptimizer"]
    # every one of ours above every peer's: the exact one-sided p is 1 / C(10, 5)
    assert gwo["p_worse"] == pytest.approx(1 / 252)
    assert gwo["verdict"] == "worse" and gwo["x_wall"] == 0.5
    assert gwo["ours_cost"] == 8 and gwo["peer_cost"] == 3
    ga = got["ga (ours)", "pymoo GA"]
    assert ga["p_worse"] == pytest.approx(1.0) and ga["verdict"] == "no worse"
    pso = got["pso (ours)", "pyswarms GlobalBestPSO"]
    assert pso["p_worse"] is None and pso["verdict"] == "n/a"  # one seed: no test
    table = bo.format_peer_comparison(bo.peer_comparison(rows))
    assert "| p | gwo (ours) | niapy GreyWolfOptimizer | 8 | 3 | 0.00397 | worse | 0.50 |" in table
