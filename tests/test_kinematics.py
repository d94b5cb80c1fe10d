"""Kinematic limits (Eqs 2-5): exact hand checks and hypothesis properties over episodes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import uav_timewindow_env as U
from uav_timewindow_env.core import ARRIVED, FLYING

EPS = 1e-9
ANGLE_EPS = 1e-6

# ------------------------------------------------------------------ exact hand checks


def one_uav_env(make_scenario, limits=None, dt=1.0, start=(50.0, 50.0, 50.0), heading=0.0,
                speed=None):
    limits = U.UAVLimits() if limits is None else limits
    s = make_scenario(
        [start],
        [[5.0, 95.0, 50.0]],  # far away, never reached in these tests
        headings=[heading],
        speeds=None if speed is None else [speed],
        limits=limits,
        dt=dt,
    )
    env = U.parallel_env(preset="random", n_uavs=1)
    env.reset(options={"scenario": s})
    return env


def test_full_turn_at_vmax_is_radius_limited(make_scenario):
    # v_max = 3, dt = 1, r_min = 3: the radius allows 3 / 3 = 1 rad < 60 deg
    env = one_uav_env(make_scenario)
    env.step({"uav_0": np.array([1.0, 0.0, 1.0], dtype=np.float32)})
    core = env.core
    assert core.psi[0, 0] == pytest.approx(1.0, abs=1e-12)
    assert core.speed[0, 0] == pytest.approx(3.0, abs=1e-12)
    np.testing.assert_allclose(
        core.pos[0, 0], [50.0 + 3.0 * math.cos(1.0), 50.0 + 3.0 * math.sin(1.0), 50.0],
        atol=1e-12,
    )
    env.step({"uav_0": np.array([-1.0, 0.0, -1.0], dtype=np.float32)})
    # at v_min = 1 the radius allows 1 / 3 rad
    assert core.psi[0, 0] == pytest.approx(1.0 - 1.0 / 3.0, abs=1e-12)
    assert core.speed[0, 0] == pytest.approx(1.0, abs=1e-12)


def test_turn_while_climbing_uses_horizontal_arc(make_scenario):
    env = one_uav_env(make_scenario)
    env.step({"uav_0": np.array([-1.0, 1.0, 1.0], dtype=np.float32)})
    c = math.cos(math.radians(45.0))
    dpsi = 3.0 * c * 1.0 / 3.0
    core = env.core
    assert core.psi[0, 0] == pytest.approx(-dpsi, abs=1e-12)
    assert core.gamma[0, 0] == pytest.approx(math.radians(45.0), abs=1e-12)
    want = [50.0 + 3.0 * c * math.cos(-dpsi), 50.0 + 3.0 * c * math.sin(-dpsi),
            50.0 + 3.0 * math.sin(math.radians(45.0))]
    np.testing.assert_allclose(core.pos[0, 0], want, atol=1e-12)


def test_turn_limited_by_max_turn_angle(make_scenario):
    lim = U.UAVLimits(min_turn_radius=0.5, max_turn_deg=60.0)
    env = one_uav_env(make_scenario, limits=lim)
    env.step({"uav_0": np.array([1.0, 0.0, 1.0], dtype=np.float32)})
    assert env.core.psi[0, 0] == pytest.approx(math.radians(60.0), abs=1e-12)
    lim0 = U.UAVLimits(min_turn_radius=0.0, max_turn_deg=30.0)
    env0 = one_uav_env(make_scenario, limits=lim0)
    env0.step({"uav_0": np.array([-1.0, 0.0, -1.0], dtype=np.float32)})
    assert env0.core.psi[0, 0] == pytest.approx(-math.radians(30.0), abs=1e-12)


def test_speed_and_climb_maps_and_dt(make_scenario):
    lim = U.UAVLimits(v_min=1.5, v_max=4.5, max_climb_deg=30.0, min_turn_radius=1.0)
    env = one_uav_env(make_scenario, limits=lim, dt=0.5)
    env.step({"uav_0": np.array([0.0, -0.5, 0.5], dtype=np.float32)})
    v = 1.5 + 0.75 * 3.0
    g = -0.5 * math.radians(30.0)
    core = env.core
    assert core.speed[0, 0] == pytest.approx(v, abs=1e-12)
    assert core.gamma[0, 0] == pytest.approx(g, abs=1e-12)
    step = v * 0.5
    np.testing.assert_allclose(
        core.pos[0, 0], [50.0 + step * math.cos(g), 50.0, 50.0 + step * math.sin(g)], atol=1e-12
    )


def test_out_of_box_actions_are_clipped(make_scenario):
    a = one_uav_env(make_scenario)
    b = one_uav_env(make_scenario)
    for big, unit in [((5.0, 7.0, 9.0), (1.0, 1.0, 1.0)), ((-4.0, -2.0, -8.0), (-1, -1, -1))]:
        a.step({"uav_0": np.array(big, dtype=np.float32)})
        b.step({"uav_0": np.array(unit, dtype=np.float32)})
        assert np.array_equal(a.core.pos, b.core.pos)
        assert np.array_equal(a.core.psi, b.core.psi)


# ------------------------------------------------------------------ properties

ACTION_VALUE = st.one_of(
    st.sampled_from([-1.0, 1.0, 0.0, -2.5, 2.5]),
    st.floats(-1.0, 1.0, allow_nan=False, width=32),
)


@st.composite
def limits_and_dt(draw):
    v_min = draw(st.floats(0.5, 3.0))
    v_max = v_min + draw(st.floats(0.0, 3.0))
    lim = U.UAVLimits(
        v_min=v_min,
        v_max=v_max,
        max_turn_deg=draw(st.floats(5.0, 180.0)),
        max_climb_deg=draw(st.floats(5.0, 80.0)),
        min_turn_radius=draw(st.floats(0.0, 10.0)),
    )
    return lim, draw(st.floats(0.25, 2.0))


def check_episode(env, actions: np.ndarray, max_steps: int = 150) -> int:
    """Fly ``actions`` (cycled) and check every kinematic limit on every full step.

    Returns how many full steps were checked.
    """
    core = env.core
    lim = env.scenario.limits
    dt = env.scenario.dt
    tan_c = math.tan(lim.max_climb)
    n = core.n_uavs
    prev_dir = np.stack([np.cos(core.psi[0]), np.sin(core.psi[0])], axis=-1)  # start heading
    checked = 0
    k = 0
    while env.agents and k < max_steps:
        live = list(env.agents)
        acts = {a: actions[k % len(actions), int(a.split("_")[1])] for a in live}
        before = core.pos[0].copy()
        was_flying = core.status[0] == FLYING
        env.step(acts)
        k += 1
        after = core.pos[0]
        status = core.status[0]
        for i in range(n):
            if not was_flying[i]:
                assert np.array_equal(after[i], before[i])  # frozen after its flight ended
                continue
            v = core.speed[0, i]
            assert lim.v_min - EPS <= v <= lim.v_max + EPS
            assert abs(core.gamma[0, i]) <= lim.max_climb + EPS
            d = after[i] - before[i]
            length = float(np.linalg.norm(d))
            horiz = math.hypot(d[0], d[1])
            if status[i] == ARRIVED:  # the segment is cut at the arrival sphere
                assert length <= v * dt * (1 + 1e-12) + EPS
                continue
            checked += 1
            assert length == pytest.approx(v * dt, rel=1e-9)
            # Eq 3: climb angle from consecutive positions
            assert abs(d[2]) <= tan_c * horiz + EPS
            # Eq 2: heading change between consecutive horizontal displacements
            cur_dir = d[:2] / horiz
            cosang = float(np.clip(np.dot(prev_dir[i], cur_dir), -1.0, 1.0))
            dpsi = math.acos(cosang)
            assert dpsi <= lim.max_turn + ANGLE_EPS
            # Eq 4 (arc-length reading): |dpsi| * r_min <= horizontal step length
            assert dpsi * lim.min_turn_radius <= horiz + 1e-5
            # the reported heading and climb angle match the flown segment
            assert math.cos(core.psi[0, i]) == pytest.approx(cur_dir[0], abs=1e-9)
            assert math.sin(core.psi[0, i]) == pytest.approx(cur_dir[1], abs=1e-9)
            assert math.atan2(d[2], horiz) == pytest.approx(core.gamma[0, i], abs=1e-9)
            prev_dir[i] = cur_dir
    return checked


@given(
    seed=st.integers(0, 2**31 - 1),
    preset=st.sampled_from(["paper", "random"]),
    actions=arrays(np.float32, st.tuples(st.integers(1, 40), st.just(4), st.just(3)),
                   elements=ACTION_VALUE),
)
def test_limits_hold_default_limits(seed, preset, actions):
    env = U.parallel_env(preset=preset)
    env.reset(seed=seed)
    assert check_episode(env, actions) >= 1


@given(
    seed=st.integers(0, 2**31 - 1),
    preset=st.sampled_from(["paper", "random"]),
    ld=limits_and_dt(),
    actions=arrays(np.float32, st.tuples(st.integers(1, 30), st.just(4), st.just(3)),
                   elements=ACTION_VALUE),
)
def test_limits_hold_random_limits(seed, preset, ld, actions):
    lim, dt = ld
    env = U.parallel_env(preset=preset, limits=lim, dt=dt, n_peaks=3)
    env.reset(seed=seed)
    assert check_episode(env, actions) >= 1


@given(
    seed=st.integers(0, 2**31 - 1),
    turn=st.sampled_from([-1.0, 1.0]),
    climb=st.sampled_from([-1.0, 0.0, 1.0]),
    speed=st.sampled_from([-1.0, 1.0]),
)
def test_limits_hold_constant_extreme_actions(seed, turn, climb, speed):
    env = U.parallel_env(preset="paper")
    env.reset(seed=seed)
    actions = np.array([[[turn, climb, speed]] * 4], dtype=np.float32)
    assert check_episode(env, actions) >= 1


@given(
    seed=st.integers(0, 2**31 - 1),
    task=st.sampled_from(U.PRESETS),
    actions=arrays(np.float32, st.tuples(st.integers(1, 20), st.just(32), st.just(3)),
                   elements=ACTION_VALUE),
)
def test_limits_hold_on_every_task(seed, task, actions):
    # the task suite's recipes (edge starts, staggered windows, nearest-neighbour
    # sensing, dense peaks, the DEM's bilinear terrain) leave the kinematics as they were
    env = U.parallel_env(task=task)
    env.reset(seed=seed)
    assert check_episode(env, actions, max_steps=60) >= 1
