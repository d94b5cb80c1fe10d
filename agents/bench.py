"""Benchmarks (``uav-tw bench ...``): measurements, never timed tests.

``bench env`` measures, side by side in one run, agent-steps per second of: the PettingZoo
env (random actions, every live UAV counts as one agent-step), the batched task
(:class:`~uav_timewindow_env.BatchedEnv`: core, observations and rewards) at several batch
sizes with every slot reset when its scenario ends, and MPE2's ``simple_spread_v3`` with
continuous actions when ``mpe2`` is installed (the ``bench`` extra).

``bench rl`` measures PPO training agent-steps per second through our SB3 adapter next to
SuperSuit's route (:func:`bench_rl`), or, with ``--engine rllib``, RLlib's PPO with 0 and
2 remote env runners next to our adapter, with RLlib's fixed start-up cost
(:func:`bench_rllib`).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

__all__ = ["bench_env", "bench_rl", "bench_rllib"]


def _pettingzoo_rate(make_env, seconds: float, seed: int) -> float:
    env = make_env()
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    env.step({a: np.zeros(3, dtype=np.float32) for a in env.agents})  # untimed: JIT/cache
    env.reset(seed=seed)
    n = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        if not env.agents:
            env.reset()
            continue
        live = env.agents
        acts = rng.uniform(-1.0, 1.0, size=(len(live), 3)).astype(np.float32)
        env.step({a: acts[i] for i, a in enumerate(live)})
        n += len(live)
    return n / (time.perf_counter() - t0)


def _mpe2_rate(seconds: float, seed: int) -> float | None:
    try:
        from mpe2 import simple_spread_v3
    except ImportError:
        return None
    env = simple_spread_v3.parallel_env(continuous_actions=True)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    n = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        if not env.agents:
            env.reset()
            continue
        live = env.agents
        shape = env.action_space(live[0]).shape
        acts = rng.uniform(0.0, 1.0, size=(len(live), *shape)).astype(np.float32)
        env.step({a: acts[i] for i, a in enumerate(live)})
        n += len(live)
    return n / (time.perf_counter() - t0)


def _batched_rate(config, n_envs: int, seconds: float, seed: int) -> float:
    from uav_timewindow_env import BatchedEnv

    rng = np.random.default_rng(seed)
    scenarios = [config.sample(rng) for _ in range(n_envs)]
    env = BatchedEnv(scenarios)
    u = env.n_uavs
    actions = rng.uniform(-1.0, 1.0, size=(16, n_envs, u, 3))
    env.step(actions[0])  # untimed: the kernels' first call compiles or loads them
    env.reset(return_obs=False)
    n = 0
    k = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        active = env.core.flying
        env.step(actions[k % 16])
        n += int(active.sum())
        k += 1
        done = ~env.core.flying.any(axis=1)
        if done.any():
            env.reset(np.flatnonzero(done), return_obs=False)
    return n / (time.perf_counter() - t0)


def bench_env(
    preset: str = "paper",
    batch_sizes: tuple[int, ...] = (1, 64, 1024),
    seconds: float = 3.0,
    seed: int = 0,
) -> dict[str, Any]:
    """Run the env benchmark and return the rates (agent-steps/s) by name."""
    from uav_timewindow_env import make_config, parallel_env

    config = make_config(preset)
    rates: dict[str, Any] = {}
    rates["pettingzoo"] = _pettingzoo_rate(lambda: parallel_env(config=config), seconds, seed)
    for b in batch_sizes:
        rates[f"batched B={b}"] = _batched_rate(config, b, seconds, seed)
    rates["mpe2 simple_spread_v3"] = _mpe2_rate(seconds, seed)
    return rates


def format_env_report(rates: dict[str, Any]) -> str:
    """A Markdown table of the rates with ratios to MPE2 (when measured)."""
    mpe = rates.get("mpe2 simple_spread_v3")
    lines = ["| what | agent-steps/s | x MPE2 |", "|---|---:|---:|"]
    for name, rate in rates.items():
        if rate is None:
            lines.append(f"| {name} | not installed (pip install 'uav-timewindow[bench]') | |")
            continue
        ratio = f"{rate / mpe:.1f}" if mpe else "n/a"
        lines.append(f"| {name} | {rate:,.0f} | {ratio} |")
    return "\n".join(lines)


def bench_rl(total_steps: int = 32_768, n_envs: int = 16, n_steps: int = 128,
             batch_size: int = 2048, seed: int = 0,
             supersuit: bool = True) -> dict[str, float | None]:
    """PPO training agent-steps/s through our adapter and through SuperSuit +
    ``black_death_v3``, same env, same PPO settings (``n_envs`` scenarios of 4 UAVs each,
    ``torch.set_num_threads(1)``), measured one after the other in this process.

    :returns: ``{"ours": rate, "supersuit": rate or None when not installed or not
        asked for}``.
    """
    import torch
    from stable_baselines3 import PPO

    from .sb3_vec_env import UAVVecEnv

    torch.set_num_threads(1)
    settings = {"n_steps": n_steps, "batch_size": batch_size, "n_epochs": 5, "device": "cpu",
                "verbose": 0}

    def rate(venv, **extra) -> float:
        model = PPO("MlpPolicy", venv, **settings, **extra)
        start = time.perf_counter()
        model.learn(total_steps)
        return model.num_timesteps / (time.perf_counter() - start)

    rates: dict[str, float | None] = {"ours": rate(UAVVecEnv(n_envs, seed=seed), seed=seed)}
    if not supersuit:
        rates["supersuit"] = None
        return rates
    try:
        from .supersuit_route import make_supersuit_vec_env

        venv = make_supersuit_vec_env(n_envs)
    except ImportError:
        rates["supersuit"] = None
    else:
        rates["supersuit"] = rate(venv)  # unseeded: the route cannot be seeded
    return rates


def bench_rllib(total_steps: int = 32_768, runners: tuple[int, ...] = (0, 2),
                batch_size: int = 2048, seed: int = 0,
                ray_address: str | None = None) -> dict[int, dict[str, float]]:
    """RLlib PPO training agent-steps/s on the PettingZoo env
    (:class:`agents.rllib_env.RLlibUAVEnv`, one shared policy) for each number of remote
    env runners in ``runners``, one after the other in this process, with the settings of
    :func:`bench_rl` where RLlib has them (minibatch ``batch_size``, 5 epochs, the default
    ``(128, 128)`` MLP, ``torch.set_num_threads(1)``) and 4,096 env steps per iteration.

    :returns: per runner count ``{"rate": agent-steps/s over the training iterations,
        "startup": seconds to build the algorithm (its env runners included),
        "ray_init": seconds to start or join Ray (the first entry only; 0 after)}``.
    """
    import ray
    import torch

    from baselines.ray_backend import start_ray

    from .rllib_ppo import RLlibTrainConfig, _agent_steps, require_rllib

    require_rllib()
    torch.set_num_threads(1)
    results: dict[int, dict[str, float]] = {}
    start = time.perf_counter()
    started = start_ray(ray_address, max([2, *runners]))
    ray_init = time.perf_counter() - start
    try:
        for n in runners:
            config = RLlibTrainConfig(train_batch_size=4096, batch_size=batch_size,
                                      n_epochs=5, seed=seed, num_env_runners=n)
            t0 = time.perf_counter()
            algo = config.algorithm_config().build_algo()
            startup = time.perf_counter() - t0
            steps = 0
            try:
                t0 = time.perf_counter()
                while steps < total_steps:
                    steps += _agent_steps(algo.train())
                rate = steps / (time.perf_counter() - t0)
            finally:
                algo.stop()
            results[n] = {"rate": rate, "startup": startup, "ray_init": ray_init}
            ray_init = 0.0
    finally:
        if started:
            ray.shutdown()
    return results
