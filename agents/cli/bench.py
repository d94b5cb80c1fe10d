"""``uav-tw bench env|rl|optimizers|soak``: the benchmarks of :mod:`agents.measuring` (the
env's agent-steps/s next to MPE2 and VMAS, PPO's through our adapter next to SuperSuit or
RLlib, our optimisers next to their peers) and the soak test."""

from __future__ import annotations

import argparse
import time

from .arg_types import (
    batch_sizes,
    non_negative_int,
    positive_float,
    positive_int,
    positive_ints,
    runner_counts,
)
from .errors import CommandError
from .extras import require

__all__ = ["NAME", "add_parser", "check", "run"]

NAME = "bench"


def add_parser(subparsers) -> argparse.ArgumentParser:
    from uav_timewindow_env.scenario import PRESETS

    bench = subparsers.add_parser(NAME, help="benchmarks")
    targets = bench.add_subparsers(dest="target", required=True, metavar="TARGET")
    env = targets.add_parser("env", help="env agent-steps/s next to MPE2")
    env.add_argument("--task", "--preset", dest="preset", choices=PRESETS, default="paper",
                     help="the task (uav_timewindow_env.TASKS; --preset: its older name)")
    env.add_argument("--seconds", type=positive_float, default=3.0,
                     help="measured time per row, over all rounds")
    env.add_argument("--rounds", type=positive_int, default=5,
                     help="the rows run interleaved, --seconds/--rounds each per round")
    env.add_argument("--batch-sizes", type=batch_sizes, default=(1, 64, 1024), metavar="N,N",
                     help="comma-separated BatchedEnv batch sizes, one row each")
    env.add_argument("--seed", type=non_negative_int, default=0,
                     help="seed of the scenarios and the random actions")
    env.add_argument("--threads", type=positive_int, default=1,
                     help="numba threads for extra parallel-kernel rows (B >= 256) and torch"
                          " threads for VMAS (default: 1, serial kernels only)")
    env.add_argument("--sb3-scenarios", type=positive_int, default=16,
                     help="scenarios of the SB3 adapter row")
    env.add_argument("--vmas-envs", type=positive_int, default=1024,
                     help="VMAS environments (batch size)")
    env.add_argument("--torchrl-envs", type=positive_int, default=1024,
                     help="scenarios of the TorchRL env row (its batch size)")
    env.add_argument("--no-startup", action="store_true",
                     help="skip the cold and warm start timings (fresh processes)")

    rl = targets.add_parser("rl", help="PPO agent-steps/s: our adapter vs SuperSuit or RLlib")
    rl.add_argument("--steps", type=positive_int, default=32_768, help="PPO timesteps")
    rl.add_argument("--n-envs", type=positive_int, default=64,
                    help="scenarios of the SB3 adapter (uav-tw train's default)")
    rl.add_argument("--n-steps", type=positive_int, default=64,
                    help="SB3 rollout steps; RLlib samples the same n-envs x n-steps x 4"
                         " agent-steps an iteration")
    rl.add_argument("--batch-size", type=positive_int, default=2048,
                    help="PPO minibatch (learner samples), both engines; at most"
                         " n-envs x n-steps x 4")
    rl.add_argument("--n-epochs", type=positive_int, default=3,
                    help="PPO passes over each iteration's batch, both engines (default"
                         " %(default)s: uav-tw train's on both)")
    rl.add_argument("--engine", choices=("sb3", "rllib"), default="sb3",
                    help="sb3: our adapter next to SuperSuit; rllib: RLlib PPO with"
                         " --env-runners next to our adapter (the rllib extra), in"
                         " learner samples/s and flying UAV-steps/s (SB3's samples"
                         " include idle slots)")
    rl.add_argument("--env-runners", type=runner_counts, default=(0, 2), metavar="N,N",
                    help="rllib: comma-separated remote env runner counts")
    rl.add_argument("--envs-per-runner", type=positive_ints, default=(64,), metavar="N,N",
                    help="rllib: comma-separated counts of scenarios per env runner, each"
                         " timed with every --env-runners count")
    rl.add_argument("--rounds", type=positive_int, default=3,
                    help="rllib: rounds in which every row trains in turn (interleaved)")
    rl.add_argument("--ray-address", default=None,
                    help="rllib: an existing Ray cluster (default: start a local instance)")
    rl.add_argument("--seed", type=non_negative_int, default=0, help="PPO and scenario seed")

    opt = targets.add_parser(
        "optimizers", help="our five optimisers next to pyswarms, niapy and pymoo")
    opt.add_argument("--evals", type=positive_int, default=10_000, help="budget per run")
    opt.add_argument("--pop-size", type=positive_int, default=100, help="population size")
    opt.add_argument("--seeds", type=positive_int, default=5, help="runs per entry (median)")
    opt.add_argument("--problems", default="path,rastrigin30",
                     help="comma-separated: path, rastrigin30")
    opt.add_argument("--no-peers", action="store_true", help="only our optimisers")

    soak = targets.add_parser(
        "soak", help="random UAV-steps through BatchedEnv and the PettingZoo env, every"
                     " observation, reward and kinematic limit checked (exit 1 on a violation)")
    soak.add_argument("--batched-steps", type=non_negative_int, default=1_000_000,
                      help="UAV-steps through BatchedEnv (0 skips the phase)")
    soak.add_argument("--env-steps", type=non_negative_int, default=20_000,
                      help="UAV-steps through the PettingZoo env (0 skips the phase)")
    soak.add_argument("--seed", type=non_negative_int, default=0,
                      help="seed of the scenarios and the random actions (with --fuzz: of the"
                           " generated cases)")
    soak.add_argument("--faults", action="store_true",
                      help="instead: kill -9 / resume of tiny reproduce, evaluate and train"
                           " runs in a temporary folder, compared with uninterrupted runs")
    soak.add_argument("--fuzz", type=positive_int, default=None, metavar="N",
                      help="instead: N generated cases through the front doors (scenario"
                           " config, make_config, reset, actions, every subcommand's"
                           " arguments), each of which must work or end in one line naming"
                           " the input (agents.measuring.fuzz; the test extra); prints the"
                           " count tried and every finding (exit 1 on one)")
    soak.add_argument("--fuzz-full", action="store_true",
                      help="with --fuzz: run the valid cases of the long commands (train,"
                           " render, readings, bench) to the end, not only their checks")
    return bench


def _soak(args: argparse.Namespace) -> int:
    from ..measuring.soak import FAULT_PHASES, PHASES, format_soak_report, run_soak

    if args.fuzz is not None:  # it fuzzes every command: agents.cli.dispatch runs it
        raise RuntimeError("bench soak --fuzz runs from agents.cli.dispatch.main")

    sizes = ({name: PHASES[name][1] for name in FAULT_PHASES} if args.faults
             else {"batched": args.batched_steps, "env": args.env_steps})
    report = run_soak(sizes, args.seed)
    print(format_soak_report(report))
    return 0 if report.ok else 1


def check(args: argparse.Namespace) -> None:
    """What each target checks before it measures.

    :raises CommandError: ``bench rl`` without SB3, an unknown ``bench optimizers``
        problem, hypothesis missing for ``bench soak --fuzz``, or ``--fuzz-full`` without
        ``--fuzz``.
    """
    if args.target == "rl":
        require("sb3", "bench rl (PPO through our adapter)")
        batch = args.n_envs * args.n_steps * 4
        if args.batch_size > batch:
            raise CommandError(f"--batch-size {args.batch_size} is more than an iteration's"
                               f" --n-envs x --n-steps x 4 UAVs = {batch} agent-steps")
    elif args.target == "optimizers":
        _problems(args)
    elif args.target == "soak" and args.fuzz is not None:
        require("hypothesis", "bench soak --fuzz")
    if args.target == "soak" and args.fuzz_full and args.fuzz is None:
        raise CommandError("--fuzz-full goes with --fuzz N")


def _problems(args: argparse.Namespace) -> tuple[str, ...]:
    from ..measuring.bench_optimizers import PROBLEMS

    problems = tuple(p.strip() for p in args.problems.split(",") if p.strip())
    bad = [p for p in problems if p not in PROBLEMS]
    if bad or not problems:
        raise CommandError(f"unknown problem(s) {bad or args.problems!r};"
                           f" choose from {','.join(PROBLEMS)}")
    return problems


def _rl(args: argparse.Namespace) -> int:
    from ..measuring.bench_rl import bench_rl, bench_rllib
    from ..measuring.bench_tables import format_rl_report, format_rllib_report

    sizes = {"n_envs": args.n_envs, "n_steps": args.n_steps, "n_epochs": args.n_epochs,
             "batch_size": args.batch_size}
    if args.engine != "rllib":
        print(format_rl_report(bench_rl(args.steps, seed=args.seed, **sizes)))
        return 0
    try:
        results = bench_rllib(args.steps, args.env_runners, seed=args.seed,
                              ray_address=args.ray_address,
                              envs_per_runner=args.envs_per_runner, rounds=args.rounds,
                              **sizes)
    except ImportError as exc:
        raise CommandError(exc) from None
    print(format_rllib_report(results))
    return 0


def _optimizers(args: argparse.Namespace) -> int:
    from ..measuring.bench_optimizers import bench_optimizers
    from ..measuring.bench_tables import format_optimizer_tables

    problems = _problems(args)
    start = time.perf_counter()
    try:
        rows = bench_optimizers(args.evals, args.pop_size, args.seeds, problems,
                                include_peers=not args.no_peers)
    except ValueError as exc:  # e.g. a population too small for one of the algorithms
        raise CommandError(exc) from None
    print(format_optimizer_tables(rows))
    print(f"\ntotal {time.perf_counter() - start:.1f} s")
    return 0


def _env(args: argparse.Namespace) -> int:
    from ..measuring.bench_env import bench_env, format_env_report

    try:
        report = bench_env(args.preset, args.batch_sizes, args.seconds, args.seed,
                           threads=args.threads, sb3_scenarios=args.sb3_scenarios,
                           vmas_envs=args.vmas_envs, torchrl_envs=args.torchrl_envs,
                           startup=not args.no_startup,
                           rounds=args.rounds)
    except ValueError as exc:  # e.g. --threads above NUMBA_NUM_THREADS
        raise CommandError(exc) from None
    print(format_env_report(report))
    return 0


_TARGETS = {"env": _env, "rl": _rl, "optimizers": _optimizers, "soak": _soak}


def run(args: argparse.Namespace) -> int:
    check(args)
    return _TARGETS[args.target](args)  # argparse enforces the choices
