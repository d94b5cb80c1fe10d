"""What the figures say, read back from their matplotlib artists: one colour per UAV for
its line, start and goal markers in every panel (plans, flown trajectories, render
frames), the key, the clearance profile, and titles that name the right scenario, run
count and protocol."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.colors import to_rgba

from agents.acting.reference import StraightLineAgent, run_episode
from baselines.paper import figures as F
from baselines.paper.experiment import ExperimentConfig, run_one, scenario_for_run
from uav_timewindow_env import parallel_env
from uav_timewindow_env.infos import status_name
from uav_timewindow_env.rendering import UAV_COLOURS, uav_colour

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


@pytest.fixture(scope="module")
def plan_records():
    """Two algorithms' tiny plans of one scenario (seed 3), as ``uav-tw plan`` makes."""
    config = ExperimentConfig(runs=1, algorithms=("ga", "pso"), seed=3, iterations=3,
                              pop_size=8)
    return config, [run_one(config, 0, alg) for alg in config.algorithms]


def _by_gid(fig, gid: str) -> list:
    return [a for ax in fig.axes for a in ax.get_children() if a.get_gid() == gid]


def _colour(artist) -> tuple:
    if hasattr(artist, "get_facecolor") and not hasattr(artist, "get_xdata"):
        face = np.atleast_2d(artist.get_facecolor())
        assert face.shape[0] == 1, "one marker per UAV artist"
        return tuple(face[0])
    return to_rgba(artist.get_color())


def _legend_texts(fig) -> list[str]:
    return [t.get_text() for ax in fig.axes if ax.get_legend() for t in
            ax.get_legend().get_texts()]


def test_paths_figure_gives_each_uav_one_colour_for_line_start_and_goal(plan_records):
    config, records = plan_records
    scenario = scenario_for_run(config.seed, 0)
    fig = F.paths_figure(records, config.algorithms, scenario, config)
    n = scenario.n_uavs
    panels_with_paths = 2 * len(config.algorithms)  # the 3D view and the top view
    for u in range(n):
        want = to_rgba(uav_colour(u))
        lines, starts, goals = (_by_gid(fig, f"{k} {u}") for k in ("path", "start", "goal"))
        assert len(lines) == len(starts) == len(goals) == panels_with_paths
        for artist in (*lines, *starts, *goals, *_by_gid(fig, f"clearance {u}")):
            assert _colour(artist) == pytest.approx(want), (u, artist)
    assert len({to_rgba(uav_colour(u)) for u in range(n)}) == n  # the UAVs differ
    # the markers sit where they claim: the start at the path's first point, the goal
    # star on the UAV's slot (top view: x, y)
    top = next(ax for ax in fig.axes if ax.get_title().startswith("top view"))
    paths = np.asarray(records[0]["paths"])
    for u in range(n):
        (start,) = [a for a in top.get_children() if a.get_gid() == f"start {u}"]
        (goal,) = [a for a in top.get_children() if a.get_gid() == f"goal {u}"]
        np.testing.assert_allclose(start.get_offsets()[0], paths[u, 0, :2])
        np.testing.assert_allclose(goal.get_offsets()[0], scenario.goals[u, :2])


def test_paths_figure_has_one_key_for_uavs_markers_and_h_min(plan_records):
    config, records = plan_records
    scenario = scenario_for_run(config.seed, 0)
    fig = F.paths_figure(records, config.algorithms, scenario, config)
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    assert len(legends) == 1
    key = legends[0]
    texts = [t.get_text() for t in key.get_texts()]
    assert texts == [f"UAV {u + 1}" for u in range(scenario.n_uavs)] + [
        "start", "goal slot", "H_min (Eq 6)"]
    for u, handle in enumerate(key.legend_handles[: scenario.n_uavs]):
        assert to_rgba(handle.get_color()) == to_rgba(uav_colour(u))
    markers = {t: h.get_marker() for t, h in zip(texts, key.legend_handles, strict=True)}
    assert markers["start"] == "o" and markers["goal slot"] == "*"
    assert fig.get_suptitle() == "Planned paths (seed 3; paper protocol, sync paper)"


def test_clearance_profile_is_height_above_terrain_along_the_distance_flown():
    ground = SimpleNamespace(terrain=SimpleNamespace(height=lambda x, y: 2.0 + 0 * x))
    # (0,0,10) -> (3,4,10): 5 long; -> (3,4,20): 10 long; the last point repeated (a
    # flown trail after its end)
    path = np.array([[0, 0, 10], [3, 4, 10], [3, 4, 20], [3, 4, 20]], dtype=float)
    s, clear = F.clearance_profile(ground, path, n=4)
    np.testing.assert_allclose(s, [0, 5, 10, 15])
    np.testing.assert_allclose(clear, [8, 8, 13, 18])


def test_titles_name_the_scenario_the_runs_and_the_protocol(plan_records):
    config, records = plan_records
    assert F.scene_label(config) == "seed 3; paper protocol, sync paper"
    sweep = ExperimentConfig(runs=20, seed=0, protocol="joint")
    assert F.scene_label(sweep) == "run 0 of 20, seed 0; joint protocol"
    # a reading other than a preset is spelled out, with every axis that is not the default
    reading = ExperimentConfig(runs=400, speed_start="v_mid", sync_rounds="once",
                               n_waypoints=1)
    assert F.scene_label(reading) == ("run 0 of 400, seed 0; paper protocol, speeds v_mid,"
                                      " Eqs 18-20 once, 1 waypoint")
    other = ExperimentConfig(runs=1, sync="consensus", scenario="fixed", goal_slot_radius=0.0,
                             n_waypoints=2)
    assert F.scene_label(other) == ("seed 0; paper protocol, sync consensus, fixed scenario,"
                                    " one goal point, 2 waypoints")
    carry_fixed = ExperimentConfig(runs=1, sync_rounds="fixed_point", goal_slot_radius=3.0)
    assert F.protocol_label(carry_fixed) == ("paper protocol, speeds carry, Eqs 18-20 to their"
                                             " fixed point, goal slot radius 3")
    fig3 = F.fitness_figure(records, config.algorithms, config)
    fig4 = F.flight_time_figure(records, config.algorithms, config)
    for fig in (fig3, fig4):
        title = fig.get_suptitle()
        assert "(seed 3; paper protocol, sync paper)" in title and "run 0" not in title
        for u in range(4):
            (line, *_) = _by_gid(fig, f"history {u}")
            assert to_rgba(line.get_color()) == to_rgba(uav_colour(u))
        assert _legend_texts(fig) == [f"UAV {u + 1}" for u in range(4)]
        # no title runs past the figure's edges (fig4's was clipped on both sides)
        fig.canvas.draw()
        box = fig._suptitle.get_window_extent()
        assert box.x0 >= 0 and box.x1 <= fig.bbox.x1, title
    # fig3 says what moves the curves
    caption = fig3._supxlabel.get_text()
    assert "re-scores" in caption and "can rise" in caption
    runs = [{**r, "run": k} for k in range(3) for r in records]
    fig6 = F.boxplot_figure(runs, config.algorithms, ExperimentConfig(runs=3, seed=3))
    assert fig6.get_suptitle() == "Over 3 runs (seed 3; paper protocol, sync paper)"
    unfinished = F.boxplot_figure(runs[:-1], config.algorithms, ExperimentConfig(runs=3))
    assert unfinished.get_suptitle().startswith("Over 2-3 runs")
    labels = [t.get_text() for t in unfinished.axes[0].get_xticklabels()]
    assert labels == ["GA\n(3 runs)", "PSO\n(2 runs)"]


def test_failed_uavs_get_a_cross_in_their_colour_where_they_ended(plan_records):
    config, records = plan_records
    scenario = scenario_for_run(config.seed, 0)
    paths = np.asarray(records[0]["paths"])
    fig = F.path_rows_figure(scenario, [(paths, "flown")], "t",
                             failed=[[False, True, False, False]])
    crosses = _by_gid(fig, "failed 1")
    assert len(crosses) == 2 and not _by_gid(fig, "failed 0")
    for cross in crosses:
        assert _colour(cross) == pytest.approx(to_rgba(uav_colour(1)))
    assert "failed here" in _legend_texts(fig)


def test_render_frame_labels_every_uav_and_marks_the_one_that_crashed():
    env = parallel_env(config="paper", render_mode="rgb_array")
    infos = run_episode(env, StraightLineAgent(), seed=0)  # uav_2 crashes (the CLI's demo)
    assert status_name(infos["uav_2"]) == "crashed"
    env.render()
    renderer = env.unwrapped._renderer
    fig = renderer.fig
    artists = {a.get_gid(): a for a in renderer.ax.get_children() if a.get_gid()}
    for u in range(4):
        want = to_rgba(UAV_COLOURS[u])
        for kind in ("path", "start", "goal"):
            assert _colour(artists[f"{kind} {u}"]) == pytest.approx(want), (kind, u)
    crosses = [g for g in artists if g.startswith("failed")]
    assert crosses == ["failed 2"]
    cross = artists["failed 2"]
    assert _colour(cross) == pytest.approx(to_rgba(UAV_COLOURS[2]))
    end = np.array(env.unwrapped._trails)[-1, 2]
    np.testing.assert_allclose([c[0] for c in cross._offsets3d], end)
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    assert texts[:4] == [f"uav_{u}: {status_name(infos[f'uav_{u}'])}"
                         + (f" at {infos[f'uav_{u}']['arrival_time']:.1f} s"
                            if math.isfinite(infos[f"uav_{u}"]["arrival_time"]) else "")
                         for u in range(4)]
    assert texts[4:] == ["start", "goal slot", "now", "failed here"]
    assert "failed 1" in renderer.ax.get_title()
    frame = env.render()  # a second frame replaces the cross, not adds one
    assert frame.ndim == 3
    assert [a.get_gid() for a in renderer.ax.get_children()].count("failed 2") == 1
    env.close()
