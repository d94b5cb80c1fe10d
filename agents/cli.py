"""The ``uav-tw`` command.

Subcommands: ``reproduce`` (the paper's Table 3 and Figures 3-6), ``readings`` (Table 3
under each combination of readings of the paper's open points), ``plan`` (one scenario,
one algorithm, its paths and curves), ``render`` (fly one episode with the straight-line
agent and write a GIF), ``train`` (PPO with SB3 or, ``--engine rllib``, RLlib),
``evaluate`` (every agent on the same held-out scenarios) and ``bench
env|rl|optimizers|soak``. Every command that writes files prints where.

Every option's help says its default (and its choices, in the usage metavar or the
text). Bad input ends the command with one line on stderr,
``uav-tw COMMAND: error: ...``, exit status 2 and nothing written: an argument argparse
refuses, an ``--out`` that names an existing file or lies under one, ``plan --algorithm``
with more than one algorithm (``plan`` plans one; ``reproduce --algorithms`` runs several),
``train`` without its extra (the message names it).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["main"]


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {value}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text}")
    return value


def _non_negative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (value >= 0 and value != float("inf")):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text}")
    return value


def _batch_sizes(text: str) -> tuple[int, ...]:
    sizes = _int_tuple(text)
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError(f"batch sizes must be >= 1, got {text!r}")
    return sizes


def _runner_counts(text: str) -> tuple[int, ...]:
    counts = _int_tuple(text)
    if not counts or min(counts) < 0:
        raise argparse.ArgumentTypeError(f"env runner counts must be >= 0, got {text!r}")
    return counts


def _positive_ints(text: str) -> tuple[int, ...]:
    counts = _int_tuple(text)
    if not counts or min(counts) < 1:
        raise argparse.ArgumentTypeError(f"expected integers >= 1, got {text!r}")
    return counts


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {value}")
    return value


def _algorithms(text: str) -> tuple[str, ...]:
    from baselines import OPTIMIZERS

    names = tuple(x.strip() for x in text.split(",") if x.strip())
    unknown = [n for n in names if n not in OPTIMIZERS]
    if not names or unknown:
        raise argparse.ArgumentTypeError(
            f"unknown algorithm(s) {unknown or text!r}; choose from {','.join(OPTIMIZERS)}"
        )
    if len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"algorithms repeat: {text!r}")
    return names


def _one_algorithm(text: str) -> tuple[str, ...]:
    names = _algorithms(text)
    if len(names) > 1:
        raise argparse.ArgumentTypeError(
            f"plan takes one algorithm, got {text!r}; run plan once per algorithm, or"
            f" reproduce --algorithms {','.join(names)} --runs 1 to compare them"
        )
    return names


def _agent_specs(text: str) -> tuple[str, ...]:
    from .measuring.evaluate import check_agent_spec

    specs = tuple(x.strip() for x in text.split(",") if x.strip())
    if not specs:
        raise argparse.ArgumentTypeError("expected at least one agent")
    try:
        return tuple(check_agent_spec(s) for s in specs)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


class _Parser(argparse.ArgumentParser):
    """``argparse`` with one-line errors (``PROG: error: MESSAGE``, exit 2) and every
    option's default in its help (:class:`_HelpFormatter`)."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", _HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class _HelpFormatter(argparse.HelpFormatter):
    """Appends ``(default: X)`` to every option's help that does not say its default
    already (tuples shown comma-separated, as they are typed)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "default" in text or action.default is argparse.SUPPRESS or not action.option_strings:
            return text
        shown = "none" if action.default is None else _show(action.default)
        return f"{text} (default: {shown.replace('%', '%%')})"


def _config_helps(cls) -> dict[str, str]:
    import re

    doc = cls.__doc__ or ""
    found = re.findall(r":param (\w+): (.+?)(?=\n\s*:param|\n\s*$|\Z)", doc, re.S)
    roles = re.compile(r":\w+:`~?(?:[\w.]*\.)?(\w+)`")  # :class:`~a.B` -> B
    return {name: roles.sub(r"\1", " ".join(text.split())) for name, text in found}


def _add_train_flags(parser: argparse.ArgumentParser) -> None:
    """One flag per field of :class:`agents.training.ppo.TrainConfig` (``--engine sb3``) and of
    :class:`agents.training.rllib_ppo.RLlibTrainConfig` (``--engine rllib``), the help from their
    docstrings. A field both have (those of :class:`agents.training.ppo_settings.PPOSettings`,
    one default each; a subclass overriding one is refused) is one shared flag; a
    flag of one engine only is left out of the namespace unless given (so :func:`_train`
    can refuse it for the other engine)."""
    import dataclasses

    from .training.ppo import TrainConfig
    from .training.rllib_ppo import RLlibTrainConfig

    engines = {"sb3": TrainConfig, "rllib": RLlibTrainConfig}
    seen: dict[str, tuple[object, list[str], str]] = {}
    for engine, cls in engines.items():
        helps = _config_helps(cls)
        for f in dataclasses.fields(cls):
            if f.name in seen:
                if seen[f.name][0] != f.default:  # one flag cannot have two defaults
                    raise RuntimeError(f"train configs disagree on the default of {f.name}")
                seen[f.name][1].append(engine)
            else:
                seen[f.name] = (f.default, [engine], helps.get(f.name, ""))
    for name, (default, owners, text) in seen.items():
        flag = "--" + name.replace("_", "-")
        only = "" if len(owners) == len(engines) else f"{owners[0]} only; "
        kwargs: dict = {"help": f"{text} ({only}default: {_show(default)})"}
        if only:
            kwargs["default"] = argparse.SUPPRESS
        else:
            kwargs["default"] = default
        if name == "preset":
            from uav_timewindow_env.scenario import PRESETS

            kwargs["choices"] = PRESETS
        elif name == "lr_schedule":
            from .training.ppo import LR_SCHEDULES

            kwargs["choices"] = LR_SCHEDULES
        elif name in ("route", "reward_scaling"):
            from .training.rllib_ppo import REWARD_SCALINGS, ROUTES

            kwargs["choices"] = ROUTES if name == "route" else REWARD_SCALINGS
        if isinstance(default, bool):
            parser.add_argument(flag, type=_bool, metavar="BOOL", **kwargs)
        elif isinstance(default, tuple):
            parser.add_argument(flag, type=_int_tuple, metavar="N,N", **kwargs)
        else:
            kind = type(default)
            if kind is int:  # seeds and counts of remote workers may be 0, the rest >= 1
                kind = (_non_negative_int if name.endswith("seed") or name == "num_env_runners"
                        else _positive_int)
            parser.add_argument(flag, type=kind, **kwargs)


def _show(default: object) -> str:
    if default == "":
        return '""'
    return ",".join(map(str, default)) if isinstance(default, tuple) else str(default)


def _bool(text: str) -> bool:
    if text.lower() in ("1", "true", "yes", "on"):
        return True
    if text.lower() in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")


def _int_tuple(text: str) -> tuple[int, ...]:
    try:
        values = tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated integers, got {text!r}"
        ) from None
    return values


def _add_reading_flags(parser: argparse.ArgumentParser, many: bool = False) -> None:
    """The readings of the paper's open points (:mod:`baselines.readings`); ``many``: each
    flag takes a comma-separated list (``uav-tw readings`` runs every combination)."""
    from baselines.paper.experiment import SCENARIOS
    from baselines.planning.time_sync import SPEED_STARTS, SYNC_ROUNDS

    def add(flag, kind, default, text):
        # the parser's formatter appends the default where the text does not give it
        if many:
            parser.add_argument(flag, type=_listed(kind), default=default, metavar="A,B",
                                help=f"{text}; comma-separated")
        elif isinstance(kind, tuple):
            parser.add_argument(flag, choices=kind, default=default, help=text)
        else:
            parser.add_argument(flag, type=kind, default=default, help=text)

    add("--speed-start", SPEED_STARTS, ",".join(SPEED_STARTS) if many else None,
        "where each generation's speeds start before Eqs 18-20: carry (last generation's),"
        " v_mid or on_time" + ("" if many else "; default: the --sync preset's"))
    add("--sync-rounds", SYNC_ROUNDS, ",".join(SYNC_ROUNDS) if many else None,
        "rounds of Eqs 18-20 per generation: once or fixed_point"
        + ("" if many else "; default: the --sync preset's"))
    add("--scenario", SCENARIOS, "fresh",
        "fresh: random mountains per run; fixed: one documented scenario in every run")
    add("--goal-slot-radius", _non_negative_float, "5" if many else 5.0,
        "radius of the goal slots around the common goal (0: the paper's one goal point)")
    add("--waypoints", _positive_int, "4" if many else 4, "free waypoints per UAV")


def _listed(kind):
    """An argparse type: comma-separated values, each a choice of ``kind`` (a tuple) or
    converted by ``kind``."""
    def parse(text: str) -> tuple:
        items = [x.strip() for x in text.split(",") if x.strip()]
        if not items:
            raise argparse.ArgumentTypeError(f"expected at least one value, got {text!r}")
        if isinstance(kind, tuple):
            bad = [x for x in items if x not in kind]
            if bad:
                raise argparse.ArgumentTypeError(
                    f"invalid choice(s) {bad}; choose from {','.join(kind)}")
            return tuple(items)
        return tuple(kind(x) for x in items)

    return parse


def _reading_fields(args: argparse.Namespace) -> dict:
    """The :class:`~baselines.experiment.ExperimentConfig` reading fields of ``args``."""
    return {"speed_start": args.speed_start, "sync_rounds": args.sync_rounds,
            "scenario": args.scenario, "goal_slot_radius": args.goal_slot_radius,
            "n_waypoints": args.waypoints}


def _add_planning_flags(parser: argparse.ArgumentParser) -> None:
    """The planner settings ``reproduce`` and ``plan`` share (budget, protocol, sync)."""
    from baselines.planner import SYNC_MODES

    _add_budget_flags(parser)
    parser.add_argument("--protocol", choices=("paper", "joint"), default="paper",
                        help="paper: one iteration per UAV per generation, then the time"
                             " adjustment (Section 3.3); joint: one optimiser over all UAVs")
    parser.add_argument("--sync", choices=SYNC_MODES, default="paper",
                        help="the time adjustment: the paper's literal rule or consensus")


def _add_budget_flags(parser: argparse.ArgumentParser) -> None:
    """The optimisers' budget (``reproduce``, ``plan``, ``readings``)."""
    from baselines.paper.experiment import EQUAL_EVALS

    parser.add_argument("--budget", choices=("paper", "equal-evals"), default="paper",
                        help="paper: Table 1 (100 individuals, 100 generations);"
                             " equal-evals: the same evaluations for every algorithm")
    parser.add_argument("--evals", type=_positive_int, default=EQUAL_EVALS,
                        help="evaluations per UAV of the equal-evals budget")
    parser.add_argument("--iterations", type=_positive_int, default=100,
                        help="generations of the paper budget")
    parser.add_argument("--pop-size", type=_positive_int, default=100,
                        help="individuals per UAV of the paper budget (Table 1: 100)")


def build_parser() -> argparse.ArgumentParser:
    from baselines.paper.experiment import ALGORITHMS
    from baselines.planner import SYNC_MODES
    from uav_timewindow_env.scenario import PRESETS

    from .acting.planner_agent import TIMINGS

    parser = _Parser(
        prog="uav-tw",
        description="Multi-UAV path planning with time windows: env, planners, PPO.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    rep = sub.add_parser("reproduce", help="the paper's Table 3 and Figures 3-6 (resumable)")
    rep.add_argument("--runs", type=_positive_int, default=20,
                     help="random scenarios (the paper: 400)")
    rep.add_argument("--algorithms", type=_algorithms, default=ALGORITHMS, metavar="A,A",
                     help="comma-separated, from gwo,wpa,pso,afsa,ga")
    _add_planning_flags(rep)
    _add_reading_flags(rep)
    rep.add_argument("--workers", type=_positive_int, default=None,
                     help="processes (default: all cores)")
    rep.add_argument("--backend", choices=("local", "ray"), default="local",
                    help="local: a process pool; ray: Ray tasks (the ray extra)")
    rep.add_argument("--ray-address", default=None,
                    help="an existing Ray cluster (default: start a local instance)")
    rep.add_argument("--seed", type=_non_negative_int, default=0,
                     help="sweep seed: run r draws its scenario and planner from"
                          " SeedSequence([seed, r])")
    rep.add_argument("--out", type=Path, default=Path("runs/reproduce"),
                     help="output folder (resumed when it holds the same sweep)")
    rep.add_argument("--no-figures", action="store_true", help="tables only")

    rd = sub.add_parser("readings", help="Table 3 under every combination of the readings"
                                         " given (each a resumable reproduce sweep)")
    _add_reading_flags(rd, many=True)
    rd.add_argument("--runs", type=_positive_int, default=40,
                    help="runs per reading (default %(default)s)")
    rd.add_argument("--algorithms", type=_algorithms, default=ALGORITHMS,
                    help="comma-separated, from gwo,wpa,pso,afsa,ga (default all five)")
    _add_budget_flags(rd)
    rd.add_argument("--seed", type=_non_negative_int, default=0,
                    help="master seed (default %(default)s)")
    rd.add_argument("--workers", type=_positive_int, default=None,
                    help="processes (default: all cores)")
    rd.add_argument("--out", type=Path, default=Path("runs/readings"),
                    help="output folder: one sub-folder per reading and sensitivity.md,"
                         " which also covers the finished readings earlier calls left there"
                         " with the same runs, budget, seed and algorithms (default"
                         " %(default)s)")

    tr = sub.add_parser("train", help="train shared-policy PPO (SB3 or RLlib) on the env")
    tr.add_argument("--engine", choices=("sb3", "rllib"), default="sb3",
                    help="sb3: Stable-Baselines3 on the batched core; rllib: RLlib PPO on the"
                         " batched core or, --route pettingzoo, the PettingZoo env (the"
                         " rllib extra)")
    _add_train_flags(tr)
    tr.add_argument("--ray-address", default=None,
                    help="rllib only: an existing Ray cluster (default: start a local instance)")
    tr.add_argument("--out", type=Path, default=Path("runs/ppo"), help="output folder")
    tr.add_argument("--resume", action="store_true",
                    help="continue the run in --out from its last checkpoint (from scratch"
                         " when it has none yet); with a larger --total-steps, extend a"
                         " finished run")
    tr.add_argument("--no-progress", action="store_true", help="no progress bar")

    ev = sub.add_parser("evaluate", help="every agent on the same held-out scenarios")
    ev.add_argument("--agents", type=_agent_specs, metavar="A,A",
                    default=("straight", "random", "gwo", "wpa", "pso", "afsa", "ga"),
                    help="comma-separated: straight, random, gwo, wpa, pso, afsa, ga, ppo=DIR,"
                         " rllib=DIR")
    ev.add_argument("--episodes", type=_positive_int, default=100,
                    help="held-out scenarios, each flown by every agent")
    ev.add_argument("--seed", type=_non_negative_int, default=2024,
                    help="seed of the held-out scenarios")
    ev.add_argument("--preset", choices=PRESETS, default="paper",
                    help="scenario preset (the env's preset=)")
    ev.add_argument("--planner-iterations", type=_positive_int, default=100,
                    help="generations of the planner agents (Table 1: 100)")
    ev.add_argument("--planner-pop-size", type=_positive_int, default=100,
                    help="individuals per UAV of the planner agents (Table 1: 100)")
    ev.add_argument("--planner-sync", choices=SYNC_MODES, default="consensus",
                    help="the planners' time adjustment (the paper's literal rule leaves"
                         " them at v_min, late)")
    ev.add_argument("--planner-separation-margin", type=_non_negative_float,
                    default=1.5,
                    help="added to the safe distance when the planner agents plan")
    ev.add_argument("--planner-timing", choices=TIMINGS, default="window",
                    help="plan: fly the plan's speeds; window: re-time each planned path to"
                         " arrive at its window's centre")
    ev.add_argument("--planner-repairs", type=_non_negative_int, default=2,
                    help="rounds of re-planning the UAVs whose plan breaks a constraint"
                         " as flown (0: fly the optimiser's plan)")
    ev.add_argument("--workers", type=_positive_int, default=None,
                    help="processes (default: all cores)")
    ev.add_argument("--backend", choices=("local", "ray"), default="local",
                    help="local: a process pool; ray: Ray tasks (the ray extra)")
    ev.add_argument("--ray-address", default=None,
                    help="an existing Ray cluster (default: start a local instance)")
    ev.add_argument("--out", type=Path, default=Path("runs/evaluate"),
                    help="output folder (resumed when it holds the same evaluation)")
    ev.add_argument("--no-figures", action="store_true", help="tables only")
    ev.add_argument("--trust-pickle", action="store_true",
                    help="also load ppo=DIR folders of the older pickled format"
                         " (vecnormalize.pkl) and rllib=DIR checkpoints without"
                         " rllib_policy.json: this runs whatever code they carry, so only"
                         " for folders you trust")

    pl = sub.add_parser("plan", help="plan one scenario with one algorithm and plot it")
    pl.add_argument("--algorithm", type=_one_algorithm, default=("gwo",), metavar="NAME",
                    help="one of gwo,wpa,pso,afsa,ga (reproduce --algorithms runs several)")
    pl.add_argument("--seed", type=_non_negative_int, default=0,
                    help="scenario and planner seed (run 0 of reproduce --seed SEED)")
    _add_planning_flags(pl)
    _add_reading_flags(pl)
    pl.add_argument("--out", type=Path, default=Path("runs/plan"), help="output folder")

    render = sub.add_parser("render", help="fly one episode (straight-line agent) to a GIF")
    render.add_argument("--seed", type=_non_negative_int, default=0, help="scenario seed")
    render.add_argument("--preset", choices=PRESETS, default="paper", help="scenario preset")
    render.add_argument("--out", type=Path, default=Path("episode.gif"), help="GIF path")
    render.add_argument("--fps", type=_positive_float, default=10.0, help="frames per second")

    bench = sub.add_parser("bench", help="benchmarks")
    bench_sub = bench.add_subparsers(dest="target", required=True, metavar="TARGET")
    benv = bench_sub.add_parser("env", help="env agent-steps/s next to MPE2")
    benv.add_argument("--preset", choices=PRESETS, default="paper", help="scenario preset")
    benv.add_argument("--seconds", type=_positive_float, default=3.0,
                      help="measured time per row, over all rounds")
    benv.add_argument("--rounds", type=_positive_int, default=5,
                      help="the rows run interleaved, --seconds/--rounds each per round")
    benv.add_argument("--batch-sizes", type=_batch_sizes, default=(1, 64, 1024), metavar="N,N",
                      help="comma-separated BatchedEnv batch sizes, one row each")
    benv.add_argument("--seed", type=_non_negative_int, default=0,
                      help="seed of the scenarios and the random actions")
    benv.add_argument("--threads", type=_positive_int, default=1,
                      help="numba threads for extra parallel-kernel rows (B >= 256) and torch"
                           " threads for VMAS (default: 1, serial kernels only)")
    benv.add_argument("--sb3-scenarios", type=_positive_int, default=16,
                      help="scenarios of the SB3 adapter row")
    benv.add_argument("--vmas-envs", type=_positive_int, default=1024,
                      help="VMAS environments (batch size)")
    benv.add_argument("--no-startup", action="store_true",
                      help="skip the cold and warm start timings (fresh processes)")
    brl = bench_sub.add_parser("rl", help="PPO agent-steps/s: our adapter vs SuperSuit or RLlib")
    brl.add_argument("--steps", type=_positive_int, default=32_768, help="PPO timesteps")
    brl.add_argument("--n-envs", type=_positive_int, default=16, help="scenarios")
    brl.add_argument("--engine", choices=("sb3", "rllib"), default="sb3",
                     help="sb3: our adapter next to SuperSuit; rllib: RLlib PPO with"
                          " --env-runners next to our adapter (the rllib extra)")
    brl.add_argument("--env-runners", type=_runner_counts, default=(0, 2), metavar="N,N",
                     help="rllib: comma-separated remote env runner counts")
    brl.add_argument("--envs-per-runner", type=_positive_ints, default=(1, 8), metavar="N,N",
                     help="rllib: comma-separated counts of scenarios per env runner, each"
                          " timed with every --env-runners count")
    brl.add_argument("--ray-address", default=None,
                     help="rllib: an existing Ray cluster (default: start a local instance)")
    brl.add_argument("--seed", type=_non_negative_int, default=0, help="PPO and scenario seed")
    bopt = bench_sub.add_parser(
        "optimizers", help="our five optimisers next to pyswarms, niapy and pymoo"
    )
    bopt.add_argument("--evals", type=_positive_int, default=10_000, help="budget per run")
    bopt.add_argument("--pop-size", type=_positive_int, default=100, help="population size")
    bopt.add_argument("--seeds", type=_positive_int, default=5, help="runs per entry (median)")
    bopt.add_argument("--problems", default="path,rastrigin30",
                      help="comma-separated: path, rastrigin30")
    bopt.add_argument("--no-peers", action="store_true", help="only our optimisers")
    bsoak = bench_sub.add_parser(
        "soak", help="random UAV-steps through BatchedEnv and the PettingZoo env, every"
                     " observation, reward and kinematic limit checked (exit 1 on a violation)"
    )
    bsoak.add_argument("--batched-steps", type=_non_negative_int, default=1_000_000,
                       help="UAV-steps through BatchedEnv (0 skips the phase)")
    bsoak.add_argument("--env-steps", type=_non_negative_int, default=20_000,
                       help="UAV-steps through the PettingZoo env (0 skips the phase)")
    bsoak.add_argument("--seed", type=_non_negative_int, default=0,
                       help="seed of the scenarios and the random actions")
    bsoak.add_argument("--faults", action="store_true",
                       help="instead: kill -9 / resume of tiny reproduce, evaluate and train"
                            " runs in a temporary folder, compared with uninterrupted runs")
    return parser


def _render(args: argparse.Namespace) -> int:
    from uav_timewindow_env import parallel_env
    from uav_timewindow_env.rendering import save_gif

    from .acting.reference import StraightLineAgent, run_episode

    env = parallel_env(preset=args.preset, render_mode="rgb_array")
    frames = []
    infos = run_episode(env, StraightLineAgent(), seed=args.seed,
                        on_step=lambda e: frames.append(e.render()))
    env.close()
    path = save_gif(frames, args.out, fps=args.fps)
    for agent, info in infos.items():
        arrival = "-" if info["arrival_time"] is None else f"{info['arrival_time']:.2f}s"
        print(f"{agent}: {info['status']:<13} arrival {arrival:>7}  path {info['path_length']:.1f}")
    print(f"wrote {len(frames)} frames to {path.resolve()}")
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    from baselines.paper.experiment import ExperimentConfig, run_experiment, write_outputs

    try:
        config = ExperimentConfig(
            runs=args.runs, algorithms=args.algorithms, budget=args.budget, seed=args.seed,
            iterations=args.iterations, pop_size=args.pop_size, evals=args.evals,
            protocol=args.protocol, sync=args.sync, **_reading_fields(args),
        )
        records = run_experiment(config, args.out, workers=args.workers,
                                 backend=args.backend, ray_address=args.ray_address)
    except (ValueError, ImportError) as exc:
        print(f"uav-tw reproduce: error: {exc}", file=sys.stderr)
        return 2
    written = write_outputs(records, config, args.out, figures=not args.no_figures)
    return _report(args.out, "table3.md", written, "runs.jsonl", len(records))


def _report(out: Path, table: str, written, results: str, n_records: int) -> int:
    """Print the table, every file written and the results file."""
    print((out / table).read_text())
    for name in written:
        print(f"wrote {(out / name).resolve()}")
    print(f"results: {(out / results).resolve()} ({n_records} records)")
    return 0


def _print_held_out(out) -> None:
    """Print ``out/held_out.json`` (the SB3 trainer's last word) as a few lines."""
    import json

    report = json.loads((out / "held_out.json").read_text())
    print(f"held-out evaluation ({report['episodes']} episodes, seed {report['eval_seed']}):")
    for name in ("final", "best"):
        r = report.get(name)
        if r is None:
            continue
        err = r["centre_error"]
        err_text = "-" if err != err else f"{err:.2f} s"
        print(f"  {name:5s}  on-time success {r['on_time_rate']:.0%}, UAVs inside their window"
              f" {r['in_window_share']:.0%}, |arrival - window centre| {err_text},"
              f" success {r['success_rate']:.0%}")


def _train(args: argparse.Namespace) -> int:
    import dataclasses

    from .training.ppo import TrainConfig
    from .training.rllib_ppo import RLlibTrainConfig

    cls = RLlibTrainConfig if args.engine == "rllib" else TrainConfig
    other = TrainConfig if args.engine == "rllib" else RLlibTrainConfig
    names = {f.name for f in dataclasses.fields(cls)}
    foreign = sorted(f.name for f in dataclasses.fields(other)
                     if f.name not in names and hasattr(args, f.name))
    if args.ray_address is not None and args.engine != "rllib":
        foreign.append("ray_address")
    if foreign:
        flags = ", ".join("--" + n.replace("_", "-") for n in foreign)
        print(f"uav-tw train: error: {flags}: not a setting of --engine {args.engine}",
              file=sys.stderr)
        return 2
    try:
        config = cls(**{f.name: getattr(args, f.name) for f in dataclasses.fields(cls)
                        if hasattr(args, f.name)})
        if args.engine == "rllib":
            from .training.rllib_ppo import train_rllib

            out = train_rllib(config, args.out, resume=args.resume,
                              progress=not args.no_progress, ray_address=args.ray_address)
            names_out = ("config.json", "checkpoint", "checkpoints", "progress.csv")
        else:
            from .training.ppo import train

            out = train(config, args.out, resume=args.resume, progress=not args.no_progress)
            names_out = ("config.json", "model.zip", "policy.json", "vecnormalize.npz", "best",
                         "checkpoints", "tb", "held_out.json")
            _print_held_out(out)
    except ImportError as exc:  # torch or SB3 (or Ray) not installed: name the extra
        extra = "rllib" if args.engine == "rllib" else "rl"
        print(f"uav-tw train: error: {exc}; --engine {args.engine} needs the {extra} extra:"
              f' pip install -e ".[{extra}]"', file=sys.stderr)
        return 2
    except (ValueError, FileExistsError, FileNotFoundError) as exc:
        print(f"uav-tw train: error: {exc}", file=sys.stderr)
        return 2
    for name in names_out:
        if (out / name).exists():
            print(f"wrote {(out / name).resolve()}")
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from .measuring.evaluate import EvaluationConfig, run_evaluation, write_outputs

    try:
        config = EvaluationConfig(
            agents=args.agents, episodes=args.episodes, seed=args.seed, preset=args.preset,
            planner_iterations=args.planner_iterations,
            planner_pop_size=args.planner_pop_size, planner_sync=args.planner_sync,
            planner_separation_margin=args.planner_separation_margin,
            planner_timing=args.planner_timing, planner_repairs=args.planner_repairs,
            trust_pickle=args.trust_pickle,
        )
        records = run_evaluation(config, args.out, workers=args.workers,
                                 backend=args.backend, ray_address=args.ray_address)
    except (ValueError, ImportError) as exc:
        print(f"uav-tw evaluate: error: {exc}", file=sys.stderr)
        return 2
    written = write_outputs(records, config, args.out, figures=not args.no_figures)
    return _report(args.out, "comparison.md", written, "episodes.jsonl", len(records))


def _plan(args: argparse.Namespace) -> int:
    import json

    from baselines.paper.experiment import ExperimentConfig, run_one
    from baselines.paper.figures import write_figures

    try:
        config = ExperimentConfig(
            runs=1, algorithms=args.algorithm, budget=args.budget, seed=args.seed,
            iterations=args.iterations, pop_size=args.pop_size, evals=args.evals,
            protocol=args.protocol, sync=args.sync, **_reading_fields(args),
        )
    except ValueError as exc:
        print(f"uav-tw plan: error: {exc}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    record = run_one(config, 0, args.algorithm[0])
    (args.out / "plan.json").write_text(json.dumps(record, indent=1) + "\n")
    names = ("fig3_fitness.png", "fig4_flight_time.png", "fig5_paths.png")
    written = write_figures([record], config, args.out, names=names)
    print(f"{args.algorithm[0]}: flight times {[round(t, 2) for t in record['flight_times']]}"
          f"  error {record['flight_time_error']:.4g} s  feasible {record['feasible']}"
          f"  evaluations {record['n_evals']:,}  {record['wall_time']:.1f} s")
    for name in ("plan.json", *written):
        print(f"wrote {(args.out / name).resolve()}")
    return 0


def _readings(args: argparse.Namespace) -> int:
    from baselines.paper.experiment import ExperimentConfig
    from baselines.paper.open_points import (
        earlier_readings,
        reading_grid,
        reading_name,
        run_readings,
        sensitivity_markdown,
    )

    try:
        base = ExperimentConfig(
            runs=args.runs, algorithms=args.algorithms, budget=args.budget, seed=args.seed,
            iterations=args.iterations, pop_size=args.pop_size, evals=args.evals,
        )
        configs = reading_grid(
            base, speed_start=args.speed_start, sync_rounds=args.sync_rounds,
            scenario=args.scenario, goal_slot_radius=args.goal_slot_radius,
            n_waypoints=args.waypoints,
        )
        results = run_readings(configs, args.out, workers=args.workers)
        earlier = earlier_readings(base, args.out, skip=[reading_name(c) for c in configs])
    except (ValueError, ImportError) as exc:
        print(f"uav-tw readings: error: {exc}", file=sys.stderr)
        return 2
    table = sensitivity_markdown(results + earlier)
    (args.out / "sensitivity.md").write_text(table)
    print(table)
    more = f", and {len(earlier)} found in {args.out} from earlier calls" if earlier else ""
    print(f"wrote {(args.out / 'sensitivity.md').resolve()} ({len(configs)} readings run"
          f"{more})")
    return 0


def _bench_rllib(args: argparse.Namespace) -> int:
    from .measuring.bench_rl import bench_rl, bench_rllib, format_rllib_table

    try:
        results = bench_rllib(args.steps, args.env_runners, seed=args.seed,
                              ray_address=args.ray_address,
                              envs_per_runner=args.envs_per_runner)
    except ImportError as exc:
        print(f"uav-tw bench rl: error: {exc}", file=sys.stderr)
        return 2
    ours = bench_rl(args.steps, args.n_envs, seed=args.seed, supersuit=False)["ours"]
    print(format_rllib_table(ours, args.n_envs, results))
    return 0


def _bench(args: argparse.Namespace) -> int:
    if args.target == "soak":
        from .measuring.soak import FAULT_PHASES, PHASES, format_soak_report, run_soak

        sizes = ({name: PHASES[name][1] for name in FAULT_PHASES} if args.faults
                 else {"batched": args.batched_steps, "env": args.env_steps})
        report = run_soak(sizes, args.seed)
        print(format_soak_report(report))
        return 0 if report.ok else 1
    if args.target == "rl" and args.engine == "rllib":
        return _bench_rllib(args)
    if args.target == "rl":
        from .measuring.bench_rl import bench_rl

        rates = bench_rl(args.steps, args.n_envs, seed=args.seed)
        ours, theirs = rates["ours"], rates["supersuit"]
        print("| route | PPO agent-steps/s |\n|---|---:|")
        print(f"| our UAVVecEnv adapter | {ours:,.0f} |")
        if theirs is None:
            print("| SuperSuit black_death_v3 | not installed (pip install supersuit) |")
        else:
            print(f"| SuperSuit black_death_v3 + concat_vec_envs | {theirs:,.0f} |")
            print(f"\nours / SuperSuit = {ours / theirs:.2f}x")
        return 0
    if args.target == "optimizers":
        import time

        from .measuring.bench_optimizers import (
            PROBLEMS,
            bench_optimizers,
            format_optimizer_report,
            format_peer_comparison,
            peer_comparison,
        )

        problems = tuple(p.strip() for p in args.problems.split(",") if p.strip())
        bad = [p for p in problems if p not in PROBLEMS]
        if bad or not problems:
            print(f"uav-tw bench optimizers: error: unknown problem(s) {bad or args.problems!r};"
                  f" choose from {','.join(PROBLEMS)}", file=sys.stderr)
            return 2
        start = time.perf_counter()
        rows = bench_optimizers(args.evals, args.pop_size, args.seeds, problems,
                                include_peers=not args.no_peers)
        print(format_optimizer_report(rows))
        pairs = peer_comparison(rows)
        if pairs:
            print("\nOurs against the peers of the same algorithm (one-sided Mann-Whitney U "
                  "over the seeds' final costs; p < 0.05: ours worse):\n")
            print(format_peer_comparison(pairs))
        print(f"\ntotal {time.perf_counter() - start:.1f} s")
        return 0
    from .measuring.bench_env import bench_env, format_env_report

    try:
        report = bench_env(args.preset, args.batch_sizes, args.seconds, args.seed,
                           threads=args.threads, sb3_scenarios=args.sb3_scenarios,
                           vmas_envs=args.vmas_envs, startup=not args.no_startup,
                           rounds=args.rounds)
    except ValueError as exc:  # e.g. --threads above NUMBA_NUM_THREADS
        print(f"uav-tw bench env: error: {exc}", file=sys.stderr)
        return 2
    print(format_env_report(report))
    return 0


def _out_problem(out: Path, is_file: bool) -> str | None:
    """Why ``--out`` cannot be written (``None`` when it can): a folder ``out`` must not be
    an existing file, a file ``out`` not an existing folder, and nothing above it a file."""
    if is_file and out.is_dir():
        return f"--out {out} is a folder; name the file to write"
    if not is_file and out.exists() and not out.is_dir():
        return f"--out {out} is an existing file, not a folder; name a folder"
    for parent in out.parents:
        if parent.exists() and not parent.is_dir():
            return f"--out {out} lies under {parent}, which is a file, not a folder"
    return None


def _interrupted(command: str, argv: list[str], exc) -> int:
    """The one line after a sweep stopped by SIGINT/SIGTERM: what is kept, how to resume."""
    import shlex

    print(f"uav-tw {command}: {exc}; {exc.kept} of {exc.total} records kept in {exc.path};"
          f" resume with: uav-tw {shlex.join(argv)}", file=sys.stderr)
    return exc.exit_code


def main(argv: list[str] | None = None) -> int:
    from baselines.runs.worker_pool import SweepInterrupted, ctrl_c_outside_compiles

    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    if getattr(args, "out", None) is not None:
        problem = _out_problem(args.out, is_file=args.command == "render")
        if problem:
            print(f"uav-tw {args.command}: error: {problem}", file=sys.stderr)
            return 2
    commands = {"reproduce": _reproduce, "evaluate": _evaluate, "readings": _readings,
                "plan": _plan, "train": _train, "render": _render, "bench": _bench}
    try:
        with ctrl_c_outside_compiles():  # never lost in numba's first compile of a kernel
            return commands[args.command](args)  # argparse enforces the choices
    except SweepInterrupted as exc:  # a resumable sweep stopped by SIGINT/SIGTERM
        return _interrupted(args.command, argv, exc)
    except KeyboardInterrupt:  # Ctrl-C in a command that is not a resumable sweep
        line = f"uav-tw {args.command}: interrupted by Ctrl-C"
        if args.command == "train":  # it checkpoints as it goes
            import shlex

            again = argv if "--resume" in argv else [*argv, "--resume"]
            line += (f"; the checkpoints in {args.out / 'checkpoints'} stay; resume with:"
                     f" uav-tw {shlex.join(again)}")
        print(f"\n{line}", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
