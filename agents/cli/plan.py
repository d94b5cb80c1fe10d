"""``uav-tw plan``: one scenario, one algorithm (:func:`baselines.paper.experiment.run_one`),
its plan as JSON and its paths and curves as figures (the ``plot`` extra, checked before
the planning starts). The flags are the :class:`~baselines.paper.experiment.ExperimentConfig`
fields of one run."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from .arg_types import one_algorithm
from .config_flags import config_from_args
from .errors import CommandError
from .experiment_flags import add_experiment_flags
from .extras import require

__all__ = ["NAME", "add_parser", "check", "run"]

NAME = "plan"
FIGURES = ("fig3_fitness.png", "fig4_flight_time.png", "fig5_paths.png")


def add_parser(subparsers) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(NAME, help="plan one scenario with one algorithm and plot it")
    parser.add_argument("--algorithm", type=one_algorithm, default=("gwo",), metavar="NAME",
                        help="one of gwo,wpa,pso,afsa,ga (reproduce --algorithms runs several)")
    add_experiment_flags(parser, skip=("runs", "algorithms"), helps={
        "seed": "scenario and planner seed (run 0 of reproduce --seed SEED)"})
    parser.add_argument("--out", type=Path, default=Path("runs/plan"), help="output folder")
    return parser


def check(args: argparse.Namespace):
    """The config of ``args``, once matplotlib imports.

    :raises CommandError: a bad setting, or matplotlib missing.
    """
    from baselines.paper.experiment import ExperimentConfig

    try:
        config = config_from_args(ExperimentConfig, args, runs=1, algorithms=args.algorithm)
    except ValueError as exc:
        raise CommandError(exc) from None
    require("figures", "each figure of plan")
    return config


def run(args: argparse.Namespace) -> int:
    from baselines.paper.experiment import run_one
    from baselines.paper.figures import write_figures

    config = check(args)
    try:
        record = run_one(config, 0, args.algorithm[0])
    except ValueError as exc:  # e.g. a scenario the readings make impossible
        raise CommandError(exc) from None
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "plan.json").write_text(json.dumps(record, indent=1) + "\n")
    written = write_figures([record], config, args.out, names=FIGURES)
    print(f"{args.algorithm[0]}: flight times {[round(t, 2) for t in record['flight_times']]}"
          f"  error {record['flight_time_error']:.4g} s  feasible {record['feasible']}"
          f"  evaluations {record['n_evals']:,}  {record['wall_time']:.1f} s")
    for name in ("plan.json", *written):
        print(f"wrote {(args.out / name).resolve()}")
    return 0
