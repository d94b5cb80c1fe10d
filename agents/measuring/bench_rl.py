"""``uav-tw bench rl``: PPO training agent-steps per second; a measurement, never a timed
test.

``bench rl`` measures PPO training agent-steps per second through our SB3 adapter next to
SuperSuit's route (:func:`bench_rl`), or, with ``--engine rllib``, RLlib's PPO on both routes
(the batched core and the PettingZoo env) for each count of remote env runners
(``--env-runners``, default 0 and 2) and of scenarios per env runner (``--envs-per-runner``),
interleaved round by round with our adapter's row, with each row's start-up cost
(:func:`bench_rllib`). Every row is the same PPO: the trainer's (128, 128) MLP, observations
and rewards normalised, the same iteration, minibatch and epochs.
"""

from __future__ import annotations

import time
from typing import Any

from ..training.ppo_settings import PPOSettings

__all__ = ["bench_rl", "bench_rllib"]


def bench_rl(total_steps: int = 32_768, n_envs: int = 64, n_steps: int = 64,
             batch_size: int = 2048, seed: int = 0, supersuit: bool = True,
             n_epochs: int = 3, net_arch: tuple[int, ...] = PPOSettings.net_arch,
             ) -> dict[str, float | None]:
    """PPO training agent-steps/s through our adapter and through SuperSuit +
    ``black_death_v3``, same env, with the network and normalisation ``uav-tw train``
    builds: the ``net_arch`` MLP (default: the trainers' shared ``PPOSettings.net_arch``,
    ``(128, 128)``; SB3's own default, ``(64, 64)``, costs about half the update) behind
    ``VecNormalize`` (observations and rewards); SB3's step size and initial action
    noise (neither changes the cost); ``n_envs`` scenarios of 4 UAVs each stepped
    ``n_steps`` a rollout, ``n_epochs`` passes in minibatches of ``batch_size``,
    ``torch.set_num_threads(1)``; measured one after the other in this process.

    :returns: ``{"ours": rate, "supersuit": rate or None when not installed or not
        asked for}``.
    """
    import torch

    torch.set_num_threads(1)

    def rate(venv=None, seed=None) -> float:
        model = _sb3_model(n_envs, n_steps, batch_size, n_epochs, net_arch, seed, venv)
        start = time.perf_counter()
        model.learn(total_steps)
        return model.num_timesteps / (time.perf_counter() - start)

    rates: dict[str, float | None] = {"ours": rate(seed=seed)}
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


def _sb3_model(n_envs: int, n_steps: int, batch_size: int, n_epochs: int,
               net_arch: tuple[int, ...], seed: int | None, venv=None):
    """The PPO of :func:`bench_rl`'s rows on ``venv`` (default: our adapter with
    ``n_envs`` scenarios)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from ..training.sb3_vec_env import UAVVecEnv

    venv = UAVVecEnv(n_envs, seed=seed) if venv is None else venv
    return PPO("MlpPolicy", VecNormalize(venv, gamma=0.99), n_steps=n_steps,
               batch_size=batch_size, n_epochs=n_epochs, device="cpu", verbose=0,
               policy_kwargs={"net_arch": [int(h) for h in net_arch]},
               **({} if seed is None else {"seed": seed}))


def bench_rllib(total_steps: int = 32_768, runners: tuple[int, ...] = (0, 2),
                batch_size: int = 2048, seed: int = 0, ray_address: str | None = None,
                envs_per_runner: tuple[int, ...] = (64,), n_envs: int = 64,
                n_steps: int = 64, n_epochs: int = 3, rounds: int = 3,
                setups: tuple[tuple[str, int, int], ...] | None = None,
                routes: tuple[str, ...] = ("batched", "pettingzoo"),
                ) -> dict[tuple[str, int, int], dict[str, float]]:
    """RLlib PPO training rates (one shared policy, observations and rewards
    normalised as the trainer's defaults do) for each ``(route, remote env runners,
    scenarios per env runner)`` setup, **interleaved** with our SB3 adapter's row (the
    PPO of :func:`bench_rl`, ``n_envs`` scenarios x ``n_steps``): every row is built
    first and trains one warm-up iteration, then ``rounds`` rounds each train every row
    in turn for ``total_steps / rounds`` agent-steps (at least one iteration), so a
    machine whose speed drifts (other jobs, frequency) slows every row alike. The
    routes: the batched one (:class:`agents.training.rllib_batched.BatchedEnvRunner`)
    and the PettingZoo one (:class:`agents.training.rllib_env.RLlibUAVEnv`). Same PPO on
    every row: ``n_envs * n_steps * 4`` agent-steps an iteration, minibatch
    ``batch_size``, ``n_epochs``, the default ``(128, 128)`` MLP,
    ``torch.set_num_threads(1)``.

    **Two rates.** ``rate`` counts the samples each learner trains on per second: SB3's
    timesteps, which include the adapter's idle slots (a UAV that has ended, waiting for
    the others of its scenario, :mod:`agents.training.sb3_vec_env`), and RLlib's agent
    steps, which do not. ``live_rate`` counts only the steps of UAVs still flying (what
    the PettingZoo env and RLlib call agent-steps), so it compares the experience each
    gathers. The idle share depends on the policy: 45% of the adapter's samples were
    idle in the bench's first 100,000 steps of a fresh policy and 14-17% over a default
    3M-step SB3 training (training seeds 0-2, measured 2026-12-24), so ``live_rate``
    from a fresh policy favours RLlib more than a whole training does
    (docs/cluster.md).

    :param setups: the ``(route, runners, envs)`` triples to time; default: every route
        of ``routes`` with every runner count of ``runners`` and every count of
        ``envs_per_runner``.
    :returns: per row, keyed ``("sb3", 0, n_envs)`` for the adapter and ``(route,
        runners, envs)`` for RLlib: ``{"rate": learner samples/s over the timed
        iterations, "live_rate": UAV-steps of flying UAVs/s, "live_share": their share
        of the samples,
        "low"/"high": the slowest and fastest round's rate, "startup": seconds to build
        the row (RLlib: its env runners included), "ray_init": seconds to start or join
        Ray (the first RLlib row only; 0 elsewhere)}``.
    """
    import ray
    import torch

    from baselines.runs.ray_backend import start_ray

    from ..training.rllib_ppo import RLlibTrainConfig, _agent_steps, require_rllib

    require_rllib()
    if setups is None:
        setups = tuple((r, n, e) for r in routes for n in runners for e in envs_per_runner)
    iteration = n_envs * n_steps * 4
    torch.set_num_threads(1)
    start = time.perf_counter()
    # every row's env runners live at once: Ray must see a CPU for each
    started = start_ray(ray_address, max([2, sum(n for _, n, _ in setups)]))
    ray_init = time.perf_counter() - start
    rows: dict[tuple[str, int, int], dict[str, Any]] = {}
    try:
        t0 = time.perf_counter()
        model = _sb3_model(n_envs, n_steps, batch_size, n_epochs, PPOSettings.net_arch,
                           seed)

        adapter = model.get_env().venv  # the UAVVecEnv under VecNormalize

        def sb3_iteration() -> tuple[int, int]:
            before, live = model.num_timesteps, adapter.live_steps
            model.learn(iteration, reset_num_timesteps=False)
            return model.num_timesteps - before, adapter.live_steps - live

        rows[("sb3", 0, n_envs)] = {"train": sb3_iteration,
                                    "startup": time.perf_counter() - t0, "ray_init": 0.0}
        for route, n, envs in setups:
            config = RLlibTrainConfig(train_batch_size=iteration, batch_size=batch_size,
                                      n_epochs=n_epochs, seed=seed, num_env_runners=n,
                                      num_envs_per_env_runner=envs, route=route)
            t0 = time.perf_counter()
            algo = config.algorithm_config().build_algo()
            rows[(route, n, envs)] = {"algo": algo, "startup": time.perf_counter() - t0,
                                      "ray_init": ray_init,
                                      "train": lambda a=algo: (_agent_steps(a.train()),) * 2}
            ray_init = 0.0
        for row in rows.values():  # warm-up: first-call costs stay out of the rates
            row["train"]()
            row["steps"], row["live"], row["seconds"], row["rounds"] = 0, 0, 0.0, []
        share = max(1, total_steps // rounds)
        for _ in range(rounds):
            for row in rows.values():
                steps = live = 0
                t0 = time.perf_counter()
                while steps < share:
                    samples, flown = row["train"]()
                    steps += samples
                    live += flown
                seconds = time.perf_counter() - t0
                row["steps"] += steps
                row["live"] += live
                row["seconds"] += seconds
                row["rounds"].append(steps / seconds)
    finally:
        for row in rows.values():
            if "algo" in row:
                row["algo"].stop()
        if started:
            ray.shutdown()
    return {key: {"rate": r["steps"] / r["seconds"], "live_rate": r["live"] / r["seconds"],
                  "live_share": r["live"] / r["steps"], "low": min(r["rounds"]),
                  "high": max(r["rounds"]), "startup": r["startup"],
                  "ray_init": r["ray_init"]} for key, r in rows.items()}
