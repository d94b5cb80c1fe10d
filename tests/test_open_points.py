"""The readings of the paper's open points: speed start and rounds of Eqs 18-20 (hand-checked
over two generations), the fixed scenario, goal slots, waypoints, one definition of flight
time, the Friedman test and the sensitivity sweep."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.cli import main
from baselines.paper.experiment import (
    FIXED_PEAKS,
    PAPER_TABLE3,
    ExperimentConfig,
    fixed_scenario,
    friedman,
    run_one,
    scenario_for_run,
)
from baselines.paper.open_points import reading_grid, reading_name, sensitivity_rows
from baselines.planner import plan
from baselines.planning.problem import PathProblem
from baselines.planning.time_sync import flight_lengths, generation_speeds
from uav_timewindow_env.graph import ring_graph
from uav_timewindow_env.infos import status_name
from uav_timewindow_env.scenario import PAPER_GOAL, PAPER_STARTS
from uav_timewindow_env.terrain import _clear_probes

# Two generations on a 4-UAV ring (UAV i hears UAV i+1), v in [1, 3], window centre 25 s.
L1 = np.array([60.0, 80.0, 70.0, 90.0])
L2 = np.array([36.0, 72.0, 63.0, 81.0])
T_C = 25.0


def _on_time(lengths):
    return np.clip(lengths / T_C, 1.0, 3.0)


# (speed_start, sync_rounds) -> ((speeds, times) after generation 1, after generation 2),
# worked out by hand round by round (Eq 18: b = t_i / t_{i+1} when t_i < t_{i+1}):
HAND = {
    # gen 1 from v_mid = 2: t = 30, 40, 35, 45 -> UAV0 b = 3/4, UAV2 b = 7/9.
    # gen 2 from the carried speeds: t = 24, 36, 40.5, 40.5 -> UAV0 b = 2/3 (v = 1),
    # UAV1 b = 8/9 (v = 16/9).
    ("carry", "once"): (([1.5, 2, 14 / 9, 2], [40, 40, 45, 45]),
                        ([1, 16 / 9, 14 / 9, 2], [36, 40.5, 40.5, 40.5])),
    # gen 2 restarts from 2: t = 18, 36, 31.5, 40.5 -> UAV0 b = 1/2 (v = 1), UAV1 waits
    # for nobody (36 > 31.5), UAV2 b = 7/9.
    ("v_mid", "once"): (([1.5, 2, 14 / 9, 2], [40, 40, 45, 45]),
                        ([1, 2, 14 / 9, 2], [36, 36, 40.5, 40.5])),
    # gen 1: three more rounds carry UAV3's 45 s around the ring: v = L1 / 45.
    # gen 2 from L1 / 45: t = 27, 40.5, 40.5, 40.5 -> UAV0 would need 8/9 < v_min: v = 1.
    ("carry", "fixed_point"): (([4 / 3, 16 / 9, 14 / 9, 2], [45, 45, 45, 45]),
                               ([1, 16 / 9, 14 / 9, 2], [36, 40.5, 40.5, 40.5])),
    # gen 2 from 2: round 1 as v_mid/once, round 2 UAV1 b = 8/9, round 3 UAV0 stuck at 1.
    ("v_mid", "fixed_point"): (([4 / 3, 16 / 9, 14 / 9, 2], [45, 45, 45, 45]),
                               ([1, 16 / 9, 14 / 9, 2], [36, 40.5, 40.5, 40.5])),
    # gen 1 from the on-time speeds 2.4, 3 (clipped), 2.8, 3 (clipped): t = 25, 80/3, 25, 30
    # -> UAV0 b = 15/16 (v = 2.25), UAV2 b = 5/6 (v = 7/3).
    # gen 2 from 1.44, 2.88, 2.52, 3 (clipped): t = 25, 25, 25, 27 -> UAV2 b = 25/27.
    ("on_time", "once"): (([2.25, 3, 7 / 3, 3], [80 / 3, 80 / 3, 30, 30]),
                          ([1.44, 2.88, 7 / 3, 3], [25, 25, 27, 27])),
    # to the fixed point every UAV waits for the one clipped at v_max: t = 30, then 27.
    ("on_time", "fixed_point"): (([2, 8 / 3, 7 / 3, 3], [30, 30, 30, 30]),
                                 ([4 / 3, 8 / 3, 7 / 3, 3], [27, 27, 27, 27])),
}


@pytest.mark.parametrize(("start", "rounds"), list(HAND))
def test_speeds_after_one_and_two_generations_match_hand_computation(start, rounds):
    (v1, t1), (v2, t2) = HAND[(start, rounds)]
    ring = ring_graph(4)
    speeds, times = generation_speeds(L1, np.full(4, 2.0), _on_time(L1), ring, 1.0, 3.0,
                                      speed_start=start, sync_rounds=rounds)
    np.testing.assert_allclose(speeds, v1, rtol=1e-12)
    np.testing.assert_allclose(times, t1, rtol=1e-12)
    speeds, times = generation_speeds(L2, speeds, _on_time(L2), ring, 1.0, 3.0,
                                      speed_start=start, sync_rounds=rounds)
    np.testing.assert_allclose(speeds, v2, rtol=1e-12)
    np.testing.assert_allclose(times, t2, rtol=1e-12)


def test_bad_reading_options_name_the_value():
    args = (L1, np.full(4, 2.0), _on_time(L1), ring_graph(4), 1.0, 3.0)
    with pytest.raises(ValueError, match="unknown speed_start 'x'"):
        generation_speeds(*args, speed_start="x", sync_rounds="once")
    with pytest.raises(ValueError, match="unknown sync_rounds 'y'"):
        generation_speeds(*args, speed_start="carry", sync_rounds="y")


@pytest.fixture(scope="module")
def scenario():
    return scenario_for_run(0, 3)


@pytest.mark.parametrize(("start", "rounds"), list(HAND))
def test_plan_runs_each_reading_on_its_own_best_paths(scenario, start, rounds):
    """Replaying the recorded generations through generation_speeds gives the plan's
    speeds and times: the planner feeds it the lengths to the arrival sphere, the speeds
    it carried and the on-time speeds of its current paths."""
    r = plan(scenario, "gwo", seed=0, iterations=2, pop_size=10, speed_start=start,
             sync_rounds=rounds)
    problem = PathProblem(scenario)
    lim = scenario.limits
    carried = np.full(4, lim.v_mid)
    for g in range(2):
        miles = r.fitness_history[g]  # paper preset: k = 0.5, K = 1, so fitness == mile
        v, t = generation_speeds(
            flight_lengths(miles, scenario.arrival_radius), carried,
            problem.on_time_speed(np.arange(4), miles), scenario.adjacency, lim.v_min,
            lim.v_max, speed_start=start, sync_rounds=rounds)
        np.testing.assert_allclose(r.speed_history[g], v, rtol=1e-12)
        np.testing.assert_allclose(r.time_history[g], t, rtol=1e-12)
        carried = v
    np.testing.assert_array_equal(r.speeds, r.speed_history[-1])


def test_old_sync_names_are_presets_of_the_two_options(scenario):
    kw = {"seed": 1, "iterations": 3, "pop_size": 8}
    for sync, (start, rounds) in {"paper": ("carry", "once"),
                                  "consensus": ("on_time", "fixed_point")}.items():
        a = plan(scenario, "pso", sync=sync, **kw)
        b = plan(scenario, "pso", sync="paper" if sync == "consensus" else "consensus",
                 speed_start=start, sync_rounds=rounds, **kw)
        np.testing.assert_array_equal(a.speed_history, b.speed_history)
        np.testing.assert_array_equal(a.paths, b.paths)
    carried = plan(scenario, "pso", speed_start="carry", **kw)
    restarted = plan(scenario, "pso", speed_start="v_mid", **kw)
    assert not np.array_equal(carried.speed_history, restarted.speed_history)


# --------------------------------------------------------------------------- flight time


def test_one_definition_of_flight_time_planner_on_time_speed_and_env(make_scenario, make_env,
                                                                     same_actions):
    # two UAVs flying straight and level at v_mid = 2 on flat ground; slots 60 and 80 away
    s = make_scenario([[10.0, 10.0, 20.0], [10.0, 60.0, 20.0]],
                      [[70.0, 10.0, 20.0], [90.0, 60.0, 20.0]], windows=[[30.0, 40.0]] * 2)
    problem = PathProblem(s, n_waypoints=1)
    x = np.stack([problem.straight_line(i) for i in range(2)])
    miles = np.array([60.0, 80.0])
    lengths = flight_lengths(miles, s.arrival_radius)
    np.testing.assert_allclose(lengths, miles - 2.0)
    # the planner's flight time: the length to the arrival sphere over the speed
    speeds = np.full(2, 2.0)
    planner_times = lengths / speeds
    # the env records the arrival where it enters the sphere: the same time
    env, _, _ = make_env(s)
    arrival = {}
    while env.agents:
        _, _, _, _, infos = env.step(same_actions(env.agents, [0.0, 0.0, 0.0]))
        for agent, info in infos.items():
            if status_name(info) == "arrived":
                arrival.setdefault(agent, info["arrival_time"])
    np.testing.assert_allclose([arrival["uav_0"], arrival["uav_1"]], planner_times, atol=1e-9)
    # the on-time speed flies that same length in the window's centre (35 s)
    v_on = problem.on_time_speed(np.arange(2), miles)
    np.testing.assert_allclose(lengths / v_on, [35.0, 35.0])
    # and the cost's window term measures that same length: UAV0 can arrive within
    # [58 / 3, 58 / 1] s, which meets its window [30, 40]: no window penalty
    terms = problem.evaluate(0, x[:1])
    np.testing.assert_allclose(terms.mile, [60.0])
    assert terms.window[0] == 0.0


def test_window_term_uses_the_length_to_the_sphere(make_scenario):
    # slot 32 away: the sphere is 30 away; at v_max = 3 the earliest arrival is 10 s
    s = make_scenario([[10.0, 10.0, 20.0]], [[42.0, 10.0, 20.0]], windows=[[0.0, 9.0]])
    problem = PathProblem(s, n_waypoints=1)
    terms = problem.evaluate(0, problem.straight_line(0)[None])
    np.testing.assert_allclose(terms.window, [30.0 / 3.0 - 9.0])


def test_plan_reports_flight_times_to_the_arrival_sphere(scenario, make_scenario):
    for protocol in ("paper", "joint"):
        r = plan(scenario, "ga", protocol=protocol, seed=2, iterations=2, pop_size=8)
        np.testing.assert_allclose(r.flight_times,
                                   (r.miles - scenario.arrival_radius) / r.speeds, rtol=1e-12)
        np.testing.assert_allclose(r.time_history[-1], r.flight_times, rtol=1e-12)
    # consensus from the on-time speeds: where no speed limit binds, the fixed point leaves
    # every flight time on the window's centre, the time the on-time speed aims at
    flat = make_scenario([[10.0, 10.0, 20.0], [10.0, 60.0, 20.0]],
                         [[70.0, 10.0, 20.0], [90.0, 60.0, 20.0]], windows=[[60.0, 80.0]] * 2)
    r = plan(flat, "ga", sync="consensus", seed=0, iterations=5, pop_size=20, n_waypoints=2)
    assert np.all((r.speeds > 1.0) & (r.speeds < 3.0))
    np.testing.assert_allclose(r.flight_times, [70.0, 70.0], rtol=1e-12)


# --------------------------------------------------------------------------- scenarios


def test_fixed_scenario_is_the_same_in_every_run_and_seed():
    ref = fixed_scenario()
    np.testing.assert_array_equal(ref.terrain.peaks, np.array(FIXED_PEAKS))
    for seed, run in [(0, 0), (0, 1), (0, 7), (5, 3)]:
        assert scenario_for_run(seed, run, scenario="fixed") == ref
    cfg = ExperimentConfig(runs=3, scenario="fixed")
    assert cfg.scenario_of(0) == cfg.scenario_of(2) == ref
    fresh = ExperimentConfig(runs=3)
    assert not np.array_equal(fresh.scenario_of(0).terrain.peaks,
                              fresh.scenario_of(1).terrain.peaks)


@pytest.mark.parametrize("radius", [0.0, 5.0])
def test_every_reading_keeps_section_4s_starts_and_goal(radius):
    for kind in ("fresh", "fixed"):
        s = scenario_for_run(0, 1, scenario=kind, goal_slot_radius=radius)
        np.testing.assert_array_equal(s.starts, np.array(PAPER_STARTS))
        np.testing.assert_array_equal(s.common_goal, np.array(PAPER_GOAL))
        dist = np.linalg.norm(s.goals - np.array(PAPER_GOAL), axis=1)
        np.testing.assert_allclose(dist, radius, atol=1e-12)
        assert s.separation_waiver_radius == (s.limits.safe_distance if radius == 0 else 0.0)
    # the frozen peaks keep the sampler's rule: min_height clear within 8 of starts and slots
    s = fixed_scenario(radius)
    pts = np.concatenate([s.starts, s.goals])
    probes = _clear_probes(pts, 8.0)
    ground = s.terrain.height(probes[..., 0], probes[..., 1])
    assert np.all(ground <= pts[:, 2:3] - s.limits.min_height)


def test_waypoints_and_slot_radius_reach_the_planner():
    cfg = ExperimentConfig(runs=1, algorithms=("ga",), iterations=2, pop_size=8,
                           n_waypoints=1, goal_slot_radius=0.0, scenario="fixed")
    record = run_one(cfg, 0, "ga")
    paths = np.array(record["paths"])
    assert paths.shape == (4, 3, 3)  # start, one free waypoint, the goal
    np.testing.assert_array_equal(paths[:, -1], np.tile(PAPER_GOAL, (4, 1)))


# --------------------------------------------------------------------------- config


def test_config_stores_one_canonical_form_of_the_time_adjustment():
    a = ExperimentConfig(speed_start="on_time", sync_rounds="fixed_point")
    assert (a.sync, a.speed_start, a.sync_rounds) == ("consensus", None, None)
    b = ExperimentConfig(sync="consensus", speed_start="carry")
    c = ExperimentConfig(sync_rounds="fixed_point")
    assert b == c and b.reading == ("carry", "fixed_point")
    assert ExperimentConfig(sync="paper", speed_start="carry") == ExperimentConfig()
    # the readings' fields enter the identity only away from their defaults
    assert ExperimentConfig().to_json() == {
        "runs": 400, "algorithms": ["gwo", "wpa", "pso", "afsa", "ga"], "budget": "paper",
        "seed": 0, "iterations": 100, "pop_size": 100, "evals": 10000, "protocol": "paper",
        "sync": "paper"}
    d = ExperimentConfig(speed_start="v_mid", scenario="fixed", n_waypoints=1).to_json()
    assert (d["speed_start"], d["scenario"], d["n_waypoints"]) == ("v_mid", "fixed", 1)
    assert ExperimentConfig(**d).to_json() == d


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"speed_start": "late"}, "unknown speed_start 'late'"),
    ({"sync_rounds": "twice"}, "unknown sync_rounds 'twice'"),
    ({"sync": "nope"}, "unknown sync 'nope'"),
    ({"scenario": "same"}, "scenario must be one of"),
    ({"goal_slot_radius": -1.0}, "goal_slot_radius must be a finite number >= 0, got -1.0"),
    ({"goal_slot_radius": float("nan")}, "goal_slot_radius must be a finite number"),
    ({"n_waypoints": 0}, "n_waypoints must be an integer >= 1, got 0"),
])
def test_bad_reading_fields(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ExperimentConfig(**kwargs)


# --------------------------------------------------------------------------- statistics


def test_friedman_statistic_matches_hand_computation():
    # 4 runs x 3 algorithms, no ties; ranks per run (a, b, c): 123, 132, 213, 123
    # rank sums R = 5, 8, 11; chi2 = 12 / (n k (k + 1)) sum R^2 - 3 n (k + 1)
    #   = 12 / 48 * (25 + 64 + 121) - 48 = 4.5; df = 2: p = exp(-4.5 / 2)
    errors = {"a": [1, 1, 2, 1], "b": [2, 3, 1, 2], "c": [3, 2, 3, 3]}
    records = [{"run": r, "algorithm": a, "flight_time_error": float(e[r])}
               for a, e in errors.items() for r in range(4)]
    res = friedman(records, ["a", "b", "c"])
    assert res["statistic"] == pytest.approx(4.5)
    assert res["p"] == pytest.approx(np.exp(-2.25))
    assert res["mean_ranks"] == pytest.approx({"a": 1.25, "b": 2.0, "c": 2.75})
    assert (res["n"], res["k"]) == (4, 3)
    # a run missing one algorithm is left out of the pairing
    res = friedman([*records, {"run": 9, "algorithm": "a", "flight_time_error": 0.0}],
                   ["a", "b", "c"])
    assert res["n"] == 4 and res["statistic"] == pytest.approx(4.5)
    # two algorithms: no Friedman test
    assert np.isnan(friedman(records, ["a", "b"])["p"])


# --------------------------------------------------------------------------- the sweep


def test_reading_grid_and_names():
    base = ExperimentConfig(runs=2)
    grid = reading_grid(base, speed_start=("carry", "v_mid"), n_waypoints=(1, 4))
    assert [reading_name(c) for c in grid] == [
        "carry-once-fresh-r5-wp1", "carry-once-fresh-r5-wp4",
        "v_mid-once-fresh-r5-wp1", "v_mid-once-fresh-r5-wp4"]
    assert all(c.runs == 2 for c in grid)
    on_time = reading_grid(base, speed_start=("on_time",), sync_rounds=("fixed_point",))
    assert on_time[0].sync == "consensus"
    with pytest.raises(ValueError, match="unknown reading field"):
        reading_grid(base, budget=("paper",))


def test_sensitivity_rows_measure_the_distance_to_the_paper():
    paper_means = {"wpa": 0.213, "afsa": 0.315, "pso": 0.382, "ga": 0.825}
    rows = [{"algorithm": a, "mean": m} for a, m in paper_means.items()]
    tenfold = [{"algorithm": a, "mean": 10 * m} for a, m in paper_means.items()]
    swapped = [{"algorithm": a, "mean": paper_means[b]}
               for a, b in zip(paper_means, ["ga", "afsa", "pso", "wpa"], strict=True)]
    cfg = ExperimentConfig(runs=1)
    same, far, order = sensitivity_rows([(cfg, rows), (cfg, tenfold), (cfg, swapped)])
    assert same["log_distance"] == pytest.approx(0.0) and same["paper_order_holds"]
    assert far["log_distance"] == pytest.approx(1.0) and far["paper_order_holds"]
    assert order["paper_order_holds"] is False
    assert PAPER_TABLE3["GWO"][1] == 0.213


def test_readings_command_runs_each_reading_and_writes_the_sensitivity_table(tmp_path, capsys):
    out = tmp_path / "readings"
    argv = ["readings", "--runs", "2", "--iterations", "2", "--pop-size", "6",
            "--algorithms", "wpa,afsa,pso,ga", "--speed-start", "carry,v_mid",
            "--sync-rounds", "once", "--scenario", "fixed", "--waypoints", "2",
            "--workers", "1", "--out", str(out)]
    assert main(argv) == 0
    names = ["carry-once-fixed-r5-wp2", "v_mid-once-fixed-r5-wp2"]
    for name in names:
        assert (out / name / "table3.md").exists() and (out / name / "stats.md").exists()
        stored = json.loads((out / name / "config.json").read_text())
        assert stored["scenario"] == "fixed" and stored["n_waypoints"] == 2
        assert len((out / name / "runs.jsonl").read_text().splitlines()) == 1 + 2 * 4  # header
    table = (out / "sensitivity.md").read_text()
    assert all(f"| {n} | 2 | wpa (paper's GWO) |" in table for n in names)
    assert "| the paper | 400 | GWO | 0.017 | 0.213 | 2.57 | 0.0453 |" in table
    before = (out / names[0] / "runs.jsonl").read_bytes()
    assert main(argv) == 0  # a rerun resumes: nothing redone
    assert (out / names[0] / "runs.jsonl").read_bytes() == before
    assert "sensitivity.md" in capsys.readouterr().out
    # a later call with another value: its table covers the earlier readings too
    later = [a if a != "carry,v_mid" else "on_time" for a in argv]
    assert main(later) == 0
    table = (out / "sensitivity.md").read_text()
    assert all(f"| {n} | 2 | wpa (paper's GWO) |" in table
               for n in [*names, "on_time-once-fixed-r5-wp2"])
    assert "2 found in" in capsys.readouterr().out
    # ... but never a reading of another budget, nor an unfinished one
    other = [a if a != "2" or i != argv.index("--iterations") + 1 else "3"
             for i, a in enumerate(later)]
    other[other.index("on_time")] = "v_mid"
    other[other.index("2", other.index("--waypoints"))] = "3"
    assert main(other) == 0
    table = (out / "sensitivity.md").read_text()
    assert "v_mid-once-fixed-r5-wp3" in table and names[0] not in table
    lines = (out / names[1] / "runs.jsonl").read_text().splitlines(keepends=True)
    (out / names[1] / "runs.jsonl").write_text("".join(lines[:-1]))  # one run short
    assert main(later) == 0
    table = (out / "sensitivity.md").read_text()
    assert names[0] in table and names[1] not in table
