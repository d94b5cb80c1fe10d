"""Each reward part on constructed situations, with the expected numbers worked by hand.

Default weights: progress 1, step_cost 0.1, clearance 1, separation 1, crash 10,
arrival 10, window 5, window_bonus 5, sync 1, time_scale 10 (tau = 10 dt), potentials
paid as ``0.99 Phi' - Phi``, window error measured from the window's centre to the
interval of arrival times a straight flight can still reach. Tests of the
parts that neither the discount nor the window target touch use ``PLAIN`` (plain
differences, distance to the window), where the hand values are simplest.
"""

from __future__ import annotations

import math
from dataclasses import asdict

import numpy as np
import pytest

import uav_timewindow_env as U
from uav_timewindow_env import RewardWeights
from uav_timewindow_env.infos import reward_parts, status_name

PLAIN = RewardWeights(shaping_gamma=1.0, window_target="window", window_estimate="speed",
                      window=1.0)
SPEED = {"window_estimate": "speed"}
FULL = [0.0, 0.0, 1.0]  # straight, level, v_max = 3
SLOW = [0.0, 0.0, -1.0]  # straight, level, v_min = 1
MID = [0.0, 0.0, 0.0]  # straight, level, v_mid = 2


def parts_of(infos, agent="uav_0"):
    return reward_parts(infos[agent])


def line(make_scenario, windows=((0.0, 1000.0),), **kw):
    """One UAV at (10, 50, 20) heading +x toward its slot at (40, 50, 20); R = 2."""
    return make_scenario([[10.0, 50.0, 20.0]], [[40.0, 50.0, 20.0]], windows=windows, **kw)


# ------------------------------------------------------------------ progress, step_cost


def test_progress_and_step_cost_full_speed(make_scenario, make_env, same_actions):
    env, _, _ = make_env(line(make_scenario), reward=PLAIN)
    _, rewards, _, _, infos = env.step(same_actions(env.agents, FULL))
    p = parts_of(infos)
    assert p["progress"] == pytest.approx(3.0 / 3.0, abs=1e-12)
    # fitness rate k + (1 - k) K = 0.5 + 0.5 * 1 = 1; step 3 of a full step 3
    assert p["step_cost"] == pytest.approx(-0.1 * 1.0 * 3.0 / 3.0, abs=1e-12)
    for name in ("clearance", "separation", "crash", "arrival", "window", "sync"):
        assert p[name] == 0.0, name
    assert rewards["uav_0"] == pytest.approx(1.0 - 0.1, abs=1e-12)


def test_progress_and_step_cost_slow_custom_weights(make_scenario, make_env, same_actions):
    k, oil = 0.3, 2.0
    s = line(make_scenario, dt=0.5, mile_weight=k, oil_per_mile=oil)
    w = RewardWeights(progress=2.5, step_cost=0.4, shaping_gamma=1.0)
    env, _, _ = make_env(s, reward=w)
    _, _, _, _, infos = env.step(same_actions(env.agents, SLOW))
    p = parts_of(infos)
    full_step = 3.0 * 0.5
    flown = 1.0 * 0.5
    rate = k + (1 - k) * oil
    assert p["progress"] == pytest.approx(2.5 * flown / full_step, abs=1e-12)
    assert p["step_cost"] == pytest.approx(-0.4 * rate * flown / full_step, abs=1e-12)


def test_progress_negative_when_flying_away(make_scenario, make_env, same_actions):
    s = line(make_scenario, headings=[math.pi])
    env, _, _ = make_env(s, reward=PLAIN)
    _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
    assert parts_of(infos)["progress"] == pytest.approx(-1.0, abs=1e-12)


def test_progress_sideways_by_hand(make_scenario, make_env, same_actions):
    s = line(make_scenario, headings=[math.pi / 2])  # flies +y, slot is 30 along +x
    env, _, _ = make_env(s, reward=PLAIN)
    _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
    assert parts_of(infos)["progress"] == pytest.approx((30.0 - math.hypot(30.0, 3.0)) / 3.0)


def test_progress_discounted_by_hand(make_scenario, make_env, same_actions):
    # Phi = -d / L paid as g Phi' - Phi: (d - g d') / L, here (30 - 0.99 * 27) / 3
    env, _, _ = make_env(line(make_scenario))
    _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
    assert parts_of(infos)["progress"] == pytest.approx((30.0 - 0.99 * 27.0) / 3.0, abs=1e-12)
    env, _, _ = make_env(line(make_scenario), reward=RewardWeights(shaping_gamma=0.5))
    _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
    assert parts_of(infos)["progress"] == pytest.approx((30.0 - 0.5 * 27.0) / 3.0, abs=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_progress_discounted_sum_is_path_independent(seed, make_scenario, make_env):
    # sum_t g^t F_t = g^T Phi_T - Phi_0 = (d_0 - g^T d_T) / L whatever the speeds
    rng = np.random.default_rng(seed)
    env, _, _ = make_env(line(make_scenario, max_steps=200))
    total, t = 0.0, 0
    while env.agents:
        _, _, _, _, infos = env.step({"uav_0": np.array([0.0, 0.0, rng.uniform(-1, 1)])})
        total += 0.99**t * parts_of(infos)["progress"]
        t += 1
    assert status_name(infos["uav_0"]) == "arrived"
    d_end = 30.0 - infos["uav_0"]["path_length"]  # straight line: flown + left = 30
    assert total == pytest.approx((30.0 - 0.99**t * d_end) / 3.0, abs=1e-9)


# ------------------------------------------------------------------ clearance


def mountain(make_scenario, **kw):
    terrain = U.Terrain(base_height=0.0, peaks=np.array([[30.0, 50.0, 40.0, 3.0, 3.0]]))
    return make_scenario([[20.0, 50.0, 10.0]], [[90.0, 50.0, 10.0]], terrain=terrain, **kw)


def ground(x):
    return 40.0 * math.exp(-(((x - 30.0) / 3.0) ** 2))


def test_clearance_part_by_hand(make_scenario, make_env, same_actions):
    env, _, _ = make_env(mountain(make_scenario), reward=RewardWeights(clearance=2.0))
    _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
    assert parts_of(infos)["clearance"] == 0.0  # 9.8 above the terrain, H_min = 5
    _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
    h = 10.0 - ground(26.0)
    assert h < 5.0
    assert parts_of(infos)["clearance"] == pytest.approx(-2.0 * (5.0 - h) / 5.0, abs=1e-12)
    _, _, _terms, _, infos = env.step(same_actions(env.agents, FULL))
    assert status_name(infos["uav_0"]) == "crashed"
    assert parts_of(infos)["clearance"] < 0.0


def test_clearance_part_large_violation(make_scenario, make_env, same_actions):
    # dive from 6 above flat ground: after 8 steps at v_min, 6 - 8 sin(45 deg) = 0.34 above
    s = make_scenario([[20.0, 50.0, 6.0]], [[90.0, 50.0, 6.0]])
    env, _, _ = make_env(s)
    for _ in range(8):
        _, _, terms, _, infos = env.step(same_actions(env.agents, [0.0, -1.0, -1.0]))
    assert not terms["uav_0"]
    h = 6.0 - 8.0 * math.sin(math.radians(45.0))
    assert parts_of(infos)["clearance"] == pytest.approx(-(5.0 - h) / 5.0, abs=1e-9)
    assert parts_of(infos)["clearance"] < -0.9
    assert parts_of(infos)["crash"] == 0.0


def test_clearance_part_zero_when_min_height_zero(make_scenario, make_env, same_actions):
    s = mountain(make_scenario, limits=U.UAVLimits(min_height=0.0))
    env, _, _ = make_env(s)
    env.step(same_actions(env.agents, FULL))
    _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
    assert infos["uav_0"]["min_clearance"] < 5.0
    assert parts_of(infos)["clearance"] == 0.0


# ------------------------------------------------------------------ separation


def test_separation_part_head_on(make_scenario, make_env, same_actions):
    s = make_scenario(
        [[40.0, 49.0, 50.0], [60.0, 51.0, 50.0]], [[95.0, 49.0, 50.0], [5.0, 51.0, 50.0]],
        headings=[0.0, math.pi], speeds=[3.0, 3.0],
    )
    env, _, _ = make_env(s, reward=RewardWeights(separation=3.0, shaping_gamma=1.0))
    got = []
    for _ in range(4):
        _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
        got.append((parts_of(infos, "uav_0")["separation"], parts_of(infos, "uav_1")["separation"]))
    assert got[0] == (0.0, 0.0) and got[1] == (0.0, 0.0)  # >= 8.2 apart
    want3 = -3.0 * (4.0 - math.sqrt(8.0)) / 4.0
    assert got[2][0] == pytest.approx(want3, abs=1e-9)
    assert got[2][1] == pytest.approx(want3, abs=1e-9)
    assert got[3][0] == pytest.approx(-3.0 * (4.0 - 2.0) / 4.0, abs=1e-9)
    assert got[3][1] == pytest.approx(-3.0 * (4.0 - 2.0) / 4.0, abs=1e-9)
    # symmetric timing: no sync term; progress 1 each
    assert parts_of(infos, "uav_0")["sync"] == pytest.approx(0.0, abs=1e-12)
    assert parts_of(infos, "uav_0")["progress"] == pytest.approx(1.0, abs=1e-12)


def test_separation_margin_starts_the_penalty_before_the_constraint(make_scenario, make_env,
                                                                      same_actions):
    """Two UAVs flying side by side 5 apart (d_safe = 4): no penalty without a margin;
    with m = 0.5 it starts at D = 6: -w (6 - 5) / 6 per step, and a head-on pass at 2
    costs -w (6 - 2) / 6; the violation the infos report is measured from d_safe."""
    side = make_scenario([[20.0, 40.0, 50.0], [20.0, 45.0, 50.0]],
                         [[90.0, 40.0, 50.0], [90.0, 45.0, 50.0]], headings=[0.0, 0.0])
    head_on = make_scenario(
        [[40.0, 49.0, 50.0], [60.0, 51.0, 50.0]], [[95.0, 49.0, 50.0], [5.0, 51.0, 50.0]],
        headings=[0.0, math.pi], speeds=[3.0, 3.0])
    for margin, want_side, want_pass in ((0.0, 0.0, -3.0 * (4.0 - 2.0) / 4.0),
                                         (0.5, -3.0 * (6.0 - 5.0) / 6.0,
                                          -3.0 * (6.0 - 2.0) / 6.0)):
        w = RewardWeights(separation=3.0, shaping_gamma=1.0, separation_margin=margin)
        env, _, _ = make_env(side, reward=w)
        for _ in range(3):
            _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
            assert infos["uav_0"]["min_separation"] == pytest.approx(5.0, abs=1e-9)
            for agent in ("uav_0", "uav_1"):
                assert parts_of(infos, agent)["separation"] == pytest.approx(want_side,
                                                                             abs=1e-12)
        env, _, _ = make_env(head_on, reward=w)
        for _ in range(4):
            _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
        assert infos["uav_0"]["min_separation"] == pytest.approx(2.0, abs=1e-9)
        assert parts_of(infos)["separation"] == pytest.approx(want_pass, abs=1e-9)
    with pytest.raises(ValueError, match="separation_margin"):
        RewardWeights(separation_margin=-0.1)


# ------------------------------------------------------------------ crash and arrival


def test_crash_part_out_of_bounds_and_window_frozen(make_scenario, make_env, same_actions):
    s = make_scenario([[95.0, 50.0, 50.0]], [[10.0, 50.0, 50.0]], headings=[0.0],
                      windows=[[0.0, 1.0]])
    env, _, _ = make_env(s, reward=RewardWeights(crash=3.0))
    _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
    assert parts_of(infos)["crash"] == 0.0
    assert parts_of(infos)["window"] != 0.0  # flying away: eta moves away from the window
    _, _rewards, _, _, infos = env.step(same_actions(env.agents, FULL))
    p = parts_of(infos)
    assert status_name(infos["uav_0"]) == "out_of_bounds"
    assert p["crash"] == -3.0
    assert p["window"] == 0.0  # a failed UAV keeps its last eta
    assert p["arrival"] == 0.0


def test_crash_part_terrain(make_scenario, make_env, same_actions):
    env, _, _ = make_env(mountain(make_scenario))
    crashes = []
    for _ in range(3):
        _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
        crashes.append(parts_of(infos)["crash"])
    assert crashes == [0.0, 0.0, -10.0]


def test_arrival_part_once(make_scenario, make_env, same_actions):
    env, _, _ = make_env(line(make_scenario), reward=RewardWeights(arrival=7.0))
    arrivals = []
    while env.agents:
        _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
        arrivals.append(parts_of(infos)["arrival"])
    assert arrivals == [0.0] * 9 + [7.0]


# ------------------------------------------------------------------ window


def test_window_part_by_hand(make_scenario, make_env, same_actions):
    # default: w 5, tau 10, g 0.99; the reachable arrivals [t + r / 3, t + r / 1] with
    # r = |g - p| - 2; window [5, 6], t_c 5.5. Reset: r 28, [9.33, 28], error 3.833
    env, _, _ = make_env(line(make_scenario, windows=[[5.0, 6.0]]))
    _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
    # t 1, r 25: [1 + 25/3, 26], the same error: only the discount is paid
    err0 = 28.0 / 3.0 - 5.5
    want = 5.0 * (err0 - 0.99 * err0) / 10.0
    assert parts_of(infos)["window"] == pytest.approx(want, abs=1e-12)
    # t 2, r 24: [10, 26], error 4.5 (the speed flown now plays no part)
    _, _, _, _, infos = env.step(same_actions(env.agents, SLOW))
    want = 5.0 * (err0 - 0.99 * 4.5) / 10.0
    assert parts_of(infos)["window"] == pytest.approx(want, abs=1e-12)


def test_window_part_reachable_late_side_by_hand(make_scenario, make_env, same_actions):
    # window [40, 41]: even at v_min the UAV arrives before 40.5 once t + r / 1 < 40.5
    env, _, _ = make_env(line(make_scenario, windows=[[40.0, 41.0]]),
                         reward=RewardWeights(shaping_gamma=1.0))
    _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
    # reset [9.33, 28] -> t 1, r 25: [9.33, 26]; error 40.5 - 28 = 12.5 -> 14.5
    assert parts_of(infos)["window"] == pytest.approx(5.0 * (12.5 - 14.5) / 10.0, abs=1e-12)
    # the arrival itself: error |t_arrival - 40.5| once the interval collapses
    while env.agents:
        _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
    t = infos["uav_0"]["arrival_time"]
    assert t == pytest.approx(28.0 / 3.0)
    before = 40.5 - (9.0 + (40.0 - 37.0 - 2.0) / 1.0)  # t 9 at x 37, r 1: late end 10
    assert parts_of(infos)["window"] == pytest.approx(5.0 * (before - (40.5 - t)) / 10.0)


def test_window_part_speed_estimate_by_hand(make_scenario, make_env, same_actions):
    # eta = t + (|g - p| - 2) / v; at reset v = 2: eta = 28 / 2 = 14; window [5, 6], t_c 5.5
    # w 5, tau 10, g 0.99, error |eta - t_c|
    env, _, _ = make_env(line(make_scenario, windows=[[5.0, 6.0]]),
                         reward=RewardWeights(**SPEED))
    _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
    eta1 = 1.0 + 25.0 / 3.0
    want = 5.0 * (abs(14.0 - 5.5) - 0.99 * abs(eta1 - 5.5)) / 10.0
    assert parts_of(infos)["window"] == pytest.approx(want, abs=1e-12)
    # constant speed on a straight line: eta stays 28/3, only the discount is paid
    _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
    want = 5.0 * (1.0 - 0.99) * abs(eta1 - 5.5) / 10.0
    assert parts_of(infos)["window"] == pytest.approx(want, abs=1e-12)


def test_window_part_edge_target_by_hand(make_scenario, make_env, same_actions):
    # window_target "window": the distance to [5, 6], 8 at reset; plain differences
    env, _, _ = make_env(line(make_scenario, windows=[[5.0, 6.0]]), reward=PLAIN)
    _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
    eta1 = 1.0 + 25.0 / 3.0
    assert parts_of(infos)["window"] == pytest.approx((8.0 - (eta1 - 6.0)) / 10.0, abs=1e-12)
    windows = []
    while env.agents:
        _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
        windows.append(parts_of(infos)["window"])
    # constant speed on a straight line: eta stays 28/3; arrival outside: no bonus
    assert windows == pytest.approx([0.0] * len(windows), abs=1e-12)
    assert status_name(infos["uav_0"]) == "arrived"


def test_window_centre_pulls_inside_the_window(make_scenario, make_env, same_actions):
    # inside the window the centre error still moves: flat for "window", not for "centre"
    s = line(make_scenario, windows=[[8.0, 10.0]])  # t_c = 9; eta 14 -> 28/3 = 9.33
    env, _, _ = make_env(s, reward=RewardWeights(shaping_gamma=1.0, **SPEED))
    _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
    assert parts_of(infos)["window"] == pytest.approx(5.0 * (5.0 - 1.0 / 3.0) / 10.0)
    _, _, _, _, infos = env.step(same_actions(env.agents, SLOW))  # eta 2 + 24 / 1 = 26
    assert parts_of(infos)["window"] == pytest.approx(5.0 * (1.0 / 3.0 - 17.0) / 10.0)


def test_window_bonus_on_arrival_inside(make_scenario, make_env, same_actions):
    w = RewardWeights(window=2.0, window_bonus=4.0, shaping_gamma=1.0, **SPEED)
    env, _, _ = make_env(line(make_scenario, windows=[[9.0, 10.0]]), reward=w)
    _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
    # eta 14 -> 28/3: distance to t_c = 9.5 goes 4.5 -> 1/6
    want = 2.0 * (4.5 - (9.5 - 28.0 / 3.0)) / 10.0
    assert parts_of(infos)["window"] == pytest.approx(want, abs=1e-12)
    while env.agents:
        _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
    assert infos["uav_0"]["arrival_time"] == pytest.approx(28.0 / 3.0)
    assert parts_of(infos)["window"] == pytest.approx(4.0, abs=1e-12)  # bonus only


def test_no_window_bonus_just_outside(make_scenario, make_env, same_actions):
    # arrival at 28/3 = 9.333, 0.01 after a window [9.0, 9.3233]
    w = RewardWeights(window=0.0, window_bonus=4.0)
    env, _, _ = make_env(line(make_scenario, windows=[[9.0, 28.0 / 3.0 - 0.01]]), reward=w)
    while env.agents:
        _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
    assert status_name(infos["uav_0"]) == "arrived"
    assert parts_of(infos)["window"] == 0.0


def test_window_part_uses_time_scale_and_dt(make_scenario, make_env, same_actions):
    s = line(make_scenario, windows=[[5.0, 6.0]], dt=0.5)
    env, _, _ = make_env(s, reward=RewardWeights(time_scale=4.0, shaping_gamma=1.0, **SPEED))
    _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
    eta1 = 0.5 + (30.0 - 1.5 - 2.0) / 3.0
    tau = 4.0 * 0.5
    want = 5.0 * (abs(14.0 - 5.5) - abs(eta1 - 5.5)) / tau
    assert parts_of(infos)["window"] == pytest.approx(want, abs=1e-12)


@pytest.mark.parametrize("estimate", ["reachable", "speed"])
@pytest.mark.parametrize("target", ["centre", "window"])
@pytest.mark.parametrize("seed", range(4))
def test_window_part_telescopes(seed, target, estimate, make_scenario, make_env):
    # discounted sum over the flight: w (e_0 - g^T e_T) / tau + g^(T-1) bonus; window
    # [15, 16] lies inside the reset's reachable [9.33, 28]: e_0 = 0 there
    rng = np.random.default_rng(seed)
    s = line(make_scenario, windows=[[15.0, 16.0]], max_steps=200)
    w = RewardWeights(window_target=target, window_estimate=estimate)
    env, _, _ = make_env(s, reward=w)
    total, steps = 0.0, 0
    eta0 = 28.0 / 2.0
    while env.agents:
        a = np.array([0.0, 0.0, rng.uniform(-1.0, 1.0)])
        _, _, _, _, infos = env.step({"uav_0": a})
        total += 0.99**steps * parts_of(infos)["window"]
        steps += 1
    t = infos["uav_0"]["arrival_time"]
    assert status_name(infos["uav_0"]) == "arrived"

    def err(x):
        if target == "centre":
            return abs(x - 15.5)
        return max(15.0 - x, 0.0) + max(x - 16.0, 0.0)

    bonus = 5.0 if 15.0 <= t <= 16.0 else 0.0
    e0 = err(eta0) if estimate == "speed" else 0.0
    want = 5.0 * (e0 - 0.99**steps * err(t)) / 10.0 + 0.99 ** (steps - 1) * bonus
    assert total == pytest.approx(want, abs=1e-9)


# ------------------------------------------------------------------ sync


def test_sync_part_two_uavs(make_scenario, make_env):
    s = make_scenario(
        [[10.0, 20.0, 20.0], [10.0, 80.0, 20.0]], [[40.0, 20.0, 20.0], [70.0, 80.0, 20.0]]
    )
    env, _, _ = make_env(s, reward=RewardWeights(sync=2.0, shaping_gamma=1.0))
    _, _, _, _, infos = env.step({"uav_0": np.array(SLOW), "uav_1": np.array(FULL)})
    before = abs(14.0 - 29.0)
    after = abs((1.0 + 27.0 / 1.0) - (1.0 + 55.0 / 3.0))
    want = 2.0 * (before - after) / 10.0
    assert parts_of(infos, "uav_0")["sync"] == pytest.approx(want, abs=1e-12)
    assert parts_of(infos, "uav_1")["sync"] == pytest.approx(want, abs=1e-12)
    assert parts_of(infos, "uav_0")["progress"] == pytest.approx(1.0 / 3.0, abs=1e-12)


def test_sync_part_mean_over_three_pairs(make_scenario, make_env):
    s = make_scenario(
        [[10.0, 20.0, 20.0], [10.0, 80.0, 20.0], [90.0, 50.0, 20.0]],
        [[40.0, 20.0, 20.0], [70.0, 80.0, 20.0], [60.0, 50.0, 20.0]],
    )
    env, _, _ = make_env(s, reward=PLAIN)
    _, _, _, _, infos = env.step(
        {"uav_0": np.array(SLOW), "uav_1": np.array(FULL), "uav_2": np.array(MID)}
    )
    e0 = [14.0, 29.0, 14.0]
    e1 = [1.0 + 27.0, 1.0 + 55.0 / 3.0, 1.0 + 26.0 / 2.0]

    def mean_pairs(e):
        return (abs(e[0] - e[1]) + abs(e[0] - e[2]) + abs(e[1] - e[2])) / 3.0

    want = (mean_pairs(e0) - mean_pairs(e1)) / 10.0
    for a in ("uav_0", "uav_1", "uav_2"):
        assert parts_of(infos, a)["sync"] == pytest.approx(want, abs=1e-12)


def test_sync_failed_uav_keeps_last_eta(make_scenario, make_env):
    # uav_1 flies out of the box in step 1; its eta (13) stays in that step's potential
    s = make_scenario(
        [[10.0, 20.0, 20.0], [98.0, 80.0, 20.0]], [[40.0, 20.0, 20.0], [70.0, 80.0, 20.0]],
        headings=[0.0, 0.0],
    )
    env, _, _ = make_env(s, reward=PLAIN)
    _, _, _terms, _, infos = env.step({"uav_0": np.array(SLOW), "uav_1": np.array(FULL)})
    assert status_name(infos["uav_1"]) == "out_of_bounds"
    want = (abs(14.0 - 13.0) - abs(28.0 - 13.0)) / 10.0
    assert parts_of(infos, "uav_0")["sync"] == pytest.approx(want, abs=1e-12)
    # the failing UAV itself is paid no timing part in the step it fails
    assert parts_of(infos, "uav_1")["sync"] == 0.0
    assert parts_of(infos, "uav_1")["window"] == 0.0
    # afterwards the failed UAV is no member: a single member has no sync term
    _, _, _, _, infos = env.step({"uav_0": np.array(SLOW)})
    assert parts_of(infos, "uav_0")["sync"] == 0.0


def test_sync_arrived_uav_keeps_pulling(make_scenario, make_env, same_actions):
    s = make_scenario(
        [[10.0, 20.0, 20.0], [10.0, 80.0, 20.0]], [[40.0, 20.0, 20.0], [90.0, 80.0, 20.0]]
    )
    env, _, _ = make_env(s, reward=PLAIN)
    for _ in range(10):
        _, _, _, _, infos = env.step(same_actions(env.agents, FULL))
    assert env.agents == ["uav_1"]
    t_arr = infos["uav_0"]["arrival_time"]
    assert t_arr == pytest.approx(28.0 / 3.0)
    _, _, _, _, infos = env.step({"uav_1": np.array(SLOW)})
    eta_prev = 10.0 + (80.0 - 30.0 - 2.0) / 3.0
    eta_new = 11.0 + (80.0 - 31.0 - 2.0) / 1.0
    want = (abs(eta_prev - t_arr) - abs(eta_new - t_arr)) / 10.0
    assert parts_of(infos, "uav_1")["sync"] == pytest.approx(want, abs=1e-9)


# ------------------------------------------------------------------ totals and weights


def test_parts_zero_for_uavs_that_did_not_fly(make_scenario):
    s = make_scenario(
        [[10.0, 20.0, 20.0], [10.0, 80.0, 20.0]], [[40.0, 20.0, 20.0], [90.0, 80.0, 20.0]]
    )
    env = U.BatchedEnv([s])
    a = np.tile(np.array(FULL), (1, 2, 1))
    for _ in range(10):
        out = env.step(a)
    assert out.events.arrived[0, 0]
    out = env.step(np.tile(np.array(SLOW), (1, 2, 1)))
    for name in U.REWARD_PARTS:
        assert out.parts[name][0, 0] == 0.0, name
    assert out.reward[0, 0] == 0.0
    assert out.reward[0, 1] != 0.0
    total = sum(out.parts[n][0, 1] for n in U.REWARD_PARTS)
    assert out.reward[0, 1] == pytest.approx(total, abs=1e-12)


def test_weights_scale_parts_linearly():
    rng = np.random.default_rng(3)
    base = RewardWeights()
    fixed = ("time_scale", "shaping_gamma", "window_target", "window_estimate")
    double = RewardWeights(**{k: (v if k in fixed else 2 * v) for k, v in asdict(base).items()})
    e1 = U.parallel_env(preset="paper", reward=base)
    e2 = U.parallel_env(preset="paper", reward=double)
    e1.reset(seed=5)
    e2.reset(seed=5)
    seen_nonzero = set()
    while e1.agents:
        acts = {a: rng.uniform(-1, 1, 3) for a in e1.agents}
        _, r1, _, _, i1 = e1.step(acts)
        _, r2, _, _, i2 = e2.step(acts)
        for a in r1:
            assert r2[a] == pytest.approx(2 * r1[a], rel=1e-12, abs=1e-12)
            for n in U.REWARD_PARTS:
                p1, p2 = reward_parts(i1[a])[n], reward_parts(i2[a])[n]
                assert p2 == pytest.approx(2 * p1, rel=1e-12, abs=1e-12)
                if p1 != 0.0:
                    seen_nonzero.add(n)
    assert {"progress", "step_cost", "window", "sync"} <= seen_nonzero


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"progress": -1.0}, "reward weight progress must be finite and >= 0"),
        ({"crash": math.inf}, "reward weight crash"),
        ({"time_scale": 0.0}, "time_scale must be > 0"),
        ({"shaping_gamma": 0.0}, r"shaping_gamma must be in \(0, 1\], got 0.0"),
        ({"shaping_gamma": 1.5}, "shaping_gamma must be in"),
        ({"shaping_gamma": math.nan}, "shaping_gamma must be"),
        ({"window_target": "edge"}, "window_target must be one of"),
        ({"window_estimate": "eta"}, "window_estimate must be one of"),
    ],
)
def test_reward_weights_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RewardWeights(**kwargs)


def test_sync_part_with_staggered_windows_by_hand(make_scenario, make_env):
    # offsets from each UAV's own window centre: uav_1's window is 15 s later, so eta 14
    # and 29 are perfectly in step (offsets 14 - 10 = 4 and 29 - 25 = 4): Psi = 0
    s = make_scenario(
        [[10.0, 20.0, 20.0], [10.0, 80.0, 20.0]], [[40.0, 20.0, 20.0], [70.0, 80.0, 20.0]],
        windows=[[9.0, 11.0], [24.0, 26.0]],
    )
    env, _, _ = make_env(s, reward=RewardWeights(shaping_gamma=1.0))
    _, _, _, _, infos = env.step({"uav_0": np.array(SLOW), "uav_1": np.array(FULL)})
    before = abs((14.0 - 10.0) - (29.0 - 25.0))
    after = abs((1.0 + 27.0 / 1.0 - 10.0) - (1.0 + 55.0 / 3.0 - 25.0))
    want = (before - after) / 10.0
    assert before == 0.0
    assert parts_of(infos, "uav_0")["sync"] == pytest.approx(want, abs=1e-12)
    assert parts_of(infos, "uav_1")["sync"] == pytest.approx(want, abs=1e-12)
