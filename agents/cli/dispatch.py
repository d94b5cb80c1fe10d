"""``uav-tw``'s entry point: parse, check ``--out``, run the subcommand, and end every way
it can end in one line (:mod:`agents.cli.errors`)."""

from __future__ import annotations

import sys

from .errors import CommandError, interrupted, refuse, stopped_by_ctrl_c
from .out_folder import out_problem
from .parser import COMMANDS, build_parser

__all__ = ["main"]


def main(argv: list[str] | None = None, *, stop_before_work: bool = False) -> int:
    """Run ``uav-tw ARGV``; returns the exit status (0 done, 2 refused, 130 Ctrl-C, or a
    resumable sweep's signal status).

    :param stop_before_work: make every check the command makes before its work (the
        arguments, ``--out``, the extras, the config: its module's ``check(args)``) and
        return 0 there; the fuzz of :mod:`agents.measuring.fuzz` runs the long commands
        so.
    """
    from baselines.runs.worker_pool import SweepInterrupted, ctrl_c_outside_compiles

    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    module = COMMANDS[args.command]  # argparse enforces the choices
    # the words of the command in its messages: uav-tw bench rl: error: ...
    label = " ".join(filter(None, (args.command, getattr(args, "target", None))))
    out = getattr(args, "out", None)
    if out is not None:
        problem = out_problem(out, is_file=getattr(module, "OUT_IS_FILE", False))
        if problem:
            return refuse(label, problem)
    try:
        with ctrl_c_outside_compiles():  # never lost in numba's first compile of a kernel
            if stop_before_work:
                getattr(module, "check", lambda args: None)(args)
                return 0
            if getattr(args, "fuzz", None) is not None:  # bench soak --fuzz N runs every
                module.check(args)  # command, so it runs from here, above them all
                from .fuzz_door import run_fuzz_command

                return run_fuzz_command(args, main)
            return module.run(args)
    except CommandError as exc:
        return refuse(label, exc)
    except SweepInterrupted as exc:  # a resumable sweep stopped by SIGINT/SIGTERM
        return interrupted(args.command, argv, exc)
    except KeyboardInterrupt:  # Ctrl-C in a command that is not a resumable sweep
        return stopped_by_ctrl_c(args.command, argv, out)
