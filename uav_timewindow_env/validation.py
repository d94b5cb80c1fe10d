"""Checks for values as they enter: each raises ``ValueError`` naming the field and value."""

from __future__ import annotations

import math
from dataclasses import asdict
from typing import Any

import numpy as np

__all__ = ["check_non_negative_fields", "check_seed", "finite", "finite_range", "integer",
           "non_negative", "numbers", "positive"]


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


def finite(name: str, value: Any) -> None:
    """``value`` must be a finite number."""
    if not (_is_number(value) and math.isfinite(value)):
        raise ValueError(f"{name} must be a finite number, got {value!r}")


def finite_range(name: str, value: Any) -> tuple[float, float]:
    """``value`` must be a pair ``(low, high)`` of finite numbers with ``low <= high``;
    returns it as floats."""
    try:
        lo, hi = value
    except (TypeError, ValueError):
        lo = hi = None
    if not (_is_number(lo) and _is_number(hi) and math.isfinite(lo) and math.isfinite(hi)
            and lo <= hi):
        raise ValueError(f"{name} must be finite with low <= high, got {value!r}")
    return float(lo), float(hi)


def numbers(name: str, value: Any) -> np.ndarray:
    """``value`` as a ``float64`` array, or a ``ValueError`` naming ``name`` where it holds
    anything but real numbers (strings, objects, ragged nesting)."""
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        arr = None
    if arr is None or isinstance(value, (str, bytes)):
        raise ValueError(f"{name} must hold real numbers, got {value!r}")
    return arr


def integer(name: str, value: Any, minimum: int, *, allow_none: bool = False) -> None:
    """``value`` must be an integer (Python or numpy, never a bool) ``>= minimum``; with
    ``allow_none``, ``None`` passes too."""
    if allow_none and value is None:
        return
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        extra = " or None" if allow_none else ""
        raise ValueError(f"{name} must be an integer >= {minimum}{extra}, got {value!r}")


def check_seed(seed: Any) -> int | None:
    """A reset seed as it enters: ``None`` or an integer >= 0 (numpy integers accepted and
    returned as ``int``, which is what Gymnasium's seeding takes)."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be None or an integer >= 0, got {seed!r}")
    return int(seed)


def check_non_negative_fields(obj: Any, label: str, skip: tuple[str, ...] = ()) -> None:
    """Every field of the dataclass ``obj`` but those in ``skip`` must be finite and >= 0
    (``label`` names the kind, e.g. ``"reward weight"``)."""
    for name, value in asdict(obj).items():
        if name in skip:
            continue
        if not (_is_number(value) and np.isfinite(value) and value >= 0):
            raise ValueError(f"{label} {name} must be finite and >= 0, got {value!r}")
