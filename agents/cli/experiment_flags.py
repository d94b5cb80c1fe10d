"""The flags of :class:`baselines.paper.experiment.ExperimentConfig` that ``reproduce``, ``plan``
and ``readings`` share: what the command line adds to the config's fields (choices,
converters, the short ``--waypoints``)."""

from __future__ import annotations

import argparse
from collections.abc import Iterable, Mapping

from .arg_types import algorithms, non_negative_float
from .config_flags import add_config_flags, add_listed_flags

__all__ = ["READING_FIELDS", "add_experiment_flags", "add_reading_lists"]

#: The fields of the readings of the paper's open points (:mod:`baselines.paper.open_points`).
READING_FIELDS = ("speed_start", "sync_rounds", "scenario", "goal_slot_radius", "n_waypoints")
_RENAMES = {"n_waypoints": "--waypoints"}


def _choices() -> dict[str, tuple]:
    from baselines.paper.experiment import BUDGETS, SCENARIOS
    from baselines.planner import PROTOCOLS, SYNC_MODES
    from baselines.planning.time_sync import SPEED_STARTS, SYNC_ROUNDS
    from uav_timewindow_env.scenario import PRESETS

    return {"budget": BUDGETS, "protocol": PROTOCOLS, "sync": SYNC_MODES,
            "speed_start": SPEED_STARTS, "sync_rounds": SYNC_ROUNDS, "scenario": SCENARIOS,
            "task": PRESETS}


_TYPES = {"algorithms": (algorithms, "A,A"), "goal_slot_radius": non_negative_float}


def add_experiment_flags(parser: argparse.ArgumentParser, *, skip: Iterable[str] = (),
                         defaults: Mapping[str, object] | None = None,
                         helps: Mapping[str, str] | None = None) -> list[str]:
    """One flag per :class:`~baselines.paper.experiment.ExperimentConfig` field but ``skip``."""
    from baselines.paper.experiment import ExperimentConfig

    return add_config_flags(parser, ExperimentConfig, skip=skip, renames=_RENAMES,
                            choices=_choices(), types=_TYPES, defaults=defaults, helps=helps)


def add_reading_lists(parser: argparse.ArgumentParser) -> None:
    """The reading fields as comma-separated lists (``uav-tw readings`` runs every
    combination); the speed start and the sync rounds default to all their values."""
    from baselines.paper.experiment import ExperimentConfig
    from baselines.planning.time_sync import SPEED_STARTS, SYNC_ROUNDS

    add_listed_flags(parser, ExperimentConfig, READING_FIELDS, renames=_RENAMES,
                     choices=_choices(), types=_TYPES,
                     defaults={"speed_start": SPEED_STARTS, "sync_rounds": SYNC_ROUNDS})
