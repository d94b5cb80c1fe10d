"""The path-planning cost (Eqs 2-3, 4 fillet, 6, 7-9, 10-12, window) against hand values."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from baselines.planning.problem import PathProblem, PenaltyWeights, path_positions
from uav_timewindow_env import Scenario, Terrain, UAVLimits, make_config

FLAT = Terrain(base_height=0.0, peaks=np.zeros((0, 5)))


def scenario(starts, goals, *, terrain=FLAT, limits=None, windows=None, **kw) -> Scenario:
    starts = np.asarray(starts, dtype=float)
    goals = np.asarray(goals, dtype=float)
    n = len(starts)
    return Scenario(
        lower=np.zeros(3), upper=np.full(3, 100.0), terrain=terrain, starts=starts,
        goals=goals,
        windows=np.tile([0.0, 1000.0], (n, 1)) if windows is None else np.asarray(windows),
        start_headings=np.zeros(n), start_speeds=np.full(n, 2.0),
        limits=UAVLimits() if limits is None else limits, **kw,
    )


def one_waypoint(s: Scenario, waypoint, **kw):
    p = PathProblem(s, n_waypoints=1, **kw)
    return p, p.evaluate(0, np.array([waypoint], dtype=float))


def test_mile_and_fitness_eqs_10_to_12():
    s = scenario([[10, 10, 10]], [[50, 10, 10]], mile_weight=0.25, oil_per_mile=2.0)
    _, c = one_waypoint(s, [30, 10, 10])
    assert c.mile[0] == pytest.approx(40.0)
    # fitness = k mile + (1 - k) K mile = 0.25*40 + 0.75*2*40
    assert c.fitness[0] == pytest.approx(10.0 + 60.0)
    assert c.total[0] == pytest.approx(70.0)  # feasible: cost is the fitness
    assert bool(c.feasible[0])


def test_turn_angle_eq_2():
    s = scenario([[10, 10, 10]], [[50, 10, 10]])
    _, c = one_waypoint(s, [30, 30, 10])  # +45 deg then -45 deg: a 90 deg turn
    assert c.turn[0] == pytest.approx(math.radians(90 - 60))
    assert c.radius[0] == 0.0  # 3 tan(45 deg) = 3 < half of 28.3
    w = PenaltyWeights().turn
    assert c.total[0] == pytest.approx(2 * math.hypot(20, 20) + w * math.radians(30))


def test_climb_angle_eq_3():
    s = scenario([[10, 10, 10]], [[50, 10, 10]])
    _, c = one_waypoint(s, [30, 10, 40])  # up 30 and down 30 over 20 horizontally
    # tan(45 deg) * 20 = 20 allowed per segment -> 10 too much on each
    assert c.climb[0] == pytest.approx(20.0)
    assert c.turn[0] == 0.0


def test_turn_radius_fillet_eq_4():
    lim = UAVLimits(max_turn_deg=180.0)
    s = scenario([[10, 10, 10]], [[12, 12, 10]], limits=lim)
    _, c = one_waypoint(s, [12, 10, 10])  # two 2-long legs with a 90 deg turn
    # needs 3 * tan(45 deg) = 3 of each leg, has 2 / 2 = 1
    assert c.radius[0] == pytest.approx(2.0)
    assert c.turn[0] == 0.0


def _plain_turn_and_fillet(p: PathProblem, x):
    """Eqs 2 and 4 (fillet) per candidate, plainly: acos and tan at every waypoint."""
    pts = p.decode(0, x)
    seg = np.diff(pts, axis=1)
    horiz = np.sqrt(seg[..., 0] ** 2 + seg[..., 1] ** 2)
    la, lb = horiz[:, :-1], horiz[:, 1:]
    cos_phi = (seg[:, :-1, 0] * seg[:, 1:, 0] + seg[:, :-1, 1] * seg[:, 1:, 1]) / np.maximum(
        la * lb, 1e-12)
    phi = np.where((la > 1e-12) & (lb > 1e-12), np.arccos(np.clip(cos_phi, -1.0, 1.0)), 0.0)
    lim = p.scenario.limits
    turn = np.maximum(phi - lim.max_turn, 0.0).sum(-1)
    need = lim.min_turn_radius * np.tan(np.minimum(phi, np.pi - 1e-6) / 2.0)
    fillet = np.maximum(need - 0.5 * np.minimum(la, lb), 0.0).sum(-1)
    return phi, turn, fillet


@pytest.mark.parametrize("max_turn_deg", [60.0, 20.0, 120.0])
def test_turn_and_fillet_match_the_plain_computation_at_every_angle(max_turn_deg):
    """The kernel skips acos and tan where a bound shows both terms are 0; the terms
    still equal the plain computation, on waypoints placed at turns just below, at and
    just above ``max_turn`` and at fillets just inside and outside their legs, and on
    random ones."""
    lim = UAVLimits(max_turn_deg=max_turn_deg)
    p = PathProblem(scenario([[10, 50, 20]], [[90, 50, 20]], limits=lim), n_waypoints=2)
    rng = np.random.default_rng(5)
    rows = [rng.uniform(0.0, 100.0, (4000, 6))]
    # first waypoint on the line, the second turning by phi after a leg of length L
    edge = lim.max_turn
    for phi in [*np.linspace(0.0, np.pi, 181), *(edge + d for d in (-1e-9, 0.0, 1e-9,
                                                                     -1e-6, 1e-6))]:
        legs = 2.0 * lim.min_turn_radius * np.tan(min(phi, np.pi - 1e-6) / 2.0)
        for L in (0.5, 2.0, 10.0, *(legs * f for f in (1 - 1e-9, 1 + 1e-9, 0.9, 1.3))):
            w1 = np.array([50.0, 50.0, 20.0])
            w2 = w1 + L * np.array([np.cos(phi), np.sin(phi), 0.0])
            rows.append(np.concatenate([w1, w2])[None])
    x = np.clip(np.concatenate(rows), p.lower, p.upper)
    c = p.evaluate(0, x)
    phi, turn, fillet = _plain_turn_and_fillet(p, x)
    np.testing.assert_allclose(c.turn, turn, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(c.radius, fillet, rtol=1e-12, atol=1e-12)
    # the draws reach both sides of both edges
    assert (turn > 0).sum() > 100 and ((turn == 0) & (phi.max(-1) > 0.9 * edge)).sum() > 10
    assert (fillet > 0).sum() > 100 and (fillet == 0).sum() > 100


def test_terrain_clearance_eq_6_sampled_along_segments():
    peak = Terrain(base_height=0.0, peaks=np.array([[30.0, 10.0, 20.0, 5.0, 5.0]]))
    s = scenario([[10, 10, 10]], [[50, 10, 10]], terrain=peak)
    _, c = one_waypoint(s, [30, 10, 10], samples_per_segment=4)
    expected = 0.0
    for x0, x1 in ((10.0, 30.0), (30.0, 50.0)):
        for f in (0.25, 0.5, 0.75, 1.0):
            x = x0 + f * (x1 - x0)
            clearance = 10.0 - 20.0 * math.exp(-(((x - 30.0) / 5.0) ** 2))
            expected += max(0.0, 5.0 - clearance)
    assert c.terrain[0] == pytest.approx(expected / 4)
    assert c.terrain[0] > 0


@pytest.mark.parametrize(("window", "violation"), [((50, 60), 12.0), ((5, 10), 38 / 3 - 10),
                                                   ((20, 30), 0.0)])
def test_arrival_window_feasibility(window, violation):
    # mile 40, arrival recorded 2 (arrival_radius) before the slot: 38 at v in [1, 3]
    # can arrive in [12.67, 38]
    s = scenario([[10, 10, 10]], [[50, 10, 10]], windows=[window])
    _, c = one_waypoint(s, [30, 10, 10])
    assert c.window[0] == pytest.approx(violation)


def test_bounds_term():
    s = scenario([[10, 10, 10]], [[50, 10, 10]])
    _, c = one_waypoint(s, [30, -2, 103])
    assert c.bounds[0] == pytest.approx(2.0 + 3.0)


def test_separation_in_space_and_time_head_on():
    s = scenario([[10, 50, 10], [90, 52, 10]], [[90, 50, 10], [10, 52, 10]])
    p = PathProblem(s, n_waypoints=1)
    other = (np.array([[90, 52, 10], [50, 52, 10], [10, 52, 10]], dtype=float), 2.0)
    c = p.evaluate(0, np.array([[50, 50, 10]], dtype=float), speed=2.0, others=[other])
    expected = 0.0
    for k in range(0, 81):  # t = 0, 0.5, ..., 40 (both fly 80 at speed 2)
        t = 0.5 * k
        d = math.hypot((10 + 2 * t) - (90 - 2 * t), 2.0)
        expected += max(0.0, 4.0 - d)
    assert c.separation[0] == pytest.approx(expected)
    assert c.separation[0] > 0


def test_separation_counts_time_crossing_paths_apart_in_time_do_not_meet():
    s = scenario([[10, 50, 10], [50, 10, 10]], [[90, 50, 10], [50, 90, 10]])
    p = PathProblem(s, n_waypoints=1)
    crossing = np.array([[50, 10, 10], [50, 50, 10], [50, 90, 10]], dtype=float)
    x = np.array([[50, 50, 10]], dtype=float)
    together = p.evaluate(0, x, speed=2.0, others=[(crossing, 2.0)])
    assert together.separation[0] > 0  # both at (50, 50) at t = 20
    # at speed 1 the other is 17.9 away at the closest (t = 24): the same paths never meet
    apart = p.evaluate(0, x, speed=2.0, others=[(crossing, 1.0)])
    assert apart.separation[0] == 0.0


def test_joint_separation_between_a_candidates_own_paths_head_on():
    # UAVs 0 and 1 fly the head-on paths above, UAV 2 a parallel path 40 away; each path
    # is 80 long and its window centred where 80 - R at speed 2 arrives
    s = scenario([[10, 50, 10], [90, 52, 10], [10, 90, 50]],
                 [[90, 50, 10], [10, 52, 10], [90, 90, 50]])
    centre = (80.0 - s.arrival_radius) / 2.0
    s = dataclasses.replace(s, windows=np.tile([centre - 1.0, centre + 1.0], (3, 1)))
    p = PathProblem(s, n_waypoints=1)
    x = np.array([[50, 50, 10, 50, 52, 10, 50, 90, 50]], dtype=float)
    terms = p.joint_terms(x)
    expected = 0.0
    for k in range(0, 81):  # t = 0, 0.5, ..., 40 (all fly 80 at speed 2)
        t = 0.5 * k
        expected += max(0.0, 4.0 - math.hypot((10 + 2 * t) - (90 - 2 * t), 2.0))
    assert expected > 0
    sep = [t.separation[0] for t in terms]
    assert sep == pytest.approx([expected, expected, 0.0])  # a pair counts for both
    alone = [p.evaluate(i, x[:, 3 * i:3 * i + 3]) for i in range(3)]
    w = p.penalties.separation
    for t, a, e in zip(terms, alone, [expected, expected, 0.0], strict=True):
        assert t.total[0] == pytest.approx(a.total[0] + w * e)
    assert p.joint_cost(x)[0] == pytest.approx(sum(t.total[0] for t in terms))


def test_path_positions_interpolates_by_arc_length():
    pts = np.array([[[0, 0, 0], [10, 0, 0], [10, 10, 0]]], dtype=float)
    pos = path_positions(pts, np.array([2.0]), np.array([0.0, 2.5, 5.0, 7.5, 100.0]))
    np.testing.assert_allclose(pos[0], [[0, 0, 0], [5, 0, 0], [10, 0, 0], [10, 5, 0],
                                        [10, 10, 0]])


def test_population_cost_is_batched_and_matches_single_rows():
    s = make_config("paper").sample(np.random.default_rng(0))
    p = PathProblem(s)
    x = np.random.default_rng(1).uniform(p.lower, p.upper, (7, p.dim))
    whole = p.cost(2, x)
    rows = np.array([p.cost(2, x[i : i + 1])[0] for i in range(7)])
    np.testing.assert_allclose(whole, rows)
    assert whole.shape == (7,)
    straight = p.evaluate(0, p.straight_line(0)[None])
    assert straight.mile[0] == pytest.approx(np.linalg.norm(s.goals[0] - s.starts[0]))


def test_bad_problem_parameters():
    s = make_config("paper").sample(np.random.default_rng(0))
    with pytest.raises(ValueError, match="n_waypoints"):
        PathProblem(s, n_waypoints=0)
    with pytest.raises(ValueError, match="samples_per_segment"):
        PathProblem(s, samples_per_segment=0)
    with pytest.raises(ValueError, match="penalty weight turn"):
        PenaltyWeights(turn=-1.0)
    with pytest.raises(ValueError, match="12 entries"):
        PathProblem(s).cost(0, np.zeros((2, 5)))


def test_on_time_speed_reaches_the_arrival_sphere_at_the_window_centre():
    s = scenario([[10, 10, 10]], [[50, 10, 10]], windows=[(19.0, 21.0)])
    p = PathProblem(s, n_waypoints=1)
    # 40 long, arrival recorded 2 before the slot: 38 in 20 s
    np.testing.assert_allclose(p.on_time_speed(0, np.array([40.0, 200.0, 10.0])),
                               [1.9, 3.0, 1.0])  # the last two clipped to the limits


def _plain_terrain_and_separation(p: PathProblem, uav, x, speed, others):
    """The plain (unpruned) computation of the terrain and separation terms."""
    scen = p.scenario
    pts = p.decode(uav, x)
    n = pts.shape[0]
    seg = np.diff(pts, axis=1)
    samples = pts[:, :-1, None, :] + p._fractions[None, None, :, None] * seg[:, :, None, :]
    samples = samples.reshape(n, -1, 3)
    ground = scen.terrain.height(samples[..., 0], samples[..., 1])
    terrain = np.maximum(scen.limits.min_height - (samples[..., 2] - ground), 0.0).sum(-1)
    terrain /= p.samples
    mile = np.sqrt((seg * seg).sum(-1)).sum(-1)
    tr = p.traffic(others)
    t_own = mile / speed
    k = int(np.searchsorted(tr.times, float(t_own.max()), side="right"))
    times, theirs = tr.times[:k], tr.positions[:, :k]
    own = path_positions(pts, speed, times)
    d2 = ((own[:, None] - theirs[None]) ** 2).sum(-1)
    safe = scen.limits.safe_distance
    ok = (times <= t_own[:, None])[:, None, :] & (times <= tr.ends[:, None])[None]
    waive = scen.separation_waiver_radius
    if waive > 0:
        near_own = ((own - scen.goals[uav]) ** 2).sum(-1) <= waive**2
        near_j = ((theirs - tr.goals[:, None]) ** 2).sum(-1) <= waive**2
        ok &= ~(near_own[:, None] & near_j[None])
    sep = (np.maximum(safe - np.sqrt(d2), 0.0) * ok).sum((1, 2))
    return terrain, sep


@pytest.mark.parametrize("waiver", [0.0, 6.0])
def test_pruned_terrain_and_separation_match_the_plain_computation(waiver):
    rng = np.random.default_rng(3)
    s = make_config("paper").sample(rng)
    s = dataclasses.replace(s, separation_waiver_radius=waiver)
    p = PathProblem(s)
    checked = 0
    for trial in range(8):
        scale = (1.0, 4.0, 15.0, 40.0)[trial % 4]
        others = []
        for j in range(1, 4):
            b = p.straight_line(j)
            xj = np.clip(b + rng.normal(0, scale, b.shape), p.lower, p.upper)
            others.append((p.decode(j, xj[None])[0], float(rng.uniform(1.0, 3.0))))
        b = p.straight_line(0)
        x = np.clip(b + rng.normal(0, scale, (60, b.size)), p.lower, p.upper)
        speed = rng.uniform(1.0, 3.0, 60)
        c = p.evaluate(0, x, speed, others)
        terrain, sep = _plain_terrain_and_separation(p, 0, x, speed, others)
        np.testing.assert_allclose(c.terrain, terrain, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(c.separation, sep, rtol=1e-12, atol=1e-12)
        checked += int((sep > 0).sum()) + int((terrain > 0).sum())
    assert checked > 0  # the draws do exercise both terms


def test_the_separation_filters_keep_every_close_sample_at_their_edges():
    """Parallel flights a constant distance ``d`` apart, for ``d`` at the edges of the
    filters' skip tests (just inside and outside ``d_safe``, the block test's reach and
    the coarse test's, by 1e-9): the term equals the plain sum over every sample, so no
    block that holds a sample closer than ``d_safe`` is skipped (a path ``1e-9`` inside
    ``d_safe`` the whole way contributes about ``1e-9`` at each sample)."""
    limits = UAVLimits()
    safe, step, v = limits.safe_distance, 0.5, 2.0
    move = 2 * v * step  # both move v * step per sample
    edges = [safe, safe + 2 * move + 1e-6, safe + 12 * move + 1e-6]  # BLOCK 5, GROUP 5
    ds = sorted({e + o for e in edges for o in (-1e-9, 0.0, 1e-9)} | {2.0, 30.0})
    dirs = [np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.6, 0.8])]
    x = np.array([[30, 60, 30, 60, 30, 35]], dtype=float)
    checked = 0
    for d in ds:
        for u in dirs:
            off = d * u
            p = PathProblem(scenario([[10, 20, 20]], [[90, 70, 40]]), n_waypoints=2)
            other = (p.decode(0, x)[0] + off, v)
            c = p.evaluate(0, x, v, [other])
            _, sep = _plain_terrain_and_separation(p, 0, x, np.array([v]), [other])
            np.testing.assert_allclose(c.separation, sep, rtol=1e-12, atol=1e-12,
                                       err_msg=f"d = {d!r}, direction {u}")
            if d < safe - 5e-10:
                assert c.separation[0] > 0
                checked += 1
            elif d > safe + 5e-10:  # (at d_safe itself rounding decides)
                assert c.separation[0] == 0.0
    assert checked == 2 * 2  # the distances inside d_safe: 2 and d_safe - 1e-9


def test_the_separation_filters_keep_a_head_on_approach_at_every_phase():
    """Head-on flights (the distance shrinks by the most the filters allow, ``2 v dt/2``
    per sample), placed so that the first sample within ``d_safe`` (by 1e-3) falls at
    every position of a block and of a group of blocks: the sample the block's test (or
    the group's) looks at is then up to its whole reach away, and the term still equals
    the plain sum over every sample."""
    v = 2.0
    p = PathProblem(scenario([[10, 50, 20]], [[90, 50, 20]]), n_waypoints=1)
    x = np.array([[50, 50, 20]], dtype=float)
    safe = p.scenario.limits.safe_distance
    for k_edge in range(40, 66):  # the sample first inside d_safe: every phase of 25
        start = 10 + 2 * v * 0.5 * k_edge + safe - 1e-3  # at t_k both have flown v t_k
        other = (np.array([[start, 50, 20], [start - 40, 50, 20], [start - 80, 50, 20]]), v)
        c = p.evaluate(0, x, v, [other])
        _, sep = _plain_terrain_and_separation(p, 0, x, np.array([v]), [other])
        assert sep[0] > 0
        np.testing.assert_allclose(c.separation, sep, rtol=1e-12, atol=1e-12,
                                   err_msg=f"first close sample {k_edge}")


@pytest.mark.parametrize("waiver", [0.0, 6.0])
def test_rows_of_several_uavs_in_one_call_match_their_own_calls(waiver):
    """``evaluate`` with one UAV index per row and a traffic of every UAV's flight (with
    owners) gives each row exactly what a call of its own UAV against the other flights
    gives, and that equals the plain computation."""
    rng = np.random.default_rng(5)
    s = dataclasses.replace(make_config("paper").sample(rng), separation_waiver_radius=waiver)
    p = PathProblem(s)
    # flight j follows UAV j-1's straight line 1.5 to the side: UAV j-1's candidates meet it
    flights = []
    for j in range(4):
        line = p.decode((j - 1) % 4, p.straight_line((j - 1) % 4)[None])[0]
        flights.append((line + np.array([1.5, 0.0, 0.0]), 2.0))
    traffic = p.traffic(flights, owners=range(4))
    xs = [np.clip(p.straight_line(i) + rng.normal(0, 3.0, (30, p.dim)), p.lower, p.upper)
          for i in range(4)]
    idx = np.repeat(np.arange(4), 30)
    speed = rng.uniform(1.5, 2.5, idx.size)
    together = p.evaluate(idx, np.concatenate(xs), speed, traffic)
    for i in range(4):
        rows = idx == i
        others = [f for j, f in enumerate(flights) if j != i]
        alone = p.evaluate(i, xs[i], speed[rows], others)
        for f in dataclasses.fields(alone):
            np.testing.assert_array_equal(getattr(together, f.name)[rows],
                                          getattr(alone, f.name), err_msg=f.name)
        _, sep = _plain_terrain_and_separation(p, i, xs[i], speed[rows], others)
        np.testing.assert_allclose(alone.separation, sep, rtol=1e-12, atol=1e-12)
    assert (together.separation > 0).sum() >= 40  # the draws do meet the other flights


def test_traffic_is_cached_read_only_and_checks_owners():
    s = make_config("paper").sample(np.random.default_rng(0))
    p = PathProblem(s)
    flights = [(p.decode(j, p.straight_line(j)[None])[0], 2.0) for j in range(3)]
    a = p.traffic(flights, owners=[0, 1, 2])
    assert p.traffic([(f.copy(), v) for f, v in flights], owners=[0, 1, 2]) is a
    assert p.traffic(flights) is not a
    np.testing.assert_array_equal(p.traffic(flights).owners, [-1, -1, -1])
    with pytest.raises(ValueError):
        a.positions[0, 0, 0] = 1.0
    with pytest.raises(ValueError, match="owners must give one UAV index per flight"):
        p.traffic(flights, owners=[0, 1])


def test_bad_uav_index():
    p = PathProblem(make_config("paper").sample(np.random.default_rng(0)))
    x = np.tile(p.straight_line(0), (2, 1))
    with pytest.raises(ValueError, match=r"uav must be in \[0, 4\), got 4"):
        p.evaluate(4, x)
    with pytest.raises(ValueError, match="uav must be an int or an integer array of shape"):
        p.evaluate(np.array([0, 1, 2]), x)
    with pytest.raises(ValueError, match=r"uav indices must be in \[0, 4\)"):
        p.evaluate(np.array([0, 7]), x)


def test_an_empty_batch_has_empty_terms():
    p = PathProblem(make_config("paper").sample(np.random.default_rng(0)))
    others = [(p.decode(j, p.straight_line(j)[None])[0], 2.0) for j in (1, 2, 3)]
    c = p.evaluate(0, np.zeros((0, p.dim)), 2.0, others)
    assert all(getattr(c, f.name).shape == (0,) for f in dataclasses.fields(c))
    idx = np.zeros(0, dtype=int)
    assert p.evaluate(idx, np.zeros((0, p.dim)), np.zeros(0), p.traffic(others)).total.size == 0


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), spread=st.sampled_from([0.5, 3.0, 12.0]),
       rows=st.lists(st.integers(0, 3), min_size=1, max_size=40))
def test_grouped_rows_equal_their_own_calls_on_random_draws(seed, spread, rows):
    """Property: for any scenario, traffic and mix of UAV rows, a grouped call gives every
    row exactly what the call of its own UAV gives."""
    rng = np.random.default_rng(seed)
    s = make_config("paper").sample(rng)
    p = PathProblem(s)
    flights = []
    for j in range(4):  # each flight near another UAV's straight line, to make them meet
        line = p.straight_line((j + rng.integers(1, 4)) % 4)
        xj = np.clip(line + rng.normal(0, spread, line.shape), p.lower, p.upper)
        flights.append((p.decode(j, xj[None])[0], float(rng.uniform(1.0, 3.0))))
    idx = np.array(rows)
    x = np.stack([np.clip(p.straight_line(i) + rng.normal(0, spread, p.dim), p.lower, p.upper)
                  for i in idx])
    speed = rng.uniform(1.0, 3.0, idx.size)
    together = p.evaluate(idx, x, speed, p.traffic(flights, owners=range(4)))
    for i in np.unique(idx):
        m = idx == i
        alone = p.evaluate(int(i), x[m], speed[m], [f for j, f in enumerate(flights) if j != i])
        for f in dataclasses.fields(alone):
            np.testing.assert_array_equal(getattr(together, f.name)[m], getattr(alone, f.name),
                                          err_msg=f.name)
