"""Eqs 18-20 (the paper's time adjustment) against hand-computed rounds."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.planning.time_sync import adjust_speeds, flight_time_error, flight_time_spread
from uav_timewindow_env.graph import complete_graph, ring_graph


def test_one_round_on_a_four_uav_ring_matches_hand_computation():
    # ring: UAV i hears UAV i+1. miles 60, 80, 70, 90 at speed 2 -> t = 30, 40, 35, 45
    miles = np.array([60.0, 80.0, 70.0, 90.0])
    v, t, b = adjust_speeds(miles, np.full(4, 2.0), ring_graph(4), 1.0, 3.0)
    # UAV0: 30 < 40 -> b = 0.75, v = 1.5, t = 40; UAV1: 40 > 35 -> b = 1
    # UAV2: 35 < 45 -> b = 7/9, v = 14/9, t = 45; UAV3: 45 > 30 -> b = 1
    np.testing.assert_allclose(b, [0.75, 1.0, 35 / 45, 1.0])
    np.testing.assert_allclose(v, [1.5, 2.0, 14 / 9, 2.0])
    np.testing.assert_allclose(t, [40.0, 40.0, 45.0, 45.0])


def test_repeated_rounds_converge_to_the_latest_time():
    miles = np.array([60.0, 80.0, 70.0, 90.0])
    v = np.full(4, 2.0)
    expected = [[40, 40, 45, 45], [40, 45, 45, 45], [45, 45, 45, 45], [45, 45, 45, 45]]
    for want in expected:
        v, t, _ = adjust_speeds(miles, v, ring_graph(4), 1.0, 3.0)
        np.testing.assert_allclose(t, want)
    assert flight_time_error(t) == 0.0


def test_speed_limit_clips_and_leaves_an_error():
    # UAV0 would need v = 10/40 = 0.25 < v_min = 1 to wait for UAV1: clipped to 1 -> t = 10
    v, t, b = adjust_speeds(np.array([10.0, 80.0]), np.array([1.0, 2.0]), ring_graph(2), 1.0, 3.0)
    np.testing.assert_allclose(b, [0.25, 1.0])
    np.testing.assert_allclose(v, [1.0, 2.0])
    np.testing.assert_allclose(t, [10.0, 40.0])


def test_complete_graph_waits_for_the_slowest_neighbour():
    v, t, _ = adjust_speeds(np.array([30.0, 40.0, 50.0]), np.full(3, 2.0), complete_graph(3),
                            0.5, 3.0)
    np.testing.assert_allclose(t, [25.0, 25.0, 25.0])
    np.testing.assert_allclose(v, [1.2, 1.6, 2.0])


@pytest.mark.parametrize(
    ("times", "error", "spread"),
    [([1.0, 2.0, 4.0], (1 + 3 + 2) / 3, 3.0), ([5.0], 0.0, 0.0), ([2.0, 2.0], 0.0, 0.0)],
)
def test_flight_time_error_is_the_mean_pairwise_difference(times, error, spread):
    assert flight_time_error(times) == pytest.approx(error)
    assert flight_time_spread(times) == pytest.approx(spread)
