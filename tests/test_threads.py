"""The kernel thread setting (:mod:`uav_timewindow_env.threads`): serial by default, and
the parallel kernels give the same numbers as the serial ones."""

from __future__ import annotations

import numba
import numpy as np
import pytest

import uav_timewindow_env as U
from uav_timewindow_env import kernels, threads
from uav_timewindow_env.scenario import make_config


def test_the_default_is_one_thread_and_the_serial_kernels(monkeypatch):
    monkeypatch.delenv(threads.ENV_VAR, raising=False)
    assert threads._from_environment() == 1
    monkeypatch.setattr(threads, "_default", 1)
    assert U.get_num_threads() == 1
    assert not threads.use_parallel(1 << 20, None)  # no batch size turns threads on
    env = U.BatchedEnv([make_config("paper").sample(np.random.default_rng(0))])
    assert env.core.threads is None  # follows the process default


def test_small_batches_stay_serial_whatever_is_asked():
    assert not threads.use_parallel(1, 2)
    assert not threads.use_parallel(threads.PARALLEL_MIN_BATCH - 1, 2)


@pytest.mark.parametrize("bad", [0, -1, 1.5, "2", True, numba.config.NUMBA_NUM_THREADS + 1])
def test_bad_thread_counts_are_refused(bad):
    scenario = make_config("paper").sample(np.random.default_rng(0))
    with pytest.raises(ValueError, match="threads must be an integer"):
        U.BatchedEnv([scenario], threads=bad)
    with pytest.raises(ValueError, match="n must be an integer"):
        U.set_num_threads(bad)


@pytest.mark.parametrize("bad", ["0", "1.5", "two", str(numba.config.NUMBA_NUM_THREADS + 1)])
def test_a_bad_environment_setting_is_refused(bad, monkeypatch):
    monkeypatch.setenv(threads.ENV_VAR, bad)
    with pytest.raises(ValueError, match=threads.ENV_VAR):
        threads._from_environment()
    limit = numba.config.NUMBA_NUM_THREADS
    monkeypatch.setenv(threads.ENV_VAR, f" {limit} ")
    assert threads._from_environment() == limit


def test_set_num_threads_sets_the_process_default(monkeypatch):
    monkeypatch.setattr(threads, "_default", 1)
    U.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    assert U.get_num_threads() == numba.config.NUMBA_NUM_THREADS


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 numba threads")
def test_one_and_two_threads_give_the_same_numbers(monkeypatch):
    monkeypatch.setattr(threads, "PARALLEL_MIN_BATCH", 2)  # a small batch runs them too
    calls = {"step_env": 0, "observe": 0}
    scope = getattr(kernels.step_env_parallel, "py_func", kernels.step_env_parallel).__globals__
    twins = {n: getattr(kernels, f"{n}_parallel") for n in ("step_world", "reward_parts",
                                                           "observe")}
    for name in calls:
        twin = getattr(kernels, f"{name}_parallel")

        def spy(*args, _twin=twin, _name=name):
            calls[_name] += 1
            return _twin(*args)

        monkeypatch.setattr(kernels, f"{name}_parallel", spy)
    rng = np.random.default_rng(5)
    config = make_config("random")
    scenarios = [config.sample(rng) for _ in range(7)]
    redraw = [config.sample(rng) for _ in range(40)]
    envs = {n: U.BatchedEnv(scenarios, threads=n) for n in (1, 2)}
    first = {n: env.observe() for n, env in envs.items()}
    resets = 0
    np.testing.assert_array_equal(first[1], first[2])
    for k in range(60):
        actions = rng.uniform(-1.0, 1.0, (7, 4, 3))
        out = {n: env.step(actions) for n, env in envs.items()}
        a, b = out[1], out[2]
        for x, y in [(a.obs, b.obs), (a.reward, b.reward), (a.terminated, b.terminated),
                     (a.truncated, b.truncated), (envs[1].core.pos, envs[2].core.pos),
                     (envs[1].eta, envs[2].eta)]:
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-12)
        for name in a.parts:
            np.testing.assert_allclose(a.parts[name], b.parts[name], rtol=0, atol=1e-12)
        done = np.flatnonzero(~envs[1].core.flying.any(axis=1))
        if done.size:
            resets += 1
            new = [redraw[(k + i) % len(redraw)] for i in range(done.size)]
            for env in envs.values():
                env.reset(done, new, return_obs=False)
    assert resets > 0
    # the 2-thread env ran the parallel step (and observed before the first step on the
    # parallel twin), which calls the twins of the world step, the rewards and observe
    assert calls == {"step_env": 60, "observe": 1}, calls
    assert all(scope[name] is twin for name, twin in twins.items())


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_the_parallel_step_refuses_a_non_finite_action_without_advancing(monkeypatch, bad):
    monkeypatch.setattr(threads, "PARALLEL_MIN_BATCH", 2)
    rng = np.random.default_rng(2)
    env = U.BatchedEnv([make_config("paper").sample(rng) for _ in range(3)], threads=2)
    a = np.zeros((3, 4, 3))
    a[1, 3, 2] = bad
    pos, steps = env.core.pos.copy(), env.core.steps.copy()
    with pytest.raises(ValueError, match=rf"actions must be finite, got {bad} at index"
                                         r" \[1, 3, 2\]"):
        env.step(a)
    assert np.array_equal(env.core.pos, pos) and np.array_equal(env.core.steps, steps)
    env.step(np.zeros((3, 4, 3)))  # and it steps on afterwards
    assert env.core.steps.tolist() == [1, 1, 1]
