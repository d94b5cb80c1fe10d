"""Episode metrics that judge a flight against its time windows: on-time success.

**On-time success** (the headline of every comparison): an episode succeeds when every
UAV arrives, none fails (crash, collision, out of the box) or times out, no two UAVs come
closer than the safe distance at any time, and every UAV's arrival time lies inside its
own window ``[lo, hi]`` (the ends included). The paper's flight-time error (the mean
pairwise ``|t_i - t_j|`` over the arrived UAVs) cannot rank an agent whose UAVs fail, so
it is reported beside this, never instead of it.

Everything here works on plain per-UAV lists (what ``episodes.jsonl`` records), so any
metric can be recomputed from the records without flying the episodes again.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["in_window", "on_time_success", "timing_summary", "wilson_interval"]


def in_window(arrival_times: Sequence[float | None], windows: Sequence[Sequence[float]]
              ) -> list[bool]:
    """Per UAV: arrived (``arrival_time`` not ``None``) inside its window ``[lo, hi]``."""
    return [t is not None and lo <= t <= hi
            for t, (lo, hi) in zip(arrival_times, windows, strict=True)]


def on_time_success(statuses: Sequence[str], arrival_times: Sequence[float | None],
                    windows: Sequence[Sequence[float]], min_separations: Sequence[float],
                    safe_distance: float) -> bool:
    """On-time success of one episode (module docstring).

    :param statuses: each UAV's final status (``"arrived"``, ``"crashed"``, ...).
    :param arrival_times: each UAV's arrival time, ``None`` where it did not arrive.
    :param windows: each UAV's ``(lo, hi)``.
    :param min_separations: each UAV's closest approach to any other UAV in the episode.
    :param safe_distance: the scenario's safe distance.
    """
    arrived = all(s == "arrived" for s in statuses)
    separated = all(m >= safe_distance for m in min_separations)
    return arrived and separated and all(in_window(arrival_times, windows))


def timing_summary(arrival_times: Sequence[float | None], windows: Sequence[Sequence[float]]
                   ) -> tuple[int, float | None]:
    """``(UAVs inside their window, mean |arrival - window centre| over the arrived UAVs)``;
    the mean is ``None`` when no UAV arrived."""
    inside = sum(in_window(arrival_times, windows))
    errors = [abs(t - 0.5 * (lo + hi))
              for t, (lo, hi) in zip(arrival_times, windows, strict=True) if t is not None]
    return inside, (float(np.mean(errors)) if errors else None)


def wilson_interval(successes: int, trials: int, z: float = 1.959963984540054
                    ) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95% for the default ``z``).

    ``(p + z^2/2n +- z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)`` with ``p = k/n``
    (Wilson 1927); ``(nan, nan)`` for ``n = 0``.

    :raises ValueError: ``successes`` outside ``[0, trials]``.
    """
    if not 0 <= successes <= trials:
        raise ValueError(f"successes must lie in [0, trials={trials}], got {successes}")
    if trials == 0:
        return math.nan, math.nan
    n = float(trials)
    p = successes / n
    z2 = z * z
    centre = p + z2 / (2 * n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    denom = 1 + z2 / n
    return max(0.0, (centre - half) / denom), min(1.0, (centre + half) / denom)
