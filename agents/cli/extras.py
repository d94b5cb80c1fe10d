"""The optional extras a command needs, checked before its work starts, so that a sweep
never runs for an hour and then stops for a missing plotting or statistics library."""

from __future__ import annotations

import importlib

from .errors import CommandError

__all__ = ["EXTRAS", "require"]

_PACKAGES = {"PIL": "Pillow", "scipy.stats": "scipy"}  # the names pip installs

#: What each need imports, and the extra of ``pyproject.toml`` that installs it.
EXTRAS = {
    "figures": (("matplotlib", "PIL"), "plot"),
    "gif": (("matplotlib", "PIL"), "plot"),
    "statistics": (("scipy.stats",), "paper"),
    "sb3": (("torch", "stable_baselines3"), "rl"),
    "hypothesis": (("hypothesis",), "test"),
}


def require(need: str, what: str, hint: str = "") -> None:
    """Import what ``need`` (a key of :data:`EXTRAS`) needs.

    :param what: what needs it, for the message (``"reproduce's stats.md"``).
    :param hint: a way round it, said last (``"--no-figures writes the tables only"``).
    :raises CommandError: a module is missing; the message names it, the extra and the
        ``pip`` line.
    """
    modules, extra = EXTRAS[need]
    for name in modules:
        try:
            importlib.import_module(name)
        except ImportError as exc:
            package = _PACKAGES.get(name, name.split(".")[0])
            raise CommandError(
                f"{what} needs {package}, which is not installed ({exc}):"
                f" pip install 'uav-timewindow[{extra}]'" + (f"; {hint}" if hint else "")
            ) from None
