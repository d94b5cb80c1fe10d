"""The failure classifier (agents.measuring.failures) against hand-made episodes, and
against flown ones: no cause exactly when the episode is an on-time success."""

from __future__ import annotations

import numpy as np
import pytest

from agents.acting.episodes import fly_episode, held_out_scenarios
from agents.acting.reference import StraightLineAgent
from agents.measuring.failures import (
    CAUSES,
    classify_episode,
    count_causes,
    primary_cause,
)

SCENARIO = held_out_scenarios("paper", 5, [0])[0]
N = SCENARIO.starts.shape[0]
LO, HI = SCENARIO.windows[0]


def straight_tracks(steps: int) -> np.ndarray:
    """``(steps + 1, U, 3)``: every UAV flies its start -> slot line in ``steps`` steps."""
    s = np.linspace(0.0, 1.0, steps + 1)[:, None, None]
    return SCENARIO.starts[None] + s * (SCENARIO.goals - SCENARIO.starts)[None]


def record(traj, statuses=None, times=None, seps=None):
    n = N
    return {"statuses": statuses or ["arrived"] * n,
            "arrival_times": times if times is not None else [0.5 * (LO + HI)] * n,
            "windows": SCENARIO.windows.tolist(),
            "min_separations": seps or [10.0] * n,
            "trajectory": np.asarray(traj).tolist()}


def test_an_on_time_episode_has_no_cause():
    causes = classify_episode(record(straight_tracks(40)), SCENARIO)
    assert causes == [] and primary_cause(causes) is None


def test_a_crash_is_located_where_the_uav_stopped():
    traj = straight_tracks(40)
    traj[6:, 2] = traj[5, 2]          # UAV 2 stops after step 5
    rec = record(traj, statuses=["arrived", "arrived", "crashed", "arrived"],
                 times=[39.0, 39.0, None, 39.0])
    (cause,) = classify_episode(rec, SCENARIO)
    assert cause["cause"] == "crash" and cause["uav"] == 2 and cause["step"] == 5
    assert cause["position"] == pytest.approx(traj[5, 2].round(3).tolist())


def test_a_separation_violation_names_the_pair_the_step_and_the_place():
    traj = straight_tracks(40)
    # at step 3, UAV 1 is put 3.0 away from UAV 0 along x (safe distance 4)
    traj[3, 1] = traj[3, 0] + np.array([3.0, 0.0, 0.0])
    rec = record(traj, seps=[3.0, 3.0, 10.0, 10.0])
    (cause,) = classify_episode(rec, SCENARIO)   # one pair, reported once
    assert cause["cause"] == "separation" and cause["pair"] == [0, 1]
    assert cause["step"] == 3 and cause["distance"] == pytest.approx(3.0)
    mid = traj[3, 0] + np.array([1.5, 0.0, 0.0])
    assert cause["position"] == pytest.approx(mid.round(3).tolist())
    assert cause["goal_distance"] == pytest.approx(
        float(np.linalg.norm(mid - SCENARIO.common_goal)), abs=1e-3)


def test_late_after_a_detour_late_and_early_are_told_apart():
    traj = straight_tracks(40)
    # UAV 0 flies out sideways and back: its length is straight + 2 * 20
    straight = float(np.linalg.norm(SCENARIO.goals[0] - SCENARIO.starts[0]))
    side = np.zeros((41, 3))
    side[:, 2] = 20.0 * np.sin(np.linspace(0.0, np.pi, 41))
    traj[:, 0] += side
    times = [HI + 3.0, HI + 1.0, LO - 2.0, 0.5 * (LO + HI)]
    causes = classify_episode(record(traj, times=times), SCENARIO)
    assert [c["cause"] for c in causes] == ["late_detour", "late", "early"]
    detour, late, early = causes
    assert detour["uav"] == 0 and detour["by"] == pytest.approx(3.0)
    flown = float(np.linalg.norm(np.diff(traj[:, 0], axis=0), axis=1).sum())
    assert detour["detour"] == pytest.approx(flown / straight, abs=1e-3) and flown / straight > 1.15
    assert late["uav"] == 1 and late["by"] == pytest.approx(1.0) and late["detour"] < 1.15
    assert early["uav"] == 2 and early["by"] == pytest.approx(2.0)


def test_causes_are_ordered_by_severity_and_counted_by_the_first():
    traj = straight_tracks(40)
    traj[11:, 3] = traj[10, 3]
    traj[3, 1] = traj[3, 0] + np.array([2.0, 0.0, 0.0])
    rec = record(traj, statuses=["arrived", "arrived", "arrived", "timeout"],
                 times=[HI + 1.0, 39.0, 39.0, None], seps=[2.0, 2.0, 10.0, 10.0])
    causes = classify_episode(rec, SCENARIO)
    assert [c["cause"] for c in causes] == ["timeout", "separation", "late"]
    assert primary_cause(causes) == "timeout"
    counts = count_causes([causes, [], []])
    assert counts["on_time"] == 2 and counts["timeout"] == 1
    assert list(counts) == ["on_time", *CAUSES] and sum(counts.values()) == 3


def test_a_record_without_trajectory_or_of_another_size_is_refused():
    rec = record(straight_tracks(40))
    with pytest.raises(ValueError, match="trajectory=True"):
        classify_episode({k: v for k, v in rec.items() if k != "trajectory"}, SCENARIO)
    with pytest.raises(ValueError, match="does not match"):
        classify_episode({**rec, "trajectory": straight_tracks(40)[:, :3].tolist()}, SCENARIO)


@pytest.mark.parametrize("k", range(6))
def test_flown_episodes_have_a_cause_exactly_when_they_are_not_on_time(k):
    scenario = held_out_scenarios("paper", 2024, [k])[0]
    rec = fly_episode(StraightLineAgent(), "paper", scenario, trajectory=True)
    causes = classify_episode(rec, scenario)
    assert (causes == []) == bool(rec["on_time"])
    for c in causes:
        if c["cause"] == "crash":
            assert rec["statuses"][c["uav"]] == "crashed"
