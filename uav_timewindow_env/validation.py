"""Checks for values as they enter: each raises ``ValueError`` naming the field and value."""

from __future__ import annotations

import math
from dataclasses import asdict
from typing import Any

import numpy as np

__all__ = ["check_non_negative_fields", "non_negative", "positive"]


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float, np.number)) and not isinstance(value, bool)


def positive(name: str, value: Any) -> None:
    """``value`` must be a finite number > 0."""
    if not (_is_number(value) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def non_negative(name: str, value: Any) -> None:
    """``value`` must be a finite number >= 0."""
    if not (_is_number(value) and math.isfinite(value) and value >= 0):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")


def check_non_negative_fields(obj: Any, label: str, skip: tuple[str, ...] = ()) -> None:
    """Every field of the dataclass ``obj`` but those in ``skip`` must be finite and >= 0
    (``label`` names the kind, e.g. ``"reward weight"``)."""
    for name, value in asdict(obj).items():
        if name in skip:
            continue
        if not (_is_number(value) and np.isfinite(value) and value >= 0):
            raise ValueError(f"{label} {name} must be finite and >= 0, got {value!r}")
