"""The readings of the paper's open points, and the sensitivity sweep over them.

The paper leaves open several things that decide the size of Table 3's flight-time
errors. Each is an :class:`~baselines.paper.experiment.ExperimentConfig` field (and a flag of
``uav-tw reproduce`` / ``plan``); :func:`reading_grid` makes every combination of the
values asked for, :func:`run_readings` runs each as its own resumable Table 3 sweep
(``OUT/NAME/``, :func:`reading_name`) and :func:`sensitivity_markdown` puts their Table 3
rows next to the paper's (``uav-tw readings``).

- ``speed_start`` (``carry``, ``v_mid``, ``on_time``): Step 5 computes the flight times
  "according to the mile and the velocity of the UAV" and Eq 19 multiplies
  "current_velocity"; whether that is the speed the last generation ended with
  (``carry``) or a fresh one every generation (``v_mid``; ``on_time``, the speed that
  reaches the arrival sphere at the window's centre) is not said;
- ``sync_rounds`` (``once``, ``fixed_point``): Step 6, "According to Equations (18)-(20),
  update the flight time of each UAV", then the next generation: one round, or rounds
  until the times stop changing;
- ``scenario`` (``fresh``, ``fixed``): Section 4's space "includes randomly generated
  obstacles", which favours new mountains per run (``fresh``); the paper shows one
  terrain, and its 400 runs may be 400 optimiser seeds on it (``fixed``:
  :func:`~baselines.paper.experiment.fixed_scenario`, runs differing only by the seeds);
- ``goal_slot_radius`` (``0``, ``5``; any >= 0): Section 4 gives one goal point for all
  four UAVs (``0``, separation waived near it); ``5`` gives each UAV its own slot around it;
- ``n_waypoints`` (``1`` to ``4``; any >= 1): Table 1's "Dimensions 3" reads as one free
  3-D waypoint per UAV (``1``); ``4`` is our default.

Section 4's starts ``(10,10,10), (10,90,10), (90,10,10), (90,90,10)`` and common goal
``(50,50,50)`` hold in every reading. ``sync="paper"`` is ``carry`` + ``once`` and
``sync="consensus"`` is ``on_time`` + ``fixed_point`` (:mod:`baselines.planning.time_sync`).
"""

from __future__ import annotations

import itertools
import json
import math
import re
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from ..planning.time_sync import SPEED_STARTS, SYNC_ROUNDS
from .experiment import (
    PAPER_TABLE3,
    SCENARIOS,
    ExperimentConfig,
    load_runs,
    run_experiment,
    summarise,
    write_outputs,
)

__all__ = [
    "PAPER_NAMES",
    "READING_OPTIONS",
    "earlier_readings",
    "reading_grid",
    "reading_name",
    "run_readings",
    "sensitivity_markdown",
    "sensitivity_rows",
]

#: The choices of each reading field (the two numeric ones: the values the issue names).
READING_OPTIONS = {
    "speed_start": SPEED_STARTS,
    "sync_rounds": SYNC_ROUNDS,
    "scenario": SCENARIOS,
    "goal_slot_radius": (0.0, 5.0),
    "n_waypoints": (1, 2, 3, 4),
}
#: Our algorithm behind each of the paper's Table 3 rows (its GWO is the wolf pack).
PAPER_NAMES = {"wpa": "GWO", "afsa": "AFO", "pso": "PSO", "ga": "GA"}
#: The paper's ranking by mean error, best first, in our names.
PAPER_ORDER = ("wpa", "afsa", "pso", "ga")
#: Mean errors below this (seconds) are floating-point rounding of equal times: readings
#: whose every mean is below it are shown without an order.
ROUNDING = 1e-9


def reading_name(config: ExperimentConfig) -> str:
    """A folder name that spells the reading, e.g. ``carry-once-fresh-r5-wp4``."""
    start, rounds = config.reading
    return (f"{start}-{rounds}-{config.scenario}-r{config.goal_slot_radius:g}"
            f"-wp{config.n_waypoints}")


def reading_grid(base: ExperimentConfig, **values: Sequence[Any]) -> list[ExperimentConfig]:
    """Every combination of the reading fields' ``values`` (a field not given keeps
    ``base``'s value), as configs that otherwise equal ``base``.

    :raises ValueError: a field that is not a reading field, or no value for one.
    """
    unknown = sorted(set(values) - set(READING_OPTIONS))
    if unknown:
        raise ValueError(f"unknown reading field(s) {unknown}; choose from"
                         f" {sorted(READING_OPTIONS)}")
    start, rounds = base.reading
    current = {"speed_start": start, "sync_rounds": rounds, "scenario": base.scenario,
               "goal_slot_radius": base.goal_slot_radius, "n_waypoints": base.n_waypoints}
    axes = {k: tuple(values.get(k, (v,))) for k, v in current.items()}
    for k, v in axes.items():
        if not v:
            raise ValueError(f"{k} needs at least one value")
    configs, seen = [], set()
    for combo in itertools.product(*axes.values()):
        cfg = replace(base, sync="paper", **dict(zip(axes, combo, strict=True)))
        if reading_name(cfg) not in seen:
            seen.add(reading_name(cfg))
            configs.append(cfg)
    return configs


_NAME = re.compile(r"(carry|v_mid|on_time)-(once|fixed_point)-(fresh|fixed)"
                   r"-r([0-9]+(?:\.[0-9]+)?)-wp([0-9]+)")


def earlier_readings(base: ExperimentConfig, out: Path, skip: Sequence[str] = ()
                     ) -> list[tuple[ExperimentConfig, list[dict]]]:
    """The finished readings already in ``out`` that belong in one table with ``base``:
    every sub-folder named as :func:`reading_name` spells it (not in ``skip``) whose stored
    sweep equals ``base`` in everything but the reading fields (the same runs, budget,
    seed and algorithms) and whose ``runs.jsonl`` holds every run. So ``uav-tw
    readings`` can be called again into the same folder with other values, and its
    ``sensitivity.md`` covers all of them. A folder that differs, or is unfinished, is
    left out (never run or extended from here); returns ``(config, summary rows)`` per
    reading, by name."""
    found = []
    for folder in sorted(Path(out).iterdir()) if Path(out).is_dir() else ():
        m = _NAME.fullmatch(folder.name)
        if m is None or folder.name in skip or not (folder / "runs.jsonl").is_file():
            continue
        start, rounds, scenario, radius, waypoints = m.groups()
        cfg = replace(base, sync="paper", speed_start=start, sync_rounds=rounds,
                      scenario=scenario, goal_slot_radius=float(radius),
                      n_waypoints=int(waypoints))
        try:
            stored = json.loads((folder / "config.json").read_text())
        except (OSError, ValueError):
            continue
        wanted = cfg.to_json()
        if reading_name(cfg) != folder.name or any(
                stored.get(k) != v for k, v in wanted.items()):
            continue
        if any(k in stored and k not in wanted for k in _READING_KEYS):
            continue  # a reading field stored as non-default that this name drops
        records = load_runs(folder / "runs.jsonl")
        if len(records) < cfg.runs * len(cfg.algorithms):
            continue
        found.append((cfg, summarise(records, cfg.algorithms)))
    return found


_READING_KEYS = tuple(READING_OPTIONS)


def run_readings(configs: Sequence[ExperimentConfig], out: Path, *, workers: int | None = None,
                 progress: bool = True) -> list[tuple[ExperimentConfig, list[dict]]]:
    """Run (or resume) each reading's sweep into ``out/NAME`` and write its tables there
    (no figures); returns ``(config, summary rows)`` per reading."""
    results = []
    for cfg in configs:
        folder = Path(out) / reading_name(cfg)
        if progress:
            print(f"reading {reading_name(cfg)} -> {folder}", flush=True)
        records = run_experiment(cfg, folder, workers=workers, progress=progress)
        write_outputs(records, cfg, folder, figures=False)
        results.append((cfg, summarise(records, cfg.algorithms)))
    return results


def sensitivity_rows(results: Sequence[tuple[ExperimentConfig, list[dict]]]) -> list[dict]:
    """One row per reading: each algorithm's Table 3 numbers, the order by mean error,
    whether the paper's order (``wpa < afsa < pso < ga``) holds, and the distance to the
    paper's magnitudes: the mean over the paper's four rows of
    ``|log10(our mean / paper's mean)|`` (0: the same means; 1: a factor of 10 off)."""
    out = []
    for cfg, rows in results:
        by = {r["algorithm"]: r for r in rows}
        means = {a: r["mean"] for a, r in by.items()}
        matched = [a for a in PAPER_NAMES if a in means]
        logs = [abs(math.log10(means[a] / PAPER_TABLE3[PAPER_NAMES[a]][1]))
                for a in matched if means[a] > 0]
        holds = None
        if all(a in means for a in PAPER_ORDER):
            holds = all(means[x] < means[y] for x, y in itertools.pairwise(PAPER_ORDER))
        out.append({
            "reading": reading_name(cfg),
            "config": cfg,
            "rows": by,
            "order": sorted(means, key=means.get),
            "paper_order_holds": holds,
            "log_distance": sum(logs) / len(logs) if logs and len(logs) == len(matched)
            else float("inf"),
        })
    return out


def sensitivity_markdown(results: Sequence[tuple[ExperimentConfig, list[dict]]]) -> str:
    """The sensitivity table: Table 3's optimal / mean / worst / variance per algorithm
    under each reading, the paper's rows beside, and the readings ranked by their
    distance to the paper's magnitudes."""
    srows = sensitivity_rows(results)
    lines = [
        "# Table 3 under each reading of the paper",
        "",
        "Flight-time error of a run = mean over UAV pairs of |t_i - t_j| (seconds); a"
        " reading is `speed_start-sync_rounds-scenario-r<goal slot radius>-wp<free"
        " waypoints>` (baselines/paper/open_points.py). Each reading's own table3.md and stats.md"
        " are in its folder.",
        "",
        "| reading | runs | algorithm | optimal | mean | worst | variance | median |"
        " infeasible runs |",
        "|---|---:|---|---:|---:|---:|---:|---:|---:|",
    ]
    for s in srows:
        for alg, r in s["rows"].items():
            paper = f" (paper's {PAPER_NAMES[alg]})" if alg in PAPER_NAMES else ""
            lines.append(
                f"| {s['reading']} | {r['runs']} | {alg}{paper} | {r['optimal']:.4g} |"
                f" {r['mean']:.4g} | {r['worst']:.4g} | {r['variance']:.4g} |"
                f" {r['median']:.4g} | {r['violation_rate']:.0%} |"
            )
    for method, (a, b, c, d) in PAPER_TABLE3.items():
        lines.append(f"| the paper | 400 | {method} | {a} | {b} | {c} | {d} | | |")
    lines += [
        "",
        "## The readings ranked by their distance to the paper's magnitudes",
        "",
        "Distance: mean over the paper's four rows (wpa = its GWO, afsa = AFO, pso, ga) of"
        " |log10(our mean / the paper's mean)|; 0 is the paper's means, 1 a factor of 10."
        " The paper's order by mean error is GWO < AFO < PSO < GA (wpa < afsa < pso < ga).",
        "",
        "| reading | distance | order by mean, best first | paper's order holds |",
        "|---|---:|---|---|",
    ]
    for s in sorted(srows, key=lambda s: s["log_distance"]):
        holds = {True: "yes", False: "no", None: "n/a"}[s["paper_order_holds"]]
        means = [r["mean"] for r in s["rows"].values()]
        order = (f"every mean below {ROUNDING:g} s (equal times): no order" if max(means) < ROUNDING
                 else " < ".join(s["order"]))
        if max(means) < ROUNDING:
            holds = "n/a"
        lines.append(f"| {s['reading']} | {s['log_distance']:.3g} | {order} | {holds} |")
    return "\n".join(lines) + "\n"
