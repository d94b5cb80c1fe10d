"""uav-tw leaderboard: the per-task episode counts, the refusals (unknown task, bad count,
a folder that holds no policy), one resumable evaluation per (task, agent) on the task's
held-out seed, the tables and the Friedman test across the tasks."""

from __future__ import annotations

import json
import shlex

import numpy as np
import pytest
from scipy import stats

from agents.cli import main
from agents.measuring.leaderboard import (
    LeaderboardConfig,
    episode_counts,
    friedman_across_tasks,
    group_rates,
    leaderboard_entries,
    run_leaderboard,
)
from baselines.paper.experiment import friedman, friedman_matrix
from baselines.runs.worker_pool import SweepInterrupted
from uav_timewindow_env import TASKS

TINY = ["--planner-iterations", "2", "--planner-pop-size", "4", "--ppo", "",
        "--generalist", ""]


def test_episode_counts_take_a_default_and_per_task_overrides():
    tasks = ("paper", "swarm8", "swarm32")
    assert episode_counts("30,swarm32=4", tasks) == {"paper": 30, "swarm8": 30, "swarm32": 4}
    assert episode_counts("paper=1,swarm8=2,swarm32=3", tasks) == {
        "paper": 1, "swarm8": 2, "swarm32": 3}
    for text, message in [("0", "N >= 1"), ("3,bogus=2", "unknown task 'bogus'"),
                          ("swarm8=2", "no count for"), ("3,paper=1,paper=2", "twice"),
                          ("3,4", "one default"), ("x", "expected N or task=N")]:
        with pytest.raises(ValueError, match=message):
            episode_counts(text, tasks)


@pytest.mark.parametrize("kwargs, message", [
    ({"tasks": ("paper", "bogus")}, "tasks: unknown task 'bogus'"),
    ({"tasks": ()}, "at least one task"),
    ({"tasks": ("paper", "paper")}, "must not repeat"),
    ({"planner_episodes": "10,bogus=3"}, "planner_episodes: unknown task 'bogus'"),
    ({"episodes": "0"}, "episodes: expected N or task=N with N >= 1"),
    ({"planners": ("ga", "nope")}, "planners: unknown planner 'nope'"),
    ({"ppo": "runs/ppo_{task}"}, "ppo must hold {task} and {seed}"),
    ({"ppo_seeds": (0, 0)}, "ppo_seeds must not repeat"),
    ({"planner_pop_size": 2}, "planner_pop_size must be >= 3"),
])
def test_bad_settings_are_refused_naming_them(kwargs, message):
    with pytest.raises(ValueError, match=message):
        LeaderboardConfig(**{"ppo": "", "generalist": "", **kwargs})


def test_a_policy_folder_that_holds_no_policy_is_refused_a_missing_one_is_listed(tmp_path):
    pattern = str(tmp_path / "ppo_{task}_s{seed}")
    (tmp_path / "ppo_paper_s1").mkdir()  # there, but nothing trained in it
    with pytest.raises(ValueError, match=r"paper/ppo_s1: agent 'ppo=.*ppo_paper_s1'.*model\.zip"
                                         r" not found"):
        LeaderboardConfig(tasks=("paper",), ppo=pattern, ppo_seeds=(0, 1), generalist="")
    with pytest.raises(ValueError, match=r"paper/generalist: .*not a trained PPO folder"):
        LeaderboardConfig(tasks=("paper",), ppo="", generalist=str(tmp_path / "ppo_paper_s1"))
    config = LeaderboardConfig(tasks=("paper",), ppo=pattern, ppo_seeds=(0,),
                               generalist=str(tmp_path / "mix"))
    entries = {e.name: e for e in leaderboard_entries(config)}
    assert entries["ppo_s0"].spec is None and entries["generalist"].spec is None
    assert entries["ppo_s0"].train == (f"uav-tw train --task paper --seed 0 --out"
                                       f" {tmp_path / 'ppo_paper_s0'}")


def _exit_code(argv):
    try:
        return main(argv)
    except SystemExit as exc:  # argparse's refusal
        return exc.code


def test_the_cli_refuses_bad_tasks_and_counts_in_one_line(tmp_path, capsys):
    for argv, message in [
        (["--tasks", "paper,bogus"], "argument --tasks: invalid choice(s) ['bogus']"),
        (["--planner-episodes", "5,swarm99=1"], "planner_episodes: unknown task 'swarm99'"),
        (["--ppo", str(tmp_path / "p_{task}")], "ppo must hold {task} and {seed}"),
        (["--workers", "0"], "argument --workers: expected an integer >= 1"),
    ]:
        assert _exit_code(["leaderboard", *TINY[:4], *argv, "--out", str(tmp_path / "lb")]) == 2
        err = capsys.readouterr().err
        assert message in err, err
        assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "lb").exists()


def test_every_agent_flies_its_tasks_held_out_set_and_a_rerun_resumes(tmp_path, capsys):
    out = tmp_path / "lb"
    config = LeaderboardConfig(tasks=("paper", "staggered"), episodes="3,staggered=2",
                               planner_episodes="1", planners=("ga", "pso"), ppo="",
                               generalist="", planner_iterations=2, planner_pop_size=4)
    rows = run_leaderboard(config, out, progress=False)
    assert [(r["task"], r["name"], r["episodes"]) for r in rows] == [
        ("paper", "straight", 3), ("paper", "ga", 1), ("paper", "pso", 1),
        ("staggered", "straight", 2), ("staggered", "ga", 1), ("staggered", "pso", 1)]
    stored = json.loads((out / "staggered" / "ga" / "config.json").read_text())
    assert stored["seed"] == TASKS["staggered"].held_out_seed  # the task's own held-out set
    assert stored["preset"] == "staggered" and stored["planner_iterations"] == 2
    assert stored["planner_pop_size"] == 4
    assert stored["agents"] == ["ga"]
    table = (out / "staggered.md").read_text()
    assert "held-out seed 2401" in table
    assert "| straight | 2 |" in table and "| ga | 1 |" in table
    summary = (out / "summary.md").read_text()
    assert "| straight | " in summary and "(3) | " in summary
    assert "Friedman test across 2 tasks" in summary
    assert "Compute per episode (seconds of planning and acting):" in summary
    lines = (out / "paper" / "straight" / "episodes.jsonl").read_text().splitlines()
    again = run_leaderboard(config, out, progress=False)  # resumes: nothing flown again
    assert (out / "paper" / "straight" / "episodes.jsonl").read_text().splitlines() == lines
    assert [r["on_time_rate"] for r in again] == [r["on_time_rate"] for r in rows]
    more = LeaderboardConfig(**{**config.to_json(), "tasks": ("paper", "staggered"),
                                "planners": ("ga", "pso"), "ppo_seeds": (0, 1, 2),
                                "episodes": "4,staggered=2"})
    extended = run_leaderboard(more, out, progress=False)  # extends to a 4th episode
    assert extended[0]["episodes"] == 4
    assert (out / "paper" / "straight" / "episodes.jsonl").read_text().splitlines()[
        : len(lines)] == lines


def test_the_command_prints_the_summary_and_lists_policies_not_trained(tmp_path, capsys):
    out = tmp_path / "lb"
    code = main(["leaderboard", "--tasks", "paper", "--episodes", "2", "--planners", "",
                 "--ppo", str(tmp_path / "ppo_{task}_s{seed}"), "--ppo-seeds", "0",
                 "--generalist", "", "--out", str(out)])
    assert code == 0
    printed = capsys.readouterr().out
    assert "# Leaderboard: on-time success per task" in printed
    assert f"wrote {(out / 'paper.md').resolve()}" in printed
    assert "1 policies not trained yet; e.g. uav-tw train --task paper --seed 0" in printed
    assert "`ppo_s0`: not trained yet" in (out / "paper.md").read_text()


def test_an_interrupted_evaluation_stops_the_leaderboard_and_keeps_what_finished(
        tmp_path, monkeypatch, capsys):
    import agents.measuring.leaderboard as lb

    calls = []
    real = lb.run_evaluation

    def stop_on_second(config, out, **kw):
        calls.append(out)
        if len(calls) == 2:
            exc = SweepInterrupted(2)
            exc.kept, exc.total, exc.path = 0, 1, out / "episodes.jsonl"
            raise exc
        return real(config, out, **kw)

    monkeypatch.setattr(lb, "run_evaluation", stop_on_second)
    argv = ["leaderboard", "--tasks", "paper", "--episodes", "2", "--planners", "ga",
            "--planner-episodes", "1", *TINY, "--out", str(tmp_path / "lb")]
    assert main(argv) == 130
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("uav-tw leaderboard: interrupted by SIGINT; 0 of 1 records kept")
    assert err.endswith(f"resume with: uav-tw {shlex.join(argv)}")
    assert (tmp_path / "lb" / "paper" / "straight" / "episodes.jsonl").exists()
    monkeypatch.setattr(lb, "run_evaluation", real)
    assert main(argv) == 0  # the rerun goes on: the straight line's episodes stay


def test_friedman_matrix_is_the_run_friedman_and_scipys():
    records = [{"run": r, "algorithm": a, "flight_time_error": v}
               for r, row in enumerate([[1, 2, 3], [2, 1, 3], [1, 3, 2], [1, 2, 3]])
               for a, v in zip("abc", row, strict=True)]
    x = np.array([[1, 2, 3], [2, 1, 3], [1, 3, 2], [1, 2, 3]], dtype=float)
    assert friedman_matrix(x, "abc") == friedman(records, "abc")
    assert friedman_matrix(x, "abc")["p"] == pytest.approx(
        stats.friedmanchisquare(*x.T).pvalue)


def _rows(table):
    return [{"task": t, "name": g, "group": g, "episodes": 10, "on_time_rate": v,
             "compute_time": 0.5}
            for g, by in table.items() for t, v in by.items()]


def test_the_friedman_test_ranks_success_across_tasks_highest_first():
    rates = group_rates(_rows({"a": {"t1": 0.9, "t2": 0.8, "t3": 1.0},
                               "b": {"t1": 0.5, "t2": 0.9, "t3": 0.6},
                               "c": {"t1": 0.1, "t2": 0.2, "t3": 0.6}}))
    (test,) = friedman_across_tasks(rates, ["t1", "t2", "t3"])
    # ranks per task, 1 the highest: t1 a1 b2 c3; t2 b1 a2 c3; t3 a1 b2.5 c2.5
    assert test["mean_ranks"] == pytest.approx({"a": 4 / 3, "b": 5.5 / 3, "c": 8.5 / 3})
    assert test["n"] == 3 and test["k"] == 3 and test["left_out"] == []
    x = -np.array([[0.9, 0.5, 0.1], [0.8, 0.9, 0.2], [1.0, 0.6, 0.6]])
    assert test["p"] == pytest.approx(stats.friedmanchisquare(*x.T).pvalue)


def test_a_group_missing_a_task_gets_a_second_test_on_the_tasks_all_have():
    rows = _rows({"a": {"t1": 0.9, "t2": 0.8, "t3": 1.0}, "b": {"t1": 0.5, "t2": 0.9},
                  "c": {"t1": 0.1, "t2": 0.2, "t3": 0.6}})
    rows += [{"task": "t1", "name": "b_s1", "group": "b", "episodes": 30,
              "on_time_rate": 0.7, "compute_time": 1.5}]
    rates = group_rates(rows)
    assert list(group_rates(_rows({"generalist": {"t1": 0.1}, "ppo": {"t1": 0.2},
                                   "ga": {"t1": 0.3}}))) == ["ga", "ppo", "generalist"]
    assert rates["b"]["t1"]["rate"] == pytest.approx(0.6)  # the mean over its seeds
    assert rates["b"]["t1"]["episodes"] == 40 and rates["b"]["t1"]["on_time"] == 26
    assert rates["b"]["t1"]["compute"] == pytest.approx(1.0)
    first, second = friedman_across_tasks(rates, ["t1", "t2", "t3"])
    assert set(first["mean_ranks"]) == {"a", "c"} and first["left_out"] == ["b"]
    assert second["tasks"] == ["t1", "t2"] and set(second["mean_ranks"]) == {"a", "b", "c"}
