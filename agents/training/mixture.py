"""Training on a mixture of tasks: one shared policy for tasks of different swarm sizes.

``uav-tw train --task mixture`` (every task of :data:`uav_timewindow_env.TASKS`) or
``--task paper,swarm8,dem`` (two or more named tasks) trains one PPO policy, *the
generalist*, on scenarios of all of them at once
(:class:`~agents.training.sb3_vec_env.MixtureVecEnv`: one
:class:`~agents.training.sb3_vec_env.UAVVecEnv` per task side by side, their slots
concatenated).

**One observation size.** A shared MLP takes one input size, but the tasks' observations
differ: ``22 + 8 (K + N)`` entries, ``K`` the graph neighbours (1 on every task's ring) and
``N`` the nearest UAVs sensed (0, 3 or 4: 30 entries on ``paper``, 54 on ``swarm8``, 62 on
``swarm16``). The mixture pads every observation to the largest with zeros at the end:
the missing nearest-neighbour slots. A zero slot is already what the env itself shows for
a slot it cannot fill (status flag 0, "failed or unused": fewer UAVs in the air than
``N``), so a padded ``paper`` observation reads as "no nearby UAV sensed", a state the
policy also meets on the swarm tasks, not an input it never sees. The alternatives were
worse: giving every task the swarms' nearest-neighbour sensing changes the tasks the
leaderboard ranks on (their observations and what a per-task policy sees), and one
network head per size is no longer one shared policy. Padding at the end keeps the own
state (22 entries) and the graph neighbours' slots at the same indices on every task;
so every task of a mixture must have the same number of graph neighbours ``K``
(:func:`mixture_observation_size` checks it). The padded policy's folder says so
(``policy.json``'s ``pads_neighbour_slots``), and its
:class:`~agents.acting.ppo_agent.PPOAgent` pads the observations of whatever task it
flies (``uav-tw evaluate --task T --agents ppo=DIR``), a smaller one only.

**The share of each task.** The mixture keeps about as many slots as one run on its
smallest task (``n_scenarios x U_min``), split evenly over its tasks: task ``t`` of
``U_t`` UAVs steps ``max(1, round(n_scenarios U_min / (T U_t)))`` scenarios
(:func:`scenarios_per_task`; the default mixture at ``n_scenarios = 64``: 8 of each
4-UAV task, 5 of each 6-UAV task, 4 of ``swarm8``, 2 of ``swarm16``, 1 of ``swarm32``,
252 slots against a 4-UAV run's 256). So each task gets about the same share of the
agent-steps (not of the episodes: a ``swarm32`` episode is 32 flights), and a rollout and
an update cost what one task's do; the ``total_steps`` are shared by all the tasks.

During training the held-out evaluation flies ``eval_episodes`` of each task (on
``eval_seed``) and averages each figure over the tasks (:func:`agents.training.ppo.train`).
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["MIXTURE", "check_training_task", "mixture_observation_size", "mixture_tasks",
           "scenarios_per_task"]

#: The training task that mixes every task of :data:`uav_timewindow_env.TASKS`.
MIXTURE = "mixture"


def mixture_tasks(preset: str) -> tuple[str, ...] | None:
    """The tasks of a mixture, or ``None`` when ``preset`` names one task.

    :param preset: a task name, ``"mixture"`` (every task, in the registry's order) or
        two or more task names separated by commas.
    :raises ValueError: an unknown name, a repeated one, or a list of one.
    """
    from uav_timewindow_env import TASKS

    if not isinstance(preset, str):
        raise ValueError(f"preset must be a task name, got {preset!r}")
    if preset in TASKS:
        return None
    if preset == MIXTURE:
        return tuple(TASKS)
    names = tuple(p.strip() for p in preset.split(","))
    unknown = [n for n in names if n not in TASKS]
    if unknown:
        raise ValueError(f"preset must be a task of {tuple(TASKS)}, {MIXTURE!r} or two or"
                         f" more tasks separated by commas, got {preset!r} (unknown:"
                         f" {', '.join(map(repr, unknown))})")
    if len(set(names)) != len(names) or len(names) < 2:
        raise ValueError(f"preset: a mixture names two or more different tasks, got"
                         f" {preset!r}")
    return names


def check_training_task(preset: str) -> None:
    """Raise ``ValueError`` unless ``preset`` is a task or a mixture whose tasks share
    one graph-neighbour count (:func:`mixture_observation_size`)."""
    tasks = mixture_tasks(preset)
    if tasks is not None:
        mixture_observation_size(tasks)


def _neighbour_slots(task: str) -> tuple[int, int]:
    """``(K, N)`` of a task: its graph's largest out-degree and its nearest UAVs sensed."""
    import numpy as np

    from uav_timewindow_env import make_config
    from uav_timewindow_env.graph import make_adjacency

    config = make_config(task)
    adjacency = make_adjacency(config.graph, config.n_uavs)
    return int((np.asarray(adjacency) > 0).sum(axis=1).max()), int(config.nearest)


def mixture_observation_size(tasks: Sequence[str]) -> int:
    """The padded observation size of a mixture: the largest of its tasks'.

    :raises ValueError: tasks with different numbers of graph neighbours (padding at the
        end would move one task's graph slots onto another's nearest slots).
    """
    from uav_timewindow_env.observations import observation_size

    slots = {t: _neighbour_slots(t) for t in tasks}
    degrees = {k for k, _ in slots.values()}
    if len(degrees) > 1:
        raise ValueError("preset: the tasks of a mixture must have the same number of graph"
                         " neighbours, got " + ", ".join(f"{t} {k}" for t, (k, _) in
                                                         slots.items()))
    return max(observation_size(k + n) for k, n in slots.values())


def scenarios_per_task(tasks: Sequence[str], n_scenarios: int) -> dict[str, int]:
    """Scenarios stepped together per task of a mixture (see the module docstring):
    ``max(1, round(n_scenarios U_min / (T U_t)))``."""
    from uav_timewindow_env import make_config

    uavs = {t: make_config(t).n_uavs for t in tasks}
    least = min(uavs.values())
    return {t: max(1, round(n_scenarios * least / (len(tasks) * u))) for t, u in uavs.items()}
