"""``bench env`` (:mod:`agents.measuring.bench_env`): the rows it returns, the floor env's
API and fair counting; tiny durations, nothing timed."""

from __future__ import annotations

import types

import numba
import numpy as np
import pytest
from gymnasium import spaces
from optional_deps import require
from pettingzoo import ParallelEnv
from pettingzoo.test import parallel_api_test

from agents.cli import main
from agents.measuring import bench_env as bench
from uav_timewindow_env import INFO_KEYS, parallel_env, threads


class EmptiedInPlace(ParallelEnv):
    """Three agents for three steps; the last step empties ``agents`` in place (as MPE2
    does), so a count taken after the step misses it. Records the live agents of every
    step."""

    metadata = {"name": "emptied_v0"}  # noqa: RUF012

    def __init__(self, continuous_actions: bool = True) -> None:
        self.possible_agents = ["a", "b", "c"]
        self.agents: list[str] = []
        self.live_per_step: list[int] = []
        self.episodes_ended = 0
        self._t = 0

    def observation_space(self, agent):
        return spaces.Box(-1.0, 1.0, (2,), np.float32)

    def action_space(self, agent):
        return spaces.Box(0.0, 1.0, (5,), np.float32)

    def reset(self, seed=None, options=None):
        self.agents[:] = self.possible_agents  # the same list object, refilled
        self._t = 0
        return {a: np.zeros(2, np.float32) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions):
        assert sorted(actions) == sorted(self.agents)
        self.live_per_step.append(len(self.agents))
        self._t += 1
        live = list(self.agents)
        if self._t == 3:
            self.agents.clear()
            self.episodes_ended += 1
        zeros = {a: np.zeros(2, np.float32) for a in live}
        return (zeros, dict.fromkeys(live, 0.0), dict.fromkeys(live, False),
                dict.fromkeys(live, self._t == 3), {a: {} for a in live})


def test_agents_are_counted_before_each_step():
    env = EmptiedInPlace()
    n, elapsed = bench._parallel_env_steps(env, 0.05, seed=0)
    assert elapsed > 0 and env.episodes_ended >= 2
    assert n == sum(env.live_per_step[1:])  # all but the untimed first step
    assert n == 3 * (len(env.live_per_step) - 1)  # the emptying steps counted too


def test_the_floor_env_passes_the_parallel_api_test_and_keeps_our_info_contract():
    floor = bench.FloorEnv("paper")
    parallel_api_test(floor, num_cycles=300)
    ours = parallel_env(preset="paper")
    assert floor.possible_agents == ours.possible_agents
    for a in ours.possible_agents:
        assert floor.observation_space(a) == ours.observation_space(a)
        assert floor.action_space(a) == ours.action_space(a)
    _, our_infos = ours.reset(seed=0)
    _, floor_infos = floor.reset(seed=0)
    assert floor_infos.keys() == our_infos.keys()
    acts = {a: np.zeros(3, np.float32) for a in ours.agents}
    mine, theirs = ours.step(acts), floor.step(acts)
    for got, want in zip(theirs, mine, strict=True):
        assert got.keys() == want.keys()
    for a, info in theirs[4].items():
        assert info.keys() == mine[4][a].keys()
        assert tuple(info) == INFO_KEYS
        assert all(isinstance(v, (int, float)) for v in info.values())


def _tiny(monkeypatch, **kwargs):
    monkeypatch.setattr(bench, "_start_time", lambda cache, preset: 1.5)
    return bench.bench_env("paper", (1, 2), 0.01, 0, sb3_scenarios=1, vmas_envs=2,
                           torchrl_envs=2, **kwargs)


OURS = ["floor: a ParallelEnv with our API contract, no physics",
        "PettingZoo env (parallel_env)", "Gymnasium view (gymnasium.make)",
        "BatchedEnv B=1", "BatchedEnv B=2", "SB3 adapter UAVVecEnv.step (1 scenarios)"]
TORCHRL = [f"TorchRL env UAVTorchRLEnv B=2 (step_and_maybe_reset, 1 torch thread(s), {what})"
           for what in ("ended scenarios restart", "new scenarios drawn")]


def test_bench_env_without_peers_says_so_loudly(monkeypatch):
    monkeypatch.setattr(bench, "_import_mpe2", lambda: None)
    monkeypatch.setattr(bench, "_import_vmas", lambda: None)
    monkeypatch.setattr(bench, "_import_torchrl", lambda: None)
    report = _tiny(monkeypatch)
    names = [r.name for r in report.rows]
    assert names == [*OURS, *TORCHRL, "MPE2 simple_spread (continuous)",
                     "VMAS simple_spread B=2 (torch CPU, 1 thread(s), 4 agents)"]
    assert all(r.rate > 0 for r in report.rows[:len(OURS)])
    assert all(r.rate is None for r in report.rows[len(OURS):])
    assert report.reference is None
    assert (report.cold_start, report.warm_start) == (1.5, 1.5)
    text = bench.format_env_report(report)
    assert "mpe2 is NOT INSTALLED" in text and "vmas is NOT INSTALLED" in text
    assert "torchrl is NOT INSTALLED" in text
    assert "x MPE2" not in text and "| agent-steps/s |" in text
    assert "cold: empty numba cache" in text


def test_bench_env_with_peers_gives_their_rows_and_the_ratio(monkeypatch):
    fake_mpe2 = types.SimpleNamespace(parallel_env=EmptiedInPlace)
    monkeypatch.setattr(bench, "_import_mpe2", lambda: (fake_mpe2, "simple_spread_v4", "9.9"))
    monkeypatch.setattr(bench, "_import_vmas", lambda: "vmas")
    def fake_vmas(vmas, b, seed, t):  # 4 agents in each of b environments, 0.5 s a slice
        yield 0, 0.0
        while True:
            yield 4 * b, 0.5

    monkeypatch.setattr(bench, "_vmas_loop", fake_vmas)
    monkeypatch.setattr(bench, "_import_torchrl", lambda: "torchrl")
    monkeypatch.setattr(bench, "_torchrl_loop", lambda config, b, seed, t, redraw: fake_vmas(
        None, b, seed, t))
    extra = []
    if numba.config.NUMBA_NUM_THREADS >= 2:
        monkeypatch.setattr(threads, "PARALLEL_MIN_BATCH", 2)
        extra = ["BatchedEnv B=2, 2 threads (prange)"]
    report = _tiny(monkeypatch, threads=2 if extra else 1, startup=False)
    mpe = "MPE2 simple_spread_v4 (continuous, 3 agents; mpe2 9.9)"
    vmas = f"VMAS simple_spread B=2 (torch CPU, {2 if extra else 1} thread(s), 4 agents)"
    torchrl = [n.replace("1 torch", f"{2 if extra else 1} torch") for n in TORCHRL]
    assert [r.name for r in report.rows] == [*OURS[:5], *extra, OURS[5], *torchrl, mpe, vmas]
    assert report.reference == mpe and report.missing == []
    assert report.rate(vmas) == 16.0
    assert report.cold_start is None
    text = bench.format_env_report(report)
    assert "| what | agent-steps/s | x MPE2 |" in text
    assert f"| {mpe} | {report.rate(mpe):,.0f} | 1.00 |" in text


def test_bench_env_refuses_too_many_threads_before_measuring():
    with pytest.raises(ValueError, match="threads must be an integer"):
        bench.bench_env(threads=numba.config.NUMBA_NUM_THREADS + 1)
    assert main(["bench", "env", "--threads", str(numba.config.NUMBA_NUM_THREADS + 1)]) == 2


def test_the_start_up_time_comes_from_a_fresh_process(tmp_path):
    # without the JIT: the process and its timing, not the compile
    seconds = bench._start_time(tmp_path, "paper", {"NUMBA_DISABLE_JIT": "1"})
    assert 0 < seconds < 600


def test_the_rows_run_interleaved_in_rounds_and_add_up(monkeypatch):
    order = []

    def recorder(label):
        def loop(*args, **kwargs):
            seconds = yield 0, 0.0
            while True:
                order.append((label, seconds))
                seconds = yield 10, 2.0

        return loop

    monkeypatch.setattr(bench, "_parallel_env_loop", lambda env, seed: recorder(
        type(env).__name__)())
    monkeypatch.setattr(bench, "_gymnasium_loop", recorder("gym"))
    monkeypatch.setattr(bench, "_batched_loop", recorder("batched"))
    monkeypatch.setattr(bench, "_sb3_loop", recorder("sb3"))
    monkeypatch.setattr(bench, "_import_mpe2", lambda: None)
    monkeypatch.setattr(bench, "_import_vmas", lambda: None)
    monkeypatch.setattr(bench, "_import_torchrl", lambda: None)
    report = bench.bench_env("paper", (1,), 0.3, 0, startup=False, rounds=3)
    one_round = ["FloorEnv", "UAVTimeWindowParallelEnv", "gym", "batched", "sb3"]
    assert [label for label, _ in order] == one_round * 3
    assert {seconds for _, seconds in order} == {0.3 / 3}
    assert all(r.rate == 5.0 for r in report.rows if r.rate is not None)  # 30 in 6 s
    with pytest.raises(ValueError, match="rounds must be an integer >= 1, got 0"):
        bench.bench_env(rounds=0)


def test_the_vmas_rows_threads_hold_only_while_it_runs(monkeypatch):
    torch = require("torch", "rl")
    seen = []

    class FakeEnv:
        def __init__(self):
            self.agents = ["a"]

        def reset(self):
            seen.append(torch.get_num_threads())

        def get_random_action(self, agent):
            return torch.zeros(2)

        def step(self, actions):
            seen.append(torch.get_num_threads())
            return None, None, torch.zeros(2, dtype=torch.bool), None

    fake = types.SimpleNamespace(make_env=lambda *a, **k: FakeEnv())
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        loop = bench._vmas_loop(fake, 2, 0, 2)
        next(loop)
        assert torch.get_num_threads() == 1
        n, _ = loop.send(0.01)
        assert torch.get_num_threads() == 1 and n > 0 and n % 2 == 0
        assert set(seen) == {2}
    finally:
        torch.set_num_threads(before)


def test_the_vmas_row_draws_its_actions_before_the_timed_slices(monkeypatch):
    """As every other row: the sampler runs while the env is built, never in a slice."""
    torch = require("torch", "rl")
    drawn = []

    class FakeEnv:
        agents = ("a", "b")

        def reset(self):
            pass

        def get_random_action(self, agent):
            drawn.append(agent)
            return torch.full((3, 2), float(len(drawn)))

        def step(self, actions):
            stepped.append([float(a[0, 0]) for a in actions])
            return None, None, torch.zeros(3, dtype=torch.bool), None

    stepped: list[list[float]] = []
    fake = types.SimpleNamespace(make_env=lambda *a, **k: FakeEnv())
    loop = bench._vmas_loop(fake, 3, 0, 1)
    next(loop)
    before = len(drawn)
    assert before == 2 + 2 * bench.BATCHED_ACTION_BLOCK  # the untimed first step, the block
    stepped.clear()
    n, _ = loop.send(0.02)
    loop.close()
    assert len(drawn) == before and n == 6 * len(stepped) > 0
    block = [[3.0 + 2 * k, 4.0 + 2 * k] for k in range(bench.BATCHED_ACTION_BLOCK)]
    assert stepped[:len(block)] == block[:len(stepped)]  # cycled in order
