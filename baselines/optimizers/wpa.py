"""Wolf pack algorithm (WPA), as the paper's Eqs 13-17 describe it."""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

from . import wpa_kernels
from .base import Batches, Optimizer

__all__ = ["WPA"]


class WPA(Optimizer):
    r"""Wolf pack algorithm: scouting, summoning, rounding-up (siege), renewal.

    References: H.-S. Wu, F.-M. Zhang, "Wolf pack algorithm for unconstrained global
    optimization", Mathematical Problems in Engineering 2014, Article ID 465082 (received
    2013), and its Chinese original, H.-S. Wu, F.-M. Zhang, L.-S. Wu, "New swarm
    intelligence algorithm - wolf pack algorithm", Systems Engineering and Electronics
    35(11) (2013) 2430-2438; as the project's paper ("Path Planning with Time Windows for
    Multiple UAVs Based on Gray Wolf Algorithm", Biomimetics 2022, 7(4), 225) states it in
    its Eqs 13-17 and Table 1. Minimisation: "better" means a lower cost.

    With ``R = upper - lower`` (per dimension), ``S`` the step factor and ``omega`` the
    distance determination factor, the step sizes are (Eq 17)
    ``step_a = step_b / 2 = 2 step_c = R / S``, and ``d_near = sum(R) / (D omega)``
    (Eq 15). Distances to the lead wolf are Manhattan, ``sum_d |x_d - g_d|``. The lead wolf
    ``g`` is always the best wolf of the pack. Every iteration after the first:

    1. **Scouting** (Eq 13). ``S_num`` scouts, a random integer in
       ``[n/(alpha+1), n/alpha]`` (see below), are the best ``S_num`` wolves other than
       the lead. In each of up to ``t_max`` rounds every scout still searching tries the
       ``h`` positions ``x + sin(2 pi p / h) step_a``, ``p = 1..h`` (one batch for all
       scouts), and moves to the best of them if it improves on its own cost. Scouting
       ends after ``t_max`` rounds or as soon as a scout beats the lead (that scout becomes
       the lead).
    2. **Summoning** (Eqs 14-15). The fierce wolves (all but the lead and the scouts) run
       towards the lead, all at once: ``x_d += step_b (g_d - x_d) / |g_d - x_d|`` per
       dimension (0 where ``x_d = g_d``), moving whatever the cost, until their distance
       to the lead is at most ``d_near``. A runner that beats the lead becomes the lead and
       the summoning restarts (every fierce wolf farther than ``d_near`` from the new lead
       runs again). The number of rounds is bounded by ``summon_rounds``.
    3. **Rounding-up / siege** (Eq 16). Every wolf but the lead tries
       ``x_d + lambda_d step_c |g_d - x_d|``, ``lambda_d ~ U[-1, 1]`` per wolf and
       dimension (the paper prints ``[1, 1]``, a misprint for ``[-1, 1]``), one batch,
       accepted if better (greedy); a wolf that beats the lead becomes the lead.
    4. **Renewal**. The worst ``R_num`` wolves, ``R_num`` a random integer in
       ``[n/(2 beta), n/beta]``, are replaced by new uniform random wolves (evaluated).

    All candidates are clipped to the box. Every evaluation counts; a budget may cut an
    iteration in any phase (see :mod:`baselines.optimizers.base`).

    Parameters (defaults; the paper's Table 1 where it gives one):

    * ``alpha=0.5``: scale factor of the scouting wolves. Wu & Zhang use ``alpha = 4``
      with ``S_num`` in ``[n/(alpha+1), n/alpha]`` (20-25 scouts of 100). Table 1 gives 0.5,
      for which ``n/alpha = 2n`` exceeds the pack. Decision: an ``alpha < 1`` is read as
      the scouting *fraction*, i.e. as Wu & Zhang's factor ``1/alpha``, so ``S_num`` is in
      ``[n alpha/(1+alpha), n alpha]`` (at most half the pack scouts for 0.5: 33-50 of
      100). For ``alpha >= 1`` Wu & Zhang's formula applies as written. ``S_num`` is kept
      in ``[1, n-1]``.
    * ``step_factor=20`` (``S``, Table 1; Wu & Zhang use 1000).
    * ``h=20``: number of directions (Table 1's "number of directions", 20). Eq 13 moves
      every scout along the single direction ``step_a``; ``sin(2 pi p / h)`` takes each
      non-zero value twice (``p`` and ``h/2 - p``) and is zero at ``p = h/2, h`` (the
      wolf's own position). Decision: each distinct non-zero offset is evaluated once
      (10 offsets for ``h = 20``). For a deterministic cost this gives the same moves as
      evaluating all ``h``, with fewer evaluations. For the same reason a scout that finds
      no better direction in a round stops scouting for the rest of the iteration (its
      next round would evaluate the same points again).
    * ``omega=10``: distance determination factor of Eq 15 (Table 1's "critical distance",
      10; Wu & Zhang use 500).
    * ``t_max=10``: maximum scouting rounds (Table 1's "maximum number of rounding up",
      10, read as ``T_max``; Wu & Zhang use 20).
    * ``beta=6``: renewal factor (Wu & Zhang; Table 1 gives none).
    * ``summon_rounds=None``: bound on the summoning rounds per iteration; ``None`` means
      ``ceil(S / 2)``, the rounds a wolf needs to come within ``step_b`` of the lead in
      every dimension from anywhere in the box (Eq 14's fixed steps then overshoot and
      may never bring the Manhattan distance under ``d_near``; the bound keeps this
      finite).

    ``pop_size`` must be >= 3 (a lead, a scout, one more); Table 1 uses 100 wolves and 100
    iterations.
    """

    name: ClassVar[str] = "wpa"
    min_pop_size: ClassVar[int] = 3
    defaults: ClassVar[dict[str, Any]] = {
        "alpha": 0.5,
        "step_factor": 20.0,
        "h": 20,
        "omega": 10.0,
        "t_max": 10,
        "beta": 6.0,
        "summon_rounds": None,
    }

    def _setup(self) -> None:
        self.alpha = self._param_number("alpha", low=0.0, low_open=True)
        s = self._param_number("step_factor", low=0.0, low_open=True)
        self.h = self._param_int("h", low=1)
        omega = self._param_number("omega", low=0.0, low_open=True)
        self.t_max = self._param_int("t_max", low=0)
        self.beta = self._param_number("beta", low=0.5)
        if self.params["summon_rounds"] is None:
            self.params["summon_rounds"] = max(1, math.ceil(s / 2.0))
        self.summon_rounds = self._param_int("summon_rounds", low=0)
        span = self.upper - self.lower
        self.step_a = span / s
        self.step_b = 2.0 * self.step_a
        self.step_c = 0.5 * self.step_a
        self.d_near = float(span.sum()) / (self.dim * omega)
        # distinct non-zero offsets sin(2 pi p / h), in order of first appearance
        raw = np.sin(2.0 * np.pi * np.arange(1, self.h + 1) / self.h)
        seen: dict[float, float] = {}
        for v in raw:
            key = round(float(v), 12)
            if key != 0.0 and key not in seen:
                seen[key] = float(v)
        self.offsets = np.array(list(seen.values()), dtype=np.float64)
        if self.alpha >= 1.0:
            self._scout_frac = (1.0 / (self.alpha + 1.0), 1.0 / self.alpha)
        else:
            self._scout_frac = (self.alpha / (1.0 + self.alpha), self.alpha)

    def _scout_count(self) -> int:
        n = self.pop_size
        hi = min(n - 1, max(1, math.floor(n * self._scout_frac[1])))
        lo = min(hi, max(1, math.ceil(n * self._scout_frac[0])))
        return int(self.rng.integers(lo, hi + 1))

    def _renew_count(self) -> int:
        n = self.pop_size
        hi = min(n - 1, math.floor(n / self.beta))
        lo = min(hi, math.ceil(n / (2.0 * self.beta)))
        return int(self.rng.integers(lo, hi + 1)) if hi > 0 else 0

    def _iterate(self) -> Batches:
        n = self.pop_size
        X, f = self.X, self.f  # updated in place after each batch's costs come back
        lead = int(np.argmin(f))

        # 1. scouting (Eq 13)
        s_num = self._scout_count()
        order = np.argsort(f, kind="stable")
        scouts = order[order != lead][:s_num]
        searching = np.ones(scouts.size, dtype=bool)
        h = self.offsets.size
        if h:
            for _ in range(self.t_max):
                pos = np.flatnonzero(searching)
                if pos.size == 0:
                    break
                cand = np.empty((pos.size * h, self.dim))
                wpa_kernels.scout_candidates(X, scouts[pos], self.offsets, self.step_a,
                                             self.lower, self.upper, cand)
                c = yield cand
                beats = wpa_kernels.scout_moves(X, f, scouts, pos, cand, c, searching, lead)
                if beats >= 0:
                    lead = int(beats)
                    break

        # 2. summoning (Eqs 14-15)
        fierce = np.ones(n, dtype=bool)
        fierce[scouts] = False
        fierce[lead] = False
        running = np.empty(n, dtype=bool)
        wpa_kernels.far_from(X, lead, fierce, self.d_near, running, True)
        for _ in range(self.summon_rounds):
            ids = np.flatnonzero(running)
            if ids.size == 0:
                break
            new = np.empty((ids.size, self.dim))
            wpa_kernels.summon(X, ids, lead, self.step_b, self.lower, self.upper, new)
            c = yield new
            lead = int(wpa_kernels.summon_moves(X, f, ids, new, c, lead, fierce,
                                                self.d_near, running))

        # 3. rounding-up / siege (Eq 16), greedy
        others = np.flatnonzero(np.arange(n) != lead)
        lam = self.rng.uniform(-1.0, 1.0, size=(others.size, self.dim))
        new = np.empty((others.size, self.dim))
        wpa_kernels.siege(X, others, lead, lam, self.step_c, self.lower, self.upper, new)
        c = yield new
        wpa_kernels.accept_better(X, f, others, new, c)

        # 4. renewal: the worst R_num wolves are replaced by random ones
        r_num = self._renew_count()
        if r_num > 0:
            worst = np.argsort(f, kind="stable")[n - r_num:]
            new = self._uniform(r_num)
            c = yield new
            X[worst] = new
            f[worst] = c
