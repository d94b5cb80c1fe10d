"""baselines: swarm-intelligence planners for the uav_timewindow problem.

The generic black-box optimisers come first: GWO, the paper's wolf-pack variant (WPA), PSO,
AFSA and GA, each a numpy class that can be stepped one iteration at a time (ask/tell,
``step(fun)``, ``reevaluate(fun)``; the GA's variation is compiled with numba,
:mod:`.variation_kernels`), and :func:`minimize` to run any of them on a batched cost
function. The planners' path cost (:mod:`.problem`) is one compiled kernel per call
(:mod:`.cost_kernels`). The paper's time adjustment and the reproduction of its Table 3 build on
them. This package imports only from ``uav_timewindow_env`` (and numpy, numba).
"""

from .afsa import AFSA
from .ga import GA
from .gwo import GWO
from .minimize import OPTIMIZERS, minimize
from .optimizer import DEFAULT_MAX_ITERS, Optimizer, OptimizeResult
from .pso import PSO
from .wpa import WPA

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
