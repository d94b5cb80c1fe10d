"""The layout of the PettingZoo env's info dicts: one flat dict of numbers per UAV.

Every value is a real number (a Python ``float``, or an ``int`` for ``status``), so that a
library that turns infos into arrays (TorchRL's ``PettingZooWrapper`` builds one tensor
spec per key from the reset infos) can read all of them, and every key is present at every
reset and step.

- ``arrival_time`` (float): when the UAV reached its slot (interpolated inside the step);
  ``inf`` until it has arrived (not NaN: an info must equal itself, as PettingZoo's seed
  test and every ``==`` on infos ask).
- ``path_length`` (float): the path flown so far (Eq 12).
- ``fitness`` (float): Eq 10 of the path so far.
- ``min_clearance`` (float): the lowest height above the terrain so far.
- ``min_separation`` (float): the closest approach to another UAV so far (``inf``: none
  yet).
- ``window_violation`` (float): the distance of the arrival time from the window; before
  arrival, the lateness so far ``max(0, t - hi)``.
- ``status`` (int): the status code; ``STATUS_NAMES[code]`` is its name (``flying``,
  ``arrived``, ``crashed``, ``collided``, ``out_of_bounds``, ``timeout``).
- ``reward_<part>`` (float): each named reward part of the step (``reward_progress``,
  ``reward_step_cost``, ...; 0 at a reset), one key per entry of ``REWARD_PARTS``.

:func:`status_name` and :func:`reward_parts` give back the name and the ``{part: value}``
dict of one info.
"""

from __future__ import annotations

from collections.abc import Mapping

from .core import STATUS_NAMES
from .layouts import REWARD_PARTS

__all__ = ["INFO_KEYS", "PART_KEYS", "reward_parts", "status_name"]

PART_KEYS: dict[str, str] = {name: f"reward_{name}" for name in REWARD_PARTS}
"""The info key of each reward part."""

INFO_KEYS: tuple[str, ...] = ("arrival_time", "path_length", "fitness", "min_clearance",
                              "min_separation", "window_violation", "status",
                              *PART_KEYS.values())
"""Every key of an info dict, in the order the env writes them."""


def status_name(info: Mapping[str, float]) -> str:
    """The name of ``info["status"]`` (``"arrived"``, ``"timeout"``...)."""
    return STATUS_NAMES[int(info["status"])]


def reward_parts(info: Mapping[str, float]) -> dict[str, float]:
    """``{part: value}`` of the reward parts in ``info``, in the order of ``REWARD_PARTS``."""
    return {name: info[key] for name, key in PART_KEYS.items()}
