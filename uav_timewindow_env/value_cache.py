"""A small cache keyed by value, for tables a reset asks for again and again."""

from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import Any

__all__ = ["ValueCache"]


class ValueCache:
    """The values made for the last ``kept`` distinct keys (the oldest goes first).

    :param kept: how many keys are kept.
    """

    def __init__(self, kept: int = 64) -> None:
        self.kept = kept
        self._values: dict[Hashable, Any] = {}

    def get(self, key: Hashable, make: Callable[[], Any]) -> Any:
        """The value kept for ``key``, or ``make()`` kept for it; an error ``make`` raises
        is raised and nothing is kept."""
        if key in self._values:
            return self._values[key]
        value = make()
        if len(self._values) >= self.kept:
            del self._values[next(iter(self._values))]  # the oldest
        self._values[key] = value
        return value
