"""``uav-tw evaluate``: every agent on the same held-out scenarios, a resumable sweep
(:mod:`agents.measuring.evaluate`). Its flags are the fields of
:class:`~agents.measuring.evaluate.EvaluationConfig`. The figures need matplotlib (the
``plot`` extra); when it is missing the command says so before the sweep starts
(``--no-figures`` needs none)."""

from __future__ import annotations

import argparse
from pathlib import Path

from .arg_types import agent_specs, non_negative_float, non_negative_int
from .config_flags import TASK_FLAG, add_config_flags, config_from_args
from .errors import CommandError
from .extras import require
from .sweep_flags import add_pool_flags, run_sweep

__all__ = ["NAME", "add_parser", "check", "run"]

NAME = "evaluate"


def add_parser(subparsers) -> argparse.ArgumentParser:
    from baselines.planner import SYNC_MODES
    from uav_timewindow_env.scenario import PRESETS

    from ..acting.planner_agent import TIMINGS
    from ..measuring.evaluate import EvaluationConfig

    parser = subparsers.add_parser(NAME, help="every agent on the same held-out scenarios")
    add_config_flags(
        parser, EvaluationConfig,
        choices={"preset": PRESETS, "planner_sync": SYNC_MODES, "planner_timing": TIMINGS},
        types={"agents": (agent_specs, "A,A"), "planner_repairs": non_negative_int,
               "planner_separation_margin": non_negative_float, "seed": non_negative_int},
        **TASK_FLAG)
    add_pool_flags(parser)
    parser.add_argument("--out", type=Path, default=Path("runs/evaluate"),
                        help="output folder (resumed when it holds the same evaluation)")
    parser.add_argument("--no-figures", action="store_true",
                        help="tables only: comparison.md and comparison.csv, without"
                             " matplotlib")
    return parser


def check(args: argparse.Namespace):
    """The config of ``args``, once the first held-out scenario and every planner's view
    of it are made and matplotlib imports where the figures need it.

    :raises CommandError: a bad setting (one the scenario cannot take, too), or matplotlib
        missing without ``--no-figures``.
    """
    from ..measuring.evaluate import EvaluationConfig, planning_scenarios

    try:
        config = config_from_args(EvaluationConfig, args)
        planning_scenarios(config)
    except ValueError as exc:
        raise CommandError(exc) from None
    if not args.no_figures:
        require("figures", "each figure of evaluate", "--no-figures writes the tables only")
    return config


def run(args: argparse.Namespace) -> int:
    from ..measuring.evaluate import run_evaluation, write_outputs

    return run_sweep(args, check(args), run_evaluation, write_outputs, "comparison.md",
                     "episodes.jsonl")
