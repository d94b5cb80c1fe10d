"""The kill -9 / resume phases of ``uav-tw bench soak``.

The fault phases (``uav-tw bench soak --faults`` runs these and only these) kill -9 and
resume a tiny run of a command in a temporary folder, through :func:`fault_run`: the
command runs uninterrupted into one folder; then into another as a subprocess, which is
sent SIGKILL once it has kept something (polled every 50 ms: a whole record line in the
results file, or the first training checkpoint), the processes under it listed just
before (from Linux's ``/proc``; elsewhere none are seen); those must all be gone within
:data:`ORPHAN_GRACE` s; the same command then runs
again (``--resume`` for ``train``) to its end, and the two folders are compared. Each
failure (an exit status, a kill that came too late, a surviving worker, a difference) is a
violation:

- ``faults-reproduce``: ``reproduce --runs N --iterations 5 --pop-size 10 --algorithms
  gwo,pso --workers 2`` (default N = 3); ``table3.md`` (less its timing column) and the
  ``runs.jsonl`` records by ``(algorithm, run)`` (less ``wall_time``) and headers equal;
- ``faults-evaluate``: ``evaluate --agents straight,gwo --episodes N`` with a planner
  budget of 5 generations of 10 and 2 workers (default N = 4); ``comparison.md`` (less
  the compute column) and ``episodes.jsonl`` (less ``compute_time``) equal;
- ``faults-train``: ``train --total-steps N`` with rollouts of 64 steps on 4 scenarios
  (1,024 UAV-steps) and a checkpoint every 1,024 (default N = 4,096); ``model.zip``'s
  policy parameters equal bit for bit, and its ``num_timesteps`` and ``_n_updates``.

The report gives each fault phase's uninterrupted time, the time of the kill, what was
kept at it, the children at the kill and those alive after, and the resume time.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
import zipfile
from collections.abc import Callable
from pathlib import Path

from .soak_report import FaultFigures, PhaseResult

__all__ = ["compare_models", "compare_records", "compare_tables", "fault_evaluate",
           "fault_reproduce", "fault_run", "fault_train", "strip_timing_columns"]

#: Columns of ``table3.md`` / ``comparison.md`` that hold timings (a header matching it).
TIMING_COLUMN = re.compile(r"wall time|compute per")
#: Record fields that hold timings, left out of the record comparison.
TIMING_FIELDS = frozenset({"wall_time", "compute_time"})
#: Fields that name a record of a results file (its key).
KEY_FIELDS = ("algorithm", "agent", "run", "episode")
#: How long after the kill the parent's children may take to die.
ORPHAN_GRACE = 5.0


def strip_timing_columns(text: str) -> list[str]:
    """The lines of a Markdown report with the cells of every timing column (a header
    matching :data:`TIMING_COLUMN`) removed; other lines as they are."""
    out, drop = [], set()
    for line in text.splitlines():
        if not line.startswith("|"):
            out.append(line)
            drop = set()
            continue
        cells = line.strip().strip("|").split("|")
        if not drop and not set(line) <= set("|-: "):
            hits = {i for i, c in enumerate(cells) if TIMING_COLUMN.search(c)}
            drop = hits or {-1}  # -1: a header without timing columns
        out.append("|".join(c for i, c in enumerate(cells) if i not in drop))
    return out


def compare_tables(whole: str, resumed: str, name: str) -> list[str]:
    """One message per line where the two reports differ (timing columns left out)."""
    a, b = strip_timing_columns(whole), strip_timing_columns(resumed)
    msgs = [f"{name} line {i + 1}: uninterrupted {x!r}, resumed {y!r}"
            for i, (x, y) in enumerate(zip(a, b, strict=False)) if x != y]
    if len(a) != len(b):
        msgs.append(f"{name}: {len(a)} lines uninterrupted, {len(b)} resumed")
    return msgs


def _records(path: Path) -> tuple[list[dict], dict[tuple, dict], list[str]]:
    """The header lines, the records by key (timing fields left out) and the problems
    (duplicate keys, unreadable lines) of a results file."""
    heads, recs, msgs = [], {}, []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            msgs.append(f"{path.name} line {n}: not JSON")
            continue
        if "identity" in rec:
            heads.append(rec)
            continue
        key = tuple((k, rec[k]) for k in KEY_FIELDS if k in rec)
        if key in recs:
            msgs.append(f"{path.name} line {n}: duplicate record {dict(key)}")
        recs[key] = {k: v for k, v in rec.items() if k not in TIMING_FIELDS}
    return heads, recs, msgs


def compare_records(whole: Path, resumed: Path) -> list[str]:
    """The records of two results files, equal key by key (timings left out)."""
    ha, ra, ma = _records(whole)
    hb, rb, mb = _records(resumed)
    msgs = ma + mb
    if ha != hb:
        msgs.append(f"{whole.name}: the sweep headers differ")
    for key in sorted(ra.keys() | rb.keys(), key=str):
        if key not in rb:
            msgs.append(f"{whole.name}: record {dict(key)} missing after the resume")
        elif key not in ra:
            msgs.append(f"{whole.name}: record {dict(key)} only after the resume")
        elif ra[key] != rb[key]:
            fields = sorted(k for k in ra[key].keys() | rb[key].keys()
                            if ra[key].get(k) != rb[key].get(k))
            msgs.append(f"{whole.name}: record {dict(key)} differs in {fields}")
    return msgs


def compare_models(whole: Path, resumed: Path) -> list[str]:
    """Two ``uav-tw train`` folders end alike: ``model.zip``'s policy parameters equal
    bit for bit, and its ``num_timesteps`` and ``_n_updates``."""
    import io

    import torch

    msgs = []
    with zipfile.ZipFile(whole / "model.zip") as za, zipfile.ZipFile(resumed / "model.zip") as zb:
        pa = torch.load(io.BytesIO(za.read("policy.pth")), weights_only=True)
        pb = torch.load(io.BytesIO(zb.read("policy.pth")), weights_only=True)
        da, db = json.loads(za.read("data")), json.loads(zb.read("data"))
    if pa.keys() != pb.keys():
        msgs.append(f"model.zip: policy parameters {sorted(pa)} against {sorted(pb)}")
    msgs += [f"model.zip: policy parameter {k} differs" for k in sorted(pa.keys() & pb.keys())
             if not torch.equal(pa[k], pb[k])]
    msgs += [f"model.zip: {k} {da.get(k)} uninterrupted, {db.get(k)} resumed"
             for k in ("num_timesteps", "_n_updates") if da.get(k) != db.get(k)]
    return msgs


def _descendants(pid: int) -> dict[int, str]:
    """The processes under ``pid`` (Linux ``/proc``), each with its start time (so that a
    reused pid is not taken for a survivor)."""
    parents: dict[int, list[tuple[int, str]]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        parents.setdefault(int(fields[1]), []).append((int(stat.parent.name), fields[19]))
    out, todo = {}, [pid]
    while todo:
        for child, start in parents.get(todo.pop(), []):
            out[child] = start
            todo.append(child)
    return out


def _alive(pid: int, start: str) -> bool:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return False
    return fields[19] == start and fields[0] != "Z"


def _cli(args: list[str], log: Path, timeout: float) -> tuple[int | None, float]:
    """Run ``uav-tw ARGS`` to its end (output to ``log``): exit status (None: timed out,
    killed) and wall time."""
    t0 = time.perf_counter()
    with open(log, "w") as out:
        proc = subprocess.Popen([sys.executable, "-m", "agents.cli", *args], stdout=out,
                                stderr=subprocess.STDOUT)
        try:
            rc = proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            rc = None
    return rc, time.perf_counter() - t0


def _last_log_lines(log: Path) -> str:
    """The last three lines of a run's ``log``, joined by `` / `` (for a violation)."""
    return " / ".join(log.read_text(errors="replace").strip().splitlines()[-3:])


def fault_run(name: str, args: Callable[[Path], list[str]], resume_flag: list[str],
              kill_point: Callable[[Path], str | None],
              compare: Callable[[Path, Path], list[str]], timeout: float = 600.0
              ) -> PhaseResult:
    """Run ``uav-tw`` with ``args(out)`` uninterrupted into one temporary folder, then
    into another, SIGKILL it once ``kill_point(out)`` says what it has kept (polled every
    50 ms), check its children die with it, run it again (with ``resume_flag``) to the
    end and ``compare(uninterrupted, resumed)``; every failure is a violation. Each run
    is bounded by ``timeout`` s."""
    result = PhaseResult(name, fault=FaultFigures())
    fig = result.fault
    t_all = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix=f"uav-tw-soak-{name}-") as tmp:
        whole, cut = Path(tmp, "whole"), Path(tmp, "cut")
        rc, fig.uninterrupted = _cli(args(whole), Path(tmp, "whole.log"), timeout)
        if rc != 0:
            result.add([f"exit {rc}: {_last_log_lines(Path(tmp, 'whole.log'))}"],
                       "uninterrupted run")
            return _with_wall_time(result, t_all)
        log = open(Path(tmp, "cut.log"), "w")
        t0 = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-m", "agents.cli", *args(cut)], stdout=log,
                                stderr=subprocess.STDOUT)
        kept = None
        while proc.poll() is None and time.perf_counter() - t0 < timeout:
            kept = kill_point(cut)
            if kept is not None:
                break
            time.sleep(0.05)
        children = _descendants(proc.pid)
        proc.send_signal(signal.SIGKILL)
        fig.killed_at = time.perf_counter() - t0
        proc.wait()
        log.close()
        if proc.returncode != -signal.SIGKILL or kept is None:
            result.add([f"not killed mid-run (exit {proc.returncode} after"
                        f" {fig.killed_at:.1f} s)"], "interrupted run")
            return _with_wall_time(result, t_all)
        fig.kept, fig.children = kill_point(cut) or kept, len(children)
        deadline = time.perf_counter() + ORPHAN_GRACE
        while time.perf_counter() < deadline and any(_alive(*c) for c in children.items()):
            time.sleep(0.1)
        left = [p for p, s in children.items() if _alive(p, s)]
        fig.survivors = len(left)
        if left:
            result.add([f"processes {left} outlived their killed parent by"
                        f" {ORPHAN_GRACE:.0f} s"], "after the kill")
            for p in left:  # ours: started by the run above
                with contextlib.suppress(OSError):
                    os.kill(p, signal.SIGKILL)
        rc, fig.resume = _cli(args(cut) + resume_flag, Path(tmp, "resume.log"), timeout)
        if rc != 0:
            result.add([f"exit {rc}: {_last_log_lines(Path(tmp, 'resume.log'))}"], "resume")
            return _with_wall_time(result, t_all)
        found = compare(whole, cut)
        fig.checks = 1
        result.add(found, "uninterrupted against resumed")
    return _with_wall_time(result, t_all)


def _with_wall_time(result: PhaseResult, t0: float) -> PhaseResult:
    """``result`` with its ``seconds`` set to the wall time since ``t0``."""
    result.seconds = time.perf_counter() - t0
    return result


def _records_kept(path: Path) -> str | None:
    """``"N record(s)"`` once ``path`` holds at least one whole record line, else None."""
    try:
        text = path.read_text()
    except OSError:
        return None
    n = sum(1 for line in text.splitlines(keepends=True)
            if line.endswith("\n") and '"identity"' not in line)
    return (f"{n} record" if n == 1 else f"{n} records") if n else None


def fault_reproduce(runs: int, seed: int, algorithms: str = "gwo,pso", workers: int = 2,
                    timeout: float = 600.0, iterations: int = 5,
                    pop_size: int = 10) -> PhaseResult:
    """``faults-reproduce``: kill -9 / resume of ``uav-tw reproduce`` (``runs`` runs per
    algorithm, ``iterations`` generations of ``pop_size``), comparing ``table3.md`` and
    ``runs.jsonl``."""
    def args(out: Path) -> list[str]:
        return ["reproduce", "--runs", str(runs), "--iterations", str(iterations),
                "--pop-size", str(pop_size),
                "--algorithms", algorithms, "--workers", str(workers), "--seed", str(seed),
                "--no-figures", "--out", str(out)]

    def compare(a: Path, b: Path) -> list[str]:
        return (compare_tables((a / "table3.md").read_text(), (b / "table3.md").read_text(),
                               "table3.md") + compare_records(a / "runs.jsonl", b / "runs.jsonl"))

    return fault_run("faults-reproduce", args, [], lambda out: _records_kept(out / "runs.jsonl"),
                     compare, timeout)


def fault_evaluate(episodes: int, seed: int, timeout: float = 600.0) -> PhaseResult:
    """``faults-evaluate``: kill -9 / resume of ``uav-tw evaluate --agents straight,gwo``
    (``episodes`` episodes, planner budget 5 generations of 10, 2 workers), comparing
    ``comparison.md`` and ``episodes.jsonl``."""
    def args(out: Path) -> list[str]:
        return ["evaluate", "--agents", "straight,gwo", "--episodes", str(episodes),
                "--planner-iterations", "5", "--planner-pop-size", "10", "--workers", "2",
                "--seed", str(seed), "--no-figures", "--out", str(out)]

    def compare(a: Path, b: Path) -> list[str]:
        return (compare_tables((a / "comparison.md").read_text(),
                               (b / "comparison.md").read_text(), "comparison.md")
                + compare_records(a / "episodes.jsonl", b / "episodes.jsonl"))

    return fault_run("faults-evaluate", args, [],
                     lambda out: _records_kept(out / "episodes.jsonl"), compare, timeout)


def _checkpoint_kept(out: Path) -> str | None:
    steps = [int(m.group(1)) for p in (out / "checkpoints").glob("step_*.pt")
             if (m := re.fullmatch(r"step_(\d+)\.pt", p.name))]
    return f"checkpoint at step {max(steps):,}" if steps else None


def fault_train(total_steps: int, seed: int, timeout: float = 600.0) -> PhaseResult:
    """``faults-train``: kill -9 / ``--resume`` of ``uav-tw train`` (``total_steps``
    steps, rollouts of 64 steps x 16 UAVs, a checkpoint every 1,024 steps, killed once
    the first is written), comparing the final ``model.zip``."""
    def args(out: Path) -> list[str]:
        return ["train", "--total-steps", str(total_steps), "--n-steps", "64",
                "--n-scenarios", "4", "--batch-size", "64", "--checkpoint-every", "1024",
                "--eval-every", str(10 * total_steps), "--torch-threads", "1",
                "--seed", str(seed), "--no-progress", "--out", str(out)]

    return fault_run("faults-train", args, ["--resume"], _checkpoint_kept, compare_models,
                     timeout)

