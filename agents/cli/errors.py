"""How a ``uav-tw`` command ends when it cannot go on: a refusal is one line on stderr,
``uav-tw COMMAND: error: ...``, and exit status 2; a sweep stopped by SIGINT/SIGTERM says
what it kept and how to resume; a Ctrl-C elsewhere says so (exit 130)."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

__all__ = ["CommandError", "interrupted", "refuse", "stopped_by_ctrl_c"]


class CommandError(Exception):
    """A refusal of bad input or of a missing extra: :func:`agents.cli.main` prints its
    message as one line and exits with status 2."""


def refuse(command: str, message: object) -> int:
    """Print ``uav-tw COMMAND: error: MESSAGE`` on one line; returns 2, the exit status.

    A message of several lines (an exception's text) is joined into one."""
    text = " ".join(str(message).split())
    print(f"uav-tw {command}: error: {text}", file=sys.stderr)
    return 2


def interrupted(command: str, argv: list[str], exc) -> int:
    """The one line after a sweep stopped by SIGINT/SIGTERM (``exc`` a
    :class:`~baselines.runs.worker_pool.SweepInterrupted`): what is kept, how to resume."""
    print(f"uav-tw {command}: {exc}; {exc.kept} of {exc.total} records kept in {exc.path};"
          f" resume with: uav-tw {shlex.join(argv)}", file=sys.stderr)
    return exc.exit_code


def stopped_by_ctrl_c(command: str, argv: list[str], out: Path | None) -> int:
    """The line after Ctrl-C in a command that is not a resumable sweep; ``train`` says
    how to resume from its checkpoints. Returns 130."""
    line = f"uav-tw {command}: interrupted by Ctrl-C"
    if command == "train" and out is not None:  # it checkpoints as it goes
        again = argv if "--resume" in argv else [*argv, "--resume"]
        line += (f"; the checkpoints in {out / 'checkpoints'} stay; resume with:"
                 f" uav-tw {shlex.join(again)}")
    print(f"\n{line}", file=sys.stderr)
    return 130
