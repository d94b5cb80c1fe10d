"""Shared helpers for the test suite.

The builders are exposed as session-scoped fixtures that return plain functions, so they
can be used from hypothesis tests (no function-scoped fixture health-check problems).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, settings
from optional_deps import MISSING, require

import uav_timewindow_env as U
from uav_timewindow_env import Scenario, Terrain, UAVLimits

settings.register_profile(
    "suite",
    max_examples=25,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    derandomize=False,
)
settings.load_profile("suite")


def flat() -> Terrain:
    """Flat ground at height 0."""
    return Terrain(base_height=0.0, peaks=np.zeros((0, 5)))


def build_scenario(
    starts: Any,
    goals: Any,
    *,
    headings: Any = None,
    speeds: Any = None,
    windows: Any = None,
    terrain: Terrain | None = None,
    limits: UAVLimits | None = None,
    lower: Any = (0.0, 0.0, 0.0),
    upper: Any = (100.0, 100.0, 100.0),
    **kwargs: Any,
) -> Scenario:
    """A concrete :class:`Scenario` with sensible defaults.

    Headings default to the horizontal direction toward the goal, speeds to ``v_mid``,
    windows to ``[0, 1000]``, terrain to flat ground, graph to the ring.
    """
    starts = np.asarray(starts, dtype=np.float64)
    goals = np.asarray(goals, dtype=np.float64)
    n = starts.shape[0]
    limits = UAVLimits() if limits is None else limits
    if headings is None:
        rel = goals - starts
        headings = np.arctan2(rel[:, 1], rel[:, 0])
    if speeds is None:
        speeds = np.full(n, 0.5 * (limits.v_min + limits.v_max))
    if windows is None:
        windows = np.tile([0.0, 1000.0], (n, 1))
    return Scenario(
        lower=np.asarray(lower, dtype=np.float64),
        upper=np.asarray(upper, dtype=np.float64),
        terrain=flat() if terrain is None else terrain,
        starts=starts,
        goals=goals,
        windows=np.asarray(windows, dtype=np.float64),
        start_headings=np.asarray(headings, dtype=np.float64),
        start_speeds=np.asarray(speeds, dtype=np.float64),
        limits=limits,
        **kwargs,
    )


def env_for(scenario: Scenario, **kwargs: Any):
    """A PettingZoo env reset onto ``scenario``; returns ``(env, obs, infos)``."""
    env = U.parallel_env(preset="random", n_uavs=scenario.n_uavs, **kwargs)
    obs, infos = env.reset(options={"scenario": scenario})
    return env, obs, infos


def const_actions(agents: list[str], action: Any) -> dict[str, np.ndarray]:
    """The same action for every agent."""
    a = np.asarray(action, dtype=np.float32)
    return {agent: a.copy() for agent in agents}


def outputs_equal(a: Any, b: Any) -> bool:
    """Bit-for-bit equality of (nested) env outputs: dicts, lists, arrays, floats, None."""
    if isinstance(a, dict):
        return (
            isinstance(b, dict)
            and list(a.keys()) == list(b.keys())
            and all(outputs_equal(a[k], b[k]) for k in a)
        )
    if isinstance(a, (list, tuple)):
        return (
            isinstance(b, type(a))
            and len(a) == len(b)
            and all(outputs_equal(x, y) for x, y in zip(a, b, strict=True))
        )
    if isinstance(a, np.ndarray):
        return (
            isinstance(b, np.ndarray)
            and a.dtype == b.dtype
            and a.shape == b.shape
            and a.tobytes() == b.tobytes()
        )
    if isinstance(a, float):
        if not isinstance(b, float):
            return False
        if math.isnan(a):
            return math.isnan(b)
        return a == b
    return type(a) is type(b) and a == b


@pytest.fixture(scope="session")
def make_scenario() -> Callable[..., Scenario]:
    return build_scenario


@pytest.fixture(scope="session")
def flat_terrain() -> Callable[[], Terrain]:
    return flat


@pytest.fixture(scope="session")
def same_actions() -> Callable[[list[str], Any], dict[str, np.ndarray]]:
    return const_actions


@pytest.fixture(scope="session")
def equal_outputs() -> Callable[[Any, Any], bool]:
    return outputs_equal


@pytest.fixture(scope="session")
def make_env() -> Callable[..., Any]:
    return env_for


@pytest.fixture(autouse=True)
def _rllib_tests_need_rllib(request) -> None:
    """A test marked ``rllib`` needs ``ray[rllib]`` and torch, checked when it runs (not at
    import: the first CI venv, built without them, collects such files and deselects
    their tests)."""
    if request.node.get_closest_marker("rllib") is not None:
        require("ray.rllib", "rllib")
        require("torch", "rllib")


@pytest.fixture(scope="module")
def local_ray():
    """A local Ray instance on two CPUs for the tests of one module (``rllib`` tests)."""
    import ray

    ray.init(num_cpus=2, include_dashboard=False, logging_level="ERROR", log_to_driver=False)
    yield
    ray.shutdown()


@pytest.fixture(autouse=True)
def _marl_tests_need_marl(request) -> None:
    """A test marked ``marl`` needs torchrl, tensordict and benchmarl (the ``marl`` extra),
    checked when it runs, as for ``rllib``: the other CI venvs collect such files and
    deselect their tests."""
    if request.node.get_closest_marker("marl") is not None:
        for module in ("torch", "tensordict", "torchrl", "benchmarl"):
            require(module, "marl")


def pytest_terminal_summary(terminalreporter) -> None:
    """Name every optional dependency that was missing (:func:`optional_deps.require`),
    so that a skip for one is never silent."""
    if MISSING:
        terminalreporter.section("optional dependencies not installed: their tests skipped")
        for module, extra in sorted(MISSING.items()):
            terminalreporter.write_line(f"{module} (pip install 'uav-timewindow[{extra}]')")
