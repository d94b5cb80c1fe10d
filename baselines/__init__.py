"""baselines: swarm-intelligence planners for the uav_timewindow problem.

The package has four rooms, one per audience; each imports only from the rooms below it
(``tests/test_import_graph.py`` holds the floors):

- :mod:`baselines.optimizers`: the black-box optimisers, a library that knows nothing of
  UAVs. GWO, the paper's wolf-pack variant (WPA), PSO, AFSA and GA, each a numpy class
  that can be stepped one iteration at a time (ask/tell, ``step(fun)``,
  ``reevaluate(fun)``) with its compiled kernels beside it (``ga.py`` and
  ``ga_kernels.py``), the base loop (:mod:`~baselines.optimizers.base`), and the registry
  with :func:`minimize` to run any of them on a batched cost function
  (:mod:`~baselines.optimizers.minimize`). It imports nothing from the other rooms.
- :mod:`baselines.runs`: the machinery of resumable sweeps (the sweep, its process pool or
  Ray, the results file, the folder's lock). ``uav-tw evaluate`` runs on it as well as
  the paper's experiment, so it knows neither planning nor the paper, nor the optimisers.
- :mod:`baselines.planning`: the path-planning problem built on them: the path cost
  (:mod:`~baselines.planning.problem`, one compiled kernel per call,
  :mod:`~baselines.planning.cost_kernels`), the paper's time adjustment
  (:mod:`~baselines.planning.time_sync`) and the planner that runs one optimiser per UAV
  (:mod:`~baselines.planning.planner`). It imports the optimisers.
- :mod:`baselines.paper`: the reproduction of the paper's Table 3 (the experiment, its
  statistics and tables, the figures, the readings of the paper's open points). It
  imports the three rooms below it.

Why these four and not fewer: the optimisers and the run machinery are each used on their
own (by the optimiser benchmark, by ``evaluate``), so neither may drag in the planning
problem; the paper's experiment is the only user of all of them. The few compiled helpers
that the optimisers' kernels share with the path cost (numpy's ``maximum``, ``minimum``
and pairwise ``sum``, to the bit) live in the lowest room that needs them,
:mod:`baselines.optimizers.numpy_kernels`.

The documented entry points stay where they were: ``from baselines import minimize,
OPTIMIZERS`` (and the optimiser classes) and :func:`baselines.planner.plan`
(:mod:`baselines.planner`). This package imports only from ``uav_timewindow_env`` (and
numpy, numba).
"""

from .optimizers.afsa import AFSA
from .optimizers.base import DEFAULT_MAX_ITERS, Optimizer, OptimizeResult
from .optimizers.ga import GA
from .optimizers.gwo import GWO
from .optimizers.minimize import OPTIMIZERS, minimize
from .optimizers.pso import PSO
from .optimizers.wpa import WPA

__all__ = [
    "AFSA",
    "DEFAULT_MAX_ITERS",
    "GA",
    "GWO",
    "OPTIMIZERS",
    "PSO",
    "WPA",
    "OptimizeResult",
    "Optimizer",
    "minimize",
]
