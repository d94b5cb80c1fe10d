"""The one way a test needs an optional dependency: :func:`require`.

Outside CI a dependency that does not import skips the tests that need it, with a reason
that names it and the extra that installs it (``pytest -ra`` lists the reasons, and the
run ends with a section naming every dependency that was missing). With ``CI=true`` (as
``.ci/run`` and CI services set it) a dependency that does not import fails the run
instead: each CI venv is built with the extras its tests need, so a missing one is a
broken install step, not a reason to drop tests unseen.
"""

from __future__ import annotations

import importlib
import os
from types import ModuleType

import pytest

#: The dependencies that did not import in this run: module -> the extra that installs it.
MISSING: dict[str, str] = {}


def in_ci() -> bool:
    """Whether the ``CI`` variable says this run is CI (``true``, ``1`` or ``yes``)."""
    return os.environ.get("CI", "").strip().lower() in {"true", "1", "yes"}


def require(module: str, extra: str) -> ModuleType:
    """Import ``module`` for the tests that need it; returns the module.

    Called at module level it covers the whole test file; inside a test or a fixture it
    covers that test.

    :param module: the module to import (``"stable_baselines3"``, ``"ray.rllib"``).
    :param extra: the ``uav-timewindow`` extra that installs it (``"rl"``), for the message.
    :raises pytest.fail.Exception: under CI, when ``module`` does not import.
    :raises pytest.skip.Exception: elsewhere, when ``module`` does not import.
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        error = str(exc)  # reported outside the handler: one message, not a chain
    hint = f"pip install 'uav-timewindow[{extra}]'"
    if in_ci():
        pytest.fail(f"{module} does not import ({error}), and CI=true: the CI venv is"
                    f" built with it, so its tests may not be skipped ({hint})", pytrace=False)
    MISSING[module] = extra
    pytest.skip(f"{module} does not import ({error}): {hint}", allow_module_level=True)
