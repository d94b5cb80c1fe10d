"""Which of RLlib's PPO settings stop the window from being learned: each change alone.

``python -m agents.measuring.rllib_ablation --out runs/rllib_ablation`` trains the
default ``--engine rllib`` config (the ``baseline`` row) and, for every entry of
:data:`VARIANTS`, the same config with that one change, all on the tuning seed
(``--seed``, default 0) for ``--steps`` agent-steps each; then flies each trained policy
on the tuning scenarios (``--eval-seeds``, default 1,000,003, the SB3 trainer's own
evaluation seed: an ablation chooses settings, so it never reads the reporting seeds 2024
and 99, which measure the chosen defaults afterwards; ``--episodes`` each) and
writes ``ablation.md`` and ``ablation.json``: per row the change, the on-time success with
its 95% Wilson interval per held-out seed, the share of UAVs inside their window, the last
logged mean episode return and the training wall time.

Every row trains into ``OUT/<row>/`` and evaluates into ``OUT/<row>/eval_<seed>/``; a row
whose training finished (``checkpoint/`` written) is not trained again, so a stopped
ablation goes on where it stopped (a row stopped half-way resumes from its last
checkpoint). The defaults are the SB3 recipe (no KL loss, no value clipping, gradient
clipping at 0.5, rewards scaled by the return's std, SB3's orthogonal initialisation, 3
epochs at lr 5e-4, 64 scenarios a runner); each variant moves one setting back to RLlib's
own default or to an earlier default of ours (``rllib_defaults``: RLlib's own values of
all of them at once, but 5 epochs where RLlib's 30 would take ten times the update), as
docs/training.md's "What made the window learnable" did for SB3.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from ..training.ppo import TrainConfig

__all__ = ["TUNING_SEED", "VARIANTS", "ablation_markdown", "main", "run_ablation"]

#: the held-out seed the rows are compared on: the SB3 trainer's evaluation seed, disjoint
#: from the reporting seeds 2024 and 99.
TUNING_SEED = TrainConfig.eval_seed

#: row name -> the fields of :class:`~agents.training.rllib_ppo.RLlibTrainConfig` it
#: changes from the default config (``baseline``: none).
VARIANTS: dict[str, dict[str, Any]] = {
    "baseline": {},
    "lr_rllib_5e-5": {"learning_rate": 5e-5},
    "lambda_rllib_1.0": {"gae_lambda": 1.0},
    "kl_loss_rllib": {"use_kl_loss": True},
    "vf_clip_rllib_10": {"vf_clip_param": 10.0},
    "no_grad_clip_rllib": {"grad_clip": 0.0},
    "vf_share_layers": {"vf_share_layers": True},
    "no_reward_scaling_rllib": {"reward_scaling": "none"},
    "clip_actions": {"normalize_actions": False, "clip_actions": True},
    "scenarios_16": {"num_envs_per_env_runner": 16},  # slower sampling (docs/cluster.md)
    "rllib_init": {"ortho_init": False},  # torch's default initialisation, RLlib's
    # SB3's policy as it is: a free log std starting at -0.5, and its initialisation
    "free_log_std": {"free_log_std": True, "log_std_init": -0.5},
    # the other fix alone: SB3's free log std with RLlib's initialisation
    "free_log_std_rllib_init": {"free_log_std": True, "log_std_init": -0.5,
                                "ortho_init": False},
    # the defaults before 2026-12-24 (5 epochs at lr 3e-4, RLlib's initialisation; they
    # trained 5M agent-steps, the row trains --steps like every row)
    "epochs_5_lr_3e-4_rllib_init": {"n_epochs": 5, "learning_rate": 3e-4,
                                    "ortho_init": False},
    "epochs_5": {"n_epochs": 5},
    # the train batch without RLlib's phantom rows, advantages standardised over the
    # agent-steps only (3% faster an iteration; learned worse, docs/cluster.md)
    "no_bootstrap_rows": {"bootstrap_rows": False},
    # RLlib's values of every setting above (5 epochs, not RLlib's 30)
    "rllib_defaults": {"use_kl_loss": True, "vf_clip_param": 10.0, "grad_clip": 0.0,
                       "reward_scaling": "none", "num_envs_per_env_runner": 16,
                       "n_epochs": 5, "learning_rate": 5e-5, "gae_lambda": 1.0,
                       "ortho_init": False},
}


def _last_return(run: Path) -> float:
    with (run / "progress.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    return float(rows[-1]["episode_return_mean"]) if rows else float("nan")


def run_ablation(out: str | Path, total_steps: int = 3_000_000, seed: int = 0,
                 eval_seeds: tuple[int, ...] = (TUNING_SEED,), episodes: int = 100,
                 rows: tuple[str, ...] | None = None, workers: int | None = None,
                 progress: bool = True, base=None) -> list[dict[str, Any]]:
    """Train and evaluate every row of :data:`VARIANTS` (or ``rows``) into ``out``
    (module docstring); returns one result dict per row and writes ``ablation.md`` and
    ``ablation.json``.

    :param base: the config the rows change (default: ``RLlibTrainConfig()``, the
        ``--engine rllib`` defaults); its ``total_steps`` and ``seed`` are replaced by
        ``total_steps`` and ``seed``.
    :raises ValueError: an unknown row name.
    """
    from ..acting.episodes import summarise
    from ..training.rllib_ppo import RLlibTrainConfig, _last_checkpoint, train_rllib
    from .evaluate import EvaluationConfig, run_evaluation

    out = Path(out)
    names = tuple(VARIANTS) if rows is None else rows
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        raise ValueError(f"rows: unknown {unknown}; choose from {', '.join(VARIANTS)}")
    base = replace(base or RLlibTrainConfig(), total_steps=total_steps, seed=seed)
    results = []
    for name in names:
        config = replace(base, **VARIANTS[name])
        run = out / name
        timing = run / "wall_time.json"
        if not (run / "checkpoint").is_dir():
            start = time.perf_counter()
            before = json.loads(timing.read_text())["seconds"] if timing.exists() else 0.0
            resume = _last_checkpoint(run) is not None
            if not resume:  # stopped before its first checkpoint: start it afresh
                for stale in ("config.json", "progress.csv"):
                    (run / stale).unlink(missing_ok=True)
            train_rllib(config, run, resume=resume, progress=progress)
            timing.write_text(json.dumps({"seconds": before + time.perf_counter() - start})
                              + "\n")
        row: dict[str, Any] = {"row": name, "changes": VARIANTS[name],
                               "wall_time_s": json.loads(timing.read_text())["seconds"]
                               if timing.exists() else None,
                               "last_episode_return": _last_return(run), "held_out": {}}
        spec = f"rllib={run}"
        for s in eval_seeds:
            ev = EvaluationConfig(agents=(spec,), episodes=episodes, seed=s)
            records = run_evaluation(ev, run / f"eval_{s}", workers=workers,
                                     progress=progress)
            row["held_out"][str(s)] = summarise(records, [spec])[0]
        results.append(row)
        _write(out, results, eval_seeds)
    return results


def ablation_markdown(results: list[dict[str, Any]], eval_seeds: tuple[int, ...]) -> str:
    """The table of :func:`run_ablation`'s results."""
    head = ["row", "change"] + [f"on time, seed {s} (95% CI)" for s in eval_seeds] + [
        "in window", "last return", "wall time (s)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in results:
        change = ", ".join(f"{k}={v}" for k, v in r["changes"].items()) or "(defaults)"
        cells = [r["row"], change]
        shares = []
        for s in eval_seeds:
            h = r["held_out"][str(s)]
            cells.append(f"{h['on_time_rate']:.0%} ({h['on_time_low']:.0%}-"
                         f"{h['on_time_high']:.0%})")
            shares.append(h["in_window_share"])
        cells.append(f"{sum(shares) / len(shares):.0%}")
        cells.append(f"{r['last_episode_return']:.3g}")
        cells.append("-" if r["wall_time_s"] is None else f"{r['wall_time_s']:,.0f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _write(out: Path, results: list[dict[str, Any]], eval_seeds: tuple[int, ...]) -> None:
    (out / "ablation.json").write_text(json.dumps(results, indent=1, default=str) + "\n")
    (out / "ablation.md").write_text(ablation_markdown(results, eval_seeds))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m agents.measuring.rllib_ablation",
        description="RLlib PPO settings, each changed alone: train on a training seed,"
                    " evaluate on the tuning seed, write ablation.md")
    parser.add_argument("--out", type=Path, default=Path("runs/rllib_ablation"),
                        help="output folder (resumed)")
    parser.add_argument("--steps", type=int, default=3_000_000,
                        help="agent-steps per row (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="training (tuning) seed")
    parser.add_argument("--eval-seeds", default=str(TUNING_SEED),
                        help="evaluation seeds, comma-separated (default: %(default)s, the tuning"
                             " seed)")
    parser.add_argument("--episodes", type=int, default=100,
                        help="held-out episodes per seed (default: %(default)s)")
    parser.add_argument("--rows", default=",".join(VARIANTS),
                        help="rows to run, comma-separated (default: all)")
    parser.add_argument("--workers", type=int, default=None,
                        help="evaluation processes (default: all cores)")
    args = parser.parse_args(argv)
    try:
        seeds = tuple(int(x) for x in args.eval_seeds.split(","))
        rows = tuple(x.strip() for x in args.rows.split(",") if x.strip())
        results = run_ablation(args.out, args.steps, args.seed, seeds, args.episodes, rows,
                               args.workers)
    except (ValueError, FileExistsError, FileNotFoundError, ImportError) as exc:
        print(f"rllib_ablation: error: {exc}", file=sys.stderr)
        return 2
    print(ablation_markdown(results, seeds))
    print(f"wrote {(args.out / 'ablation.md').resolve()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
