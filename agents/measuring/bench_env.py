"""``uav-tw bench env``: agent-steps per second of our env and its peers; a measurement,
never a timed test.

``bench env`` (:func:`bench_env`, printed by :func:`format_env_report`) measures in one
process, each for ``seconds`` of random actions after an untimed first step, the
agent-steps per second of (one row each; the rows run interleaved, ``rounds`` slices of
``seconds / rounds`` each in turn, so that a drift of the machine's speed weighs on
every row alike; the random actions of every row, VMAS's too, are drawn ahead in blocks,
so the timed loops pay a dict build and not the sampler):

- ``floor``: :class:`FloorEnv`, a ``ParallelEnv`` with our env's agents, spaces, dicts and
  infos (the same flat info dicts) and no physics: the ceiling of any
  env with this API contract in Python on this machine;
- our PettingZoo env (``parallel_env``);
- the Gymnasium view (``gymnasium.make("uav_timewindow_env/UAVTimeWindow-v0")``);
- :class:`~uav_timewindow_env.BatchedEnv` (core, observations, rewards) at each of
  ``batch_sizes``, every scenario reset when its last UAV ends; with ``threads > 1`` also
  those batch sizes that run the parallel kernels (``B >= PARALLEL_MIN_BATCH``) on
  ``threads`` numba threads;
- the SB3 adapter's raw ``step`` (:class:`agents.training.sb3_vec_env.UAVVecEnv`,
  ``sb3_scenarios`` scenarios, no policy) when Stable-Baselines3 is installed;
- the TorchRL env (:class:`agents.training.torchrl_env.UAVTorchRLEnv`, ``torchrl_envs``
  scenarios, no policy, torch on ``threads`` threads), stepped as TorchRL's collectors
  step it (``step_and_maybe_reset``: the tensordict layer and the reset of the scenarios
  that ended), when torchrl is installed (the ``marl`` extra), in two rows: ended
  scenarios restart, as in the ``BatchedEnv`` rows (beside ``BatchedEnv`` at the same
  ``B``: the cost of the tensordict layer alone), and new scenarios drawn, as in training
  (drawing a scenario, rejection sampling of its terrain, is Python once per episode);
- MPE2's ``simple_spread`` (``simple_spread_v4``, else ``simple_spread_v3``; continuous
  actions, its defaults: 3 agents, 25 cycles) when ``mpe2`` is installed;
- VMAS's ``simple_spread`` (torch on the CPU with ``threads`` torch threads, 4 agents,
  ``vmas_envs`` environments, 25 steps an episode) when ``vmas`` is installed.

Counting is the same for all: the agents alive **before** each step (PettingZoo:
``len(env.agents)`` before ``step``, since MPE2 empties its agents list in place at the
episode's end; the Gymnasium view: its UAVs still flying; batched, SB3 adapter, TorchRL
env: the UAV slots flying, not idle; VMAS: every agent of every environment, all of them run until
their episode ends together). A peer that is not installed gives a row without a rate and
a loud line in the report; without MPE2 there is no ratio column.

With ``startup=True`` it also times the start of a fresh process: ``import
uav_timewindow_env`` + ``parallel_env().reset()`` + one ``step``, first with an empty
numba cache (``NUMBA_CACHE_DIR`` a new temporary directory: the cold compile) and then
again with the cache that first start filled (the warm start), timed inside the process.
"""

from __future__ import annotations

import importlib
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Generator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

__all__ = ["EnvReport", "EnvRow", "FloorEnv", "bench_env", "format_env_report"]

INSTALL_HINT = "pip install 'uav-timewindow[bench]'"


@dataclass
class EnvRow:
    """One row of :func:`bench_env`.

    :param name: what was measured.
    :param rate: agent-steps per second; ``None`` when not measured (see ``note``).
    :param note: why it was not measured, or what it ran on.
    """

    name: str
    rate: float | None
    note: str = ""


@dataclass
class EnvReport:
    """What :func:`bench_env` measured.

    :param rows: the rates, in the order measured.
    :param reference: the name of the MPE2 row (the ratios' denominator), ``None`` without
        MPE2.
    :param missing: one loud line per peer that is not installed.
    :param cold_start, warm_start: seconds to import, build, reset and step in a fresh
        process with an empty and with a filled numba cache (``None``: not measured).
    """

    rows: list[EnvRow] = field(default_factory=list)
    reference: str | None = None
    missing: list[str] = field(default_factory=list)
    cold_start: float | None = None
    warm_start: float | None = None

    def rate(self, name: str) -> float | None:
        return {r.name: r.rate for r in self.rows}[name]


# ---------------------------------------------------------------------- the floor


class FloorEnv(ParallelEnv):
    """No physics, our API contract: the agents, spaces, dicts and infos of
    :class:`~uav_timewindow_env.UAVTimeWindowParallelEnv` (the same flat info dicts of
    numbers, :data:`~uav_timewindow_env.INFO_KEYS`), zero observations and rewards, every agent
    flying ``max_steps`` steps (those of a scenario of ``config``) and truncated then. A
    step reads the actions (stacks them, as an env must to use them) and builds the five
    dicts, nothing else."""

    metadata: ClassVar[dict[str, Any]] = {"name": "floor_v0", "render_modes": [],
                                          "is_parallelizable": True}

    def __init__(self, config: Any = "paper") -> None:
        from uav_timewindow_env import INFO_KEYS, parallel_env

        ours = parallel_env(preset=config)
        self.possible_agents = list(ours.possible_agents)
        self.observation_spaces = dict(ours.observation_spaces)
        self.action_spaces = dict(ours.action_spaces)
        self.max_steps = ours.config.sample(np.random.default_rng(0)).max_steps  # a scenario's
        self.render_mode = None
        self.agents: list[str] = []
        self._keys = tuple(INFO_KEYS)
        size = self.observation_spaces[self.possible_agents[0]].shape[0]
        self._obs = np.zeros((len(self.possible_agents), size), dtype=np.float32)
        self._steps = 0

    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

    def _infos(self, agents: list[str]) -> dict[str, dict[str, Any]]:
        return {a: {**dict.fromkeys(self._keys, 0.0), "arrival_time": math.inf, "status": 0}
                for a in agents}

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        self.agents = self.possible_agents[:]
        self._steps = 0
        return {a: self._obs[i] for i, a in enumerate(self.agents)}, self._infos(self.agents)

    def step(self, actions: dict[str, Any]):
        live = self.agents
        np.array([actions[a] for a in live], dtype=np.float64)  # read the actions
        self._steps += 1
        over = self._steps >= self.max_steps
        obs = {a: self._obs[i] for i, a in enumerate(live)}
        rewards = dict.fromkeys(live, 0.0)
        terms = dict.fromkeys(live, False)
        truncs = dict.fromkeys(live, over)
        infos = self._infos(live)
        self.agents = [] if over else live[:]
        return obs, rewards, terms, truncs, infos


# ---------------------------------------------------------------------- the loops


#: joint random actions drawn ahead of a timed loop and cycled through: the loop then
#: pays a dict build per step, not the sampler (``Generator.uniform`` with array bounds
#: took 12 us a step here, more than our env's whole step)
ACTION_BLOCK = 1024
#: the same for the batched rows (ours, the SB3 adapter's and VMAS's), whose one joint
#: action already holds a whole batch
BATCHED_ACTION_BLOCK = 16


#: ``loop.send(seconds)`` -> ``(agent-steps, seconds)`` of one more timed slice, after
#: ``next(loop)`` primes it (the env is built, and its untimed first step taken, when the
#: loop is made)
Loop = Generator[tuple[int, float], float, None]


def _run_once(loop: Loop, seconds: float) -> tuple[int, float]:
    """One timed slice of ``seconds`` of a fresh ``loop``."""
    next(loop)
    try:
        return loop.send(seconds)
    finally:
        loop.close()


def _timed(step: Callable[[], int],
           around: Callable[[Callable[[], tuple[int, float]]], tuple[int, float]]
           | None = None) -> Loop:
    """The slices of every row: ``step()`` takes one step of a built env and returns the
    agent-steps it counts; a slice steps until its seconds are up. ``around`` runs each
    whole slice (VMAS: under its torch threads)."""
    def one_slice(seconds: float) -> tuple[int, float]:
        n = 0
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            n += step()
        return n, time.perf_counter() - t0

    seconds = yield 0, 0.0
    while True:
        seconds = yield (one_slice(seconds) if around is None
                         else around(lambda s=seconds: one_slice(s)))


def _parallel_env_loop(env: ParallelEnv, seed: int) -> Loop:
    """Slices of ``env`` under random actions, the live agents counted before each step.
    The actions are drawn uniformly in the first agent's action box, :data:`ACTION_BLOCK`
    joint actions ahead (float32 rows, one per possible agent), and cycled through; the
    ``i``-th live agent takes the ``i``-th row. Each slice goes on where the last one
    stopped."""
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    space = env.action_space(env.possible_agents[0])
    low, high = space.low, space.high
    block = rng.uniform(low, high, size=(ACTION_BLOCK, len(env.possible_agents),
                                         *low.shape)).astype(np.float32)
    joint = [list(rows) for rows in block]  # per step: the agents' action arrays
    env.step({a: env.action_space(a).sample() for a in env.agents})  # untimed: JIT/cache
    env.reset(seed=seed)
    k = 0

    def step() -> int:
        nonlocal k
        live = list(env.agents)  # a copy: counted before the step
        if not live:
            env.reset()
            return 0
        env.step(dict(zip(live, joint[k % ACTION_BLOCK], strict=False)))  # fewer live
        k += 1
        return len(live)

    return _timed(step)


def _parallel_env_steps(env: ParallelEnv, seconds: float, seed: int) -> tuple[int, float]:
    """``(agent-steps, seconds)`` of one slice of :func:`_parallel_env_loop`."""
    return _run_once(_parallel_env_loop(env, seed), seconds)


def _gymnasium_loop(config: Any, seed: int) -> Loop:
    import gymnasium

    from uav_timewindow_env import GYM_ID

    env = gymnasium.make(GYM_ID, preset=config)
    multi = env.unwrapped.multi
    rng = np.random.default_rng(seed)
    shape = env.action_space.shape
    block = list(rng.uniform(-1.0, 1.0, size=(ACTION_BLOCK, *shape)).astype(np.float32))
    env.reset(seed=seed)
    env.step(np.zeros(shape, dtype=np.float32))  # untimed; the env checker's first step
    env.reset(seed=seed)
    k = 0

    def step() -> int:
        nonlocal k
        live = len(multi.agents)  # UAVs flying before the step
        _, _, terminated, truncated, _ = env.step(block[k % ACTION_BLOCK])
        k += 1
        if terminated or truncated:
            env.reset()
        return live

    return _timed(step)


def _batched_loop(config, n_envs: int, seed: int, threads: int | None = None) -> Loop:
    from uav_timewindow_env import BatchedEnv

    rng = np.random.default_rng(seed)
    scenarios = [config.sample(rng) for _ in range(n_envs)]
    env = BatchedEnv(scenarios, threads=threads)
    u = env.n_uavs
    actions = rng.uniform(-1.0, 1.0, size=(BATCHED_ACTION_BLOCK, n_envs, u, 3))
    env.step(actions[0])  # untimed: the kernels' first call compiles or loads them
    env.reset(return_obs=False)
    k = 0

    def step() -> int:
        nonlocal k
        active = env.core.flying  # a new array: the UAVs flying before the step
        env.step(actions[k % BATCHED_ACTION_BLOCK])
        k += 1
        done = ~env.core.flying.any(axis=1)
        if done.any():
            env.reset(np.flatnonzero(done), return_obs=False)
        return int(active.sum())

    return _timed(step)


def _sb3_loop(config, n_scenarios: int, seed: int) -> Loop:
    from ..training.sb3_vec_env import UAVVecEnv

    venv = UAVVecEnv(n_scenarios, preset=config, seed=seed)
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1.0, 1.0, size=(BATCHED_ACTION_BLOCK, venv.num_envs, 3)
                          ).astype(np.float32)
    venv.reset()
    venv.step(actions[0])  # untimed
    k = 0

    def step() -> int:
        nonlocal k
        live = int(venv.batch.core.flying.sum())  # slots flying (not idle) before the step
        venv.step(actions[k % BATCHED_ACTION_BLOCK])
        k += 1
        return live

    return _timed(step)


def _on_torch_threads(threads: int) -> Callable[[Callable[[], Any]], Any]:
    """``on(fn)``: ``fn()`` with torch on ``threads`` threads, the process's own setting
    put back after (so the rows around it keep theirs)."""
    import torch

    def on(fn):
        before = torch.get_num_threads()
        torch.set_num_threads(threads)
        try:
            return fn()
        finally:
            torch.set_num_threads(before)

    return on


def _torchrl_loop(config, n_scenarios: int, seed: int, threads: int = 1,
                  redraw: bool = False) -> Loop:
    """Slices of :class:`~agents.training.torchrl_env.UAVTorchRLEnv` stepped as a TorchRL
    collector steps it (``step_and_maybe_reset``), torch on ``threads`` threads while a
    slice runs (as for VMAS: torch's own threads on a busy machine made its masked reset
    merge ten times slower here). ``redraw=False``: an ended scenario restarts, as in the
    ``BatchedEnv`` rows (the tensordict layer alone); ``True``: a new one is drawn, as in
    training."""
    import torch

    from ..training.torchrl_env import GROUP, UAVTorchRLEnv

    on_threads = _on_torch_threads(threads)
    env = UAVTorchRLEnv(n_scenarios, preset=config, seed=seed, redraw=redraw)
    rng = np.random.default_rng(seed)
    actions = torch.from_numpy(rng.uniform(-1.0, 1.0, size=(
        BATCHED_ACTION_BLOCK, n_scenarios, env.n_uavs, 3)).astype(np.float32))

    def first():
        td = env.reset()
        td[GROUP, "action"] = actions[0]
        return env.step_and_maybe_reset(td)[1]  # untimed

    td = on_threads(first)
    k = 0

    def step() -> int:
        nonlocal k, td
        live = int(env.batch.core.flying.sum())  # slots flying (not idle) before the step
        td[GROUP, "action"] = actions[k % BATCHED_ACTION_BLOCK]
        _, td = env.step_and_maybe_reset(td)
        k += 1
        return live

    return _timed(step, around=on_threads)


def _import_torchrl() -> Any | None:
    try:
        import torchrl
    except ImportError:
        return None
    return torchrl


def _import_mpe2() -> tuple[Any, str, str] | None:
    """``(module, name, mpe2 version)`` of MPE2's ``simple_spread`` (``v4``, else ``v3``),
    ``None`` when mpe2 is not installed."""
    try:
        import mpe2
    except ImportError:
        return None
    version = getattr(mpe2, "__version__", "?")
    for name in ("simple_spread_v4", "simple_spread_v3"):
        try:
            return importlib.import_module(f"mpe2.{name}"), name, version
        except ImportError:
            continue
    return None


def _import_vmas() -> Any | None:
    try:
        import vmas
    except ImportError:
        return None
    return vmas


def _vmas_loop(vmas: Any, n_envs: int, seed: int, threads: int) -> Loop:
    """Slices of VMAS's ``simple_spread``, torch on ``threads`` threads while a slice runs
    (and while it is built); the process's own setting is put back between slices, so
    the rows around it keep theirs. The random actions (VMAS's own
    ``get_random_action``, every environment and agent) are drawn when the env is built,
    :data:`BATCHED_ACTION_BLOCK` joint actions ahead, and cycled through, as the other
    rows draw theirs."""
    import torch

    on_threads = _on_torch_threads(threads)

    def build():
        env = vmas.make_env("simple_spread", num_envs=n_envs, device="cpu",
                            continuous_actions=True, n_agents=4, max_steps=25, seed=seed)
        env.reset()
        env.step([env.get_random_action(a) for a in env.agents])  # untimed
        env.reset()
        block = [[env.get_random_action(a) for a in env.agents]
                 for _ in range(BATCHED_ACTION_BLOCK)]
        return env, block

    env, block = on_threads(build)
    k = 0

    def step() -> int:
        nonlocal k
        live = len(env.agents) * n_envs  # every environment runs until all end
        _, _, dones, _ = env.step(block[k % BATCHED_ACTION_BLOCK])
        k += 1
        if bool(dones.any()):
            if bool(dones.all()):
                env.reset()
            else:
                for i in torch.nonzero(dones).flatten().tolist():
                    env.reset_at(i)
        return live

    return _timed(step, around=on_threads)


# ---------------------------------------------------------------------- start-up

_START = """
import time
t0 = time.perf_counter()
import uav_timewindow_env as U
env = U.parallel_env(preset={preset!r})
env.reset(seed=0)
env.step({{a: env.action_space(a).sample() for a in env.agents}})  # float32, as policies give
print("START", time.perf_counter() - t0, U.__file__)
"""


def _start_time(cache_dir: str | os.PathLike, preset: str = "paper",
                extra_env: dict[str, str] | None = None) -> float:
    """Seconds a fresh process takes to import the package (the copy this process
    imported), build the env, reset it and step it once, with ``NUMBA_CACHE_DIR`` set to
    ``cache_dir``; timed inside that process."""
    import uav_timewindow_env

    package = Path(uav_timewindow_env.__file__).parent
    path = os.pathsep.join(p for p in (str(package.parent), os.environ.get("PYTHONPATH"))
                           if p)
    env = {**os.environ, "PYTHONPATH": path, "NUMBA_CACHE_DIR": str(cache_dir),
           **(extra_env or {})}
    res = subprocess.run([sys.executable, "-c", _START.format(preset=preset)],
                         capture_output=True, text=True, env=env, cwd=package.parent,
                         timeout=1800)
    if res.returncode != 0:
        raise RuntimeError(f"the start-up process failed:\n{res.stderr}")
    seconds, where = res.stdout.split("START", 1)[1].split()
    if Path(where).parent != package:
        raise RuntimeError(f"the start-up process imported {where}, not {package}")
    return float(seconds)


# ---------------------------------------------------------------------- bench env


def bench_env(
    preset: str = "paper",
    batch_sizes: tuple[int, ...] = (1, 64, 1024),
    seconds: float = 3.0,
    seed: int = 0,
    *,
    threads: int = 1,
    sb3_scenarios: int = 16,
    vmas_envs: int = 1024,
    torchrl_envs: int = 1024,
    startup: bool = True,
    rounds: int = 5,
) -> EnvReport:
    """Run the env benchmark (see the module docstring).

    :param seconds: measured time per row, in ``rounds`` slices.
    :param rounds: the rows run interleaved, ``seconds / rounds`` each per round, so a
        change of the machine's speed during the run (single runs here moved by 30% on
        unchanged code) weighs on every row alike and not on one row's ratio.

    :param threads: numba threads for the extra parallel-kernel rows (1: none) and torch
        threads for VMAS; every other row of ours runs the default, serial kernels.
    :param startup: also time a cold and a warm start in fresh processes.
    """
    from uav_timewindow_env import make_config
    from uav_timewindow_env.threads import check_threads

    check_threads(threads)  # before any measurement
    if isinstance(rounds, bool) or not isinstance(rounds, int) or rounds < 1:
        raise ValueError(f"rounds must be an integer >= 1, got {rounds!r}")
    config = make_config(preset)
    report = EnvReport()
    loops = _our_loops(config, batch_sizes, seed, threads)
    loops += _peer_loops(report, config, seed, sb3_scenarios, vmas_envs, threads,
                         torchrl_envs)
    totals = _run_interleaved(loops, seconds, rounds)
    report.rows = [EnvRow(name, None, "not installed") if loop is None
                   else EnvRow(name, totals[name][0] / totals[name][1])
                   for name, loop in loops]
    if startup:
        report.cold_start, report.warm_start = _cold_and_warm_start(preset)
    return report


def _our_loops(config, batch_sizes: tuple[int, ...], seed: int, threads: int
               ) -> list[tuple[str, Loop | None]]:
    """The rows of ours, built: the floor, the PettingZoo env, the Gymnasium view, the
    batched env at each batch size, and (``threads > 1``) the batch sizes that run the
    parallel kernels on ``threads`` threads."""
    from uav_timewindow_env import parallel_env
    from uav_timewindow_env.threads import PARALLEL_MIN_BATCH

    loops: list[tuple[str, Loop | None]] = [
        ("floor: a ParallelEnv with our API contract, no physics",
         _parallel_env_loop(FloorEnv(config), seed)),
        ("PettingZoo env (parallel_env)", _parallel_env_loop(parallel_env(preset=config), seed)),
        ("Gymnasium view (gymnasium.make)", _gymnasium_loop(config, seed)),
    ]
    loops += [(f"BatchedEnv B={b}", _batched_loop(config, b, seed)) for b in batch_sizes]
    if threads > 1:
        loops += [(f"BatchedEnv B={b}, {threads} threads (prange)",
                   _batched_loop(config, b, seed, threads=threads))
                  for b in batch_sizes if b >= PARALLEL_MIN_BATCH]
    return loops


def _peer_loops(report: EnvReport, config, seed: int, sb3_scenarios: int, vmas_envs: int,
                threads: int, torchrl_envs: int = 1024) -> list[tuple[str, Loop | None]]:
    """The rows of the SB3 adapter, the TorchRL env, MPE2 and VMAS, built; a ``None`` loop
    for each one not installed, with its loud line added to ``report.missing``. Sets
    ``report.reference`` to the MPE2 row's name when MPE2 is installed."""
    loops: list[tuple[str, Loop | None]] = []
    name = f"SB3 adapter UAVVecEnv.step ({sb3_scenarios} scenarios)"
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        loops.append((name, None))
        report.missing.append(
            "!!! stable-baselines3 is NOT INSTALLED: no SB3 adapter row"
            " (pip install 'uav-timewindow[rl]')")
    else:
        loops.append((name, _sb3_loop(config, sb3_scenarios, seed)))
    names = [(f"TorchRL env UAVTorchRLEnv B={torchrl_envs} (step_and_maybe_reset,"
              f" {threads} torch thread(s), {what})", redraw)
             for what, redraw in (("ended scenarios restart", False),
                                  ("new scenarios drawn", True))]
    if _import_torchrl() is None:
        loops += [(name, None) for name, _ in names]
        report.missing.append(
            "!!! torchrl is NOT INSTALLED: no TorchRL env rows (pip install"
            " 'uav-timewindow[marl]')")
    else:
        loops += [(name, _torchrl_loop(config, torchrl_envs, seed, threads, redraw))
                  for name, redraw in names]
    found = _import_mpe2()
    if found is None:
        loops.append(("MPE2 simple_spread (continuous)", None))
        report.missing.append(
            f"!!! mpe2 is NOT INSTALLED: no MPE2 row and no ratios ({INSTALL_HINT})")
    else:
        module, version_name, version = found
        name = f"MPE2 {version_name} (continuous, 3 agents; mpe2 {version})"
        loops.append((name, _parallel_env_loop(module.parallel_env(continuous_actions=True),
                                               seed)))
        report.reference = name
    vmas = _import_vmas()
    name = f"VMAS simple_spread B={vmas_envs} (torch CPU, {threads} thread(s), 4 agents)"
    if vmas is None:
        loops.append((name, None))
        report.missing.append(f"!!! vmas is NOT INSTALLED: no VMAS row ({INSTALL_HINT})")
    else:
        loops.append((name, _vmas_loop(vmas, vmas_envs, seed, threads)))
    return loops


def _run_interleaved(loops: list[tuple[str, Loop | None]], seconds: float, rounds: int
                     ) -> dict[str, list]:
    """``{name: [agent-steps, seconds]}`` of every built loop, after ``rounds`` rounds in
    which each loop runs one slice of ``seconds / rounds`` in turn (a drift of the
    machine's speed meets every row alike). The loops are closed after."""
    live = [(name, loop) for name, loop in loops if loop is not None]
    for _, loop in live:  # every env is built by now: ready the slices
        next(loop)
    totals = {name: [0, 0.0] for name, _ in live}
    try:
        for _ in range(rounds):
            for name, loop in live:
                n, elapsed = loop.send(seconds / rounds)
                totals[name][0] += n
                totals[name][1] += elapsed
    finally:
        for _, loop in live:
            loop.close()
    return totals


def _cold_and_warm_start(preset: str) -> tuple[float, float]:
    """Seconds of a fresh process's start (:func:`_start_time`) with an empty numba cache
    and then with the cache that first start filled."""
    with tempfile.TemporaryDirectory(prefix="uav_tw_numba_cache_") as cache:
        cold = _start_time(cache, preset)
        return cold, _start_time(cache, preset)


def format_env_report(report: EnvReport) -> str:
    """Markdown tables of the rates (with the ratio to MPE2 when it was measured) and of
    the start-up times, after a loud line per peer not installed."""
    lines = list(report.missing)
    if lines:
        lines.append("")
    ref = report.rate(report.reference) if report.reference else None
    if ref:
        lines += ["| what | agent-steps/s | x MPE2 |", "|---|---:|---:|"]
    else:
        lines += ["| what | agent-steps/s |", "|---|---:|"]
    for row in report.rows:
        cells = [row.name, "NOT INSTALLED" if row.rate is None else f"{row.rate:,.0f}"]
        if ref:
            cells.append("" if row.rate is None else f"{row.rate / ref:.2f}")
        lines.append("| " + " | ".join(cells) + " |")
    if report.cold_start is not None:
        lines += ["", "| start of a fresh process (import, parallel_env, reset, step) | s |",
                  "|---|---:|",
                  f"| cold: empty numba cache (compiles the kernels) | {report.cold_start:.1f} |",
                  f"| warm: the cache the cold start filled | {report.warm_start:.1f} |"]
    return "\n".join(lines)
