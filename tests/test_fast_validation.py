"""The one-pass validation of :class:`Scenario` and :class:`Terrain` (what a reset pays)
against the checks one by one (what names the error): for every value the two give the
same verdict, the same error and the same fields."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from uav_timewindow_env import Scenario, Terrain, make_config
from uav_timewindow_env.scenario import UAVLimits


def _outcome(make, force_slow: bool, monkeypatch, cls):
    with monkeypatch.context() as m:
        if force_slow:
            m.setattr(cls, "_fast_init" if cls is Scenario else "_fast", lambda self: False)
        try:
            obj = make()
        except (ValueError, TypeError) as exc:
            return type(exc), str(exc)
    return obj


def _same(a, b) -> None:
    if isinstance(a, tuple):
        assert a == b
        return
    assert not isinstance(b, tuple), b
    assert a == b
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape
            assert not x.flags.writeable and not y.flags.writeable
        else:
            assert type(x) is type(y)


def _base() -> dict:
    s = make_config("random", n_uavs=3).sample(np.random.default_rng(1))
    return {f.name: getattr(s, f.name) for f in dataclasses.fields(s)}


def _bad_scenarios():
    """``(label, field changes)``: each breaks one check, or none (the edges that pass)."""
    s = _base()
    starts, goals, windows = s["starts"].copy(), s["goals"].copy(), s["windows"].copy()
    ground = s["terrain"].height(starts[:, 0], starts[:, 1])
    lim = s["limits"]

    def with_(arr, index, value):
        out = np.array(arr)
        out[index] = value
        return out

    yield "as drawn", {}
    yield "nan start", {"starts": with_(starts, (1, 0), np.nan)}
    yield "inf goal", {"goals": with_(goals, (0, 2), np.inf)}
    yield "nan lower", {"lower": with_(s["lower"], 0, np.nan)}
    yield "lower above upper", {"lower": with_(s["lower"], 2, 200.0)}
    yield "start outside", {"starts": with_(starts, (0, 0), s["upper"][0] + 1)}
    yield "goal outside", {"goals": with_(goals, (2, 1), s["lower"][1] - 1)}
    yield "start in a mountain", {"starts": with_(starts, (1, 2), ground[1] - 1.0)}
    yield "start too low", {"starts": with_(starts, (1, 2), ground[1] + 0.5 * lim.min_height)}
    yield "start exactly min_height up", {"starts": with_(starts, (1, 2),
                                                          ground[1] + lim.min_height)}
    yield "window lo < 0", {"windows": with_(windows, (0, 0), -1.0)}
    yield "window lo > hi", {"windows": with_(windows, (2, 0), windows[2, 1] + 1)}
    yield "nan window", {"windows": with_(windows, (1, 1), np.nan)}
    yield "slow start", {"start_speeds": with_(s["start_speeds"], 0, lim.v_min - 0.1)}
    yield "fast start", {"start_speeds": with_(s["start_speeds"], 2, lim.v_max + 0.1)}
    yield "nan heading", {"start_headings": with_(s["start_headings"], 0, np.nan)}
    yield "starts too close", {"starts": with_(starts, 1, starts[0] + [lim.safe_distance / 2,
                                                                       0, 0])}
    yield "starts exactly safe apart", {"starts": with_(starts, 1, starts[0] + [
        lim.safe_distance, 0, 0])}
    yield "starts shape", {"starts": starts[:, :2]}
    yield "goals count", {"goals": goals[:2]}
    yield "windows shape", {"windows": windows[:, :1]}
    yield "common goal shape", {"common_goal": np.zeros(2)}
    yield "common goal nan", {"common_goal": np.array([np.nan, 0, 0])}
    yield "common goal None", {"common_goal": None}
    yield "adjacency None", {"adjacency": None}
    yield "adjacency unbalanced", {"adjacency": np.array([[0, 1, 1], [0, 0, 1], [1, 0, 0.0]])}
    yield "adjacency shape", {"adjacency": np.zeros((2, 2))}
    yield "dt 0", {"dt": 0.0}
    yield "dt int", {"dt": 2}
    yield "max_steps float", {"max_steps": 10.0}
    yield "max_steps numpy", {"max_steps": np.int64(12)}
    yield "arrival radius nan", {"arrival_radius": np.nan}
    yield "waiver < 0", {"separation_waiver_radius": -1.0}
    yield "mile weight 2", {"mile_weight": 2.0}
    yield "terrain not a Terrain", {"terrain": "hills"}
    yield "limits not UAVLimits", {"limits": {"v_min": 1}}
    yield "starts as lists", {"starts": starts.tolist(), "goals": goals.tolist()}
    yield "starts as strings", {"starts": [["1", "2", "30"]] * 3}
    yield "int limits", {"limits": UAVLimits(v_min=1, v_max=3)}


@pytest.mark.parametrize(("label", "changes"), list(_bad_scenarios()),
                         ids=[label for label, _ in _bad_scenarios()])
def test_one_pass_scenario_check_agrees_with_the_checks_one_by_one(label, changes,
                                                                   monkeypatch):
    kw = {**_base(), **changes}
    fast = _outcome(lambda: Scenario(**kw), False, monkeypatch, Scenario)
    slow = _outcome(lambda: Scenario(**kw), True, monkeypatch, Scenario)
    _same(fast, slow)


def test_the_edge_cases_take_the_fast_path(monkeypatch):
    """A drawn scenario, and the exact edges (exactly min_height up, exactly safe_distance
    apart), pass the one-pass check itself, not only the fallback."""
    calls = []
    real = Scenario._checked_init
    monkeypatch.setattr(Scenario, "_checked_init",
                        lambda self: (calls.append(1), real(self))[1])
    for label, changes in _bad_scenarios():
        if label in ("as drawn", "starts exactly safe apart", "adjacency None",
                     "common goal None", "starts as lists", "dt int"):
            Scenario(**{**_base(), **changes})
    assert calls == []


def _bad_terrains():
    peaks = make_config("paper").sample(np.random.default_rng(0)).terrain.peaks

    def with_(index, value):
        out = np.array(peaks)
        out[index] = value
        return out

    yield "as drawn", 0.0, peaks
    yield "flat", 1.5, np.zeros((0, 5))
    yield "int base", 2, peaks
    yield "bool base", True, peaks
    yield "nan base", np.nan, peaks
    yield "string base", "1.0", peaks
    yield "nan peak", 0.0, with_((0, 1), np.nan)
    yield "negative height", 0.0, with_((1, 2), -1.0)
    yield "zero height", 0.0, with_((1, 2), 0.0)
    yield "zero spread", 0.0, with_((2, 3), 0.0)
    yield "negative spread", 0.0, with_((2, 4), -2.0)
    yield "shape", 0.0, peaks[:, :4]
    yield "1-d", 0.0, peaks[0]
    yield "lists", 0.0, peaks.tolist()
    yield "strings", 0.0, [["1", "2", "3", "4", "5"]]


@pytest.mark.parametrize(("label", "base", "peaks"), list(_bad_terrains()),
                         ids=[label for label, *_ in _bad_terrains()])
def test_one_pass_terrain_check_agrees_with_the_checks_one_by_one(label, base, peaks,
                                                                  monkeypatch):
    fast = _outcome(lambda: Terrain(base, peaks), False, monkeypatch, Terrain)
    slow = _outcome(lambda: Terrain(base, peaks), True, monkeypatch, Terrain)
    _same(fast, slow)
    if not isinstance(fast, tuple):
        np.testing.assert_array_equal(fast._kernel_peaks[0], fast.peaks)
        assert fast._kernel_peaks.flags.writeable and fast._kernel_base[0] == fast.base_height
