"""``uav-tw train``: shared-policy PPO with Stable-Baselines3 (:mod:`agents.training.ppo`),
``--engine rllib``, RLlib (:mod:`agents.training.rllib_ppo`), or ``--engine benchmarl``,
BenchMARL's MAPPO, IPPO or MASAC (:mod:`agents.training.benchmarl_train`). The flags are
the fields of :class:`~agents.training.ppo.TrainConfig`,
:class:`~agents.training.rllib_ppo.RLlibTrainConfig` and
:class:`~agents.training.benchmarl_train.BenchMARLTrainConfig`, their help the classes'
docstrings."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from .arg_types import non_negative_int, show, training_task
from .config_flags import TASK_FLAG, add_flag, config_from_args, config_helps
from .errors import CommandError

__all__ = ["NAME", "add_parser", "check", "run"]

NAME = "train"
ENGINES = ("sb3", "rllib", "benchmarl")
EXTRAS = {"sb3": "rl", "rllib": "rllib", "benchmarl": "marl"}


def _configs() -> dict:
    from ..training.benchmarl_train import BenchMARLTrainConfig
    from ..training.ppo import TrainConfig
    from ..training.rllib_ppo import RLlibTrainConfig

    return {"sb3": TrainConfig, "rllib": RLlibTrainConfig, "benchmarl": BenchMARLTrainConfig}


def add_train_flags(parser: argparse.ArgumentParser) -> None:
    """One flag per field of :class:`agents.training.ppo.TrainConfig` (``--engine sb3``), of
    :class:`agents.training.rllib_ppo.RLlibTrainConfig` (``--engine rllib``) and of
    :class:`agents.training.benchmarl_train.BenchMARLTrainConfig` (``--engine benchmarl``),
    the help from their docstrings. A field several have (those of
    :class:`agents.training.ppo_settings.PPOSettings`) is one shared flag; where the
    engines' defaults differ (a subclass overrides the field, e.g. ``n_epochs``), the help
    names each and the field is left out of the namespace unless given, so that each
    engine's config takes its own default. A flag of one engine only is left out of the
    namespace unless given too (so :func:`run` can refuse it for the other engine)."""
    from uav_timewindow_env.scenario import PRESETS

    from ..training.benchmarl_train import ALGORITHMS, MAPPO_CRITICS
    from ..training.ppo import LR_SCHEDULES
    from ..training.rllib_ppo import LEARNER_BATCHES, REWARD_SCALINGS, ROUTES

    engines = _configs()
    seen: dict[str, tuple[dict[str, object], dict[str, str]]] = {}
    for engine, cls in engines.items():
        helps = config_helps(cls)
        for f in dataclasses.fields(cls):
            defaults, texts = seen.setdefault(f.name, ({}, {}))
            defaults[engine] = f.default
            texts[engine] = helps.get(f.name, "")
    for name, (defaults, texts) in seen.items():
        owners = list(defaults)
        only = len(owners) != len(engines)
        first = defaults[owners[0]]
        text = texts[owners[0]]
        if only and len(set(texts.values())) > 1:  # a flag of some engines, each its own
            text = "; ".join(f"{e}: {t}" for e, t in texts.items())
        differ = len({repr(v) for v in defaults.values()}) > 1
        add_flag(parser, name, first, text,
                 choices={"lr_schedule": LR_SCHEDULES, "route": ROUTES,
                          "reward_scaling": REWARD_SCALINGS, "algorithm": ALGORITHMS,
                          "mappo_critic": MAPPO_CRITICS, "learner_batch": LEARNER_BATCHES},
                 types={"num_env_runners": non_negative_int,
                        "preset": (training_task, "{" + ",".join((*PRESETS, "mixture")) + "}")},
                 **TASK_FLAG,
                 note=f"{', '.join(owners)} only; " if only else "", suppress=only or differ,
                 shown=", ".join(f"{e} {show(v)}" for e, v in defaults.items())
                 if differ else None)


def add_parser(subparsers) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        NAME, help="train shared-policy PPO (SB3 or RLlib) or MAPPO/IPPO/MASAC (BenchMARL)"
                   " on the env")
    parser.add_argument("--engine", choices=ENGINES, default="sb3",
                        help="sb3: Stable-Baselines3 on the batched core; rllib: RLlib PPO on"
                             " the batched core or, --route pettingzoo, the PettingZoo env"
                             " (the rllib extra); benchmarl: BenchMARL's --algorithm on the"
                             " batched TorchRL env (the marl extra)")
    add_train_flags(parser)
    parser.add_argument("--ray-address", default=None,
                        help="rllib only: an existing Ray cluster (default: start a local"
                             " instance)")
    parser.add_argument("--out", type=Path, default=Path("runs/ppo"), help="output folder")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in --out from its last checkpoint (from"
                             " scratch when it has none yet); with a larger --total-steps,"
                             " extend a finished run")
    parser.add_argument("--no-progress", action="store_true",
                        help="no progress bar (sb3, rllib; BenchMARL shows its own)")
    return parser


def check(args: argparse.Namespace):
    """The config of ``args``.

    :raises CommandError: a flag of the other engine, or a bad setting.
    """
    engines = _configs()
    cls = engines[args.engine]
    names = {f.name for f in dataclasses.fields(cls)}
    foreign = sorted(f.name for other in engines.values() if other is not cls
                     for f in dataclasses.fields(other)
                     if f.name not in names and hasattr(args, f.name))
    if args.ray_address is not None and args.engine != "rllib":
        foreign.append("ray_address")
    if foreign:
        flags = ", ".join("--" + n.replace("_", "-") for n in foreign)
        raise CommandError(f"{flags}: not a setting of --engine {args.engine}")
    try:
        return config_from_args(cls, args)
    except ValueError as exc:
        raise CommandError(exc) from None


def print_held_out(out: Path) -> None:
    """Print ``out/held_out.json`` (the SB3 trainer's last word) as a few lines."""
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


def run(args: argparse.Namespace) -> int:
    config = check(args)
    try:
        if args.engine == "rllib":
            from ..training.rllib_ppo import train_rllib

            out = train_rllib(config, args.out, resume=args.resume,
                              progress=not args.no_progress, ray_address=args.ray_address)
            names_out = ("config.json", "checkpoint", "checkpoints", "progress.csv")
        elif args.engine == "benchmarl":
            from ..training.benchmarl_train import train_benchmarl

            out = train_benchmarl(config, args.out, resume=args.resume)
            names_out = ("config.json", "benchmarl", "policy")
        else:
            from ..training.ppo import train

            out = train(config, args.out, resume=args.resume, progress=not args.no_progress)
            names_out = ("config.json", "model.zip", "policy.json", "vecnormalize.npz", "best",
                         "checkpoints", "tb", "held_out.json")
            print_held_out(out)
    except ImportError as exc:  # torch or SB3 (or Ray, BenchMARL) not installed: name the extra
        extra = EXTRAS[args.engine]
        raise CommandError(f"{exc}; --engine {args.engine} needs the {extra} extra:"
                           f' pip install -e ".[{extra}]"') from None
    except (ValueError, FileExistsError, FileNotFoundError) as exc:
        raise CommandError(exc) from None
    for name in names_out:
        if (out / name).exists():
            print(f"wrote {(out / name).resolve()}")
    return 0
