"""``uav-tw reproduce``: the paper's Table 3 and Figures 3-6, a resumable sweep
(:mod:`baselines.paper.experiment`). Its flags are the fields of
:class:`~baselines.paper.experiment.ExperimentConfig`. ``stats.md`` needs scipy and the figures
matplotlib (both the ``paper`` extra); what is missing is said before the sweep starts,
and ``--no-figures`` needs no matplotlib."""

from __future__ import annotations

import argparse
from pathlib import Path

from .config_flags import config_from_args
from .errors import CommandError
from .experiment_flags import add_experiment_flags
from .extras import require
from .sweep_flags import add_pool_flags, run_sweep

__all__ = ["NAME", "add_parser", "check", "run"]

NAME = "reproduce"


def add_parser(subparsers) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(NAME, help="the paper's Table 3 and Figures 3-6 (resumable)")
    add_experiment_flags(parser, defaults={"runs": 20})
    add_pool_flags(parser)
    parser.add_argument("--out", type=Path, default=Path("runs/reproduce"),
                        help="output folder (resumed when it holds the same sweep)")
    parser.add_argument("--no-figures", action="store_true",
                        help="tables only: table3.md, table3.csv and stats.md, without"
                             " matplotlib (stats.md needs scipy all the same: the paper extra"
                             " or pip install scipy; without it the command refuses up front)")
    return parser


def check(args: argparse.Namespace):
    """The config of ``args``, once run 0's scenario is made and every extra the outputs
    need imports.

    :raises CommandError: a bad setting (one the scenario cannot take, too), or scipy
        (or, with figures, matplotlib) missing.
    """
    from baselines.paper.experiment import ExperimentConfig

    try:
        config = config_from_args(ExperimentConfig, args)
        config.scenario_of(0)  # a reading the scenarios cannot take, before the sweep
    except ValueError as exc:
        raise CommandError(exc) from None
    require("statistics", "reproduce's stats.md (the Friedman and Wilcoxon tests)")
    if not args.no_figures:
        require("figures", "each figure of reproduce", "--no-figures writes the tables only")
    return config


def run(args: argparse.Namespace) -> int:
    from baselines.paper.experiment import run_experiment, write_outputs

    return run_sweep(args, check(args), run_experiment, write_outputs, "table3.md", "runs.jsonl")
