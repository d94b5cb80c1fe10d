"""``uav-tw readings``: Table 3 under every combination of the readings of the paper's open
points given (:mod:`baselines.paper.open_points`), each reading a resumable ``reproduce`` sweep in a
sub-folder, and ``sensitivity.md`` over all of them. Each reading writes its ``stats.md``,
so scipy (the ``paper`` extra) is checked before the first sweep starts."""

from __future__ import annotations

import argparse
from pathlib import Path

from .arg_types import positive_int
from .config_flags import config_from_args
from .errors import CommandError
from .experiment_flags import READING_FIELDS, add_experiment_flags, add_reading_lists
from .extras import require

__all__ = ["NAME", "add_parser", "check", "run"]

NAME = "readings"


def add_parser(subparsers) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(NAME, help="Table 3 under every combination of the readings"
                                              " given (each a resumable reproduce sweep)")
    add_reading_lists(parser)
    add_experiment_flags(parser, skip=("protocol", "sync", *READING_FIELDS),
                         defaults={"runs": 40}, helps={"runs": "runs per reading"})
    parser.add_argument("--workers", type=positive_int, default=None,
                        help="processes (default: all cores)")
    parser.add_argument("--out", type=Path, default=Path("runs/readings"),
                        help="output folder: one sub-folder per reading and sensitivity.md,"
                             " which also covers the finished readings earlier calls left there"
                             " with the same runs, budget, seed and algorithms (default"
                             " %(default)s)")
    return parser


def check(args: argparse.Namespace):
    """The base config and every reading's config of ``args``, once scipy imports.

    :raises CommandError: a bad setting or reading, or scipy missing.
    """
    from baselines.paper.experiment import ExperimentConfig
    from baselines.paper.open_points import reading_grid

    try:
        base = config_from_args(ExperimentConfig, args, skip=READING_FIELDS)
        configs = reading_grid(base, **{name: getattr(args, name) for name in READING_FIELDS})
        for config in configs:  # a reading the scenarios cannot take, before any sweep
            config.scenario_of(0)
    except ValueError as exc:
        raise CommandError(exc) from None
    require("statistics", "each reading's stats.md (the Friedman and Wilcoxon tests)")
    return base, configs


def run(args: argparse.Namespace) -> int:
    from baselines.paper.open_points import (
        earlier_readings,
        reading_name,
        run_readings,
        sensitivity_markdown,
    )

    base, configs = check(args)
    try:
        results = run_readings(configs, args.out, workers=args.workers)
        earlier = earlier_readings(base, args.out, skip=[reading_name(c) for c in configs])
    except (ValueError, ImportError) as exc:
        raise CommandError(exc) from None
    table = sensitivity_markdown(results + earlier)
    (args.out / "sensitivity.md").write_text(table)
    print(table)
    more = f", and {len(earlier)} found in {args.out} from earlier calls" if earlier else ""
    print(f"wrote {(args.out / 'sensitivity.md').resolve()} ({len(configs)} readings run"
          f"{more})")
    return 0
