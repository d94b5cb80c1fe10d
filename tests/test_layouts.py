"""The named rows of the kernels' blocks (uav_timewindow_env.layouts): each table names
its rows in order, once, and every row has the source of its value."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import uav_timewindow_env as U
from baselines.planning import cost_kernels
from uav_timewindow_env import layouts
from uav_timewindow_env.core import limit_column


def test_rows_are_numbered_in_order_and_named_once():
    rows = layouts.Rows(first=3)
    assert (rows.row("a"), rows.row("b"), rows.rows(("c", "d")), rows.row("e")) == (3, 4, 5, 7)
    assert rows.names == ["a", "b", "c", "d", "e"]
    with pytest.raises(ValueError, match="row 'a' is already in this block"):
        rows.row("a")


def test_each_constant_is_its_rows_index():
    for prefix, names, first in (("S_", layouts.STATE_ROWS, 0), ("L_", layouts.LIMITS, 0),
                                 ("P_", layouts.REWARD_PARTS, 0)):
        for k, name in enumerate(names):
            assert getattr(layouts, prefix + name.upper()) == first + k, (prefix, name)
    assert layouts.FLOAT_ROWS[: len(layouts.STATE_ROWS)] == layouts.STATE_ROWS
    assert layouts.FLOAT_ROWS[layouts.F_ETA] == "eta"
    parts = layouts.FLOAT_ROWS[layouts.F_FIRST_PART:layouts.F_END_PARTS]
    assert parts == tuple(f"reward_{p}" for p in layouts.REWARD_PARTS)
    assert layouts.FLAG_ROWS[layouts.E_TRUNCATED] == "truncated"
    assert layouts.CORE_FLOATS == layouts.F_STEP_SEPARATION + 1
    assert layouts.CORE_FLAGS == layouts.E_OUT_OF_BOUNDS + 1


def test_every_weight_row_is_a_reward_weight_field():
    fields = {f.name for f in dataclasses.fields(U.RewardWeights)}
    assert set(layouts.WEIGHTS) <= fields
    assert layouts.WEIGHTS[: len(layouts.REWARD_PARTS)] == layouts.REWARD_PARTS


def test_the_limit_column_reads_each_row_from_the_scenario_or_its_uav_limits():
    s = U.make_config("random").sample(np.random.default_rng(4))
    column = dict(zip(layouts.LIMITS, limit_column(s), strict=True))
    assert column["dt"] == s.dt and column["max_steps"] == s.max_steps
    assert column["waiver_radius"] == s.separation_waiver_radius
    assert column["fitness_rate"] == s.mile_weight + (1 - s.mile_weight) * s.oil_per_mile
    assert column["max_turn"] == s.limits.max_turn and column["v_max"] == s.limits.v_max
    env = U.BatchedEnv([s])
    for name, value in column.items():
        assert env.core.limit_block[layouts.LIMITS.index(name), 0, 0] == value, name


def test_the_planners_limit_rows_come_from_uav_limits_or_are_derived():
    from baselines.planning.problem import PathProblem

    s = U.make_config("paper").sample(np.random.default_rng(0))
    lim = PathProblem(s)._limits
    assert lim[cost_kernels.LIM_TIME_STEP] == s.dt / 2
    assert lim[cost_kernels.LIM_TAN_CLIMB] == np.tan(s.limits.max_climb)
    assert lim[cost_kernels.LIM_SAFE_DISTANCE] == s.limits.safe_distance
    assert cost_kernels.CONSTRAINT_TERMS == ("terrain", "turn", "climb", "radius", "bounds",
                                             "window", "separation")
