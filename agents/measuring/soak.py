"""``uav-tw bench soak``: a long random run that checks every step's invariants, and
(``--faults``) kill -9 / resume of ``reproduce``, ``evaluate`` and ``train``.

Not a timed test: a command to run before a release (or after a change to the kernels).
Its phases, each a function ``phase(size, seed) -> PhaseResult``, are listed in
:data:`PHASES`:

- the in-process invariants (:mod:`agents.measuring.soak_invariants`): ``batched`` drives
  the batched env and ``env`` the PettingZoo env with random actions, and every step of
  every UAV is checked (observations in their space, finite rewards, the kinematic
  limits read back from the positions flown);
- the kill-and-resume faults (:mod:`agents.measuring.soak_faults`): ``faults-reproduce``,
  ``faults-evaluate`` and ``faults-train`` kill -9 a tiny run of a command, resume it and
  compare its outputs with an uninterrupted run's.

:func:`run_soak` runs them and :func:`~agents.measuring.soak_report.format_soak_report`
prints the report; the command exits 1 if any phase found a violation. Adding a phase is
one function returning a :class:`~agents.measuring.soak_report.PhaseResult` and one entry
in :data:`PHASES`; :func:`run_soak` and the report need no change.
"""

from __future__ import annotations

from collections.abc import Callable

from .soak_faults import fault_evaluate, fault_reproduce, fault_train
from .soak_invariants import soak_batched, soak_env
from .soak_report import PhaseResult, SoakReport, format_soak_report

__all__ = ["FAULT_PHASES", "PHASES", "format_soak_report", "run_soak"]

#: name -> (phase function, its default size: UAV-steps for the stepping phases; runs per
#: algorithm, episodes per agent and training steps for the fault phases)
PHASES: dict[str, tuple[Callable[[int, int], PhaseResult], int]] = {
    "batched": (soak_batched, 1_000_000),
    "env": (soak_env, 20_000),
    "faults-reproduce": (fault_reproduce, 3),
    "faults-evaluate": (fault_evaluate, 4),
    "faults-train": (fault_train, 4096),
}
#: The kill -9 / resume phases (what ``uav-tw bench soak --faults`` runs).
FAULT_PHASES = ("faults-reproduce", "faults-evaluate", "faults-train")


def run_soak(sizes: dict[str, int] | None = None, seed: int = 0) -> SoakReport:
    """Run the phases of :data:`PHASES` (``sizes``: the size of each phase, a phase left
    out or 0 is skipped; ``None``: every phase, the fault phases too, at its default size)."""
    sizes = {name: default for name, (_, default) in PHASES.items()} if sizes is None else sizes
    report = SoakReport()
    for name, (phase, _) in PHASES.items():
        if sizes.get(name, 0) > 0:
            report.phases.append(phase(sizes[name], seed))
    return report
