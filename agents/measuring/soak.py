"""``uav-tw bench soak``: a long random run that checks every step's invariants, and
(``--faults``) kill -9 / resume of ``reproduce``, ``evaluate`` and ``train``.

Not a timed test: a command to run before a release (or after a change to the kernels)
that drives many random UAV-steps through the two front doors of the world and checks,
on every step of every UAV, what must always hold:

- **observations** inside their space: ``float32``, the right shape, finite, in
  ``[-1, 1]`` (the ``Box`` of :mod:`uav_timewindow_env.observations`), after every reset
  and every step;
- **rewards** finite, and every named reward part finite;
- **kinematic limits** (Eqs 2-5, :mod:`uav_timewindow_env.kinematics`) of every UAV that
  flew the step, read back from the positions it moved between: speed in
  ``[v_min, v_max]``; ``|gamma| <= max_climb`` and the climb of the segment
  ``|dz| <= tan(max_climb) * horizontal length``; the heading change between the previous
  and this segment at most ``min(max_turn, v cos(gamma) dt / r_min)``; the segment's
  length ``v dt`` (at most that when it ends at the arrival sphere); the reported heading
  and climb angle those of the segment flown; a UAV whose flight has ended never moves.

The phases, each a function ``phase(size, seed) -> PhaseResult``, in :data:`PHASES`:

- ``batched``: :class:`~uav_timewindow_env.BatchedEnv` (``n_envs`` = 128 slots of 4 UAVs,
  a slot reset to a scenario picked at random from a pool when its last UAV ends), the
  pool (up to ``pool`` = 1,024 scenarios, drawn as the run needs them: drawing a scenario
  costs more than flying it) drawn from the ``paper`` and ``random`` presets and from
  ``random`` with randomised limits and ``dt`` (as the hypothesis properties of
  ``tests/test_kinematics.py`` draw them); actions uniform in ``[-1.25, 1.25]`` so that
  clipping is exercised too (default 1,000,000 UAV-steps);
- ``env``: the PettingZoo env (``parallel_env``) with the dict API, across the ``paper``
  preset and ``random`` with 6 and 12 UAVs (default 20,000 UAV-steps).

A UAV-step is one UAV flying one step (those flying before the step are counted). The
report gives the counts, episodes, wall time and every violation found (the first few in
full, each naming the phase, step, slot and UAV); the command exits 1 if there is any.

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
Adding a phase is one function returning a :class:`PhaseResult` and one entry in
:data:`PHASES`; :func:`run_soak` and :func:`format_soak_report` need no change.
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
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["FAULT_PHASES", "PHASES", "FaultFigures", "PhaseResult", "SoakReport", "check_step",
           "compare_records", "compare_tables", "fault_run", "format_soak_report", "run_soak"]

#: Tolerances of the kinematic checks (float64 kinematics; the same as the property tests).
LENGTH_EPS = 1e-9
ANGLE_EPS = 1e-6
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


# ---------------------------------------------------------------------- the checks


def _first(mask: np.ndarray, what: str, values: np.ndarray | None = None) -> list[str]:
    """One message per violating ``(slot, uav)`` in ``mask`` (at most :data:`KEEP`)."""
    out = []
    for b, u in np.argwhere(mask)[:KEEP]:
        got = "" if values is None else f" ({values[b, u]!r})"
        out.append(f"slot {b} uav {u}: {what}{got}")
    return out


def check_observations(obs: np.ndarray, n_envs: int, n_uavs: int, size: int) -> list[str]:
    """``obs`` ``(B, U, O)`` lies in the observation space: float32, shaped, in [-1, 1]."""
    if obs.dtype != np.float32 or obs.shape != (n_envs, n_uavs, size):
        return [f"observations have dtype {obs.dtype} and shape {obs.shape}, want float32"
                f" {(n_envs, n_uavs, size)}"]
    bad = ~(np.isfinite(obs) & (obs >= -1.0) & (obs <= 1.0))
    if not bad.any():
        return []
    worst = np.where(bad, np.nan_to_num(np.abs(obs), nan=np.inf), 0.0).max(axis=2)
    return _first(bad.any(axis=2), "observation outside Box(-1, 1) (largest |entry|)", worst)


def check_step(core, before: dict[str, np.ndarray], reward: np.ndarray,
               parts: dict[str, np.ndarray], arrived: np.ndarray) -> list[str]:
    """Every invariant of one step of ``core`` (a ``BatchedCore``), vectorised over the
    batch and the UAVs. ``before`` holds ``pos``, ``psi`` and ``flying`` from before the
    step; ``arrived`` marks the UAVs that arrived in it (their segment is cut)."""
    msgs: list[str] = []
    msgs += _first(~np.isfinite(reward), "reward not finite", reward)
    for name, part in parts.items():
        msgs += _first(~np.isfinite(part), f"reward part {name} not finite", part)
    flew = before["flying"]
    disp = core.pos - before["pos"]
    moved = np.any(disp != 0.0, axis=2)
    msgs += _first(~flew & moved, "moved after its flight ended")
    v, gamma, dt = core.speed, core.gamma, core.dt
    msgs += _first(flew & ((v < core.v_min - LENGTH_EPS) | (v > core.v_max + LENGTH_EPS)),
                   "speed outside [v_min, v_max] (Eq 5)", v)
    msgs += _first(flew & (np.abs(gamma) > core.max_climb + ANGLE_EPS),
                   "|climb angle| above max_climb (Eq 3)", gamma)
    length = np.linalg.norm(disp, axis=2)
    horiz = np.hypot(disp[..., 0], disp[..., 1])
    full = flew & ~arrived
    msgs += _first(full & (np.abs(length - v * dt) > 1e-9 * np.maximum(1.0, v * dt)),
                   "segment length is not v dt", length)
    msgs += _first(flew & arrived & (length > v * dt * (1 + 1e-12) + LENGTH_EPS),
                   "arrival segment longer than v dt", length)
    msgs += _first(flew & (np.abs(disp[..., 2]) > np.tan(core.max_climb) * horiz
                           + LENGTH_EPS), "segment climbs steeper than max_climb (Eq 3)")
    # heading change between the previous segment (heading psi before) and this one
    seg = flew & (horiz > 1e-9)
    cos_turn = (np.cos(before["psi"]) * disp[..., 0] + np.sin(before["psi"]) * disp[..., 1])
    turn = np.arccos(np.clip(cos_turn / np.where(seg, horiz, 1.0), -1.0, 1.0))
    with np.errstate(divide="ignore"):
        by_radius = np.where(core.min_turn_radius > 0,
                             v * np.cos(gamma) * dt / core.min_turn_radius, np.inf)
    limit = np.minimum(core.max_turn, by_radius)
    msgs += _first(seg & (turn > limit + ANGLE_EPS),
                   "heading change above min(max_turn, v cos(gamma) dt / r_min) (Eqs 2, 4)",
                   turn)
    # the reported heading and climb angle are those of the segment flown
    safe_h = np.where(seg, horiz, 1.0)
    off = (np.abs(np.cos(core.psi) - disp[..., 0] / safe_h)
           + np.abs(np.sin(core.psi) - disp[..., 1] / safe_h))
    msgs += _first(seg & (off > 1e-6), "reported heading is not the segment's", off)
    climb = np.arctan2(disp[..., 2], horiz)
    msgs += _first(seg & (np.abs(climb - gamma) > 1e-6), "reported climb angle is not the"
                   " segment's", climb)
    return msgs


def _snapshot(core) -> dict[str, np.ndarray]:
    return {"pos": core.pos.copy(), "psi": core.psi.copy(), "flying": core.flying}


# ---------------------------------------------------------------------- phases


def _soak_configs():
    """The recipes the batched phase draws from (all 4 UAVs on the ring)."""
    from uav_timewindow_env import UAVLimits, make_config

    def random_limits(rng: np.random.Generator):
        v_min = rng.uniform(0.5, 3.0)
        lim = UAVLimits(v_min=v_min, v_max=v_min + rng.uniform(0.0, 3.0),
                        max_turn_deg=rng.uniform(5.0, 180.0),
                        max_climb_deg=rng.uniform(5.0, 80.0),
                        min_turn_radius=rng.uniform(0.0, 10.0))
        return make_config("random", limits=lim, dt=rng.uniform(0.25, 2.0), n_peaks=3)

    paper, rand = make_config("paper"), make_config("random")
    return [lambda rng: paper, lambda rng: rand, random_limits]


def soak_batched(uav_steps: int, seed: int, n_envs: int = 128, pool: int = 1024
                 ) -> PhaseResult:
    """The ``batched`` phase (see the module docstring)."""
    from uav_timewindow_env import BatchedEnv

    result = PhaseResult("batched")
    rng = np.random.default_rng(seed)
    recipes = _soak_configs()
    drawn: list = []

    def draw() -> object:
        result.episodes += 1
        k = int(rng.integers(pool))
        if k >= len(drawn):  # the pool grows until it holds ``pool`` scenarios
            drawn.append(recipes[int(rng.integers(len(recipes)))](rng).sample(rng))
            return drawn[-1]
        return drawn[k]

    env = BatchedEnv([draw() for _ in range(n_envs)])
    core = env.core
    t0 = time.perf_counter()
    obs = env.observe()
    result.add(check_observations(obs, n_envs, core.n_uavs, env.obs_size), "reset")
    step = 0
    while result.uav_steps < uav_steps:
        before = _snapshot(core)
        out = env.step(rng.uniform(-1.25, 1.25, size=(n_envs, core.n_uavs, 3)))
        step += 1
        result.uav_steps += int(before["flying"].sum())
        where = f"batched step {step}"
        result.add(check_step(core, before, out.reward, out.parts, out.events.arrived), where)
        result.add(check_observations(out.obs, n_envs, core.n_uavs, env.obs_size), where)
        done = np.flatnonzero(~core.flying.any(axis=1))
        if done.size:
            obs = env.reset(done, [draw() for _ in done])
            result.add(check_observations(obs, n_envs, core.n_uavs, env.obs_size),
                       f"{where} (after resetting slots {done.tolist()})")
    result.seconds = time.perf_counter() - t0
    result.scenarios = len(drawn)
    return result


def soak_env(uav_steps: int, seed: int) -> PhaseResult:
    """The ``env`` phase (see the module docstring)."""
    from uav_timewindow_env import parallel_env
    from uav_timewindow_env.core import ARRIVED

    result = PhaseResult("env")
    rng = np.random.default_rng(seed)
    envs = [parallel_env("paper"), parallel_env("random", n_uavs=6),
            parallel_env("random", n_uavs=12)]
    t0 = time.perf_counter()
    k = 0
    while result.uav_steps < uav_steps:
        env = envs[k % len(envs)]
        k += 1
        obs, _ = env.reset(seed=int(rng.integers(2**31)))
        result.episodes += 1
        result.scenarios += 1
        step = 0
        where = f"env {env.config.name} n_uavs={len(env.possible_agents)} episode {k}"
        result.add(_dict_obs_problems(env, obs), f"{where} reset")
        while env.agents and result.uav_steps < uav_steps:
            live = list(env.agents)
            acts = rng.uniform(-1.0, 1.0, size=(len(live), 3)).astype(np.float32)
            before = _snapshot(env.core)
            obs, rewards, terms, truncs, _ = env.step(dict(zip(live, acts, strict=True)))
            step += 1
            result.uav_steps += len(live)
            at = f"{where} step {step}"
            reward = np.zeros((1, env.core.n_uavs))
            reward[0, [env.possible_agents.index(a) for a in rewards]] = list(rewards.values())
            arrived = env.core.status == ARRIVED
            result.add(check_step(env.core, before, reward, {}, arrived & before["flying"]), at)
            result.add(_dict_obs_problems(env, obs), at)
            ended = [a for a in live if terms[a] or truncs[a]]
            if sorted(ended + env.agents) != sorted(live):
                result.add([f"agents {env.agents} after the step: not the live {live} less the"
                            f" ended {ended}"], at)
    result.seconds = time.perf_counter() - t0
    return result


def _dict_obs_problems(env, obs: dict) -> list[str]:
    return [f"{a}: observation {o!r} not in {env.observation_space(a)}"
            for a, o in obs.items() if not env.observation_space(a).contains(o)][:KEEP]


# ---------------------------------------------------------------------- fault phases

#: Columns of ``table3.md`` / ``comparison.md`` that hold timings (a header matching it).
TIMING_COLUMN = re.compile(r"wall time|compute per")
#: Record fields that hold timings, left out of the record comparison.
TIMING_FIELDS = frozenset({"wall_time", "compute_time"})
#: Fields that name a record of a results file (its key).
KEY_FIELDS = ("algorithm", "agent", "run", "episode")
#: How long after the kill the parent's children may take to die.
ORPHAN_GRACE = 5.0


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


def _tail(log: Path) -> str:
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
            result.add([f"exit {rc}: {_tail(Path(tmp, 'whole.log'))}"], "uninterrupted run")
            return _done(result, t_all)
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
            return _done(result, t_all)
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
            result.add([f"exit {rc}: {_tail(Path(tmp, 'resume.log'))}"], "resume")
            return _done(result, t_all)
        found = compare(whole, cut)
        fig.checks = 1
        result.add(found, "uninterrupted against resumed")
    return _done(result, t_all)


def _done(result: PhaseResult, t0: float) -> PhaseResult:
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
