"""``uav-tw bench rl``: PPO training agent-steps per second; a measurement, never a timed
test.

``bench rl`` measures PPO training agent-steps per second through our SB3 adapter next to
SuperSuit's route (:func:`bench_rl`), or, with ``--engine rllib``, RLlib's PPO on both routes
(the batched core and the PettingZoo env) for each count of remote env runners
(``--env-runners``, default 0 and 2) and of scenarios per env runner (``--envs-per-runner``)
next to our adapter, with RLlib's fixed start-up cost (:func:`bench_rllib`).
"""

from __future__ import annotations

import time

__all__ = ["bench_rl", "bench_rllib"]


def bench_rl(total_steps: int = 32_768, n_envs: int = 64, n_steps: int = 64,
             batch_size: int = 2048, seed: int = 0, supersuit: bool = True,
             n_epochs: int = 5, net_arch: tuple[int, ...] = (128, 128),
             ) -> dict[str, float | None]:
    """PPO training agent-steps/s through our adapter and through SuperSuit +
    ``black_death_v3``, same env, same PPO as ``uav-tw train`` builds it: the trainer's
    ``net_arch`` MLP (default ``(128, 128)``; SB3's own default is ``(64, 64)``, about
    half the update's cost) behind ``VecNormalize`` (observations and rewards), ``n_envs``
    scenarios of 4 UAVs each stepped ``n_steps`` a rollout, ``n_epochs`` passes in
    minibatches of ``batch_size``, ``torch.set_num_threads(1)``; measured one after the
    other in this process.

    :returns: ``{"ours": rate, "supersuit": rate or None when not installed or not
        asked for}``.
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from ..training.sb3_vec_env import UAVVecEnv

    torch.set_num_threads(1)
    settings = {"n_steps": n_steps, "batch_size": batch_size, "n_epochs": n_epochs,
                "device": "cpu", "verbose": 0,
                "policy_kwargs": {"net_arch": [int(h) for h in net_arch]}}

    def rate(venv, **extra) -> float:
        model = PPO("MlpPolicy", VecNormalize(venv, gamma=0.99), **settings, **extra)
        start = time.perf_counter()
        model.learn(total_steps)
        return model.num_timesteps / (time.perf_counter() - start)

    rates: dict[str, float | None] = {"ours": rate(UAVVecEnv(n_envs, seed=seed), seed=seed)}
    if not supersuit:
        rates["supersuit"] = None
        return rates
    try:
        from ..training.supersuit_route import make_supersuit_vec_env

        venv = make_supersuit_vec_env(n_envs)
    except ImportError:
        rates["supersuit"] = None
    else:
        rates["supersuit"] = rate(venv)  # unseeded: the route cannot be seeded
    return rates


def bench_rllib(total_steps: int = 32_768, runners: tuple[int, ...] = (0, 2),
                batch_size: int = 2048, seed: int = 0, ray_address: str | None = None,
                envs_per_runner: tuple[int, ...] = (64,), train_batch_size: int = 16_384,
                n_epochs: int = 5,
                setups: tuple[tuple[str, int, int], ...] | None = None,
                routes: tuple[str, ...] = ("batched", "pettingzoo"),
                ) -> dict[tuple[str, int, int], dict[str, float]]:
    """RLlib PPO training agent-steps/s (one shared policy, observations normalised as in
    training) for each ``(route, remote env runners, scenarios per env runner)`` setup,
    one after the other in this process: the batched route
    (:class:`agents.training.rllib_batched.BatchedEnvRunner`) and the PettingZoo route
    (:class:`agents.training.rllib_env.RLlibUAVEnv`), with the settings of
    :func:`bench_rl` where RLlib has them (``train_batch_size`` agent-steps per iteration,
    :func:`bench_rl`'s ``n_steps * n_envs * 4`` UAVs; minibatch ``batch_size``;
    ``n_epochs``; the default ``(128, 128)`` MLP; observations and rewards normalised
    as the trainer's defaults do; ``torch.set_num_threads(1)``).

    :param setups: the ``(route, runners, envs)`` triples to time; default: every route
        of ``routes`` with every runner count of ``runners`` and every count of
        ``envs_per_runner``.
    :returns: per ``(route, runners, envs)`` ``{"rate": agent-steps/s over the training
        iterations, "startup": seconds to build the algorithm (its env runners included),
        "ray_init": seconds to start or join Ray (the first entry only; 0 after)}``.
    """
    import ray
    import torch

    from baselines.runs.ray_backend import start_ray

    from ..training.rllib_ppo import RLlibTrainConfig, _agent_steps, require_rllib

    require_rllib()
    if setups is None:
        setups = tuple((r, n, e) for r in routes for n in runners for e in envs_per_runner)
    torch.set_num_threads(1)
    results: dict[tuple[str, int, int], dict[str, float]] = {}
    start = time.perf_counter()
    started = start_ray(ray_address, max([2, *(n for _, n, _ in setups)]))
    ray_init = time.perf_counter() - start
    try:
        for route, n, envs in setups:
            config = RLlibTrainConfig(train_batch_size=train_batch_size,
                                      batch_size=batch_size, n_epochs=n_epochs, seed=seed,
                                      num_env_runners=n, num_envs_per_env_runner=envs,
                                      route=route)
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
            results[(route, n, envs)] = {"rate": rate, "startup": startup,
                                         "ray_init": ray_init}
            ray_init = 0.0
    finally:
        if started:
            ray.shutdown()
    return results
