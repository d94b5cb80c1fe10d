"""Grey Wolf Optimizer (GWO)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from .base import Batches, Optimizer

__all__ = ["GWO"]


class GWO(Optimizer):
    r"""Grey Wolf Optimizer.

    Reference: S. Mirjalili, S. M. Mirjalili, A. Lewis, "Grey Wolf Optimizer", Advances in
    Engineering Software 69 (2014) 46-61, Eqs 3.1-3.7.

    The three best solutions found so far lead the pack: alpha, beta, delta (the best three
    of the previous leaders and the current population, so a leader is kept until a better
    wolf replaces it, as in the reference code). Every iteration after the first moves every
    wolf, with fresh uniform numbers ``r1, r2`` in ``[0, 1]`` per wolf, per leader and per
    dimension:

    .. math::

        A = 2 a r_1 - a, \quad C = 2 r_2, \quad
        D_\ell = |C_\ell X_\ell - X|, \quad X_\ell' = X_\ell - A_\ell D_\ell
        \quad (\ell = \alpha, \beta, \delta),

        X \leftarrow \mathrm{clip}\big((X_\alpha' + X_\beta' + X_\delta') / 3\big).

    There is no greedy acceptance: the pack moves regardless and every new position is
    evaluated (``pop_size`` evaluations per iteration). ``a`` decreases linearly from 2
    towards 0 over the planned iterations ``T`` (:attr:`planned_iters`, from ``max_iters``
    or ``max_evals // pop_size``), as in the reference code: the ``l``-th position update
    (``l = 0, 1, ...``) uses ``a = 2 - 2 l / T``, clipped at 0 if the run goes on longer.

    Parameters: none beyond ``pop_size`` (>= 3: three leaders) and the planned length.
    """

    name: ClassVar[str] = "gwo"
    min_pop_size: ClassVar[int] = 3
    defaults: ClassVar[dict[str, Any]] = {}

    def _on_initialized(self) -> None:
        self.leaders_x = np.empty((0, self.dim))
        self.leaders_f = np.empty(0)
        self._update_leaders()

    def _update_leaders(self) -> None:
        pool_x = np.concatenate([self.leaders_x, self.X], axis=0)
        pool_f = np.concatenate([self.leaders_f, self.f])
        idx = np.argsort(pool_f, kind="stable")[:3]
        self.leaders_x = pool_x[idx].copy()
        self.leaders_f = pool_f[idx].copy()

    def _iterate(self) -> Batches:
        update = self._n_iters - 1  # position updates made before this one
        a = max(0.0, 2.0 - 2.0 * update / self.planned_iters)
        n, d = self.pop_size, self.dim
        r1 = self.rng.random((3, n, d))
        r2 = self.rng.random((3, n, d))
        big_a = 2.0 * a * r1 - a
        big_c = 2.0 * r2
        lead = self.leaders_x[:, None, :]  # (3, 1, D)
        dist = np.abs(big_c * lead - self.X[None, :, :])
        xk = lead - big_a * dist  # X1, X2, X3
        x_new = self._clip((xk[0] + xk[1] + xk[2]) / 3.0)
        f = yield x_new
        self.X, self.f = x_new, f
        self._update_leaders()

    def _rescore_points(self) -> list[np.ndarray]:
        return [self.X, self.leaders_x]

    def _apply_rescore(self, costs: list[np.ndarray]) -> None:
        self.f, leaders_f = costs
        self.leaders_f = leaders_f
        # re-rank the leaders under the new cost (population included)
        order = np.argsort(self.leaders_f, kind="stable")
        self.leaders_x, self.leaders_f = self.leaders_x[order], self.leaders_f[order]
        self._update_leaders()
