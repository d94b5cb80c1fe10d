"""Communication graphs between UAVs (Section 2.1 of the paper).

A graph is its adjacency matrix ``A``: ``A[i, j] != 0`` means that ``j`` is a neighbour of
``i`` (``i`` receives ``j``'s information). Out-degree of ``i`` is ``sum_j A[i, j]``,
in-degree ``sum_j A[j, i]``; the graph is *balanced* when the two are equal for every node,
which the paper assumes for its time adjustment and which we require.
"""

from __future__ import annotations

import numpy as np

from .validation import numbers
from .value_cache import ValueCache

__all__ = ["GRAPH_KINDS", "complete_graph", "make_adjacency", "neighbour_table", "ring_graph",
           "shared_neighbour_table"]

GRAPH_KINDS = ("ring", "complete")


def ring_graph(n: int) -> np.ndarray:
    """The balanced directed ring: UAV ``i`` hears UAV ``(i + 1) % n``."""
    a = np.zeros((n, n), dtype=np.float64)
    if n > 1:
        a[np.arange(n), (np.arange(n) + 1) % n] = 1.0
    return a


def complete_graph(n: int) -> np.ndarray:
    """Every UAV hears every other one."""
    return np.ones((n, n), dtype=np.float64) - np.eye(n)


def make_adjacency(graph: str | object, n: int) -> np.ndarray:
    """Build and validate an adjacency matrix from a kind name or a matrix.

    :param graph: ``"ring"``, ``"complete"`` or an ``(n, n)`` array-like.
    :param n: number of UAVs.
    :raises ValueError: unknown kind, a matrix of anything but numbers, or one that is
        not square ``(n, n)``, has a
        non-zero diagonal, negative or non-finite weights, or is not balanced.
    """
    if isinstance(graph, str):
        if graph == "ring":
            return ring_graph(n)
        if graph == "complete":
            return complete_graph(n)
        raise ValueError(f"graph must be one of {GRAPH_KINDS} or a matrix, got {graph!r}")
    a = numbers("graph", graph)
    validate_adjacency(a, n)
    return a


_VALID = ValueCache()  # the last 64 distinct matrices found valid (by value)


def validate_adjacency(a: np.ndarray, n: int) -> None:
    """Raise ``ValueError`` naming the problem when ``a`` is not a valid balanced graph
    (a matrix found valid before is recognised by its value and not checked again)."""
    _VALID.get((n, a.shape, a.dtype.str, a.tobytes()), lambda: _check_adjacency(a, n))


def _check_adjacency(a: np.ndarray, n: int) -> None:
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(f"graph must be a square matrix, got shape {a.shape}")
    if a.shape[0] != n:
        raise ValueError(f"graph must be {n}x{n} for n_uavs={n}, got shape {a.shape}")
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise ValueError(f"graph weights must be finite and >= 0, got {a.tolist()}")
    if np.any(np.diag(a) != 0):
        raise ValueError(f"graph must have a zero diagonal, got diagonal {np.diag(a).tolist()}")
    out_deg = a.sum(axis=1)
    in_deg = a.sum(axis=0)
    if not np.all(np.abs(out_deg - in_deg) <= 1e-8 + 1e-5 * np.abs(in_deg)):  # allclose
        raise ValueError(
            f"graph must be balanced (in-degree == out-degree per node): out-degrees"
            f" {out_deg.tolist()}, in-degrees {in_deg.tolist()}"
        )


def neighbour_table(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Neighbours of each UAV as a padded index table.

    :returns: ``(idx, valid)``, both ``(n, K)`` with ``K`` the largest out-degree:
        ``idx[i, k]`` is the k-th neighbour of ``i`` (in increasing order; ``i`` itself where
        padded) and ``valid[i, k]`` says whether the entry is a real neighbour.
    """
    n = a.shape[0]
    mask = a != 0
    k = int(mask.sum(axis=1).max()) if n else 0
    # each row's neighbours first, in increasing order (a stable sort of "not a neighbour")
    order = np.argsort(~mask, axis=1, kind="stable")[:, :k]
    valid = np.take_along_axis(mask, order, axis=1)
    idx = np.where(valid, order, np.arange(n)[:, None])
    return idx, valid


_TABLES = ValueCache()


def shared_neighbour_table(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`neighbour_table` of ``a``, read-only and shared: computed once per distinct
    matrix (by value; the last 64 distinct ones are kept), since every reset of an env
    asks for the table of the same graph again."""
    a = np.asarray(a)
    return _TABLES.get((a.shape, a.dtype.str, a.tobytes()), lambda: _read_only(neighbour_table(a)))


def _read_only(arrays):
    for x in arrays:
        x.setflags(write=False)
    return arrays
