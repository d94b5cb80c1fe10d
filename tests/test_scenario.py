"""Scenario recipes: presets, goal slots, windows, graphs, validation of the built world."""

from __future__ import annotations

import math
import pickle
from dataclasses import replace

import numpy as np
import pytest

import uav_timewindow_env as U
from uav_timewindow_env import Scenario, ScenarioConfig, UAVLimits, make_config
from uav_timewindow_env.graph import make_adjacency, neighbour_table

PAPER_STARTS = [(10.0, 10.0, 10.0), (10.0, 90.0, 10.0), (90.0, 10.0, 10.0), (90.0, 90.0, 10.0)]


def paper_scenario(seed: int = 0) -> Scenario:
    return make_config("paper").sample(np.random.default_rng(seed))


def test_paper_preset_starts_goal_and_slots_by_hand():
    s = paper_scenario(0)
    assert s.n_uavs == 4
    assert np.array_equal(s.starts, np.array(PAPER_STARTS))
    assert np.array_equal(s.common_goal, np.array([50.0, 50.0, 50.0]))
    r = 5.0 / math.sqrt(2.0)
    # each slot lies on the radius-5 circle in the direction of its own start
    want = np.array(
        [
            [50.0 - r, 50.0 - r, 50.0],
            [50.0 - r, 50.0 + r, 50.0],
            [50.0 + r, 50.0 - r, 50.0],
            [50.0 + r, 50.0 + r, 50.0],
        ]
    )
    np.testing.assert_allclose(s.goals, want, atol=1e-9)
    # headings from each start toward its slot: 45, -45, 135, -135 degrees
    np.testing.assert_allclose(
        s.start_headings, np.radians([45.0, -45.0, 135.0, -135.0]), atol=1e-9
    )
    assert np.array_equal(s.start_speeds, np.full(4, 2.0))  # (v_min + v_max) / 2
    assert s.separation_waiver_radius == 0.0
    assert s.dt == 1.0
    assert s.limits == UAVLimits()


def test_paper_windows_and_max_steps_by_hand():
    s = paper_scenario(3)
    horiz = 40.0 * math.sqrt(2.0) - 5.0
    longest = math.sqrt(horiz**2 + 40.0**2) - 2.0  # to the arrival sphere (radius 2)
    t_star = 1.25 * longest / 2.0  # window_margin * longest / v_mid
    assert longest / 3.0 <= t_star <= longest / 1.0  # inside the straight-line times
    np.testing.assert_allclose(s.windows, np.tile([t_star - 1.0, t_star + 1.0], (4, 1)), atol=1e-9)
    assert s.max_steps == math.ceil(2.0 * (t_star + 1.0) / 1.0)
    assert s.horizon == s.max_steps * s.dt
    assert np.array_equal(s.extent, np.full(3, 100.0))


def test_paper_goal_slots_evenly_spaced_and_safe():
    s = paper_scenario(1)
    rel = s.goals - s.common_goal
    assert np.allclose(rel[:, 2], 0.0)
    np.testing.assert_allclose(np.hypot(rel[:, 0], rel[:, 1]), 5.0, atol=1e-9)
    angles = np.sort(np.arctan2(rel[:, 1], rel[:, 0]))
    gaps = np.diff(np.concatenate([angles, [angles[0] + 2 * np.pi]]))
    np.testing.assert_allclose(gaps, 2 * np.pi / 4, atol=1e-9)
    d = np.linalg.norm(s.goals[:, None] - s.goals[None], axis=-1)
    d[np.diag_indices(4)] = np.inf
    assert d.min() >= s.limits.safe_distance
    assert d.min() == pytest.approx(5.0 * math.sqrt(2.0), abs=1e-9)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("n_uavs", [3, 4, 6])
def test_random_preset_draws_within_the_recipe(seed, n_uavs):
    cfg = make_config("random", n_uavs=n_uavs)
    s = cfg.sample(np.random.default_rng(seed))
    assert s.n_uavs == n_uavs
    g = s.common_goal
    assert np.all(g >= 25.0) and np.all(g <= 75.0)  # central half of the box
    lo, hi = 0.5 * cfg.terrain.margin, 100.0 - 0.5 * cfg.terrain.margin
    assert np.all(s.starts[:, :2] >= lo) and np.all(s.starts[:, :2] <= hi)
    assert np.all(s.starts[:, 2] >= 10.0) and np.all(s.starts[:, 2] <= 30.0)
    horiz = np.hypot(s.starts[:, 0] - g[0], s.starts[:, 1] - g[1])
    assert np.all(horiz >= cfg.min_start_goal_distance)
    d = np.linalg.norm(s.starts[:, None] - s.starts[None], axis=-1)
    d[np.diag_indices(n_uavs)] = np.inf
    assert d.min() >= 2.0 * cfg.limits.safe_distance
    # slots: evenly spaced on the circle around the goal, in the starts' angular order
    rel = s.goals - g
    np.testing.assert_allclose(np.hypot(rel[:, 0], rel[:, 1]), 5.0, atol=1e-9)
    assert np.allclose(rel[:, 2], 0.0)
    slot_ang = np.arctan2(rel[:, 1], rel[:, 0])
    start_ang = np.arctan2(s.starts[:, 1] - g[1], s.starts[:, 0] - g[0])
    order = np.argsort(start_ang)
    seq = np.unwrap(slot_ang[order])
    np.testing.assert_allclose(np.diff(seq), 2 * np.pi / n_uavs, atol=1e-9)
    # headings point at the slots, speeds v_mid
    to_slot = s.goals - s.starts
    np.testing.assert_allclose(
        s.start_headings, np.arctan2(to_slot[:, 1], to_slot[:, 0]), atol=1e-12
    )
    assert np.all(s.start_speeds == 2.0)


def test_zero_slot_radius_puts_all_on_goal_and_waives_separation():
    s = make_config("paper", goal_slot_radius=0.0).sample(np.random.default_rng(0))
    assert np.array_equal(s.goals, np.tile([50.0, 50.0, 50.0], (4, 1)))
    assert s.separation_waiver_radius == s.limits.safe_distance


def test_window_center_tolerance_dt_and_max_steps_overrides():
    cfg = make_config("paper", window_center=30.0, window_tolerance=2.0, dt=0.5)
    s = cfg.sample(np.random.default_rng(0))
    assert np.array_equal(s.windows, np.tile([28.0, 32.0], (4, 1)))
    assert s.dt == 0.5
    assert s.max_steps == math.ceil(2.0 * 32.0 / 0.5)
    s2 = make_config("paper", max_steps=17).sample(np.random.default_rng(0))
    assert s2.max_steps == 17
    s3 = make_config("paper", window_center=0.5, window_tolerance=3.0).sample(
        np.random.default_rng(0)
    )
    assert np.array_equal(s3.windows, np.tile([0.0, 3.5], (4, 1)))  # lo clipped at 0


def test_per_uav_windows_override():
    w = ((10.0, 12.0), (20.0, 25.0), (30.0, 31.0), (5.0, 50.0))
    s = make_config("paper", windows=w).sample(np.random.default_rng(0))
    assert np.array_equal(s.windows, np.array(w))
    assert s.max_steps == 100


def test_fitness_weights_pass_through():
    s = make_config("paper", mile_weight=0.25, oil_per_mile=3.0).sample(np.random.default_rng(0))
    assert s.mile_weight == 0.25
    assert s.oil_per_mile == 3.0


def test_sampling_is_deterministic_per_seed():
    for preset in ("paper", "random"):
        cfg = make_config(preset)
        a = cfg.sample(np.random.default_rng(7))
        b = cfg.sample(np.random.default_rng(7))
        c = cfg.sample(np.random.default_rng(8))
        assert a == b
        assert a != c
        assert a.terrain != c.terrain


def test_graphs_and_observation_sizes():
    ring = make_adjacency("ring", 4)
    assert np.array_equal(ring, np.roll(np.eye(4), 1, axis=1))
    comp = make_adjacency("complete", 4)
    assert np.array_equal(comp, np.ones((4, 4)) - np.eye(4))
    idx, valid = neighbour_table(ring)
    assert idx.tolist() == [[1], [2], [3], [0]] and valid.all()
    s = make_config("paper", graph="complete").sample(np.random.default_rng(0))
    assert np.array_equal(s.adjacency, comp)
    env = U.parallel_env(preset="paper")
    assert env.observation_space("uav_0").shape == (30,)
    env_c = U.parallel_env(preset="paper", graph="complete")
    assert env_c.observation_space("uav_0").shape == (22 + 8 * 3,)
    obs, _ = env_c.reset(seed=0)
    assert obs["uav_0"].shape == (46,)
    env_r = U.parallel_env(preset="random", n_uavs=6)
    assert env_r.possible_agents == [f"uav_{i}" for i in range(6)]
    obs, _ = env_r.reset(seed=0)
    assert len(obs) == 6


def test_custom_balanced_graph_accepted():
    g = ((0, 1, 0, 1), (1, 0, 1, 0), (0, 1, 0, 1), (1, 0, 1, 0))
    cfg = make_config("paper", graph=g)
    s = cfg.sample(np.random.default_rng(0))
    assert np.array_equal(s.adjacency, np.array(g, dtype=float))
    env = U.parallel_env(preset=cfg)
    obs, _ = env.reset(seed=0)
    assert obs["uav_0"].shape == (22 + 8 * 2,)


def test_scenario_is_frozen_read_only_and_pickles():
    s = paper_scenario(2)
    with pytest.raises(ValueError):
        s.starts[0, 0] = 1.0
    with pytest.raises(ValueError):
        s.adjacency[0, 1] = 0.0
    with pytest.raises(AttributeError):
        s.dt = 2.0  # type: ignore[misc]
    back = pickle.loads(pickle.dumps(s))
    assert back == s
    assert back != paper_scenario(3)
    assert back != replace(s, dt=0.5)


def test_make_config_from_config_and_n_peaks():
    base = make_config("random", n_uavs=5)
    cfg = make_config(base, n_peaks=3, dt=2.0)
    assert isinstance(cfg, ScenarioConfig)
    assert cfg.n_uavs == 5 and cfg.terrain.n_peaks == 3 and cfg.dt == 2.0
    assert make_config("paper").name == "paper"
    assert make_config("random").name == "random"
    assert make_config("paper") == make_config("paper")


def test_derived_window_is_reachable_by_every_uav_flying_straight():
    # random starts at different distances: T* is clipped into [d_max/v_max, d_min/v_min]
    cfg = U.make_config("random", n_uavs=5)
    for seed in range(10):
        s = cfg.sample(np.random.default_rng(seed))
        d = np.linalg.norm(s.goals - s.starts, axis=1) - s.arrival_radius
        t_star = s.windows[0].mean()
        lim = s.limits
        if d.max() / lim.v_max <= d.min() / lim.v_min:
            assert d.max() / lim.v_max - 1e-9 <= t_star <= d.min() / lim.v_min + 1e-9


def test_shared_neighbour_table_is_the_table_read_only_and_computed_once():
    from uav_timewindow_env.graph import shared_neighbour_table

    ring = make_adjacency("ring", 5)
    idx, valid = shared_neighbour_table(ring)
    assert idx.tolist() == [[1], [2], [3], [4], [0]] and valid.all()
    want_idx, want_valid = neighbour_table(ring)
    assert np.array_equal(idx, want_idx) and np.array_equal(valid, want_valid)
    assert not idx.flags.writeable and not valid.flags.writeable
    again = shared_neighbour_table(make_adjacency("ring", 5))  # another array, same value
    assert again[0] is idx and again[1] is valid
    # a matrix of another value has its own table: node 0 hears 1 and 2, nodes 1 and 2
    # hear 0 only (their second column is padding: the UAV itself, marked invalid)
    other = np.array([[0, 1, 1], [1, 0, 0], [1, 0, 0]], dtype=np.float64)
    o_idx, o_valid = shared_neighbour_table(other)
    assert o_idx.tolist() == [[1, 2], [0, 1], [0, 2]]
    assert o_valid.tolist() == [[True, True], [True, False], [True, False]]


def test_validate_adjacency_remembers_only_valid_matrices():
    from uav_timewindow_env.graph import validate_adjacency

    good = np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0]], dtype=np.float64)
    validate_adjacency(good, 3)
    validate_adjacency(good.copy(), 3)  # known by value: accepted again
    with pytest.raises(ValueError, match=r"graph must be 4x4 for n_uavs=4, got shape \(3, 3\)"):
        validate_adjacency(good, 4)  # the count is part of what was checked
    bad = good.copy()
    bad[0, 2] = 1.0  # out-degree 2 for node 0, in-degree 1
    for _ in range(2):  # an invalid matrix is refused every time
        with pytest.raises(ValueError, match="graph must be balanced"):
            validate_adjacency(bad, 3)


def test_sampled_slots_are_goal_slots_and_scenarios_own_their_arrays():
    from uav_timewindow_env.scenario import _shared_goal_slots, goal_slots

    cfg = make_config("paper")
    goal, starts = np.array(cfg.goal), np.array(cfg.starts)
    shared = _shared_goal_slots(goal, starts, cfg.slot_radius)
    assert np.array_equal(shared, goal_slots(goal, starts, cfg.slot_radius))
    assert not shared.flags.writeable
    assert _shared_goal_slots(goal.copy(), starts.copy(), cfg.slot_radius) is shared
    assert goal_slots(goal, starts, cfg.slot_radius).flags.writeable  # the public one: a copy
    a, b = (cfg.sample(np.random.default_rng(s)) for s in (0, 1))
    assert np.array_equal(a.goals, shared) and np.array_equal(b.goals, shared)
    assert not np.shares_memory(a.goals, shared) and not np.shares_memory(a.goals, b.goals)
    # another goal, other slots (radius 5 around (40, 50, 50), aligned with the starts)
    moved = _shared_goal_slots(np.array([40.0, 50.0, 50.0]), starts, 5.0)
    assert np.allclose(moved, goal_slots(np.array([40.0, 50.0, 50.0]), starts, 5.0))
    assert np.allclose(np.linalg.norm(moved[:, :2] - [40.0, 50.0], axis=1), 5.0)


def test_start_exactly_min_height_above_the_terrain_is_accepted(make_scenario):
    # flat ground at 0, min_height 5: z = 5 is allowed (>=), z = 4.999 is not
    build_scenario = make_scenario
    goals = [[80.0, 80.0, 30.0], [80.0, 20.0, 30.0]]
    s = build_scenario([[10.0, 10.0, 5.0], [10.0, 90.0, 20.0]], goals)
    assert s.starts[0, 2] == 5.0
    with pytest.raises(ValueError, match=r"starts\[0\].*is 4\.999 above the terrain, below"):
        build_scenario([[10.0, 10.0, 4.999], [10.0, 90.0, 20.0]], goals)
    with pytest.raises(ValueError, match=r"goals\[1\]=\[80\.0, 20\.0, -1\.0\] lies outside"):
        build_scenario([[10.0, 10.0, 5.0], [10.0, 90.0, 20.0]],
                       [[80.0, 80.0, 30.0], [80.0, 20.0, -1.0]])


def test_configs_with_list_or_array_fields_draw_as_their_tuple_twins():
    """The draw keeps what a fixed goal and fixed starts derive, and the terrain's probe
    inputs, on the config itself: never by hashing it, whose fields may be lists or
    arrays (a hash of such a config raised TypeError at the first reset)."""
    from uav_timewindow_env import TerrainConfig

    starts = [[10, 10, 10], [10, 90, 10], [90, 10, 10], [90, 90, 10]]
    twins = [
        ({"starts": starts}, {"starts": tuple(map(tuple, starts))}),
        ({"starts": np.array(starts, dtype=float)}, {"starts": tuple(map(tuple, starts))}),
        ({"terrain": TerrainConfig(height_range=[20, 60])}, {}),
        ({"graph": np.ones((4, 4)) - np.eye(4)}, {"graph": "complete"}),
        ({"windows": [[1, 50]] * 4}, {"windows": ((1, 50),) * 4}),
    ]
    for loose, strict in twins:
        a, b = make_config("paper", **loose), make_config("paper", **strict)
        ra, rb = np.random.default_rng(3), np.random.default_rng(3)
        for _ in range(3):  # the kept values serve the later draws
            assert a.sample(ra) == b.sample(rb)
    cfg = make_config("paper")
    first = cfg.sample(np.random.default_rng(0))
    assert cfg == make_config("paper") and "_kept_parts" not in repr(cfg)
    assert first == make_config("paper").sample(np.random.default_rng(0))
