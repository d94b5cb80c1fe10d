"""The fuzz of the front doors (issue 20): a bounded number of generated cases through
every place where input enters (:mod:`agents.measuring.fuzz`), and one test for each edge
it found, at the module where the input enters."""

from __future__ import annotations

import math
from functools import partial

import numpy as np
import pytest

from agents.cli import main
from agents.cli.fuzz_door import cli_door
from agents.measuring.fuzz import DOORS, format_fuzz_report, run_fuzz
from uav_timewindow_env import BatchedEnv, ScenarioConfig, TerrainConfig, make_config
from uav_timewindow_env.scenario import MAX_UAVS
from uav_timewindow_env.terrain import MAX_PEAKS, MAX_TRIES

# the one finding the fuzz still makes, in a module this suite does not own the fix of:
# BatchedEnv's check_actions puts the array's repr, several lines long, in its message
KNOWN = "a message of several lines: actions must"


def _unknown(report):
    return [f for f in report.findings if not (f.door == "actions" and f.what.startswith(KNOWN)
                                               and f.case.startswith("BatchedEnv.step"))]


@pytest.mark.parametrize("door", DOORS)
def test_every_api_case_works_or_names_its_input(door):
    report = run_fuzz(150, seed=0, doors=(door,))
    assert report.tried == {door: 150}
    assert _unknown(report) == [], format_fuzz_report(report)


def test_every_cli_case_works_or_is_one_line_and_writes_nothing():
    report = run_fuzz(60, seed=0, doors=(), more={"cli": partial(cli_door, main=main)})
    assert report.tried == {"cli": 60}
    assert report.findings == [], format_fuzz_report(report)
    outcomes = [o for _, _, o in report.outcomes]
    assert "works" in outcomes and any(o.startswith("uav-tw ") for o in outcomes)


@pytest.mark.parametrize("actions", [np.zeros((4, 3)), np.zeros((2, 4, 3)),
                                     np.full((1, 4, 3), "a"), np.full((3, 4, 3), "a"),
                                     [[object()] * 3] * 4])
def test_batched_actions_of_the_wrong_shape_or_kind_are_one_line(actions):
    """The fuzz (seed 5) found numpy's multi-line repr of the given array in the message."""
    batch = BatchedEnv([make_config("paper").sample(np.random.default_rng(0))])
    batch.reset()
    with pytest.raises(ValueError, match=r"^actions must") as err:
        batch.step(actions)
    assert "\n" not in str(err.value)


def test_bench_soak_fuzz_prints_the_count_and_what_it_found(capsys):
    rc = main(["bench", "soak", "--fuzz", "10", "--seed", "3"])
    text = capsys.readouterr().out
    assert text.startswith("fuzz: 10 cases tried (scenario 2, make_config 2, reset 2,"
                           " actions 2, cli 2)")
    findings = text.count("FINDING")
    assert f"{findings} finding(s)" in text and rc == (1 if findings else 0)


def test_fuzz_full_goes_with_fuzz(capsys):
    assert main(["bench", "soak", "--fuzz-full"]) == 2
    assert "--fuzz-full goes with --fuzz N" in capsys.readouterr().err


# --------------------------------------------------------------------------- edges it found


@pytest.mark.parametrize("kwargs, match", [
    ({"base_height": None}, "base_height must be a finite number, got None"),
    ({"height_range": 14.0}, r"height_range must be finite with low <= high, got 14.0"),
    ({"height_range": []}, r"height_range must be finite with low <= high, got \[\]"),
    ({"spread_range": ("a", 2)}, "spread_range must be finite with low <= high"),
    ({"margin": "1"}, "margin must be a finite number >= 0, got '1'"),
    ({"n_peaks": 10**9}, f"n_peaks must be <= {MAX_PEAKS}, got {10**9}"),
    ({"max_tries": 10**12}, f"max_tries must be <= {MAX_TRIES}"),
])
def test_terrain_config_names_the_bad_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TerrainConfig(**kwargs)


@pytest.mark.parametrize("kwargs, match", [
    ({"goal": object()}, "goal must hold real numbers, got <object"),
    ({"lower": b"\x00"}, r"lower must hold real numbers, got b'\\x00'"),
    ({"lower": "abc"}, "lower must hold real numbers, got 'abc'"),
    ({"starts": [[1, 2, "x"]] * 4}, "starts must hold real numbers"),
    ({"windows": [[0, "late"]] * 4}, "windows must hold real numbers"),
    ({"start_z_range": 5}, "start_z_range must be finite with low <= high, got 5"),
    ({"start_z_range": (math.nan, 3)}, "start_z_range must be finite with low <= high"),
    ({"n_uavs": 10**6, "starts": None}, f"n_uavs must be <= {MAX_UAVS}, got {10**6}"),
    ({"max_tries": 10**12}, f"max_tries must be <= {MAX_TRIES}"),
    ({"graph": {}}, "graph must hold real numbers, got {}"),
    ({"graph": [[0, "a"], [1, 0]]}, "graph must hold real numbers"),
])
def test_scenario_config_names_the_bad_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ScenarioConfig(**kwargs)


def test_bounds_leave_room_for_what_the_tasks_use():
    assert ScenarioConfig(n_uavs=MAX_UAVS, starts=None, goal=None, goal_slot_radius=0)
    assert TerrainConfig(n_peaks=MAX_PEAKS, max_tries=MAX_TRIES)
    assert make_config("random", n_uavs=16, n_peaks=40).n_uavs == 16


def test_an_arrival_radius_that_reaches_the_goal_names_it():
    config = make_config("paper", arrival_radius=1e6)
    with pytest.raises(ValueError, match=r"arrival_radius=1e\+06 reaches from start 0 to its"
                                         r" goal slot"):
        config.sample(np.random.default_rng(0))
