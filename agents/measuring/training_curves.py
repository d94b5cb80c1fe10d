"""Time-to-target curves of training runs, read from their TensorBoard logs.

``python -m agents.measuring.training_curves --out FIG.png LABEL=RUN [LABEL=RUN ...]``
reads ``RUN/tb`` of each ``uav-tw train --engine sb3`` run (every ``events.out.tfevents``
file under it: a resumed run has several) and draws the held-out on-time success
(``eval/on_time_rate``, what the trainer logs at each evaluation) against the wall time
since the run's first logged point and against agent-steps, one panel each, one line a
run. Runs given with the same label are drawn in one colour (training seeds of one
setting). It also prints, per run, the first agent-step count and wall time at which the
on-time success reached each ``--targets`` level (``-`` when it never did).

Wall time is what the logs' timestamps say: the time from the first logged scalar (a
rollout's end, a few seconds after the start) to each evaluation, so a run that was
stopped and resumed counts its pause too. Read it for runs measured alone on the machine.

Needs the ``rl`` extra (tensorboard) and, for the figure, the ``plot`` extra.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

__all__ = ["Curve", "first_reaching", "main", "plot_curves", "read_curve"]

TAG = "eval/on_time_rate"


class Curve:
    """One run's held-out on-time success: ``steps``, ``seconds`` (from the run's first
    logged scalar) and ``values``, in step order."""

    def __init__(self, run: Path, steps: list[int], seconds: list[float],
                 values: list[float]) -> None:
        self.run, self.steps, self.seconds, self.values = run, steps, seconds, values


def read_curve(run: str | Path) -> Curve:
    """The on-time curve of the run folder ``run`` (from ``run/tb``).

    :raises FileNotFoundError: ``run/tb`` holds no event file.
    :raises ValueError: none of its event files has logged ``eval/on_time_rate``.
    """
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run = Path(run)
    files = sorted(Path(run, "tb").rglob("events.out.tfevents.*"))
    if not files:
        raise FileNotFoundError(f"{run}: no TensorBoard event file under {run / 'tb'}")
    start, points = float("inf"), {}
    for f in files:
        acc = EventAccumulator(str(f), size_guidance={"scalars": 0})
        acc.Reload()
        for tag in acc.Tags()["scalars"]:
            for event in acc.Scalars(tag):
                start = min(start, event.wall_time)
                if tag == TAG:  # a resumed run may log a step again: the later one stays
                    points[event.step] = (event.wall_time, event.value)
    if not points:
        raise ValueError(f"{run}: its logs hold no {TAG!r} (no held-out evaluation yet)")
    steps = sorted(points)
    return Curve(run, steps, [points[s][0] - start for s in steps],
                 [points[s][1] for s in steps])


def first_reaching(curve: Curve, target: float) -> tuple[int, float] | None:
    """The first ``(steps, seconds)`` at which ``curve`` reached ``target``, or ``None``."""
    for s, t, v in zip(curve.steps, curve.seconds, curve.values, strict=True):
        if v >= target:
            return s, t
    return None


def plot_curves(curves: Sequence[tuple[str, Curve]], out: str | Path,
                title: str = "held-out on-time success while training") -> Path:
    """Draw ``(label, curve)`` pairs into ``out`` (on-time success against wall time,
    left, and against agent-steps, right); returns ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = list(dict.fromkeys(label for label, _ in curves))
    colours = {lab: f"C{i % 10}" for i, lab in enumerate(labels)}
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    seen: set[str] = set()
    for label, c in curves:
        kw = {"color": colours[label], "alpha": 0.85, "lw": 1.4}
        if label not in seen:
            kw["label"] = label
            seen.add(label)
        left.plot(c.seconds, c.values, **kw)
        right.plot([s / 1e6 for s in c.steps], c.values, **kw)
    left.set_xlabel("wall time since the start (s)")
    right.set_xlabel("agent-steps (millions)")
    left.set_ylabel("on-time success on the held-out evaluation")
    for ax in (left, right):
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    left.legend(loc="lower right", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m agents.measuring.training_curves",
        description="On-time success against wall time and agent-steps, from runs' TB logs.")
    parser.add_argument("runs", nargs="+", metavar="LABEL=RUN",
                        help="a label and a training run folder (the same label: one colour)")
    parser.add_argument("--out", required=True, help="the figure to write (.png)")
    parser.add_argument("--targets", default="0.8,0.9,0.95",
                        help="comma-separated on-time levels to report (default: 0.8,0.9,0.95)")
    parser.add_argument("--title", default="held-out on-time success while training")
    args = parser.parse_args(argv)
    try:
        targets = [float(x) for x in args.targets.split(",")]
    except ValueError:
        parser.error(f"--targets must be comma-separated numbers, got {args.targets!r}")
    curves = []
    for item in args.runs:
        label, sep, run = item.partition("=")
        if not sep or not label or not run:
            parser.error(f"runs are LABEL=RUN, got {item!r}")
        try:
            curves.append((label, read_curve(run)))
        except (OSError, ValueError) as exc:
            parser.error(str(exc))
    for label, c in curves:
        reached = []
        for target in targets:
            hit = first_reaching(c, target)
            reached.append(f">= {target:g}: " + (f"{hit[0] / 1e6:.2f}M steps, {hit[1]:.0f} s"
                                                 if hit else "-"))
        print(f"{label} ({c.run}): final {c.values[-1]:.2f}, best {max(c.values):.2f}; "
              + "; ".join(reached))
    print(f"wrote {plot_curves(curves, args.out, args.title)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
