"""The task suite: named scenario recipes, each with its own held-out seed, graded from
the paper's scene to swarms, landing schedules and dense terrain.

:data:`TASKS` maps each name of :data:`~uav_timewindow_env.scenario.PRESETS` to a
:class:`Task`: its :class:`~uav_timewindow_env.scenario.ScenarioConfig` (the preset's,
:data:`~uav_timewindow_env.scenario.PRESET_CONFIGS`), a description and
the seed of its held-out scenarios (episode ``k`` of the held-out set is
``task.config.sample(default_rng(SeedSequence([held_out_seed, k])))``, as ``uav-tw
evaluate`` draws them). Every task is a preset of :func:`~.scenario.make_config`, so
``parallel_env("swarm16")``, ``parallel_env(task="swarm16")``,
``gymnasium.make(gym_id("swarm16"))`` and ``--task swarm16`` on the command line all
build the same env. ``paper`` and ``random`` are the presets as they were before the
suite (their episodes are unchanged, and so is their held-out seed, 2024).

The figures that grade the tasks (straight-line and planner on-time success, compute per
episode) are measured in ``docs/tasks.md``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

from .scenario import PRESET_CONFIGS, PRESETS, Scenario, ScenarioConfig

__all__ = ["GYM_NAMESPACE", "TASKS", "Task", "gym_id", "held_out_scenarios"]

#: The Gymnasium namespace of the tasks' ids (:func:`gym_id`).
GYM_NAMESPACE = "uav_timewindow_env"


@dataclass(frozen=True)
class Task:
    """One named task.

    :param name: the task's name (its key in :data:`TASKS`, its ``config.name``).
    :param config: the recipe each episode is drawn from.
    :param description: one paragraph: what the task asks and why it is hard.
    :param held_out_seed: the seed of the task's held-out scenarios (see the module
        docstring): 2024 for ``paper`` and ``random`` (``uav-tw evaluate``'s seed before
        the suite), one of its own for every other task.
    """

    name: str
    config: ScenarioConfig
    description: str
    held_out_seed: int

    def __post_init__(self) -> None:
        if not isinstance(self.config, ScenarioConfig):
            raise TypeError(f"config must be a ScenarioConfig, got {type(self.config).__name__}")
        if self.config.name != self.name:
            raise ValueError(f"config.name={self.config.name!r} must be the task's name"
                             f" {self.name!r}")
        if isinstance(self.held_out_seed, bool) or not isinstance(self.held_out_seed, int) or (
                self.held_out_seed < 0):
            raise ValueError(f"held_out_seed must be an integer >= 0, got"
                             f" {self.held_out_seed!r}")

    @property
    def gym_id(self) -> str:
        """The task's Gymnasium id (:func:`gym_id`)."""
        return gym_id(self.name)

    def held_out(self, episodes: int | range) -> list[Scenario]:
        """The task's held-out scenarios: the first ``episodes`` (an int) or those of a
        range (:func:`held_out_scenarios` with :attr:`held_out_seed`)."""
        ks = range(episodes) if isinstance(episodes, int) else episodes
        return held_out_scenarios(self.config, self.held_out_seed, ks)

    def to_json(self) -> dict[str, Any]:
        """Plain JSON values; :meth:`from_json` reads them back."""
        return {"name": self.name, "description": self.description,
                "held_out_seed": self.held_out_seed, "config": self.config.to_json()}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Task:
        """The task :meth:`to_json` wrote."""
        return cls(name=data["name"], config=ScenarioConfig.from_json(dict(data["config"])),
                   description=data["description"], held_out_seed=data["held_out_seed"])


def held_out_scenarios(config: ScenarioConfig, seed: int, episodes) -> list[Scenario]:
    """Scenario ``k`` for each ``k`` of ``episodes``, drawn from
    ``SeedSequence([seed, k])`` (each independent of the others)."""
    return [config.sample(np.random.default_rng(np.random.SeedSequence([seed, int(k)])))
            for k in episodes]


def gym_id(task: str) -> str:
    """The Gymnasium id of ``task``: ``uav_timewindow_env/UAVTimeWindow-<task>-v0`` (the
    ``paper`` task also keeps the original ``uav_timewindow_env/UAVTimeWindow-v0``).

    :raises ValueError: an unknown task.
    """
    if task not in PRESETS:
        raise ValueError(f"unknown task {task!r}; choose one of {PRESETS}")
    return f"{GYM_NAMESPACE}/UAVTimeWindow-{task}-v0"


_TASK_LIST = (
    Task("paper", PRESET_CONFIGS["paper"], held_out_seed=2024, description=(
        "Section 4 of the paper: four UAVs from the four corners (10,10,10), (10,90,10),"
        " (90,10,10), (90,90,10) to four slots around the common goal (50,50,50), over six"
        " random mountains, inside one common window. Every start is the same distance"
        " from its slot, so the synchrony is easy; the mountains are the task.")),
    Task("random", PRESET_CONFIGS["random"], held_out_seed=2024, description=(
        "Four random starts and a random goal in the box's central half, six random"
        " mountains, one common window derived from the longest start-slot distance."
        " Unequal distances make the UAVs pace themselves; starts may lie on either side"
        " of a mountain.")),
    Task("staggered", PRESET_CONFIGS["staggered"], held_out_seed=2401, description=(
        "A landing schedule: six random starts, a random goal, and UAV k's window opens"
        " 4k seconds after UAV 0's (each window 2 s wide), so the UAVs must not arrive"
        " together: each has to pace its own flight, and the late ones wait in the air"
        " without crowding the early ones' slots.")),
    Task("swarm8", PRESET_CONFIGS["swarm8"], held_out_seed=2402, description=(
        "Eight UAVs started around the box's edge (evenly spaced along it from a random"
        " phase, jittered), to eight slots (radius 11, 8.4 apart) around a random goal,"
        " one common window. Each UAV observes its ring neighbour and its 3 nearest"
        " flying UAVs: who is near changes as the swarm converges.")),
    Task("swarm16", PRESET_CONFIGS["swarm16"], held_out_seed=2403, description=(
        "Sixteen UAVs from the box's edge to sixteen slots (radius 21, 8.2 apart) around a"
        " random goal, one common window; each observes its ring neighbour and its 4 nearest"
        " flying UAVs. Separation now depends on who is near, and every one of the 16"
        " must arrive on time for the episode to count.")),
    Task("swarm32", PRESET_CONFIGS["swarm32"], held_out_seed=2404, description=(
        "Thirty-two UAVs in a wider box (170 x 170 x 100, seventeen mountains: the same"
        " density) from its edge (20 apart along it) to thirty-two slots (radius 42, 8.2"
        " apart) around a random goal, one common window, ring neighbour and 4 nearest."
        " The scaling test of the planners: their cost checks every pair of paths.")),
    Task("dense", PRESET_CONFIGS["dense"], held_out_seed=2405, description=(
        "Four random starts and a random goal over fourteen tall narrow peaks (40-75 high,"
        " spreads 5-9, against 20-60 and 6-14 elsewhere): straight lines meet a peak, and"
        " the valleys between them are narrow, so the UAVs must climb over or thread"
        " through and still arrive inside one common window.")),
    Task("dem", PRESET_CONFIGS["dem"], held_out_seed=2406, description=(
        "Real terrain: six random starts and a random goal over a random 64 x 64-node"
        " sub-window (in one of 8 orientations) of matplotlib's sample elevation model"
        " jacksboro_fault_dem.npz (a ridge in Tennessee, 3 arc-second grid), its relief"
        " scaled to 50 (less where a start or slot needs it, down to 25) and interpolated"
        " bilinearly. Ridges and valleys instead of round hills; one common window.")),
)

#: Every task by name, in the order of :data:`~uav_timewindow_env.scenario.PRESETS`
#: (read-only).
TASKS: Mapping[str, Task] = MappingProxyType({t.name: t for t in _TASK_LIST})
assert tuple(TASKS) == PRESETS, "one task per preset, in their order"
assert all(t.config is PRESET_CONFIGS[n] for n, t in TASKS.items())
