"""The in-process phases of ``uav-tw bench soak``: random runs that check every step's
invariants.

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

The phases, each a function ``phase(size, seed) ->``
:class:`~agents.measuring.soak_report.PhaseResult` (listed in
:data:`agents.measuring.soak.PHASES`):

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
"""

from __future__ import annotations

import time

import numpy as np

from .soak_report import KEEP, PhaseResult

__all__ = ["check_observations", "check_step", "soak_batched", "soak_env"]

#: Tolerances of the kinematic checks (float64 kinematics; the same as the property tests).
LENGTH_EPS = 1e-9
ANGLE_EPS = 1e-6


# ---------------------------------------------------------------------- the checks


def _messages_where(mask: np.ndarray, what: str, values: np.ndarray | None = None) -> list[str]:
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
    return _messages_where(bad.any(axis=2), "observation outside Box(-1, 1) (largest |entry|)",
                           worst)


def check_step(core, before: dict[str, np.ndarray], reward: np.ndarray,
               parts: dict[str, np.ndarray], arrived: np.ndarray) -> list[str]:
    """Every invariant of one step of ``core`` (a ``BatchedCore``), vectorised over the
    batch and the UAVs. ``before`` holds ``pos``, ``psi`` and ``flying`` from before the
    step; ``arrived`` marks the UAVs that arrived in it (their segment is cut)."""
    msgs: list[str] = []
    msgs += _messages_where(~np.isfinite(reward), "reward not finite", reward)
    for name, part in parts.items():
        msgs += _messages_where(~np.isfinite(part), f"reward part {name} not finite", part)
    flew = before["flying"]
    disp = core.pos - before["pos"]
    moved = np.any(disp != 0.0, axis=2)
    msgs += _messages_where(~flew & moved, "moved after its flight ended")
    v, gamma, dt = core.speed, core.gamma, core.dt
    msgs += _messages_where(flew & ((v < core.v_min - LENGTH_EPS) | (v > core.v_max + LENGTH_EPS)),
                   "speed outside [v_min, v_max] (Eq 5)", v)
    msgs += _messages_where(flew & (np.abs(gamma) > core.max_climb + ANGLE_EPS),
                   "|climb angle| above max_climb (Eq 3)", gamma)
    length = np.linalg.norm(disp, axis=2)
    horiz = np.hypot(disp[..., 0], disp[..., 1])
    full = flew & ~arrived
    msgs += _messages_where(full & (np.abs(length - v * dt) > 1e-9 * np.maximum(1.0, v * dt)),
                   "segment length is not v dt", length)
    msgs += _messages_where(flew & arrived & (length > v * dt * (1 + 1e-12) + LENGTH_EPS),
                   "arrival segment longer than v dt", length)
    msgs += _messages_where(flew & (np.abs(disp[..., 2]) > np.tan(core.max_climb) * horiz
                           + LENGTH_EPS), "segment climbs steeper than max_climb (Eq 3)")
    # heading change between the previous segment (heading psi before) and this one
    seg = flew & (horiz > 1e-9)
    cos_turn = (np.cos(before["psi"]) * disp[..., 0] + np.sin(before["psi"]) * disp[..., 1])
    turn = np.arccos(np.clip(cos_turn / np.where(seg, horiz, 1.0), -1.0, 1.0))
    with np.errstate(divide="ignore"):
        by_radius = np.where(core.min_turn_radius > 0,
                             v * np.cos(gamma) * dt / core.min_turn_radius, np.inf)
    limit = np.minimum(core.max_turn, by_radius)
    msgs += _messages_where(seg & (turn > limit + ANGLE_EPS),
                   "heading change above min(max_turn, v cos(gamma) dt / r_min) (Eqs 2, 4)",
                   turn)
    # the reported heading and climb angle are those of the segment flown
    safe_h = np.where(seg, horiz, 1.0)
    off = (np.abs(np.cos(core.psi) - disp[..., 0] / safe_h)
           + np.abs(np.sin(core.psi) - disp[..., 1] / safe_h))
    msgs += _messages_where(seg & (off > 1e-6), "reported heading is not the segment's", off)
    climb = np.arctan2(disp[..., 2], horiz)
    msgs += _messages_where(seg & (np.abs(climb - gamma) > 1e-6), "reported climb angle is not the"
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

