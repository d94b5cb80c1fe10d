"""A pickle payload for the tests that check a loader never unpickles what it is given."""

from __future__ import annotations


class Marker:
    """Unpickling this calls ``open(path, "w")``: it creates the marker file."""

    def __init__(self, path) -> None:
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))
