"""On-time success, the window summary and the Wilson interval, against hand-made
episodes and hand-computed values; the evaluation records that carry them."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import binomtest

from uav_timewindow_env.metrics import (
    in_window,
    on_time_success,
    timing_summary,
    wilson_interval,
)

WINDOWS = [(42.0, 44.0)] * 4
ARRIVED = ["arrived"] * 4
SEPARATED = [7.0, 6.5, 4.0, 9.0]  # safe distance 4: 4.0 itself is not a violation


def test_on_time_when_everything_holds():
    times = [42.0, 43.1, 44.0, 42.5]  # both window ends count as inside
    assert on_time_success(ARRIVED, times, WINDOWS, SEPARATED, 4.0)


def test_one_uav_a_hundredth_outside_is_not_on_time():
    assert not on_time_success(ARRIVED, [43.0, 43.0, 44.01, 43.0], WINDOWS, SEPARATED, 4.0)
    assert not on_time_success(ARRIVED, [41.99, 43.0, 43.0, 43.0], WINDOWS, SEPARATED, 4.0)


def test_one_failed_uav_is_not_on_time():
    statuses = ["arrived", "crashed", "arrived", "arrived"]
    assert not on_time_success(statuses, [43.0, None, 43.0, 43.0], WINDOWS, SEPARATED, 4.0)
    # a timeout has no arrival either
    statuses = ["arrived", "arrived", "timeout", "arrived"]
    assert not on_time_success(statuses, [43.0, 43.0, None, 43.0], WINDOWS, SEPARATED, 4.0)


def test_a_separation_violation_is_not_on_time():
    close = [7.0, 3.99, 3.99, 9.0]
    assert not on_time_success(ARRIVED, [43.0] * 4, WINDOWS, close, 4.0)


def test_per_uav_windows():
    windows = [(10.0, 11.0), (20.0, 21.0)]
    assert on_time_success(["arrived"] * 2, [10.5, 20.5], windows, [5.0, 5.0], 4.0)
    # each UAV is judged by its own window, not by the other's
    assert not on_time_success(["arrived"] * 2, [20.5, 10.5], windows, [5.0, 5.0], 4.0)
    assert in_window([20.5, 10.5], windows) == [False, False]


def test_timing_summary_by_hand():
    inside, err = timing_summary([42.5, None, 45.0, 43.0], WINDOWS)
    assert inside == 2
    assert err == pytest.approx((0.5 + 2.0 + 0.0) / 3.0)
    assert timing_summary([None, None], WINDOWS[:2]) == (0, None)


def test_wilson_interval_by_hand():
    # 8 of 10, z = 1.96: (0.8 + 0.19207 -+ 1.96 sqrt(0.016 + 0.0096037)) / 1.38415
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.49016, abs=1e-4)
    assert hi == pytest.approx(0.94331, abs=1e-4)
    assert wilson_interval(0, 20)[0] == 0.0
    assert wilson_interval(20, 20)[1] == 1.0
    assert all(math.isnan(v) for v in wilson_interval(0, 0))


@pytest.mark.parametrize("k, n", [(0, 7), (3, 7), (6, 100), (93, 100), (100, 100)])
def test_wilson_interval_matches_scipy(k, n):
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    assert wilson_interval(k, n) == pytest.approx((ci.low, ci.high), abs=1e-12)


def test_wilson_interval_refuses_impossible_counts():
    with pytest.raises(ValueError, match="successes must lie in"):
        wilson_interval(11, 10)


def test_episode_records_carry_arrivals_windows_and_on_time():
    from agents.acting.episodes import fly_episode, held_out_scenarios
    from agents.acting.reference import StraightLineAgent

    scenarios = held_out_scenarios("paper", 2024, range(6))
    seen = set()
    for s in scenarios:
        rec = fly_episode(StraightLineAgent(), "paper", s)
        assert rec["windows"] == s.windows.tolist()
        assert len(rec["arrival_times"]) == len(rec["statuses"]) == 4
        for status, t in zip(rec["statuses"], rec["arrival_times"], strict=True):
            assert (t is None) == (status != "arrived")
        # the headline recomputed from the record alone
        again = on_time_success(rec["statuses"], rec["arrival_times"], rec["windows"],
                                rec["min_separations"], s.limits.safe_distance)
        assert rec["on_time"] == again
        assert rec["in_window"] == sum(in_window(rec["arrival_times"], rec["windows"]))
        seen.add(rec["on_time"])
    assert seen == {True, False}  # the six episodes hold both outcomes


def test_best_model_is_chosen_by_on_time_success():
    from agents.training.ppo import evaluation_score

    early = {"on_time_rate": 0.10, "in_window_share": 0.60, "centre_error": 1.2,
             "success_rate": 0.95}
    on_time = {"on_time_rate": 0.50, "in_window_share": 0.55, "centre_error": 2.0,
               "success_rate": 0.60}
    assert evaluation_score(on_time) > evaluation_score(early)
    closer = dict(on_time, centre_error=0.5)
    assert evaluation_score(closer) > evaluation_score(on_time)
    nobody = dict(on_time, centre_error=np.nan)
    assert evaluation_score(nobody) < evaluation_score(on_time)
