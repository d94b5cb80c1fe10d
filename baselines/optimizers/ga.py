"""Real-coded genetic algorithm: tournament selection, SBX, polynomial mutation, elitism
(parents and offspring compete for survival, or a generational step with elites)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from . import ga_kernels
from .base import Batches, Optimizer

__all__ = ["GA"]


class GA(Optimizer):
    r"""Real-coded genetic algorithm with elitist survival.

    References: K. Deb, R. B. Agrawal, "Simulated binary crossover for continuous search
    space", Complex Systems 9 (1995) 115-148 (SBX); K. Deb, M. Goyal, "A combined genetic
    adaptive search (GeneAS) for engineering design", Computer Science and Informatics 26(4)
    (1996) 30-45 (polynomial mutation); the bounded forms of both as in K. Deb et al.'s
    NSGA-II (IEEE Trans. Evol. Comput. 6(2), 2002).

    Every iteration after the first:

    1. selection: ``2 * ceil(m / 2)`` parents by tournaments of ``tournament_size``
       individuals drawn uniformly with replacement (lowest cost wins), ``m`` the number
       of offspring (below);
    2. SBX crossover of consecutive parents, with probability ``p_c`` per pair and, within
       a crossed pair, probability 1/2 per variable (variables equal within ``1e-14`` are not
       crossed). With ``y1 <= y2`` the parents' values, ``u ~ U[0, 1)`` and
       ``eta = eta_c``, the bounded form: for the child towards the lower bound
       ``beta = 1 + 2 (y1 - lower) / (y2 - y1)``, towards the upper bound
       ``beta = 1 + 2 (upper - y2) / (y2 - y1)``; ``alpha = 2 - beta^-(eta+1)``;
       ``beta_q = (u alpha)^(1/(eta+1))`` if ``u <= 1/alpha`` else
       ``(1 / (2 - u alpha))^(1/(eta+1))``; children ``0.5 (y1 + y2) -/+ beta_q (y2 - y1)``,
       swapped between the two children with probability 1/2;
    3. polynomial mutation, probability ``p_m`` per variable, ``eta = eta_m``,
       ``delta1 = (y - lower)/(upper - lower)``, ``delta2 = (upper - y)/(upper - lower)``,
       ``u ~ U[0, 1)``: ``delta_q = (2u + (1-2u)(1-delta1)^(eta+1))^(1/(eta+1)) - 1`` if
       ``u < 1/2`` else ``1 - (2(1-u) + 2(u-1/2)(1-delta2)^(eta+1))^(1/(eta+1))``,
       ``y += delta_q (upper - lower)``;
    4. the first ``m`` children, clipped to the box, are evaluated (``m`` evaluations), then
       survival:

       - ``survival="plus"`` (default): ``m = pop_size``; parents and offspring together,
         the ``pop_size`` best survive (``(mu + lambda)``, as in NSGA-II's and pymoo's
         single-objective GA; ties keep the older individual). A child that neither
         crossover (its pair not crossed in any variable) nor mutation would change gets
         one variable, chosen at random, mutated in step 3, and a child still equal to a
         parent after it (a value at a bound can stay put) gets another, up to three
         times: no evaluation is spent on a copy of the population;
       - ``survival="generational"``: ``m = pop_size - n_elite``; the best ``n_elite``
         parents survive unchanged next to the ``m`` children.

    Decision: ``plus`` is the default because at equal evaluations it is the stronger
    elitism (on the 30-D shifted Rastrigin of ``uav-tw bench optimizers`` the generational
    form with 2 elites trailed pymoo's GA by a factor 2.7); pymoo's removal of duplicate
    offspring is not done.

    Parameters (defaults): ``eta_c=15``, ``p_c=0.9``, ``eta_m=20``, ``p_m=None`` (``1/D``),
    ``tournament_size=2``, ``survival="plus"``, ``n_elite=2`` (generational only, where
    ``pop_size`` must exceed it). ``pop_size >= 2``.
    """

    name: ClassVar[str] = "ga"
    min_pop_size: ClassVar[int] = 2
    defaults: ClassVar[dict[str, Any]] = {
        "eta_c": 15.0,
        "p_c": 0.9,
        "eta_m": 20.0,
        "p_m": None,
        "n_elite": 2,
        "tournament_size": 2,
        "survival": "plus",
    }

    def _setup(self) -> None:
        self.eta_c = self._param_number("eta_c", low=0.0)
        self.eta_m = self._param_number("eta_m", low=0.0)
        self.p_c = self._param_number("p_c", low=0.0, high=1.0)
        if self.params["p_m"] is None:
            self.params["p_m"] = 1.0 / self.dim
        self.p_m = self._param_number("p_m", low=0.0, high=1.0)
        survival = self.params["survival"]
        if survival not in ("plus", "generational"):
            raise ValueError(f"survival must be 'plus' or 'generational', got {survival!r}")
        self.plus = survival == "plus"
        self.n_elite = self._param_int("n_elite", low=0)
        if not self.plus and self.n_elite >= self.pop_size:
            raise ValueError(f"n_elite must be < pop_size = {self.pop_size}, got "
                             f"{self.params['n_elite']!r}")
        self.tournament_size = self._param_int("tournament_size", low=1)
        self._deck: np.ndarray | None = None  # the tournaments' unshuffled entrants

    def _iterate(self) -> Batches:
        n, d = self.pop_size, self.dim
        m = n if self.plus else n - self.n_elite
        pairs = (m + 1) // 2
        rng = self.rng
        # tournaments from shuffled copies of the population: everyone enters equally often
        need = 2 * pairs * self.tournament_size
        if self._deck is None:
            self._deck = np.tile(np.arange(n), (-(-need // n), 1))
        perms = rng.permuted(self._deck, axis=1)
        entrants = perms.reshape(-1)[:need].reshape(2 * pairs, self.tournament_size)
        # SBX's pair, variable, spread and swap uniforms, then the mutation mask's: one
        # stream, in the order of separate draws
        draws = rng.random(pairs + 3 * pairs * d + m * d)
        winners = np.empty(2 * pairs, dtype=np.intp)
        children = np.empty((m, d))
        mask = np.empty((m, d), dtype=bool)
        copy = np.empty(m, dtype=bool)
        n_mask, n_copy = ga_kernels.select_cross(
            self.X, self.f, entrants, draws, self.p_c, self.p_m, self.lower, self.upper,
            self.eta_c, self.plus, winners, children, mask, copy)
        if self.plus:
            # a child that neither crossover nor mutation would change gets one variable,
            # chosen at random, mutated (no evaluation is spent on a copy of a parent)
            # (a draw of no integers leaves the Generator as it is: skipped)
            if n_copy:
                mask[np.flatnonzero(copy), rng.integers(0, d, n_copy)] = True
        out = np.empty_like(children)
        dup = ga_kernels.mutate_distinct(
            children, mask, rng.random(n_mask + n_copy), self.lower, self.upper, self.eta_m,
            self.X, winners, self.plus, out)
        children = self._distinct(out, dup, winners)
        f = yield children
        if self.plus:
            X, f_new = np.empty_like(self.X), np.empty(n)
            ga_kernels.survive_plus(self.X, self.f, children, f, X, f_new)
            self.X, self.f = X, f_new
        else:
            elite = np.argsort(self.f, kind="stable")[: self.n_elite]
            self.X = np.concatenate([self.X[elite], children], axis=0)
            self.f = np.concatenate([self.f[elite], f])

    def _distinct(self, children: np.ndarray, dup: np.ndarray, winners: np.ndarray,
                  tries: int = 3) -> np.ndarray:
        """A child still equal to either of its parents (``dup``; a forced mutation at a
        bound can leave a value unchanged) gets one more variable mutated, up to ``tries``
        rounds."""
        for _ in range(tries):
            if dup.size == 0:
                break
            one = np.zeros(children.shape, dtype=bool)
            one[dup, self.rng.integers(0, self.dim, dup.size)] = True
            out = np.empty_like(children)
            dup = ga_kernels.mutate_distinct(
                children, one, self.rng.random(dup.size), self.lower, self.upper,
                self.eta_m, self.X, winners, True, out)
            children = out
        return children
