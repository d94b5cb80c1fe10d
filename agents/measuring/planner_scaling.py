"""The planners' compute per episode as the swarm grows (docs/tasks.md).

``python -m agents.measuring.planner_scaling`` plans one recipe at several swarm sizes:
``swarm32``'s (edge starts, the 170 x 170 x 100 box, seventeen mountains) with ``n_uavs``
from ``--sizes`` (default 4, 8, 16, 32), the slot radius the smallest whole number that
puts adjacent slots 8 apart, ``--scenarios`` scenarios each (``SeedSequence([seed, k])``)
and every optimiser at the paper's budget (100 individuals, 100 generations per UAV,
the ``consensus`` time adjustment). Per row: the seconds of
:func:`baselines.planner.plan` alone, its evaluations and the microseconds per
evaluation, the seconds of the planner agent as ``uav-tw evaluate`` flies it (plan
repair and the flight included) and its on-time success. It prints a markdown table and
the JSON rows (``--json PATH``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["main", "measure", "scaling_config", "scaling_markdown"]

ALGORITHMS = ("gwo", "wpa", "pso", "afsa", "ga")
SLOT_GAP = 8.0  # adjacent slots at least this far apart (2 safe distances)


def scaling_config(n_uavs: int):
    """``swarm32``'s recipe with ``n_uavs`` UAVs, up to 4 nearest neighbours sensed and the
    smallest whole slot radius that puts adjacent slots :data:`SLOT_GAP` apart."""
    from uav_timewindow_env import make_config
    from uav_timewindow_env.scenario import min_slot_radius

    radius = float(math.ceil(max(5.0, min_slot_radius(n_uavs, SLOT_GAP))))
    return make_config("swarm32", n_uavs=n_uavs, nearest=min(4, n_uavs - 1),
                       goal_slot_radius=radius)


def measure(sizes: tuple[int, ...], scenarios: int, seed: int,
            algorithms: tuple[str, ...] = ALGORITHMS) -> list[dict[str, Any]]:
    """One row per (size, algorithm), in that order (see the module docstring)."""
    from agents.acting.episodes import fly_episode
    from agents.measuring.evaluate import EvaluationConfig, _planner_options, make_agent
    from baselines.planner import plan
    from uav_timewindow_env.tasks import held_out_scenarios

    options = _planner_options(EvaluationConfig(agents=("straight",)))
    rows = []
    for n in sizes:
        cfg = scaling_config(n)
        drawn = held_out_scenarios(cfg, seed, range(scenarios))
        for alg in algorithms:
            plan_s, evals, agent_s, on_time = [], [], [], []
            for k, s in enumerate(drawn):
                start = time.perf_counter()
                result = plan(s, alg, sync=options["sync"], seed=k)
                plan_s.append(time.perf_counter() - start)
                evals.append(result.n_evals)
                record = fly_episode(make_agent(alg, options), cfg, s, seed=k)
                agent_s.append(record["compute_time"])
                on_time.append(bool(record["on_time"]))
            rows.append({"n_uavs": n, "algorithm": alg, "plan_s": float(np.mean(plan_s)),
                         "evals": float(np.mean(evals)),
                         "us_per_eval": 1e6 * float(np.sum(plan_s)) / float(np.sum(evals)),
                         "agent_s": float(np.mean(agent_s)),
                         "on_time": float(np.mean(on_time))})
    return rows


def scaling_markdown(rows: list[dict[str, Any]]) -> str:
    """One line per algorithm: optimiser / as-flown seconds and microseconds per evaluation
    at each size."""
    sizes = sorted({r["n_uavs"] for r in rows})
    algs = list(dict.fromkeys(r["algorithm"] for r in rows))
    cell = {(r["algorithm"], r["n_uavs"]): r for r in rows}
    head = " | ".join(f"{n} UAVs" for n in sizes)
    lines = [f"| planner: optimiser / as flown (s), us per evaluation | {head} |",
             "|---|" + "---:|" * len(sizes)]
    for a in algs:
        parts = [f"{cell[a, n]['plan_s']:.2f} / {cell[a, n]['agent_s']:.2f},"
                 f" {cell[a, n]['us_per_eval']:.1f} us" for n in sizes]
        lines.append(f"| {a} | " + " | ".join(parts) + " |")
    return "\n".join(lines) + "\n"


def _ints(text: str) -> tuple[int, ...]:
    try:
        values = tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated integers, got {text!r}") from None
    if not values or min(values) < 2:
        raise argparse.ArgumentTypeError(f"sizes must be integers >= 2, got {text!r}")
    return values


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m agents.measuring.planner_scaling",
        description="the planners' compute per episode at several swarm sizes")
    parser.add_argument("--sizes", type=_ints, default=(4, 8, 16, 32),
                        help="numbers of UAVs, comma-separated (default: 4,8,16,32)")
    parser.add_argument("--scenarios", type=int, default=2,
                        help="scenarios per size (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=77, help="seed of the scenarios")
    parser.add_argument("--algorithms", default=",".join(ALGORITHMS),
                        help="optimisers, comma-separated (default: all five)")
    parser.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = parser.parse_args(argv)
    algorithms = tuple(a.strip() for a in args.algorithms.split(",") if a.strip())
    from baselines import OPTIMIZERS

    unknown = [a for a in algorithms if a not in OPTIMIZERS]
    if unknown or args.scenarios < 1:
        print(f"planner_scaling: error: unknown algorithm(s) {unknown} or --scenarios"
              f" {args.scenarios} < 1", file=sys.stderr)
        return 2
    rows = measure(args.sizes, args.scenarios, args.seed, algorithms)
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")
    print(scaling_markdown(rows), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
