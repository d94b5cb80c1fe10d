"""The compiled path cost (``baselines/planning/cost_kernels.py``) against the numpy cost it
replaced (``tests/numpy_cost_oracle.py``), on calls recorded from every optimiser's
planning, and the kernels (with the GA's, AFSA's, WPA's and the ask/tell loop's:
``baselines/optimizers/ga_kernels.py``, ``afsa_kernels.py``, ``wpa_kernels.py``,
``box_kernels.py``) run as plain Python (``NUMBA_DISABLE_JIT=1``)."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from baselines import planner
from baselines.optimizers.minimize import OPTIMIZERS
from baselines.planning.problem import PathCost, PathProblem, Traffic
from tests import numpy_cost_oracle as oracle
from uav_timewindow_env import make_config

TERMS = [f.name for f in dataclasses.fields(PathCost)]


def assert_terms_equal(got: PathCost, want: PathCost, what: str) -> None:
    """Every term equal to 1e-12, or to 1e-13 of its size where that is larger (terms above
    10). Not to the bit: numpy's ``exp`` and ``arccos`` (the oracle's) are its own SIMD
    code on CPUs with AVX-512 and differ from libm's (the kernel's) by an ulp for some
    arguments (on this project's AMD EPYC CI machine 9,266 and 17,659 of 200,000 uniform
    draws). On such a machine a penalised total of 2.8e4 differs by an ulp (3.6e-12), and
    a turn-radius term of 194 by 2.2e-14 of itself (``arccos`` near 1, where a 1-ulp
    argument moves the angle by far more); where numpy falls back to libm, the two agree
    to the bit."""
    for name in TERMS:
        np.testing.assert_allclose(getattr(got, name), getattr(want, name), rtol=1e-13,
                                   atol=1e-12, err_msg=f"{what}: {name}")


def record_calls(monkeypatch, algorithm: str, waiver: float, protocol: str = "paper"):
    """Every ``PathProblem.evaluate`` call of a short planning run: its arguments (copied)
    and the compiled result."""
    calls = []
    compiled = PathProblem.evaluate

    def recording(self, uav, x, speed=None, others=()):
        got = compiled(self, uav, x, speed, others)
        calls.append((self, np.copy(uav), np.array(x, copy=True),
                      None if speed is None else np.array(speed, copy=True), others,
                      PathCost(*(getattr(got, t).copy() for t in TERMS))))
        return got  # (the joint protocol's caller then adds its own separation to it)

    monkeypatch.setattr(PathProblem, "evaluate", recording)
    s = make_config("paper").sample(np.random.default_rng(11))
    s = dataclasses.replace(s, separation_waiver_radius=waiver)
    planner.plan(s, algorithm, protocol=protocol, pop_size=12, iterations=4, seed=2)
    monkeypatch.undo()
    return calls


@pytest.mark.parametrize("waiver", [0.0, 6.0])
@pytest.mark.parametrize("algorithm", sorted(OPTIMIZERS))
def test_every_term_equals_the_numpy_cost_on_recorded_calls(monkeypatch, algorithm, waiver):
    calls = record_calls(monkeypatch, algorithm, waiver)
    assert len(calls) >= 5
    seen = {"multi": 0, "single": 0, "separation": 0, "terrain": 0}
    for n, (problem, uav, x, speed, others, got) in enumerate(calls):
        uav = int(uav) if uav.ndim == 0 else uav
        assert_terms_equal(got, oracle.evaluate(problem, uav, x, speed, others),
                           f"call {n}")
        seen["separation"] += int((got.separation > 0).sum())
        seen["terrain"] += int((got.terrain > 0).sum())
        if isinstance(uav, int):
            seen["single"] += 1
            continue
        seen["multi"] += 1
        # each UAV's rows as a call of its own (a single-UAV call), the same traffic
        for u in np.unique(uav):
            rows = uav == u
            alone = problem.evaluate(int(u), x[rows], None if speed is None else speed[rows],
                                     others)
            assert_terms_equal(alone, oracle.evaluate(problem, int(u), x[rows],
                                                      None if speed is None else speed[rows],
                                                      others), f"call {n}, UAV {u}")
            seen["single"] += 1
    assert seen["multi"] > 0 and seen["single"] > 0
    assert seen["separation"] > 0 and seen["terrain"] > 0  # both pruned terms exercised


def test_on_time_speeds_pairs_and_the_joint_protocol_equal_the_numpy_cost(monkeypatch):
    calls = record_calls(monkeypatch, "gwo", 6.0, protocol="joint")
    assert calls
    for n, (problem, uav, x, speed, others, got) in enumerate(calls):
        assert speed is None and not isinstance(others, Traffic)
        assert_terms_equal(got, oracle.evaluate(problem, int(uav), x, speed, others),
                           f"joint call {n}")
    # on-time speeds against (path, speed) pairs, for the UAV's own flight among them too
    problem = calls[0][0]
    rng = np.random.default_rng(4)
    pairs = [(problem.decode(j, problem.straight_line(j)[None])[0] + [1.0, 0.0, 0.0], 2.0)
             for j in range(4)]
    x = np.clip(problem.straight_line(1) + rng.normal(0, 3.0, (40, problem.dim)),
                problem.lower, problem.upper)
    got = problem.evaluate(1, x, None, pairs)
    assert (got.separation > 0).any()
    assert_terms_equal(got, oracle.evaluate(problem, 1, x, None, pairs), "pairs")


@pytest.mark.parametrize("waiver", [0.0, 15.0])
@pytest.mark.parametrize("seed", [0, 5])
def test_the_joint_separation_equals_the_numpy_oracle_on_random_candidates(seed, waiver):
    """``PathProblem.joint_terms``'s separation (``cost_kernels.joint_separations``)
    against ``oracle.joint_separations``, to the bit: the same samples, positions and
    tests, each UAV's deficits summed in the same order. 100 candidates near the straight
    lines (many close pairs) and 100 uniform in the box; the waiver of 15 m exempts
    some of the close samples."""
    s = make_config("paper").sample(np.random.default_rng(seed))
    s = dataclasses.replace(s, separation_waiver_radius=waiver)
    p = PathProblem(s)
    rng = np.random.default_rng(seed + 50)
    base = np.concatenate([p.straight_line(i) for i in range(p.n_uavs)])
    lo, hi = np.tile(p.lower, p.n_uavs), np.tile(p.upper, p.n_uavs)
    x = np.concatenate([np.clip(base + rng.normal(0, 6.0, (100, base.size)), lo, hi),
                        rng.uniform(lo, hi, (100, base.size))])
    want = oracle.joint_separations(p, x)
    terms = p.joint_terms(x)
    np.testing.assert_array_equal(np.stack([t.separation for t in terms]), want)
    assert (want > 0).sum() >= 20
    unwaived = oracle.joint_separations(
        PathProblem(dataclasses.replace(s, separation_waiver_radius=0.0)), x)
    assert (want < unwaived).any() == (waiver > 0)
    # every other term is the UAV's own evaluate call, the separation added to its total
    d = p.dim
    for i, t in enumerate(terms):
        alone = p.evaluate(i, x[:, i * d:(i + 1) * d])
        for name in TERMS:
            if name not in ("separation", "total"):
                np.testing.assert_array_equal(getattr(t, name), getattr(alone, name))
        np.testing.assert_array_equal(t.total, alone.total + p.penalties.separation * want[i])


def test_bad_joint_candidates():
    p = PathProblem(make_config("paper").sample(np.random.default_rng(0)))
    x = np.concatenate([p.straight_line(i) for i in range(p.n_uavs)])[None]
    with pytest.raises(ValueError, match="must have 48 entries"):
        p.joint_terms(x[:, :-1])
    x[0, 3] = np.nan
    with pytest.raises(ValueError, match="joint decision vectors must be finite, got"):
        p.joint_terms(x)


# one multi-UAV call against a traffic close to every UAV; prints its terms
CALL = """
import json, sys
import numpy as np
from numba import config
from baselines.planning.problem import PathProblem
from uav_timewindow_env import make_config
p = PathProblem(make_config("paper").sample(np.random.default_rng(5)))
rng = np.random.default_rng(6)
flights = [(p.decode((j + 1) % 4, p.straight_line((j + 1) % 4)[None])[0] + [1.5, 0, 0], 2.0)
           for j in range(4)]
traffic = p.traffic(flights, owners=range(4))
x = np.concatenate([np.clip(p.straight_line(i) + rng.normal(0, 3.0, (5, p.dim)), p.lower,
                            p.upper) for i in range(4)])
c = p.evaluate(np.repeat(np.arange(4), 5), x, rng.uniform(1.5, 2.5, 20), traffic)
terms = {k: v.tolist() for k, v in vars(c).items()}
# the GA's SBX and mutation kernels (baselines/optimizers/ga_kernels.py) on a small problem
from baselines import minimize
ga = minimize(lambda x: ((x - 0.3) ** 2).sum(1), np.zeros(6), np.ones(6), algorithm="ga",
              pop_size=10, max_evals=200, seed=1)
terms["ga_x"] = ga.x.tolist()
# the AFSA's (baselines/optimizers/afsa_kernels.py; a wide sight, so fish swarm and
# follow), the WPA's (wpa_kernels.py) and the ask/tell loop's (box_kernels.py) kernels
for name, params in (("afsa", {"visual": 0.9, "delta": 2.0}), ("wpa", {})):
    run = minimize(lambda x: ((x - 0.3) ** 2).sum(1), np.zeros(6), np.ones(6),
                   algorithm=name, pop_size=10, max_evals=300, seed=1, **params)
    terms[name + "_x"] = run.x.tolist()
print("JIT", not config.DISABLE_JIT)
print("TERMS", json.dumps(terms))
"""


def test_the_kernels_run_as_python_with_jit_disabled():
    def run(**env: str) -> tuple[str, dict]:
        res = subprocess.run([sys.executable, "-c", CALL], capture_output=True, text=True,
                             timeout=600, env={**os.environ, **env})
        assert res.returncode == 0, res.stderr
        return res.stdout.split("JIT ")[1].split()[0], json.loads(
            res.stdout.split("TERMS", 1)[1])

    flag_jit, jit = run()
    flag_python, python = run(NUMBA_DISABLE_JIT="1")
    assert (flag_jit, flag_python) == ("True", "False")
    assert sum(v > 0 for v in jit["separation"]) > 0
    for name in [*TERMS, "ga_x", "afsa_x", "wpa_x"]:
        np.testing.assert_allclose(python[name], jit[name], rtol=0, atol=1e-12,
                                   err_msg=name)


def test_one_compiled_specialisation_whatever_the_arrays():
    """A read-only ``x`` or speed, strided UAV indices and a user-built (writable)
    Traffic are handed to the kernel as the arrays ``traffic()`` and the optimisers make:
    no second compilation, and the same terms."""
    from baselines.planning import cost_kernels

    p = PathProblem(make_config("paper").sample(np.random.default_rng(0)))
    flights = [(p.decode(j, p.straight_line(j)[None])[0], 2.0) for j in range(4)]
    built = p.traffic(flights, owners=range(4))
    rng = np.random.default_rng(1)
    x = np.clip(p.straight_line(0) + rng.normal(0, 3.0, (20, p.dim)), p.lower, p.upper)
    want = p.evaluate(0, x, 2.0, built)
    frozen_x = x.copy()
    frozen_x.setflags(write=False)
    frozen_speed = np.full(20, 2.0)
    frozen_speed.setflags(write=False)
    user = Traffic(times=np.array(built.times), positions=np.array(built.positions),
                   ends=np.array(built.ends), goals=np.array(built.goals),
                   step_move=np.array(built.step_move), owners=np.array(built.owners))
    got = p.evaluate(np.zeros(40, dtype=np.int64)[::2], frozen_x, frozen_speed, user)
    for name in TERMS:
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
    assert len(cost_kernels.path_costs.signatures) == 1
