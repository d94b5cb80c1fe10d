"""``uav-tw leaderboard``: every agent on every task's held-out set, one table per task, a
summary and a Friedman test across the tasks (:mod:`agents.measuring.leaderboard`). Its
flags are the fields of :class:`~agents.measuring.leaderboard.LeaderboardConfig`; each
(task, agent) is a resumable ``uav-tw evaluate`` sweep in ``OUT/<task>/<agent>/``."""

from __future__ import annotations

import argparse
from pathlib import Path

from .arg_types import int_tuple, positive_int
from .config_flags import add_config_flags, config_from_args
from .errors import CommandError

__all__ = ["NAME", "add_parser", "check", "run"]

NAME = "leaderboard"


def _names(choices: tuple[str, ...]):
    """Comma-separated names of ``choices``, none twice; ``""`` for none."""
    def parse(text: str) -> tuple[str, ...]:
        names = tuple(x.strip() for x in text.split(",") if x.strip())
        bad = [n for n in names if n not in choices]
        if bad:
            raise argparse.ArgumentTypeError(f"invalid choice(s) {bad}; choose from"
                                             f" {','.join(choices)}")
        if len(set(names)) != len(names):
            raise argparse.ArgumentTypeError(f"names repeat: {text!r}")
        return names

    return parse


def add_parser(subparsers) -> argparse.ArgumentParser:
    from baselines import OPTIMIZERS
    from uav_timewindow_env.scenario import PRESETS

    from ..measuring.leaderboard import LeaderboardConfig

    parser = subparsers.add_parser(
        NAME, help="every agent on every task's held-out set: tables, summary, Friedman ranks")
    add_config_flags(parser, LeaderboardConfig,
                     types={"tasks": (_names(PRESETS), "T,T"),
                            "planners": (_names(tuple(OPTIMIZERS)), "P,P"),
                            "ppo_seeds": (int_tuple, "S,S")})
    parser.add_argument("--workers", type=positive_int, default=1,
                        help="processes per evaluation (1: this process)")
    parser.add_argument("--out", type=Path, default=Path("runs/leaderboard"),
                        help="output folder (resumed when it holds the same evaluations)")
    return parser


def check(args: argparse.Namespace):
    """The config of ``args``.

    :raises CommandError: an unknown task, a bad episode count, a policy folder that
        holds no trained policy.
    """
    from ..measuring.leaderboard import LeaderboardConfig

    try:
        return config_from_args(LeaderboardConfig, args)
    except ValueError as exc:
        raise CommandError(exc) from None


def run(args: argparse.Namespace) -> int:
    from ..measuring.leaderboard import run_leaderboard

    config = check(args)
    try:
        rows = run_leaderboard(config, args.out, workers=args.workers)
    except (ValueError, ImportError) as exc:
        raise CommandError(exc) from None
    print((args.out / "summary.md").read_text())
    for t in config.tasks:
        print(f"wrote {(args.out / f'{t}.md').resolve()}")
    for name in ("summary.md", "summary.csv", "leaderboard.json"):
        print(f"wrote {(args.out / name).resolve()}")
    missing = [r for r in rows if "missing" in r]
    if missing:
        print(f"{len(missing)} policies not trained yet; e.g. {missing[0]['missing']}")
    return 0
