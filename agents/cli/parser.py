"""The ``uav-tw`` argument parser: one-line errors, every default in the help, and one
sub-parser per subcommand (each command module's ``add_parser``)."""

from __future__ import annotations

import argparse

from . import bench, evaluate, leaderboard, plan, readings, render, reproduce, train
from .arg_types import show

__all__ = ["COMMANDS", "HelpFormatter", "Parser", "build_parser"]

#: Each subcommand's module: ``NAME``, ``add_parser(subparsers)`` and ``run(args) -> int``
#: (``OUT_IS_FILE``: its ``--out`` names a file, not a folder).
COMMANDS = {m.NAME: m for m in (reproduce, readings, train, evaluate, leaderboard, plan, render,
                                 bench)}


class Parser(argparse.ArgumentParser):
    """``argparse`` with one-line errors (``PROG: error: MESSAGE``, exit 2) and every
    option's default in its help (:class:`HelpFormatter`)."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    def parse_args(self, args=None, namespace=None):
        """As argparse's, but an unrecognised argument is refused by the subcommand it was
        given to (``uav-tw reproduce: error: unrecognized arguments: --bogus``), not by
        the top-level parser, which cannot name the command."""
        parsed, extras = self.parse_known_args(args, namespace)
        if extras:
            self._chosen(parsed).error(f"unrecognized arguments: {' '.join(extras)}")
        return parsed

    def _chosen(self, parsed: argparse.Namespace) -> argparse.ArgumentParser:
        """The deepest subcommand's parser that ``parsed`` chose."""
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction):
                sub = action.choices.get(getattr(parsed, action.dest, None))
                if sub is not None:
                    return sub._chosen(parsed) if isinstance(sub, Parser) else sub
        return self


class HelpFormatter(argparse.HelpFormatter):
    """Appends ``(default: X)`` to every option's help that does not say its default
    already (tuples shown comma-separated, as they are typed)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "default" in text or action.default is argparse.SUPPRESS or not action.option_strings:
            return text
        return f"{text} (default: {show(action.default).replace('%', '%%')})"


def build_parser() -> argparse.ArgumentParser:
    """The parser of every subcommand (:data:`COMMANDS`)."""
    parser = Parser(
        prog="uav-tw",
        description="Multi-UAV path planning with time windows: env, planners, PPO.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in COMMANDS.values():
        module.add_parser(sub)
    return parser
