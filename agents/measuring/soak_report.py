"""What a phase of ``uav-tw bench soak`` found (:class:`PhaseResult`, with a fault
phase's :class:`FaultFigures`), all phases of a soak (:class:`SoakReport`) and their
Markdown tables (:func:`format_soak_report`). The phases are in
:mod:`agents.measuring.soak_invariants` and :mod:`agents.measuring.soak_faults`."""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["KEEP", "FaultFigures", "PhaseResult", "SoakReport", "format_soak_report"]

#: Violations kept in full per phase (all are counted).
KEEP = 20


@dataclass
class PhaseResult:
    """What one phase of the soak did.

    :param name: the phase.
    :param uav_steps: UAV-steps flown and checked.
    :param episodes: episodes started.
    :param scenarios: distinct scenarios flown.
    :param seconds: wall time.
    :param n_violations: violations found.
    :param violations: the first :data:`KEEP` of them, in words.
    :param fault: a fault phase's figures (None for the stepping phases).
    """

    name: str
    uav_steps: int = 0
    episodes: int = 0
    scenarios: int = 0
    seconds: float = 0.0
    n_violations: int = 0
    violations: list[str] = field(default_factory=list)
    fault: FaultFigures | None = None

    def add(self, messages: list[str], where: str) -> None:
        self.n_violations += len(messages)
        room = KEEP - len(self.violations)
        self.violations.extend(f"{where}: {m}" for m in messages[:max(room, 0)])


@dataclass
class SoakReport:
    """All phases of one soak, in order."""

    phases: list[PhaseResult] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(p.n_violations == 0 for p in self.phases)


@dataclass
class FaultFigures:
    """What one kill -9 / resume of a command measured.

    :param uninterrupted: wall time of the uninterrupted run, s.
    :param killed_at: seconds from the start of the interrupted run to its SIGKILL.
    :param kept: what the interrupted run had kept at the kill, in words.
    :param children: processes under the killed parent just before the kill.
    :param survivors: of those, alive :data:`ORPHAN_GRACE` s after it.
    :param resume: wall time of the resuming run, s.
    :param checks: comparisons made with the uninterrupted run.
    """

    uninterrupted: float = 0.0
    killed_at: float = 0.0
    kept: str = "-"
    children: int = 0
    survivors: int = 0
    resume: float = 0.0
    checks: int = 0



def format_soak_report(report: SoakReport) -> str:
    """A Markdown table of the stepping phases, one of the fault phases, then every
    violation kept, then the verdict."""
    lines = []
    steps = [p for p in report.phases if p.fault is None]
    faults = [p for p in report.phases if p.fault is not None]
    if steps:
        lines += ["| phase | UAV-steps checked | episodes | scenarios | seconds | violations |",
                  "|---|---:|---:|---:|---:|---:|"]
    for p in steps:
        lines.append(f"| {p.name} | {p.uav_steps:,} | {p.episodes:,} | {p.scenarios:,} |"
                     f" {p.seconds:.1f} | {p.n_violations:,} |")
    if faults:
        lines += [""] if steps else []
        lines += ["| fault phase | uninterrupted (s) | SIGKILL at (s) | kept at the kill |"
                  " children at the kill | alive 5 s after | resume (s) | tables equal |"
                  " seconds | violations |",
                  "|---|---:|---:|---|---:|---:|---:|---|---:|---:|"]
    for p in faults:
        f = p.fault
        equal = "yes" if f.checks and not p.n_violations else ("no" if f.checks else "-")
        lines.append(f"| {p.name} | {f.uninterrupted:.1f} | {f.killed_at:.1f} | {f.kept} |"
                     f" {f.children} | {f.survivors} | {f.resume:.1f} | {equal} |"
                     f" {p.seconds:.1f} | {p.n_violations:,} |")
    for p in report.phases:
        for v in p.violations:
            lines.append(f"- {p.name}: {v}")
    lines.append("\nall invariants held" if report.ok else "\nINVARIANTS BROKEN (see above)")
    return "\n".join(lines)
