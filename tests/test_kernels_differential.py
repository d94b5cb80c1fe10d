"""The compiled kernels against the numpy oracle (``tests/numpy_oracle.py``, the code they
replaced): on seeded random episodes, every state array, observation, reward part,
status, arrival time and ``StepEvents`` array agrees to 1e-12.

Observations are float32: where the two float64 values differ by a rounding error near a
float32 rounding boundary they round to neighbouring float32 numbers, so an observation
entry may also differ by exactly one float32 step (counted, and required to be rare).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from numpy_oracle import OracleEnv
from numpy_oracle import integrate as oracle_integrate
from numpy_oracle import sync_potential as oracle_sync_potential
from numpy_oracle import terrain_height as oracle_terrain_height
from numpy_oracle import timing_error as oracle_timing_error

import uav_timewindow_env as U
from uav_timewindow_env.core import ARRIVED, COLLIDED, FLYING, TIMEOUT
from uav_timewindow_env.kinematics import integrate
from uav_timewindow_env.observations import estimated_arrival, observe
from uav_timewindow_env.rewards import sync_potential, timing_error
from uav_timewindow_env.terrain import terrain_height

TOL = 1e-12
STATE = ("pos", "psi", "gamma", "speed", "status", "arrival_time", "path_length",
         "clearance", "goal_dist", "min_clearance", "min_separation", "time", "steps")
EVENTS = ("active", "prev_pos", "step_length", "clearance", "min_separation", "arrived",
          "crashed", "collided", "out_of_bounds", "truncated")

WEIGHTS = {
    "default": U.RewardWeights(),
    "window-speed-undiscounted": U.RewardWeights(window_target="window",
                                                 window_estimate="speed", shaping_gamma=1.0),
    "centre-speed": U.RewardWeights(window_estimate="speed", shaping_gamma=0.9, sync=2.5,
                                    time_scale=3.0, window_bonus=1.5),
    "window-reachable": U.RewardWeights(window_target="window", progress=0.3, step_cost=0.7,
                                        clearance=2.0, separation=3.0, crash=4.0,
                                        arrival=6.0, window=1.0, shaping_gamma=0.95),
}


def close(a, b) -> bool:
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    assert a.shape == b.shape
    same = (a == b) | (np.isnan(a) & np.isnan(b))
    with np.errstate(invalid="ignore"):
        near = np.abs(a - b) <= TOL
    return bool((same | near).all())


def check_obs(a: np.ndarray, b: np.ndarray, tally: dict) -> None:
    """Float32 observations: within TOL, or one float32 step apart (rounding)."""
    assert a.dtype == b.dtype == np.float32 and a.shape == b.shape
    exact = np.abs(a.astype(np.float64) - b.astype(np.float64)) <= TOL
    step = np.nextafter(a, b) == b
    assert (exact | step).all(), np.argwhere(~(exact | step))[:5]
    tally["obs"] = tally.get("obs", 0) + a.size
    tally["obs_step"] = tally.get("obs_step", 0) + int((~exact).sum())


def check_same(env: U.BatchedEnv, oracle: OracleEnv, out, ref, tally: dict) -> None:
    for name in STATE:
        assert close(getattr(env.core, name), getattr(oracle.core, name)), name
    assert env.core.status.dtype == oracle.core.status.dtype
    for name in EVENTS:
        got, want = getattr(out.events, name), getattr(ref.events, name)
        assert got.dtype == want.dtype, name
        assert close(got, want), name
    for name in U.REWARD_PARTS:
        assert close(out.parts[name], ref.parts[name]), name
    assert list(out.parts) == list(ref.parts)
    assert close(out.reward, ref.reward)
    assert np.array_equal(out.terminated, ref.terminated)
    assert np.array_equal(out.truncated, ref.truncated)
    assert close(env.eta, oracle.eta)
    check_obs(out.obs, ref.obs, tally)


def steer(core, rng: np.random.Generator, noise: float) -> np.ndarray:
    """Roughly toward each UAV's slot (so that flights arrive), plus uniform noise."""
    to_goal = core.goals - core.pos
    want = np.arctan2(to_goal[..., 1], to_goal[..., 0]) - core.psi
    want = (want + np.pi) % (2 * np.pi) - np.pi
    horiz = np.hypot(to_goal[..., 0], to_goal[..., 1])
    climb = np.arctan2(to_goal[..., 2], horiz) / core.max_climb
    speed = rng.uniform(-1.0, 1.0, core.psi.shape)
    a = np.stack([3.0 * want, climb, speed], axis=-1)
    a += noise * rng.uniform(-1.0, 1.0, a.shape)
    return np.clip(a, -1.0, 1.0)


def fly(configs, n_envs: int, weights: U.RewardWeights, seed: int, n_steps: int,
        noise: float) -> dict:
    """Step a BatchedEnv and the oracle side by side; every finished slot is reset to a new
    scenario from the same list of configs. Returns counts of what happened."""
    rng = np.random.default_rng(seed)

    def draw(k: int):
        return [configs[int(rng.integers(len(configs)))].sample(rng) for _ in range(k)]

    scenarios = draw(n_envs)
    env = U.BatchedEnv(scenarios, weights)
    oracle = OracleEnv(scenarios, weights)
    tally: dict = {}
    check_obs(env.reset(), oracle.reset(), tally)
    counts = {"arrived": 0, "collided": 0, "crashed": 0, "waived": 0, "inside": 0,
              "truncated": 0, "out_of_bounds": 0}
    for _ in range(n_steps):
        if rng.uniform() < 0.2:
            actions = rng.uniform(-1.0, 1.0, (n_envs, env.n_uavs, 3))
        else:
            actions = steer(env.core, rng, noise)
        out = env.step(actions)
        ref = oracle.step(actions)
        check_same(env, oracle, out, ref, tally)
        ev = out.events
        counts["arrived"] += int(ev.arrived.sum())
        counts["collided"] += int(ev.collided.sum())
        counts["crashed"] += int(ev.crashed.sum())
        counts["out_of_bounds"] += int(ev.out_of_bounds.sum())
        counts["truncated"] += int(ev.truncated.sum())
        counts["waived"] += _waived_pairs(env.core, ev)
        at = env.core.arrival_time[ev.arrived]
        counts["inside"] += int((np.abs(at - np.round(at)) > 1e-9).sum())
        done = ~env.core.flying.any(axis=1)
        if done.any():
            idx = np.flatnonzero(done)
            new = draw(idx.size)
            check_obs(env.reset(idx, new), oracle.reset(idx, new), tally)
    assert tally["obs_step"] <= 1e-4 * tally["obs"], tally
    return counts


def _waived_pairs(core, ev) -> int:
    """Pairs of UAVs flying at the start of the step and both within the waiver radius of
    their slots after it (exempt from separation)."""
    near = np.linalg.norm(core.pos - core.goals, axis=-1) <= core.waiver_radius
    ok = ev.active & near & (core.waiver_radius > 0)
    n = ok.sum(axis=1)
    return int((n * (n - 1) // 2).sum())


PAPER = U.make_config("paper")
RANDOM = U.make_config("random")
STAGGERED = U.make_config("random", windows=((20.0, 22.0), (24.0, 27.0), (30.0, 31.0),
                                             (36.0, 40.0)), n_peaks=9)
WAIVED = U.make_config("random", goal_slot_radius=0.0, n_peaks=3)
CROWDED = U.make_config(
    "random", goal_slot_radius=None,  # 4.24: adjacent slots safe_distance apart
    limits=U.UAVLimits(collision_distance=3.0, safe_distance=6.0, min_turn_radius=0.0),
)


SWARM8 = U.make_config("swarm8")
EDGE6 = U.make_config("random", n_uavs=6, start_layout="edge", nearest=5, n_peaks=3)


@pytest.mark.parametrize("config", [SWARM8, EDGE6], ids=["swarm8", "edge6_nearest5"])
@pytest.mark.parametrize("seed", range(3))
def test_nearest_neighbour_episodes(config, seed):
    # nearest-neighbour sensing: the kernel's selection against the oracle's argsort, as
    # UAVs arrive, fail and drop out of the nearest (B = 1 and B = 33)
    for n_envs in (1, 33):
        counts = fly([config], n_envs, U.RewardWeights(), seed=300 + seed, n_steps=120,
                     noise=0.4)
        assert counts["arrived"] + counts["crashed"] + counts["collided"] > 0, counts


DEM = U.make_config("dem")


@pytest.mark.parametrize("seed", range(3))
def test_dem_episodes(seed):
    # the bilinear elevation grid in every kernel that reads the terrain (the step's
    # clearance and crashes, the look-ahead and route probes): B = 1, and B = 17 mixing
    # DEM and Gaussian terrains (grid blocks of no grid among them)
    counts = fly([DEM], 1, U.RewardWeights(), seed=400 + seed, n_steps=120, noise=0.4)
    assert counts["arrived"] + counts["crashed"] > 0, counts
    edge4 = replace(SWARM8, name="edge4", n_uavs=4, nearest=0, goal_slot_radius=None)
    dem4 = replace(DEM, n_uavs=4)
    counts = fly([dem4, RANDOM, edge4], 17, U.RewardWeights(), seed=410 + seed, n_steps=120,
                 noise=0.4)
    assert counts["crashed"] > 0, counts


@pytest.mark.parametrize("weights", list(WEIGHTS))
def test_batch_257_mixed_scenarios(weights):
    counts = fly([PAPER, RANDOM, STAGGERED, WAIVED, CROWDED], 257, WEIGHTS[weights],
                 seed=list(WEIGHTS).index(weights), n_steps=70, noise=0.3)
    for what in ("arrived", "collided", "crashed", "waived", "inside"):
        assert counts[what] > 0, (what, counts)


@pytest.mark.parametrize("preset", ["paper", "random"])
@pytest.mark.parametrize("seed", range(4))
def test_batch_1_episodes(preset, seed):
    configs = [PAPER] if preset == "paper" else [RANDOM, STAGGERED, WAIVED, CROWDED]
    weights = list(WEIGHTS.values())[seed % len(WEIGHTS)]
    counts = fly(configs, 1, weights, seed=100 + seed, n_steps=250, noise=0.5)
    assert counts["truncated"] + counts["arrived"] + counts["crashed"] > 0


def test_batch_257_random_actions_to_truncation():
    # random actions: most flights end in the terrain, the box or at max_steps
    rng = np.random.default_rng(7)
    scenarios = [RANDOM.sample(rng) for _ in range(257)]
    env, oracle = U.BatchedEnv(scenarios), OracleEnv(scenarios)
    tally: dict = {}
    check_obs(env.reset(), oracle.reset(), tally)
    while env.core.flying.any():
        a = rng.uniform(-1.0, 1.0, (257, 4, 3))
        check_same(env, oracle, env.step(a), oracle.step(a), tally)
    assert (env.core.status == TIMEOUT).any()
    assert (env.core.status != FLYING).all()


def test_head_on_collision_and_arrival_inside_a_step(make_scenario):
    # two UAVs head-on (they collide), two more arriving inside a step
    s = make_scenario(
        [[20.0, 50.0, 30.0], [30.0, 50.0, 30.0], [50.0, 20.0, 30.0], [60.0, 80.0, 30.0]],
        [[90.0, 50.0, 30.0], [5.0, 50.0, 30.0], [50.0, 26.5, 30.0], [60.0, 70.0, 30.0]],
        max_steps=30, separation_waiver_radius=3.0,
    )
    env, oracle = U.BatchedEnv([s]), OracleEnv([s])
    tally: dict = {}
    check_obs(env.reset(), oracle.reset(), tally)
    full = np.tile([0.0, 0.0, 1.0], (1, 4, 1))
    statuses = []
    while env.core.flying.any():
        check_same(env, oracle, env.step(full), oracle.step(full), tally)
        statuses.append(env.core.status.copy())
    assert env.core.status[0, 0] == COLLIDED and env.core.status[0, 1] == COLLIDED
    assert env.core.status[0, 2] == ARRIVED
    assert not math.isclose(env.core.arrival_time[0, 2] % 1.0, 0.0, abs_tol=1e-6)


# ------------------------------------------------------------------ the public wrappers


def test_terrain_height_matches_oracle():
    rng = np.random.default_rng(3)
    for n_peaks in (0, 1, 6, 11):
        peaks = np.column_stack([rng.uniform(0, 100, (n_peaks, 2)), rng.uniform(20, 60, n_peaks),
                                 rng.uniform(6, 14, (n_peaks, 2))])
        x, y = rng.uniform(-10, 110, (2, 40))
        assert close(terrain_height(x, y, 1.5, peaks), oracle_terrain_height(x, y, 1.5, peaks))
        batch = np.repeat(peaks[None], 3, axis=0)
        xb, yb = rng.uniform(0, 100, (2, 3, 7))
        base = np.array([0.0, -2.0, 5.0])
        assert close(terrain_height(xb, yb, base, batch),
                     oracle_terrain_height(xb, yb, base, batch))


def test_two_line_heights_match_oracle_to_rounding():
    # the observation's probes along two lines from one point, against Eq 1 point by point:
    # random lines, and lines aimed at a peak from afar (the worst case of the exp
    # recurrence: large exponents cancelling near the peak), past _FACTOR_LIMIT too
    from uav_timewindow_env.kernels import two_line_heights

    rng = np.random.default_rng(11)
    worst = 0.0
    for trial in range(3000):
        n_peaks = int(rng.integers(1, 10))
        peaks = np.column_stack([rng.uniform(0, 100, (n_peaks, 2)), rng.uniform(0, 80, n_peaks),
                                 rng.uniform(0.5, 20, (n_peaks, 2))])
        x, y = rng.uniform(-10, 110, 2)
        if trial % 2:
            j = int(rng.integers(n_peaks))
            angle = math.atan2(peaks[j, 1] - y, peaks[j, 0] - x) + rng.normal(0.0, 0.05)
            step = math.hypot(peaks[j, 0] - x, peaks[j, 1] - y) / rng.uniform(1.0, 5.0)
            ux, uy = step * math.cos(angle), step * math.sin(angle)
        else:
            ux, uy = rng.uniform(-25, 25, 2)
        wx, wy = rng.uniform(-20, 20, 2)
        base = float(rng.uniform(-5, 5))
        u, w = np.empty(4), np.empty(5)
        two_line_heights(x, y, ux, uy, wx, wy, base, peaks, np.zeros((1, 1, 6)), 0, u, w)
        m = np.arange(1, 6)
        want_u = oracle_terrain_height(x + m[:4] * ux, y + m[:4] * uy, base, peaks)
        want_w = oracle_terrain_height(x + m * wx, y + m * wy, base, peaks)
        scale = abs(base) + peaks[:, 2].sum()
        err = max(np.abs(u - want_u).max(), np.abs(w - want_w).max()) / scale
        worst = max(worst, err)
    # the docstring's bound (measured: 2.5e-14 over 200,000 such lines)
    assert worst <= 1e-13, worst


def test_integrate_matches_oracle():
    rng = np.random.default_rng(4)
    action = rng.uniform(-1, 1, (5, 4, 3))
    psi = rng.uniform(-np.pi, np.pi, (5, 4))
    limits = (0.5, 1.0, 3.0, 1.0, 0.7, np.array([[0.0], [1.0], [3.0], [10.0], [0.5]]))
    for got, want in zip(integrate(action, psi, *limits), oracle_integrate(action, psi, *limits),
                         strict=True):
        assert got.shape == want.shape and close(got, want)


@given(
    action=arrays(np.float64, (6, 3), elements=st.floats(-1.0, 1.0)),
    psi=arrays(np.float64, (6,), elements=st.floats(-4.0, 4.0)),
    dt=st.floats(0.1, 3.0),
    v_min=st.floats(0.1, 3.0),
    v_span=st.floats(0.0, 4.0),
    max_turn=st.floats(0.01, math.pi),
    max_climb=st.floats(0.01, 1.5),
    min_turn_radius=st.one_of(st.just(0.0), st.floats(0.0, 20.0)),
)
def test_integrate_matches_oracle_for_any_limits(action, psi, dt, v_min, v_span, max_turn,
                                                 max_climb, min_turn_radius):
    limits = (dt, v_min, v_min + v_span, max_turn, max_climb, min_turn_radius)
    for got, want in zip(integrate(action, psi, *limits), oracle_integrate(action, psi, *limits),
                         strict=True):
        assert close(got, want)


def test_timing_error_and_sync_potential_match_oracle():
    rng = np.random.default_rng(5)
    early = rng.uniform(0, 50, (6, 4))
    late = early + rng.uniform(0, 10, (6, 4))
    windows = np.sort(rng.uniform(10, 40, (6, 4, 2)), axis=-1)
    for target in ("centre", "window"):
        assert close(timing_error(early, late, windows, target),
                     oracle_timing_error(early, late, windows, target))
    members = rng.uniform(size=(6, 4)) < 0.7
    eta = np.where(members, early, np.nan)
    assert close(sync_potential(eta, members), oracle_sync_potential(eta, members))


def test_observe_rows_equals_full_observation():
    rng = np.random.default_rng(6)
    env = U.BatchedEnv([RANDOM.sample(rng) for _ in range(5)])
    for _ in range(3):
        env.step(steer(env.core, rng, 0.2))
    rows = env.core.rows([3, 1])
    sub = observe(rows, estimated_arrival(rows))
    assert np.array_equal(sub, env.observe()[[3, 1]])


def test_mixed_waiver_batch_keeps_the_global_flag():
    # a batch with one waiver slot: the flag is per batch, as in the numpy step
    rng = np.random.default_rng(8)
    scenarios = [WAIVED.sample(rng), RANDOM.sample(rng)]
    scenarios[1] = replace(scenarios[1], separation_waiver_radius=0.0)
    env, oracle = U.BatchedEnv(scenarios), OracleEnv(scenarios)
    assert env.core._any_waiver
    tally: dict = {}
    for _ in range(40):
        a = steer(env.core, rng, 0.2)
        check_same(env, oracle, env.step(a), oracle.step(a), tally)
