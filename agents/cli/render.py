"""``uav-tw render``: fly one episode with the straight-line agent and write it as a GIF
(matplotlib and Pillow, the ``plot`` extra, checked before the episode is flown)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from .arg_types import gif_fps, non_negative_int
from .errors import CommandError
from .extras import require

__all__ = ["NAME", "OUT_IS_FILE", "add_parser", "check", "run"]

NAME = "render"
OUT_IS_FILE = True  # --out names the GIF


def add_parser(subparsers) -> argparse.ArgumentParser:
    from uav_timewindow_env.scenario import PRESETS

    parser = subparsers.add_parser(NAME, help="fly one episode (straight-line agent) to a GIF")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="scenario seed")
    parser.add_argument("--task", "--preset", dest="preset", choices=PRESETS, default="paper",
                        help="the task (uav_timewindow_env.TASKS; --preset: its older name)")
    parser.add_argument("--out", type=Path, default=Path("episode.gif"),
                        help="GIF path, ending in .gif")
    parser.add_argument("--fps", type=gif_fps, default=10.0,
                        help="frames per second, from 0.01 to 100 (a GIF frame lasts from"
                             " 10 ms to 100 s)")
    return parser


def check(args: argparse.Namespace) -> None:
    """:raises CommandError: an ``--out`` that does not end in ``.gif`` (the format is
        read from the name), or matplotlib or Pillow missing."""
    if args.out.suffix.lower() != ".gif":
        raise CommandError(f"--out {args.out} does not end in .gif; name the GIF to write,"
                           " e.g. episode.gif")
    require("gif", "render's GIF")


def run(args: argparse.Namespace) -> int:
    from uav_timewindow_env import parallel_env, status_name
    from uav_timewindow_env.rendering import save_gif

    from ..acting.reference import StraightLineAgent, run_episode

    check(args)
    env = parallel_env(preset=args.preset, render_mode="rgb_array")
    frames = []
    infos = run_episode(env, StraightLineAgent(), seed=args.seed,
                        on_step=lambda e: frames.append(e.render()))
    env.close()
    path = save_gif(frames, args.out, fps=args.fps)
    for agent, info in infos.items():
        arrival = "-" if math.isinf(info["arrival_time"]) else f"{info['arrival_time']:.2f}s"
        print(f"{agent}: {status_name(info):<13} arrival {arrival:>7}  path"
              f" {info['path_length']:.1f}")
    print(f"wrote {len(frames)} frames to {path.resolve()}")
    return 0
