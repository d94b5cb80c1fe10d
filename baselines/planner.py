"""The documented entry point of the planners: ``from baselines.planner import plan``.

The planner lives in :mod:`baselines.planning.planner` (beside the path cost and the time
adjustment it runs); this module re-exports its public names so that the documented
import, and every script written against it, keeps working.
"""

from .planning.planner import PAPER_BUDGET, PROTOCOLS, SYNC_MODES, PlanResult, plan

__all__ = ["PAPER_BUDGET", "PROTOCOLS", "SYNC_MODES", "PlanResult", "plan"]
