"""Artificial fish swarm algorithm (AFSA)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from . import afsa_kernels
from .base import Batches, Optimizer

__all__ = ["AFSA"]


class AFSA(Optimizer):
    r"""Artificial fish swarm algorithm, for minimisation.

    Reference: Li Xiaolei, Shao Zhijiang, Qian Jixin, "An optimizing method based on
    autonomous animats: fish-swarm algorithm", Systems Engineering - Theory & Practice
    22(11) (2002) 32-38 (in Chinese).

    Notation: ``X_i`` a fish, ``Y_i`` its cost, ``N`` the number of fish, ``visual`` the
    range of sight (Euclidean), ``step`` the largest move, ``delta`` the crowd factor.
    ``move(X, T) = X + r step (T - X) / ||T - X||`` with ``r ~ U[0, 1)`` per fish (no move if
    ``T = X``). The neighbours of fish ``i`` are the other fish within ``visual``; ``n_f``
    their number. Every iteration after the first, for all fish at once:

    * **swarm**: the centre ``X_c`` (mean of the neighbours) is evaluated; eligible if
      ``n_f > 0``, ``Y_c < Y_i`` and the neighbourhood is not crowded, ``n_f / N < delta``;
      candidate ``move(X_i, X_c)``.
    * **follow**: ``X_j`` the best neighbour (known cost); eligible if ``n_f > 0``,
      ``Y_j < Y_i`` and ``n_f / N < delta``; candidate ``move(X_i, X_j)``.
    * a fish eligible for either evaluates its candidate(s) (one batch for the swarm) and
      moves to the better one (whether or not it improves on ``X_i``: these moves are not
      greedy in the original).
    * **prey**, for the other fish: up to ``try_number`` attempts, each drawing
      ``X_j = X_i + visual U(-1, 1)^D`` for every fish still searching (one batch per
      attempt); the first ``X_j`` with ``Y_j < Y_i`` ends the search and the fish moves
      ``move(X_i, X_j)``; after ``try_number`` failures it makes a **random move**
      ``X_i + visual U(-1, 1)^D``. The new positions are evaluated (one batch).

    All points are clipped to the box. The best point ever evaluated (the original's
    "bulletin board") is :attr:`best_x`.

    Crowding for minimisation. The original (maximising food concentration) moves to the
    centre if ``Y_c / n_f > delta Y_i``: the centre is better *and* not crowded, with the
    crowding measured through the food concentration per fish. That product form does not
    carry over to costs (which may be negative or zero), so, as is usual for minimisation,
    the two conditions are tested separately: ``Y_c < Y_i`` (better) and
    ``n_f / N < delta`` (fewer than a fraction ``delta`` of the swarm in sight), the same
    test for following. With ``delta >= 1`` crowding never blocks a move.

    Parameters (defaults): ``visual=None`` (``0.05 * ||upper - lower||``, 5% of the box's
    diagonal), ``step=None`` (``= visual``), ``delta=0.618``, ``try_number=5``,
    ``shrink=1.0``: ``visual`` and ``step`` are multiplied by ``shrink`` after every
    iteration. ``shrink=1`` (the original) keeps them fixed, and fixed parameters limit the
    precision to about the scale of ``visual``; a ``shrink`` below 1 (e.g. 0.98) is a
    common extension for precision, not part of Li et al. The defaults for ``visual`` and
    ``step`` (the reference gives none that scale with the box) were the best of a small
    grid on 10-D sphere/Rastrigin with ``shrink=1``. ``pop_size >= 2``.
    """

    name: ClassVar[str] = "afsa"
    min_pop_size: ClassVar[int] = 2
    defaults: ClassVar[dict[str, Any]] = {
        "visual": None,
        "step": None,
        "delta": 0.618,
        "try_number": 5,
        "shrink": 1.0,
    }

    def _setup(self) -> None:
        if self.params["visual"] is None:
            self.params["visual"] = 0.05 * float(np.linalg.norm(self.upper - self.lower))
        self.visual = self._param_number("visual", low=0.0, low_open=True)
        if self.params["step"] is None:
            self.params["step"] = self.visual
        self.step_size = self._param_number("step", low=0.0, low_open=True)
        self.delta = self._param_number("delta", low=0.0, low_open=True)
        self.try_number = self._param_int("try_number", low=0)
        self.shrink = self._param_number("shrink", low=0.0, high=1.0, low_open=True)

    def _iterate(self) -> Batches:
        n, d = self.pop_size, self.dim
        X, f = self.X, self.f
        lo, hi = self.lower, self.upper
        visual = self.visual
        nb = np.empty((n, n), dtype=bool)
        n_f = np.empty(n, dtype=np.int64)
        ok = np.empty(n, dtype=bool)
        j = np.empty(n, dtype=np.intp)
        y_j = np.empty(n)
        afsa_kernels.neighbours(X, f, X @ X.T, visual * visual, self.delta, nb, n_f, ok,
                                j, y_j)

        # swarm: evaluate the centres of the fish that may swarm
        has = np.flatnonzero(ok)
        y_c = np.full(n, np.inf)
        centre = np.zeros_like(X)
        if has.size:
            batch = np.empty((has.size, d))
            afsa_kernels.centres(nb[has].astype(np.float64) @ X, n_f, has, lo, hi, centre,
                                 batch)
            y_c[has] = yield batch
        # swarm if the centre is better, follow the best neighbour if it is better
        swarm = np.empty(n, dtype=bool)
        follow = np.empty(n, dtype=bool)
        i_s, i_f, prey = afsa_kernels.behaviours(ok, f, y_c, y_j, swarm, follow)
        n_move = i_s.size + i_f.size
        # the moves to the centre, then to the best neighbour (one uniform per fish)
        x_move = np.empty((n_move, d))
        if n_move:
            r = self.rng.random(i_s.size)
            r_f = self.rng.random(i_f.size)
            step = self.step_size
            afsa_kernels.move(X, i_s, centre, i_s, r, step, lo, hi, x_move, 0)
            afsa_kernels.move(X, i_f, X, j[i_f], r_f, step, lo, hi, x_move, i_s.size)
        # prey (then a random move) for the rest; its first attempt is scored in the same
        # batch as the swarm/follow moves (it depends on neither's outcome)
        found = np.zeros(prey.size, dtype=bool)
        target = X[prey]
        f_prey = f[prey]
        act = np.arange(prey.size)
        for attempt in range(self.try_number if prey.size else 0):
            ids = prey[act]
            trial = np.empty((ids.size, d))
            afsa_kernels.offset(X, ids, visual, self.rng.uniform(-1.0, 1.0, (ids.size, d)),
                                lo, hi, trial)
            if attempt == 0 and n_move:
                c = yield np.concatenate([x_move, trial], axis=0)
                afsa_kernels.take_moves(X, f, swarm, follow, x_move, c[:n_move])
                c = c[n_move:]
                n_move = 0
            else:
                c = yield trial
            if afsa_kernels.prey_found(c, f_prey, act, trial, found, target) == 0:
                break
            act = np.flatnonzero(~found)
        if n_move:  # no prey attempt was made: the moves alone
            c_move = yield x_move.copy()
            afsa_kernels.take_moves(X, f, swarm, follow, x_move, c_move)
        if prey.size:
            new = np.empty((prey.size, d))
            got = np.flatnonzero(found)
            if got.size:
                afsa_kernels.move(X, prey[got], target, got, self.rng.random(got.size),
                                  self.step_size, lo, hi, new, 0)
            lost = np.flatnonzero(~found)
            if lost.size:
                afsa_kernels.offset(X, prey[lost], visual,
                                    self.rng.uniform(-1.0, 1.0, (lost.size, d)), lo, hi,
                                    new[got.size:])
                new[np.concatenate([got, lost])] = new.copy()
            c = yield new
            X[prey] = new
            f[prey] = c

        self.visual *= self.shrink
        self.step_size *= self.shrink
