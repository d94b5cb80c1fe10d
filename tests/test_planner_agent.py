"""agents.acting.planner_agent.PlannerAgent: plans at reset, tracks the plan, arrives on schedule.

The tracking is measured on the plan as the optimiser left it (``AS_PLANNED``: no margin,
no repair, the plan's own speeds), with the guidance law's defaults (lookahead 1.5 steps,
min look-ahead r_min tan(phi_max / 2) + v_min dt = 2.73, schedule gain 1), deviation
|p(t) - plan.positions(t)| over the UAVs still flying after each step:

- flat ground, GWO 50 x 50, consensus sync, the 7 feasible plans among seeds 0-29: max 2.07
  (the first steps: the env starts each UAV heading at its slot, the plan's first segment
  points elsewhere), mean 0.08; after step 5: max 1.27. Arrival minus the plan's entry into
  the arrival sphere: |.| <= 1e-4 s (measured when ``plan.flight_times`` still ran to the
  slot; they now end at the sphere, ``arrival_radius`` before it, as the env's do).
- paper preset (mountains), GWO 15 x 30, seeds 0-7 (plans infeasible at this budget): max
  4.46 (consensus) and 3.58 (paper sync), means 0.15 and 0.33.

The bounds asserted below are those figures with margin: 3.0 (max) and 0.25 (mean) on flat
ground for feasible plans, where a feasible plan's corners (<= phi_max) are flyable and only
the initial turn (<= 2 v dt sin(alpha / 2)) is not; 2 r_min = 6.0 (max: a U-turn at the
minimum radius swings 2 r_min off the polyline) and 0.6 (mean) on the paper preset.
"""

from __future__ import annotations

import numpy as np
import pytest

import uav_timewindow_env as U
from agents import Agent
from agents.acting.planner_agent import PlannerAgent, sphere_entry_times, window_speeds
from agents.acting.reference import run_episode
from baselines import OPTIMIZERS
from uav_timewindow_env import Scenario, Terrain
from uav_timewindow_env.infos import status_name

FLAT_BUDGET = {"iterations": 50, "pop_size": 50, "sync": "consensus"}
SMALL_BUDGET = {"iterations": 15, "pop_size": 30}
# the plan flown as the optimiser left it, with the planner's own time adjustment
AS_PLANNED = {"sync": "paper", "separation_margin": 0.0, "timing": "plan", "repair_rounds": 0}


def as_planned(algorithm: str, **options) -> PlannerAgent:
    """A PlannerAgent that flies its plan as planned (``AS_PLANNED``, then ``options``)."""
    return PlannerAgent(algorithm, **{**AS_PLANNED, **SMALL_BUDGET, **options})


def flat_scenario() -> Scenario:
    """The paper's starts, slots and window over flat ground (a straight climb is flyable)."""
    base = U.make_config("paper").sample(np.random.default_rng(0))
    return Scenario(
        lower=base.lower,
        upper=base.upper,
        terrain=Terrain(base_height=0.0, peaks=np.zeros((0, 5))),
        starts=base.starts,
        goals=base.goals,
        windows=base.windows,
        start_headings=base.start_headings,
        start_speeds=base.start_speeds,
        max_steps=base.max_steps,
        arrival_radius=base.arrival_radius,
    )


def fly(env, agent, seed, options=None):
    """One episode; returns positions ``(T+1, U, 3)``, times ``(T+1,)``, flying-after-step
    mask ``(T+1, U)``, the actions of every step and the progress after every step."""
    obs, _ = env.reset(seed=seed, options=options)
    agent.reset(env, seed=seed)
    core = env.unwrapped.core
    pos, times, live, actions, progress = [core.pos[0].copy()], [0.0], [core.flying[0]], [], []
    while env.agents:
        for a, o in obs.items():  # the clock decoded from the observation is the env's
            row = np.array([env.unwrapped.possible_agents.index(a)])
            t = agent._clock(o[None, U.feature_slice("time_to_window")].astype(float), row)
            assert abs(t[0] - core.time[0]) < 1e-4
        act = agent.act(obs)
        actions.append(act)
        obs, *_ = env.step(act)
        pos.append(core.pos[0].copy())
        times.append(float(core.time[0]))
        live.append(core.flying[0].copy())
        progress.append(agent.progress.copy())
    return np.array(pos), np.array(times), np.array(live), actions, np.array(progress)


def deviations(agent, pos, times, live) -> np.ndarray:
    """|p - planned p| at every step for the UAVs still flying after it."""
    planned = agent.plan.positions(times).transpose(1, 0, 2)
    return np.linalg.norm(pos - planned, axis=-1)[live]


@pytest.fixture(scope="module")
def flat_runs():
    """Episodes on flat ground of the first two feasible GWO plans (seeds scanned)."""
    scenario = flat_scenario()
    runs = []
    for seed in range(30):
        env = U.parallel_env(preset="paper")
        agent = as_planned("gwo", **FLAT_BUDGET)
        env.reset(options={"scenario": scenario})
        agent.reset(env, seed=seed)
        if not agent.plan.feasible:
            continue
        pos, times, live, _, progress = fly(env, agent, seed, {"scenario": scenario})
        runs.append((agent, env, pos, times, live, progress))
        if len(runs) == 2:
            break
    assert len(runs) == 2, "fewer than 2 feasible GWO plans on flat ground in 30 seeds"
    return runs


@pytest.mark.parametrize("algorithm", sorted(OPTIMIZERS))
def test_every_algorithm_flies_a_paper_episode(algorithm):
    env = U.parallel_env(preset="paper")
    agent = PlannerAgent(algorithm, **SMALL_BUDGET)
    assert isinstance(agent, Agent)
    last = run_episode(env, agent, seed=1)
    assert env.agents == []
    assert set(last) == set(env.possible_agents)
    assert agent.plan.algorithm == algorithm
    assert agent.plan.paths.shape == (4, 6, 3)
    assert 0.0 < agent.planning_time < 30.0
    assert {status_name(info) for info in last.values()} <= set(U.STATUS_NAMES[1:])
    assert agent.planning_time >= agent.plan.wall_time


def test_actions_are_keyed_by_the_live_agents_and_in_the_box():
    env = U.parallel_env(preset="paper")
    agent = PlannerAgent("pso", **SMALL_BUDGET)
    obs, _ = env.reset(seed=2)
    agent.reset(env, seed=2)
    while env.agents:
        act = agent.act(obs)
        assert list(act) == list(obs)
        for a in act.values():
            assert a.dtype == np.float32 and a.shape == (3,)
            assert np.all(np.abs(a) <= 1.0)
        obs, *_ = env.step(act)
    assert agent.act({}) == {}


def test_tracks_a_feasible_plan_on_flat_ground(flat_runs):
    for agent, _, pos, times, live, progress in flat_runs:
        dev = deviations(agent, pos, times, live)
        assert dev.size > 100
        assert dev.max() < 3.0, dev.max()
        assert dev.mean() < 0.25, dev.mean()
        assert np.all(np.diff(progress, axis=0) >= 0.0)  # progress is monotonic
        assert np.all(progress[-1] > 0.9 * agent._length)


def test_every_uav_arrives_on_its_planned_schedule(flat_runs):
    for agent, env, *_ in flat_runs:
        core = env.unwrapped.core
        scenario = env.unwrapped.scenario
        assert np.all(core.status[0] == U.core.ARRIVED)
        arrival = core.arrival_time[0]
        plan = agent.plan
        # the env ends a flight at the arrival sphere, arrival_radius before the slot on the
        # plan's last segment: where plan.flight_times end too (one definition)
        last_segment = np.linalg.norm(plan.paths[:, -1] - plan.paths[:, -2], axis=-1)
        assert np.all(last_segment > scenario.arrival_radius)
        np.testing.assert_allclose(arrival, plan.flight_times, atol=0.05)
        np.testing.assert_allclose(agent.planned_arrival_times, plan.flight_times, atol=1e-9)


def test_tracks_the_plan_on_the_paper_preset():
    limit = 2.0 * U.UAVLimits().min_turn_radius
    for sync in ("paper", "consensus"):
        for seed in (0, 1):
            env = U.parallel_env(preset="paper")
            agent = as_planned("gwo", sync=sync)
            pos, times, live, _, progress = fly(env, agent, seed)
            dev = deviations(agent, pos, times, live)
            assert dev.size > 50
            assert dev.max() < limit, (sync, seed, dev.max())
            assert dev.mean() < 0.6, (sync, seed, dev.mean())
            assert np.all(np.diff(progress, axis=0) >= 0.0)


def test_same_seed_same_actions():
    def actions(seed):
        env = U.parallel_env(preset="paper")
        agent = PlannerAgent("gwo", **SMALL_BUDGET)
        _, _, _, acts, _ = fly(env, agent, seed)
        return np.concatenate([np.stack(list(a.values())) for a in acts])

    a, b, c = actions(4), actions(4), actions(5)
    assert a.tobytes() == b.tobytes()
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_sphere_entry_times_by_hand():
    paths = np.array([
        [[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [10.0, 10.0, 0.0]],  # enters on the last leg
        [[0.0, 0.0, 0.0], [9.0, 0.0, 0.0], [0.0, 0.0, 0.0]],  # passes the sphere, leaves
        [[0.0, 0.0, 0.0], [0.0, 5.0, 0.0], [0.0, 0.0, 0.0]],  # never comes near
    ])
    centres = np.array([[10.0, 10.0, 0.0], [10.0, 0.0, 0.0], [10.0, 0.0, 0.0]])
    t = sphere_entry_times(paths, np.array([2.0, 1.0, 1.0]), centres, 2.0)
    np.testing.assert_allclose(t[:2], [(20.0 - 2.0) / 2.0, 8.0])
    assert t[2] == np.inf


def test_bad_arguments_and_act_before_reset():
    with pytest.raises(ValueError, match="unknown algorithm"):
        PlannerAgent("nope")
    with pytest.raises(ValueError, match="lookahead"):
        PlannerAgent(lookahead=0.0)
    with pytest.raises(ValueError, match="schedule_gain"):
        PlannerAgent(schedule_gain=1.5)
    with pytest.raises(TypeError, match="seed"):
        PlannerAgent(seed=3)
    with pytest.raises(RuntimeError, match="before reset"):
        PlannerAgent().act({"uav_0": np.zeros(30, np.float32)})
    with pytest.raises(ValueError, match=r"sync must be one of \(.*\), got 'late'"):
        PlannerAgent(sync="late")


def test_the_defaults_are_the_settings_the_comparison_flies():
    from agents.measuring.evaluate import EvaluationConfig

    agent = PlannerAgent("ga")
    settings = (agent.sync, agent.separation_margin, agent.timing, agent.repair_rounds)
    assert settings == ("consensus", 1.5, "window", 2)
    config = EvaluationConfig()
    assert settings == (config.planner_sync, config.planner_separation_margin,
                        config.planner_timing, config.planner_repairs)
    assert agent.planner_options == {}  # plan's Table 1 budget, as evaluate's 100 x 100


def test_planner_agent_with_its_defaults_flies_as_evaluate_does():
    from agents.acting.episodes import fly_episode, held_out_scenarios
    from agents.measuring.evaluate import EvaluationConfig, run_episode_record

    config = EvaluationConfig(agents=("ga",), episodes=1, planner_iterations=6,
                              planner_pop_size=10)
    record = run_episode_record(config, 0, "ga")
    scenario = held_out_scenarios("paper", config.seed, [0])[0]
    own = fly_episode(PlannerAgent("ga", iterations=6, pop_size=10), "paper", scenario,
                      seed=0, trajectory=True)
    del record["compute_time"], own["compute_time"]
    assert record == {"episode": 0, "agent": "ga", **own}


def test_a_repair_keeps_the_plan_options_out_of_the_algorithm(monkeypatch):
    import agents.acting.planner_agent as pa

    seen = []
    real = pa.repair_plan

    def spy(*args, **kw):
        seen.append(kw)
        return real(*args, **kw)

    monkeypatch.setattr(pa, "repair_plan", spy)
    env = U.parallel_env(preset="paper")
    env.reset(seed=4)
    agent = PlannerAgent("pso", speed_start="on_time", sync_rounds="once", protocol="paper",
                         variant="constriction", **SMALL_BUDGET)
    agent.reset(env, seed=0)
    assert agent.repair is not None and len(seen) == 1
    assert seen[0]["variant"] == "constriction"
    assert not {"speed_start", "sync_rounds", "protocol", "sync"} & set(seen[0])
    with pytest.raises(TypeError, match=r"unexpected keyword argument 'inertia'$"):
        PlannerAgent("pso", inertia=0.5, **SMALL_BUDGET).reset(env, seed=0)


@pytest.mark.parametrize("bad", [-0.5, float("nan"), float("inf"), True, "2"])
def test_separation_margin_is_validated(bad):
    with pytest.raises(ValueError, match="separation_margin must be a finite number >= 0"):
        PlannerAgent(separation_margin=bad)


def test_separation_margin_plans_with_a_larger_safe_distance(monkeypatch):
    import agents.acting.planner_agent as pa

    seen = []
    real = pa.plan_paths

    def spy(scenario, algorithm, **kw):
        seen.append(scenario)
        return real(scenario, algorithm, **kw)

    monkeypatch.setattr(pa, "plan_paths", spy)
    env = U.parallel_env(preset="paper")
    env.reset(seed=4)
    flown = env.unwrapped.scenario
    as_planned("gwo", separation_margin=2.5).reset(env, seed=0)
    as_planned("gwo").reset(env, seed=0)
    with_margin, without = seen
    assert with_margin.limits.safe_distance == flown.limits.safe_distance + 2.5
    assert without is flown
    # only the planner's copy changes: the env still judges the scenario's own distance
    assert env.unwrapped.scenario.limits.safe_distance == flown.limits.safe_distance
    assert np.array_equal(with_margin.starts, flown.starts)
    assert with_margin.limits.collision_distance == flown.limits.collision_distance


def test_window_timing_reaches_the_arrival_sphere_at_the_window_centre():
    env = U.parallel_env(preset="paper")
    env.reset(seed=4)
    s = env.unwrapped.scenario
    plain = as_planned("gwo", sync="consensus")
    plain.reset(env, seed=0)
    timed = as_planned("gwo", sync="consensus", timing="window")
    timed.reset(env, seed=0)
    assert np.array_equal(plain.plan.paths, timed.plan.paths)  # the same plan
    np.testing.assert_allclose(timed._speeds, window_speeds(plain.plan.paths,
                                                            plain._speeds, s))
    with pytest.raises(ValueError, match="timing must be one of"):
        PlannerAgent(timing="centre")


def _straight_paths(lengths):
    """Paths along +x from (10, 50, 50) of the given lengths to slots at their ends."""
    paths = np.zeros((len(lengths), 3, 3))
    for i, n in enumerate(lengths):
        paths[i, :, 0] = [10.0, 10.0 + n / 2, 10.0 + n]
        paths[i, :, 1] = 20.0 + 20.0 * i
        paths[i, :, 2] = 50.0
    return paths


def _scenario_for(paths, window):
    s = Scenario(
        lower=np.zeros(3), upper=np.full(3, 200.0),
        terrain=Terrain(base_height=0.0, peaks=np.zeros((0, 5))),
        starts=paths[:, 0], goals=paths[:, -1], start_headings=np.zeros(len(paths)),
        start_speeds=np.full(len(paths), 2.0), windows=np.tile(window, (len(paths), 1)),
    )
    return s


def test_window_speeds_by_hand():
    # arrival radius 2: the spheres are entered 2 before each path's end
    paths = _straight_paths([62.0, 42.0])  # entries at 60 and 40
    s = _scenario_for(paths, (19.0, 21.0))  # centre 20: speeds 3 and 2
    np.testing.assert_allclose(window_speeds(paths, np.ones(2), s), [3.0, 2.0])
    # centre 10: 60 / 10 = 6 is beyond v_max; the common time is 60 / 3 = 20
    s = _scenario_for(paths, (9.0, 11.0))
    np.testing.assert_allclose(window_speeds(paths, np.ones(2), s), [3.0, 2.0])
    # centre 60: 40 / 60 < v_min = 1; the common time is 40 / 1 = 40
    s = _scenario_for(paths, (59.0, 61.0))
    np.testing.assert_allclose(window_speeds(paths, np.ones(2), s), [1.5, 1.0])
    # no common time (60 / 3 = 20 > 4 / 1): as early as the long path can be
    paths = _straight_paths([62.0, 6.0])
    s = _scenario_for(paths, (9.0, 11.0))
    np.testing.assert_allclose(window_speeds(paths, np.ones(2), s), [3.0, 1.0])
