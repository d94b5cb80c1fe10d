"""Particle swarm optimisation (global-best PSO)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from .base import Batches, Optimizer

__all__ = ["PSO"]


class PSO(Optimizer):
    r"""Global-best particle swarm optimisation.

    References: J. Kennedy, R. Eberhart, "Particle swarm optimization", Proc. ICNN 1995;
    Y. Shi, R. Eberhart, "A modified particle swarm optimizer", Proc. IEEE ICEC 1998
    (inertia weight, linearly decreasing 0.9 -> 0.4); M. Clerc, J. Kennedy, "The particle
    swarm - explosion, stability, and convergence in a multidimensional complex space",
    IEEE Trans. Evol. Comput. 6(1) (2002) 58-73 (constriction).

    Velocities start at zero. Every iteration after the first, with fresh uniform ``r1, r2``
    in ``[0, 1]`` per particle and dimension, ``p`` the personal bests and ``g`` the best of
    them:

    * ``variant="inertia"`` (default): ``v = w v + c1 r1 (p - x) + c2 r2 (g - x)`` with ``w``
      linear from ``w_max`` to ``w_min`` over the planned iterations (the first update uses
      ``w_max``, the ``(T-1)``-th, the last one a ``T``-iteration run evaluates, ``w_min``;
      ``w_min`` after that), ``c1 = c2 = 2``;
    * ``variant="constriction"``: ``v = chi (v + c1 r1 (p - x) + c2 r2 (g - x))`` with
      ``chi = 0.7298``, ``c1 = c2 = 2.05``;

    then ``v`` is clamped to ``[-vmax, vmax]`` per dimension, ``x = clip(x + v)`` (positions
    clipped to the box, velocities kept), and the personal bests are updated where the new
    cost is strictly lower. ``pop_size`` evaluations per iteration.

    Parameters (defaults): ``variant="inertia"``, ``w_max=0.9``, ``w_min=0.4``,
    ``c1``/``c2`` (``None``: 2.0 for inertia, 2.05 for constriction), ``chi=0.7298``,
    ``vmax`` (``None``: ``0.2 * (upper - lower)``; a number or a ``(D,)`` array otherwise).
    """

    name: ClassVar[str] = "pso"
    min_pop_size: ClassVar[int] = 1
    defaults: ClassVar[dict[str, Any]] = {
        "variant": "inertia",
        "w_max": 0.9,
        "w_min": 0.4,
        "c1": None,
        "c2": None,
        "chi": 0.7298,
        "vmax": None,
    }

    def _setup(self) -> None:
        variant = self.params["variant"]
        if variant not in ("inertia", "constriction"):
            raise ValueError(f"variant must be 'inertia' or 'constriction', got {variant!r}")
        self.variant = variant
        self.w_max = self._param_number("w_max")
        self.w_min = self._param_number("w_min")
        self.chi = self._param_number("chi", low=0.0, low_open=True)
        default_c = 2.0 if variant == "inertia" else 2.05
        for name in ("c1", "c2"):
            if self.params[name] is None:
                self.params[name] = default_c
            setattr(self, name, self._param_number(name, low=0.0))
        vmax = self.params["vmax"]
        if vmax is None:
            self.vmax = 0.2 * (self.upper - self.lower)
        else:
            try:
                v = np.broadcast_to(np.asarray(vmax, dtype=np.float64), (self.dim,)).copy()
            except (TypeError, ValueError):
                raise ValueError(f"vmax must be a number or an array of shape ({self.dim},), "
                                 f"got {vmax!r}") from None
            if not np.all(np.isfinite(v) & (v > 0)):
                raise ValueError(f"vmax must be finite and > 0, got {vmax!r}")
            self.vmax = v

    def _on_initialized(self) -> None:
        self.V = np.zeros_like(self.X)
        self.pbest_x = self.X.copy()
        self.pbest_f = self.f.copy()

    def _iterate(self) -> Batches:
        update = self._n_iters - 1
        g = self.pbest_x[int(np.argmin(self.pbest_f))]
        r1 = self.rng.random(self.X.shape)
        r2 = self.rng.random(self.X.shape)
        pull = self.c1 * r1 * (self.pbest_x - self.X) + self.c2 * r2 * (g - self.X)
        if self.variant == "inertia":
            frac = min(1.0, update / max(self.planned_iters - 2, 1))
            w = self.w_max - (self.w_max - self.w_min) * frac
            v = w * self.V + pull
        else:
            v = self.chi * (self.V + pull)
        v = np.clip(v, -self.vmax, self.vmax)
        x_new = self._clip(self.X + v)
        f = yield x_new
        self.X, self.V, self.f = x_new, v, f
        better = f < self.pbest_f
        self.pbest_x[better] = x_new[better]
        self.pbest_f[better] = f[better]

    def _rescore_points(self) -> list[np.ndarray]:
        return [self.X, self.pbest_x]

    def _apply_rescore(self, costs: list[np.ndarray]) -> None:
        self.f, self.pbest_f = costs
        # the personal best is the better of the two re-scored points
        better = self.f < self.pbest_f
        self.pbest_x[better] = self.X[better]
        self.pbest_f[better] = self.f[better]
