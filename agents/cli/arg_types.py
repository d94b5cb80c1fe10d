"""The argparse ``type=`` converters of the ``uav-tw`` flags: each turns one command-line
string into a value or raises :class:`argparse.ArgumentTypeError` with a message that
says what is accepted (argparse prefixes it with the flag's name)."""

from __future__ import annotations

import argparse
import math

__all__ = [
    "agent_specs", "algorithms", "batch_sizes", "gif_fps", "int_tuple", "listed",
    "non_negative_float", "non_negative_int", "one_algorithm", "positive_float",
    "positive_int", "positive_ints", "runner_counts", "show", "training_task", "true_or_false",
]


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None


def _integer(text: str, low: int, parse_error: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{parse_error}, got {text!r}") from None
    if value < low:
        raise argparse.ArgumentTypeError(f"expected an integer >= {low}, got {value}")
    return value


def non_negative_int(text: str) -> int:
    """An integer >= 0 (seeds, counts that may be 0)."""
    return _integer(text, 0, "expected an integer")


def positive_int(text: str) -> int:
    """An integer >= 1 (sizes and counts)."""
    return _integer(text, 1, "expected an integer >= 1")


def positive_float(text: str) -> float:
    """A finite number > 0."""
    value = _number(text)
    if not 0 < value < math.inf:
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text}")
    return value


def gif_fps(text: str) -> float:
    """Frames per second of a GIF: from 0.01 to 100 (GIF frame times are stored in
    hundredths of a second, in 16 bits)."""
    value = _number(text)
    if not 0.01 <= value <= 100:
        raise argparse.ArgumentTypeError(f"expected frames per second from 0.01 to 100, got"
                                         f" {text}")
    return value


def non_negative_float(text: str) -> float:
    """A finite number >= 0."""
    value = _number(text)
    if not 0 <= value < math.inf:
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text}")
    return value


def true_or_false(text: str) -> bool:
    """``1/true/yes/on`` or ``0/false/no/off`` (any case)."""
    if text.lower() in ("1", "true", "yes", "on"):
        return True
    if text.lower() in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")


def int_tuple(text: str) -> tuple[int, ...]:
    """Comma-separated integers (any sign: the callers bound them)."""
    try:
        return tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated integers, got {text!r}") from None


def _bounded_ints(text: str, low: int, what: str) -> tuple[int, ...]:
    values = int_tuple(text)
    if not values or min(values) < low:
        raise argparse.ArgumentTypeError(f"{what} >= {low}, got {text!r}")
    return values


def batch_sizes(text: str) -> tuple[int, ...]:
    """Comma-separated batch sizes >= 1."""
    return _bounded_ints(text, 1, "batch sizes must be")


def runner_counts(text: str) -> tuple[int, ...]:
    """Comma-separated env runner counts >= 0."""
    return _bounded_ints(text, 0, "env runner counts must be")


def positive_ints(text: str) -> tuple[int, ...]:
    """Comma-separated integers >= 1."""
    return _bounded_ints(text, 1, "expected integers")


def algorithms(text: str) -> tuple[str, ...]:
    """Comma-separated optimiser names of :data:`baselines.OPTIMIZERS`, none twice."""
    from baselines import OPTIMIZERS

    names = tuple(x.strip() for x in text.split(",") if x.strip())
    unknown = [n for n in names if n not in OPTIMIZERS]
    if not names or unknown:
        raise argparse.ArgumentTypeError(
            f"unknown algorithm(s) {unknown or text!r}; choose from {','.join(OPTIMIZERS)}")
    if len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"algorithms repeat: {text!r}")
    return names


def one_algorithm(text: str) -> tuple[str, ...]:
    """One optimiser name (``plan`` plans with one), as a 1-tuple."""
    names = algorithms(text)
    if len(names) > 1:
        raise argparse.ArgumentTypeError(
            f"plan takes one algorithm, got {text!r}; run plan once per algorithm, or"
            f" reproduce --algorithms {','.join(names)} --runs 1 to compare them")
    return names


def agent_specs(text: str) -> tuple[str, ...]:
    """Comma-separated ``evaluate`` agent specs
    (:func:`agents.measuring.evaluate.check_agent_spec`)."""
    from ..measuring.evaluate import check_agent_spec

    specs = tuple(x.strip() for x in text.split(",") if x.strip())
    if not specs:
        raise argparse.ArgumentTypeError("expected at least one agent")
    try:
        return tuple(check_agent_spec(s) for s in specs)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def listed(kind):
    """An argparse type: comma-separated values, each a choice of ``kind`` (a tuple) or
    converted by ``kind``."""
    def parse(text: str) -> tuple:
        items = [x.strip() for x in text.split(",") if x.strip()]
        if not items:
            raise argparse.ArgumentTypeError(f"expected at least one value, got {text!r}")
        if isinstance(kind, tuple):
            bad = [x for x in items if x not in kind]
            if bad:
                raise argparse.ArgumentTypeError(
                    f"invalid choice(s) {bad}; choose from {','.join(kind)}")
            return tuple(items)
        return tuple(kind(x) for x in items)

    return parse


def show(value: object) -> str:
    """A default as it is typed on the command line (tuples comma-separated)."""
    if value == "":
        return '""'
    if value is None:
        return "none"
    return ",".join(map(str, value)) if isinstance(value, tuple) else str(value)


def training_task(text: str) -> str:
    """What ``uav-tw train --task`` takes: a task, ``mixture`` (every task) or two or more
    tasks separated by commas (:func:`agents.training.mixture.mixture_tasks`)."""
    from ..training.mixture import mixture_tasks

    text = text.strip()
    try:
        tasks = mixture_tasks(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("preset: ")) from None
    return text if tasks is None or text == "mixture" else ",".join(tasks)
