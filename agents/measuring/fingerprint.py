"""Fingerprints of the project's outputs, to check that a refactor changes no bit.

``python -m agents.measuring.fingerprint`` prints one SHA-256 prefix per area, each over
outputs reached through the public API on fixed seeds:

- ``pettingzoo``: episodes of both presets under random actions (every observation,
  reward, flag and info);
- ``batched``: a ``BatchedEnv`` of 257 mixed scenarios for 60 steps (observations,
  rewards, ends, reward parts);
- ``sb3``: the SB3 adapter for 120 steps (skipped without the ``rl`` extra);
- ``plan_<algorithm>``: every planner on one scenario (paths, speeds, flight-time error),
  and ``plan_joint``: the joint protocol;
- ``episodes``: the straight-line agent and a PSO planner agent flying one episode (the
  planner agent is given every setting, so a change of its defaults does not show here);
- ``reproduce`` and ``evaluate``: the records of a small ``uav-tw reproduce`` and
  ``uav-tw evaluate`` (wall and compute times left out).

Run it before and after a change and compare the lines: a line that changes names the
area to look at. It takes about a minute (a fresh numba cache adds the compile).
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["fingerprints"]


def _digest(*parts: Any) -> str:
    m = hashlib.sha256()
    for a in parts:
        if isinstance(a, np.ndarray):
            m.update(str(a.dtype).encode())
            m.update(np.ascontiguousarray(a).tobytes())
        else:
            m.update(json.dumps(a, sort_keys=True, default=str).encode())
    return m.hexdigest()[:16]


def _pettingzoo() -> str:
    from uav_timewindow_env import parallel_env

    acc: list[Any] = []
    for preset in ("paper", "random"):
        for seed in range(3):
            env = parallel_env(preset=preset)
            obs, _ = env.reset(seed=seed)
            rng = np.random.default_rng(seed)
            acc.append(sorted((k, v.tolist()) for k, v in obs.items()))
            while env.agents:
                act = {a: rng.uniform(-1, 1, 3).astype(np.float32) * 0.3 for a in env.agents}
                obs, rew, term, trunc, infos = env.step(act)
                acc.append(sorted((k, v.tolist(), rew[k], term[k], trunc[k], infos[k])
                                  for k, v in obs.items()))
    return _digest(acc)


def _batched() -> str:
    from uav_timewindow_env import BatchedEnv, make_config

    cfg = make_config("random")
    rng = np.random.default_rng(5)
    env = BatchedEnv([cfg.sample(rng) for _ in range(257)])
    parts: list[Any] = [env.reset()]
    arng = np.random.default_rng(1)
    for _ in range(60):
        s = env.step(arng.uniform(-1, 1, (257, env.n_uavs, 3)).astype(np.float32) * 0.5)
        parts += [s.obs, s.reward, s.terminated, s.truncated]
        parts += [s.parts[k] for k in sorted(s.parts)]
    return _digest(*parts)


def _sb3() -> str:
    try:
        from ..training.sb3_vec_env import UAVVecEnv
    except ImportError as exc:
        return f"skipped ({exc})"
    venv = UAVVecEnv(n_scenarios=8, preset="paper", seed=3)
    parts: list[Any] = [venv.reset()]
    arng = np.random.default_rng(2)
    for _ in range(120):
        venv.step_async(arng.uniform(-1, 1, (venv.num_envs, 3)).astype(np.float32))
        o, r, d, infos = venv.step_wait()
        parts += [o, r, d, [sorted((k, str(x)) for k, x in i.items() if k != "episode")
                            for i in infos]]
    return _digest(*parts)


def _plans() -> dict[str, str]:
    from baselines.planner import plan
    from uav_timewindow_env import make_config

    scenario = make_config("paper").sample(np.random.default_rng(0))
    out = {}
    for alg in ("gwo", "wpa", "pso", "afsa", "ga"):
        r = plan(scenario, alg, budget=3000, seed=1)
        out[f"plan_{alg}"] = _digest(np.asarray(r.paths), np.asarray(r.speeds),
                                     r.flight_time_error)
    r = plan(scenario, "gwo", protocol="joint", budget=3000, seed=2)
    out["plan_joint"] = _digest([np.asarray(p).tolist() for p in r.paths],
                                np.asarray(r.speeds))
    return out


def _episodes() -> str:
    from uav_timewindow_env import parallel_env

    from ..acting.planner_agent import PlannerAgent
    from ..acting.reference import StraightLineAgent, run_episode

    planner = PlannerAgent("pso", sync="paper", lookahead=1.5, schedule_gain=1.0,
                           separation_margin=0.0, timing="plan", repair_rounds=0,
                           budget=2000)
    return _digest([str(run_episode(parallel_env(preset="paper"), agent, seed=4))
                    for agent in (StraightLineAgent(), planner)])


def _records(folder: Path, name: str, drop) -> list[dict[str, Any]]:
    recs = []
    for f in sorted(folder.rglob(name)):
        for line in f.read_text().splitlines():
            recs.append({k: v for k, v in json.loads(line).items() if not drop(k)})
    return recs


def _sweeps() -> dict[str, str]:
    cli = [sys.executable, "-m", "agents.cli"]
    with tempfile.TemporaryDirectory() as d:
        subprocess.run([*cli, "reproduce", "--runs", "2", "--workers", "1", "--no-figures",
                        "--out", f"{d}/rep"], check=True, capture_output=True)
        subprocess.run([*cli, "evaluate", "--agents", "straight,gwo", "--episodes", "3",
                        "--workers", "1", "--seed", "7", "--no-figures", "--out",
                        f"{d}/ev"], check=True, capture_output=True)
        return {
            "reproduce": _digest(_records(Path(d, "rep"), "*.jsonl",
                                          lambda k: "wall" in k)),
            "evaluate": _digest(_records(Path(d, "ev"), "episodes.jsonl",
                                         lambda k: "compute" in k or "wall" in k
                                         or "time_s" in k)),
        }


def fingerprints() -> dict[str, str]:
    """Every area's fingerprint (module docstring), in a fixed order."""
    return {"pettingzoo": _pettingzoo(), "batched": _batched(), "sb3": _sb3(), **_plans(),
            "episodes": _episodes(), **_sweeps()}


def main() -> int:
    for key, value in fingerprints().items():
        print(f"{key:12s} {value}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
