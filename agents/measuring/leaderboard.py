"""The task leaderboard: every agent on every task's held-out set, one table per task,
a summary and a Friedman test across the tasks (``uav-tw leaderboard``).

For each task of :data:`uav_timewindow_env.TASKS` asked for, the leaderboard flies, on
the task's own held-out seed (``TASKS[task].held_out_seed``):

- the straight-line reference (``straight``);
- every planner (``gwo``, ``wpa``, ``pso``, ``afsa``, ``ga``, at the evaluation's default
  settings: :class:`~agents.measuring.evaluate.EvaluationConfig`);
- the per-task PPO policies, one per training seed: the folders ``ppo`` names with
  ``{task}`` and ``{seed}`` filled in (by default ``runs/ppo_{task}_s{seed}``, seeds 0, 1
  and 2, as ``uav-tw train --task T --seed S --out runs/ppo_T_sS`` writes them);
- the generalist: one PPO trained on the mixture of tasks (``uav-tw train --task
  mixture``, :mod:`agents.training.mixture`), by default ``runs/ppo_mixture_s0``.

Each (task, agent) is its own ``uav-tw evaluate`` sweep
(:func:`~agents.measuring.evaluate.run_evaluation`) in ``OUT/<task>/<agent>/``
(``episodes.jsonl`` written as it goes, ``comparison.md``), so the leaderboard resumes
where it stopped (a Ctrl-C keeps every finished episode), a larger episode count extends
it, and an agent added later (a policy trained since) runs alone. The episode count is a
setting per task and per kind of agent (``planner_episodes``: the planners cost seconds
an episode on the swarms; ``episodes``: the straight line and the policies), and every
table states it.

A policy folder that does not exist yet is left out (the tables say which, with the
command that trains it); one that exists but holds no trained policy is refused before
anything runs, as is an unknown task.

Outputs in ``OUT``: ``<task>.md`` (one table per task: on-time success with its 95%
Wilson interval, the UAVs inside their window, the episodes with a separation violation
and the compute per episode, i.e. the agent's planning and acting seconds), ``summary.md``
and ``summary.csv`` (on-time success of every agent on every task, and the Friedman test
with the mean ranks across the tasks, :func:`baselines.paper.experiment.friedman_matrix`;
the per-task PPO enters it as the mean of its seeds) and ``leaderboard.json`` (every
row).
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from baselines.optimizers.minimize import OPTIMIZERS
from uav_timewindow_env.metrics import wilson_interval

from ..acting.episodes import summarise
from .evaluate import EvaluationConfig, check_agent_spec, run_evaluation, write_outputs

__all__ = ["LeaderboardConfig", "LeaderboardEntry", "episode_counts", "leaderboard_entries",
           "run_leaderboard", "write_leaderboard"]

PLANNERS = ("gwo", "wpa", "pso", "afsa", "ga")
PPO_ROW = "ppo"  # the per-task PPO over its seeds, in the summary and the Friedman test
GENERALIST = "generalist"
_COUNT = re.compile(r"^\s*(?:(\w+)\s*=\s*)?(\d+)\s*$")


def episode_counts(text: str, tasks) -> dict[str, int]:
    """Episodes per task from ``"N"`` or ``"N,task=M,..."`` (``N`` for every task not
    named; the default first).

    :raises ValueError: a count below 1, an unknown or repeated task, no default.
    """
    from uav_timewindow_env import TASKS

    default, given = None, {}
    for item in str(text).split(","):
        m = _COUNT.match(item)
        if m is None or int(m.group(2)) < 1:
            raise ValueError(f"expected N or task=N with N >= 1, got {item.strip()!r} in"
                             f" {text!r}")
        name, n = m.group(1), int(m.group(2))
        if name is None:
            if default is not None:
                raise ValueError(f"one default count only, got {text!r}")
            default = n
        elif name not in TASKS:
            raise ValueError(f"unknown task {name!r} in {text!r}; tasks: {tuple(TASKS)}")
        elif name in given:
            raise ValueError(f"task {name!r} counted twice in {text!r}")
        else:
            given[name] = n
    if default is None and set(tasks) - set(given):
        raise ValueError(f"no count for {sorted(set(tasks) - set(given))} in {text!r}: start"
                         " with a default N")
    return {t: given.get(t, default) for t in tasks}


@dataclass(frozen=True)
class LeaderboardConfig:
    """What a leaderboard flies (``uav-tw leaderboard``; copied to ``OUT/leaderboard.json``).

    :param tasks: the tasks (names of ``uav_timewindow_env.TASKS``), each on its own
        held-out seed.
    :param episodes: held-out episodes of the straight line and of every policy: ``N``,
        or ``N,task=M,...`` for other counts on some tasks.
    :param planner_episodes: held-out episodes of every planner, the same form: fewer on
        the swarms, whose plans cost seconds each.
    :param planners: the planners flown (optimiser names); empty for none.
    :param ppo: the per-task PPO folders, ``{task}`` and ``{seed}`` filled in; empty for
        none. A folder not there yet is left out and named in the tables.
    :param ppo_seeds: the training seeds of the per-task PPO.
    :param generalist: the folder of the PPO trained on the mixture of tasks (``uav-tw
        train --task mixture``); empty for none; left out while it is not there.
    :param planner_iterations: generations of the planners (Table 1: 100; the
        evaluation's ``planner_iterations``).
    :param planner_pop_size: individuals per UAV of the planners (Table 1: 100).
    """

    tasks: tuple[str, ...] = ("paper", "random", "staggered", "swarm8", "swarm16", "swarm32",
                              "dense", "dem")
    episodes: str = "100"
    planner_episodes: str = "30,staggered=20,dem=20,swarm8=12,swarm16=6,swarm32=4"
    planners: tuple[str, ...] = PLANNERS
    ppo: str = "runs/ppo_{task}_s{seed}"
    ppo_seeds: tuple[int, ...] = (0, 1, 2)
    generalist: str = "runs/ppo_mixture_s0"
    planner_iterations: int = 100
    planner_pop_size: int = 100

    def __post_init__(self) -> None:
        from uav_timewindow_env import TASKS

        for name in ("tasks", "planners", "ppo_seeds"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        if not self.tasks:
            raise ValueError("tasks must name at least one task")
        for t in self.tasks:
            if t not in TASKS:
                raise ValueError(f"tasks: unknown task {t!r}; choose from {tuple(TASKS)}")
        if len(set(self.tasks)) != len(self.tasks):
            raise ValueError(f"tasks must not repeat, got {list(self.tasks)}")
        for name in ("episodes", "planner_episodes"):
            try:
                episode_counts(getattr(self, name), self.tasks)
            except ValueError as exc:
                raise ValueError(f"{name}: {exc}") from None
        for p in self.planners:
            if p not in OPTIMIZERS:
                raise ValueError(f"planners: unknown planner {p!r}; choose from"
                                 f" {tuple(OPTIMIZERS)}")
        if len(set(self.planners)) != len(self.planners):
            raise ValueError(f"planners must not repeat, got {list(self.planners)}")
        if self.ppo and not ("{task}" in self.ppo and "{seed}" in self.ppo):
            raise ValueError(f"ppo must hold {{task}} and {{seed}} (e.g."
                             f" runs/ppo_{{task}}_s{{seed}}), got {self.ppo!r}")
        for s in self.ppo_seeds:
            if isinstance(s, bool) or not isinstance(s, int) or s < 0:
                raise ValueError(f"ppo_seeds must be integers >= 0, got {s!r}")
        if len(set(self.ppo_seeds)) != len(self.ppo_seeds):
            raise ValueError(f"ppo_seeds must not repeat, got {list(self.ppo_seeds)}")
        for entry in leaderboard_entries(self):  # a folder there but not a policy: refused
            if entry.spec is not None:
                try:
                    check_agent_spec(entry.spec)
                    self.evaluation(entry)
                except ValueError as exc:
                    raise ValueError(f"{entry.task}/{entry.name}: {exc}") from None

    def evaluation(self, entry: LeaderboardEntry) -> EvaluationConfig:
        """The ``uav-tw evaluate`` config of one entry (its task's held-out seed).

        :raises ValueError: a setting the evaluation refuses (e.g. a planner population
            too small for its algorithm), or a folder that holds no trained policy.
        """
        return EvaluationConfig(agents=(entry.spec,), episodes=entry.episodes,
                                preset=entry.task, planner_iterations=self.planner_iterations,
                                planner_pop_size=self.planner_pop_size)

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


@dataclass(frozen=True)
class LeaderboardEntry:
    """One (task, agent) of a leaderboard: ``name`` (its row and folder: ``straight``,
    ``ga``, ``ppo_s0``, ``generalist``), ``group`` (its row in the summary: the planner's
    name, ``ppo`` for every seed of the per-task PPO), ``spec`` (the ``--agents`` entry;
    ``None`` while its policy folder does not exist), ``episodes`` and ``train`` (the
    command that trains a missing policy)."""

    task: str
    name: str
    group: str
    spec: str | None
    episodes: int
    train: str = ""


def leaderboard_entries(config: LeaderboardConfig) -> list[LeaderboardEntry]:
    """Every (task, agent) of ``config``, in table order."""
    episodes = episode_counts(config.episodes, config.tasks)
    planner_episodes = episode_counts(config.planner_episodes, config.tasks)
    out = []
    for t in config.tasks:
        out.append(LeaderboardEntry(t, "straight", "straight", "straight", episodes[t]))
        out += [LeaderboardEntry(t, p, p, p, planner_episodes[t]) for p in config.planners]
        if config.ppo:
            for s in config.ppo_seeds:
                folder = config.ppo.format(task=t, seed=s)
                out.append(LeaderboardEntry(
                    t, f"ppo_s{s}", PPO_ROW, f"ppo={folder}" if Path(folder).exists() else None,
                    episodes[t], f"uav-tw train --task {t} --seed {s} --out {folder}"))
        if config.generalist:
            folder = config.generalist
            out.append(LeaderboardEntry(
                t, GENERALIST, GENERALIST, f"ppo={folder}" if Path(folder).exists() else None,
                episodes[t], f"uav-tw train --task mixture --out {folder}"))
    return out


def run_leaderboard(config: LeaderboardConfig, out: str | Path, *, workers: int | None = None,
                    progress: bool = True, say=print) -> list[dict[str, Any]]:
    """Run (or resume, or extend) every evaluation of ``config`` into ``out/<task>/<agent>``;
    returns one summary row per entry (:func:`agents.acting.episodes.summarise`'s, plus
    ``task``, ``name``, ``group``; entries whose policy is missing get ``missing``).

    :raises ValueError: a folder that holds another evaluation (from
        :func:`~agents.measuring.evaluate.run_evaluation`).
    :raises SweepInterrupted: SIGINT or SIGTERM; what is finished stays on disk.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "leaderboard.json").write_text(json.dumps({"config": config.to_json()}, indent=2)
                                          + "\n")
    rows = []
    for entry in leaderboard_entries(config):
        base = {"task": entry.task, "name": entry.name, "group": entry.group,
                "planned_episodes": entry.episodes}
        if entry.spec is None:
            rows.append({**base, "missing": entry.train})
            continue
        evaluation = config.evaluation(entry)
        folder = out / entry.task / entry.name
        if progress:
            say(f"{entry.task} / {entry.name}: {entry.episodes} episodes in {folder}")
        records = run_evaluation(evaluation, folder, workers=workers, progress=progress)
        write_outputs(records, evaluation, folder, figures=False)
        (row,) = summarise(records, [entry.spec])
        rows.append({**base, **row, "seed": evaluation.seed})
    write_leaderboard(rows, config, out)
    return rows


# --------------------------------------------------------------------------- outputs


def _pct(x: float) -> str:
    return "-" if isinstance(x, float) and math.isnan(x) else f"{x:.0%}"


def _seconds(x: float) -> str:
    return "-" if math.isnan(x) else f"{x:.3g}"


def group_rates(rows: list[dict[str, Any]]) -> dict[str, dict[str, dict[str, Any]]]:
    """``{group: {task: {"rate", "episodes", "on_time", "low", "high", "members",
    "compute"}}}``: a group's on-time success on a task, the per-task PPO's the mean over
    its seeds (its interval from the pooled episodes), and its compute per episode (the
    mean over the seeds)."""
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for r in rows:
        if "missing" in r:
            continue
        g = out.setdefault(r["group"], {}).setdefault(
            r["task"], {"rates": [], "episodes": 0, "on_time": 0, "seconds": []})
        g["rates"].append(r["on_time_rate"])
        g["seconds"].append(r["compute_time"])
        g["episodes"] += r["episodes"]
        g["on_time"] += round(r["on_time_rate"] * r["episodes"])
    # in table order, the learned ones last: per-task PPO, then the generalist
    out = {g: out[g] for g in sorted(out, key=lambda g: (g == GENERALIST, g == PPO_ROW))}
    for tasks in out.values():
        for g in tasks.values():
            g["rate"] = float(np.mean(g["rates"]))
            g["compute"] = float(np.mean(g["seconds"]))
            g["low"], g["high"] = wilson_interval(g["on_time"], g["episodes"])
            g["members"] = len(g["rates"])
    return out


def friedman_across_tasks(rates: dict[str, dict[str, dict[str, Any]]], tasks) -> list[dict]:
    """The Friedman test of on-time success with the tasks as blocks
    (:func:`baselines.paper.experiment.friedman_matrix`; rank 1: the highest success on a
    task): first over the groups measured on every task of ``tasks``; when some group
    lacks a task, a second test over every group on the tasks that all of them have."""
    from baselines.paper.experiment import friedman_matrix

    tests = []
    complete = [g for g in rates if all(t in rates[g] for t in tasks)]
    if complete:
        x = [[-rates[g][t]["rate"] for g in complete] for t in tasks]
        tests.append({**friedman_matrix(x, complete), "tasks": list(tasks),
                      "left_out": [g for g in rates if g not in complete]})
    if len(complete) < len(rates):
        shared = [t for t in tasks if all(t in rates[g] for g in rates)]
        if shared:
            groups = list(rates)
            x = [[-rates[g][t]["rate"] for g in groups] for t in shared]
            tests.append({**friedman_matrix(x, groups), "tasks": shared, "left_out": []})
    return tests


def _task_table(task: str, rows: list[dict[str, Any]]) -> str:
    from uav_timewindow_env import TASKS

    seed = TASKS[task].held_out_seed
    lines = [f"# `{task}` (held-out seed {seed})", "",
             "On-time success: every UAV arrives inside its own window, none fails, no"
             " separation violation (95% Wilson interval). Compute: the agent's planning"
             " and acting seconds per episode.", "",
             "| agent | episodes | on-time success | 95% interval | UAVs inside their window |"
             " episodes with a separation violation | compute per episode (s) |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    missing = []
    for r in rows:
        if "missing" in r:
            missing.append(f"- `{r['name']}`: not trained yet (`{r['missing']}`)")
            continue
        lines.append(f"| {r['name']} | {r['episodes']} | {_pct(r['on_time_rate'])} |"
                     f" {_pct(r['on_time_low'])}-{_pct(r['on_time_high'])} |"
                     f" {_pct(r['in_window_share'])} | {_pct(r['separation_violations'])} |"
                     f" {_seconds(r['compute_time'])} |")
    if missing:
        lines += ["", "Not measured:", *missing]
    return "\n".join(lines) + "\n"


def summary_markdown(rows: list[dict[str, Any]], tasks) -> str:
    """``summary.md``: every group's on-time success per task (episodes in brackets) and
    the Friedman tests (:func:`friedman_across_tasks`)."""
    rates = group_rates(rows)
    head = "| agent | " + " | ".join(f"`{t}`" for t in tasks) + " |"
    lines = ["# Leaderboard: on-time success per task", "",
             "Each task on its own held-out seed; episodes in brackets (`ppo`: the mean over"
             " its training seeds, their episodes added up; `-`: not measured).", "",
             head, "|---|" + "---:|" * len(tasks)]
    for g, by_task in rates.items():
        cells = [f"{_pct(by_task[t]['rate'])} ({by_task[t]['episodes']})" if t in by_task
                 else "-" for t in tasks]
        lines.append(f"| {g} | " + " | ".join(cells) + " |")
    lines += ["", "Compute per episode (seconds of planning and acting):", "", head,
              "|---|" + "---:|" * len(tasks)]
    for g, by_task in rates.items():
        cells = [_seconds(by_task[t]["compute"]) if t in by_task else "-" for t in tasks]
        lines.append(f"| {g} | " + " | ".join(cells) + " |")
    for test in friedman_across_tasks(rates, tasks):
        order = sorted(test["mean_ranks"], key=test["mean_ranks"].get)
        verdict = ("not applicable (needs 3 agents, 2 tasks and a task without a full tie)"
                   if test["p"] != test["p"] else
                   f"chi-square = {test['statistic']:.4g}, df = {test['k'] - 1},"
                   f" p = {test['p']:.3g}")
        lines += ["", f"## Friedman test across {test['n']} tasks", "",
                  f"{test['k']} agents on {', '.join(f'`{t}`' for t in test['tasks'])}"
                  f" (scipy.stats.friedmanchisquare on on-time success, the tasks as blocks):"
                  f" {verdict}." + (f" Left out (not measured on every task):"
                                    f" {', '.join(test['left_out'])}." if test["left_out"]
                                    else ""),
                  "", "| agent | mean rank (1: best) |", "|---|---:|",
                  *(f"| {a} | {test['mean_ranks'][a]:.2f} |" for a in order)]
    return "\n".join(lines) + "\n"


def write_leaderboard(rows: list[dict[str, Any]], config: LeaderboardConfig,
                      out: str | Path) -> dict[str, Path]:
    """Write ``<task>.md`` per task, ``summary.md``, ``summary.csv`` and
    ``leaderboard.json``; returns their paths."""
    out = Path(out)
    written = {}
    for t in config.tasks:
        written[f"{t}.md"] = out / f"{t}.md"
        written[f"{t}.md"].write_text(_task_table(t, [r for r in rows if r["task"] == t]))
    written["summary.md"] = out / "summary.md"
    written["summary.md"].write_text(summary_markdown(rows, config.tasks))
    keys = ("task", "name", "group", "episodes", "on_time_rate", "on_time_low",
            "on_time_high", "in_window_share", "separation_violations", "compute_time")
    csv = [",".join(keys)] + [",".join(str(r.get(k, "")) for k in keys) for r in rows
                              if "missing" not in r]
    written["summary.csv"] = out / "summary.csv"
    written["summary.csv"].write_text("\n".join(csv) + "\n")
    rates = group_rates(rows)
    written["leaderboard.json"] = out / "leaderboard.json"
    written["leaderboard.json"].write_text(json.dumps(
        {"config": config.to_json(), "rows": rows,
         "friedman": friedman_across_tasks(rates, config.tasks)}, indent=2,
        default=float) + "\n")
    return written
