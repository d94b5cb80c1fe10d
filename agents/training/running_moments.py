"""The running statistics of the reward scalers (the RLlib connector
:mod:`agents.training.rllib_reward_norm` and the TorchRL transform
:mod:`agents.training.torchrl_return_scaling`): ``(count, mean, var)`` triples merged as
SB3's ``RunningMeanStd`` merges them. No ray, no torch."""

from __future__ import annotations

__all__ = ["EMPTY", "START", "combine"]

START = (1e-4, 0.0, 1.0)
"""VecNormalize's ``RunningMeanStd(epsilon=1e-4)`` before any sample: count, mean, var."""
EMPTY = (0.0, 0.0, 0.0)
"""No sample."""


def combine(a: tuple[float, float, float],
            b: tuple[float, float, float]) -> tuple[float, float, float]:
    """``(count, mean, var)`` of two samples together (the parallel-variance formula, as
    SB3's ``RunningMeanStd.update_from_moments``; var is the population variance)."""
    (na, ma, va), (nb, mb, vb) = a, b
    n = na + nb
    if nb == 0:
        return a
    if na == 0:
        return b
    delta = mb - ma
    mean = ma + delta * nb / n
    m2 = va * na + vb * nb + delta * delta * na * nb / n
    return n, mean, m2 / n
