"""agents.measuring.planner_scaling: the recipe at each size and that the budget per UAV
is kept (the evaluations grow exactly with the UAVs)."""

from __future__ import annotations

import numpy as np

from agents.measuring.planner_scaling import main, measure, scaling_config, scaling_markdown


def test_recipe_puts_the_slots_8_apart():
    for n, radius in ((4, 6.0), (8, 11.0), (16, 21.0), (32, 42.0)):
        cfg = scaling_config(n)
        assert (cfg.n_uavs, cfg.goal_slot_radius, cfg.nearest) == (n, radius, min(4, n - 1))
        s = cfg.sample(np.random.default_rng(0))
        gaps = np.linalg.norm(s.goals[:, None] - s.goals[None], axis=-1)
        gaps[np.diag_indices(n)] = np.inf
        assert gaps.min() >= 8.0
        assert tuple(cfg.upper) == (170.0, 170.0, 100.0)


def test_the_evaluations_grow_with_the_uavs_and_the_table_lists_them(capsys):
    rows = measure((2, 4), 1, 0, ("ga",))
    assert [r["n_uavs"] for r in rows] == [2, 4]
    assert rows[1]["evals"] == 2 * rows[0]["evals"]  # the same budget for every UAV
    assert all(r["plan_s"] > 0 and r["agent_s"] > 0 for r in rows)
    text = scaling_markdown(rows)
    assert "| ga |" in text and "2 UAVs | 4 UAVs" in text
    assert main(["--sizes", "2", "--scenarios", "0"]) == 2
    assert "error" in capsys.readouterr().err
