"""uav-tw evaluate: every output, the same scenarios for every agent, resume, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.cli import main
from agents.measuring.evaluate import (
    EvaluationConfig,
    held_out_scenarios,
    run_evaluation,
    summarise,
)


def test_evaluate_writes_every_output(tmp_path, capsys):
    out = tmp_path / "ev"
    assert main(["evaluate", "--agents", "straight,random,ga", "--episodes", "2",
                 "--planner-iterations", "3", "--planner-pop-size", "8", "--workers", "1",
                 "--out", str(out)]) == 0
    for name in ("config.json", "episodes.jsonl", "comparison.md", "comparison.csv",
                 "comparison.png", "trajectories_straight.png", "trajectories_random.png",
                 "trajectories_ga.png"):
        assert (out / name).stat().st_size > 0, name
    lines = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines()[1:]]
    assert sorted((r["episode"], r["agent"]) for r in lines) == sorted(
        (k, a) for k in range(2) for a in ("straight", "random", "ga"))
    table = (out / "comparison.md").read_text()
    assert "| straight | 2 |" in table and "| ga | 2 |" in table
    assert "wrote" in capsys.readouterr().out


def test_every_agent_flies_the_same_scenarios_and_resume_redoes_nothing(tmp_path):
    a = held_out_scenarios("paper", 5, [0, 1])
    b = held_out_scenarios("paper", 5, [0, 1])
    assert a[0] == b[0] and a[1] == b[1] and not a[0] == a[1]
    cfg = EvaluationConfig(agents=("straight", "random"), episodes=3, seed=5)
    first = run_evaluation(cfg, tmp_path, workers=1, progress=False)
    before = (tmp_path / "episodes.jsonl").read_bytes()
    again = run_evaluation(cfg, tmp_path, workers=1, progress=False)
    assert (tmp_path / "episodes.jsonl").read_bytes() == before
    np.testing.assert_equal(summarise(first, cfg.agents), summarise(again, cfg.agents))
    rows = {r["agent"]: r for r in summarise(first, cfg.agents)}
    assert rows["random"]["success_rate"] <= rows["straight"]["success_rate"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["evaluate", "--agents", "straight,nope"], "unknown agent 'nope'"),
        (["evaluate", "--agents", "ppo=/nonexistent/dir"], "model.zip not found"),
        (["evaluate", "--agents", "rllib=/nonexistent/dir"], "no RLlib checkpoint"),
        (["evaluate", "--episodes", "-3"], "expected an integer >= 1, got -3"),
        (["evaluate", "--episodes", "0"], "expected an integer >= 1"),
        (["evaluate", "--planner-repairs", "-1"], "expected an integer >= 0"),
    ],
)
def test_bad_evaluate_input(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("bad", [-1, 1.5, True])
def test_planner_repairs_is_validated(bad):
    with pytest.raises(ValueError, match="planner_repairs must be an integer >= 0"):
        EvaluationConfig(agents=("gwo",), planner_repairs=bad)


def test_evaluate_refuses_other_arguments_in_the_same_folder(tmp_path):
    run_evaluation(EvaluationConfig(agents=("straight",), episodes=1), tmp_path, workers=1,
                   progress=False)
    with pytest.raises(ValueError, match=r"other arguments: seed \(stored 2024, asked 7\)"):
        run_evaluation(EvaluationConfig(agents=("straight",), episodes=1, seed=7), tmp_path,
                       workers=1, progress=False)


def test_an_agent_with_no_arrival_gets_dashes_not_nan(tmp_path):
    from agents.measuring.evaluate import write_outputs

    rec = {"episode": 0, "agent": "random", "statuses": ["crashed"] * 4, "success": False,
           "failed": 4, "separation_violation": False, "window_violations": 0, "arrived": 0,
           "arrival_spread": None, "flight_time_error": None, "path_length": 12.5,
           "fitness": 12.5, "compute_time": 0.001, "on_time": False, "in_window": 0,
           "centre_error": None, "arrival_times": [None] * 4,
           "windows": [[42.0, 44.0]] * 4, "min_separations": [9.0] * 4}
    cfg = EvaluationConfig(agents=("random",), episodes=1)
    (row,) = summarise([rec], cfg.agents)
    assert np.isnan(row["window_violations"]) and np.isnan(row["arrival_spread"])
    assert np.isnan(row["centre_error"])
    write_outputs([rec], cfg, tmp_path, figures=False)
    line = next(ln for ln in (tmp_path / "comparison.md").read_text().splitlines()
                if ln.startswith("| random |"))
    assert line == ("| random | 1 | 0% | 0%-79% | 0% | - | 0% | 100% | 0% | - | - | - | 12.5 |"
                    " 12.5 | 0.001 |")
    assert "nan" not in line


def test_agent_labels_keep_several_policies_apart():
    from agents.measuring.evaluate import agent_label

    assert agent_label("gwo") == "gwo"
    assert agent_label("ppo=runs/ppo_s0") == "ppo:ppo_s0"
    assert agent_label("ppo=runs/ppo_s0/best") == "ppo:ppo_s0-best"
    assert agent_label("rllib=/tmp/rl/") == "rllib:rl"
    labels = {agent_label(f"ppo=runs/ppo_s{i}") for i in range(3)}
    assert len(labels) == 3


def _rllib_folder(tmp_path, state: bytes):
    """A training folder shaped as ``uav-tw train --engine rllib`` leaves it (the files
    the loader looks for), whose observation filter's ``state.pkl`` holds ``state``."""
    from agents.training.rllib_ppo import _FILTER_PATHS, _MODULE_PATH

    root = tmp_path / "run" / "checkpoint"
    root.joinpath(*_MODULE_PATH).mkdir(parents=True)
    (root / "rllib_checkpoint.json").write_text("{}")
    found = root.joinpath(*_FILTER_PATHS[0])
    found.mkdir(parents=True)
    (found / "state.pkl").write_bytes(state)
    return tmp_path / "run", root, found / "state.pkl"


@pytest.mark.parametrize("kind", ["truncated", "garbage", "not a dict"])
def test_a_damaged_rllib_filter_state_is_a_one_line_error(kind, tmp_path, capsys):
    """Before: a raw UnpicklingError or EOFError from deep inside the loader."""
    import pickle

    from agents.training.rllib_ppo import RLlibAgent, load_filter_state

    whole = pickle.dumps({"shared": {"mean": [0.0] * 28, "count": 3}})
    state = {"truncated": whole[: len(whole) // 2], "garbage": b"\x00not a pickle\xff" * 8,
             "not a dict": pickle.dumps([1, 2, 3])}[kind]
    run, root, pkl = _rllib_folder(tmp_path, state)
    with pytest.raises(ValueError) as exc:
        load_filter_state(root)
    message = str(exc.value)
    assert str(root) in message and str(pkl) in message and "\n" not in message
    with pytest.raises(ValueError, match="pickled format"):  # not read without the flag
        RLlibAgent.load(run)
    with pytest.raises(ValueError, match="observation filter's state"):
        RLlibAgent.load(run, trust_pickle=True)
    out = tmp_path / "eval"
    try:  # refused before any episode, at the arguments or at the config
        code = main(["evaluate", "--agents", f"straight,rllib={run}", "--episodes", "1",
                     "--trust-pickle", "--no-figures", "--out", str(out)])
    except SystemExit as stop:
        code = stop.code
    err = capsys.readouterr().err
    assert code == 2 and not out.exists()
    (line,) = [x for x in err.splitlines() if "error" in x]
    assert "RLlib checkpoint" in line and str(pkl) in line and "Traceback" not in err


def test_evaluate_never_unpickles_an_rllib_folder_before_trust_is_given(tmp_path, capsys):
    """A payload in an older-format folder's state.pkl must not run while the agent specs
    are checked: without --trust-pickle the command refuses in one line and the payload's
    marker file is never written."""
    import pickle

    from pickle_payload import Marker

    marker = tmp_path / "ran"
    run, _, _ = _rllib_folder(tmp_path, pickle.dumps(Marker(marker)))
    out = tmp_path / "eval"
    try:
        code = main(["evaluate", "--agents", f"straight,rllib={run}", "--episodes", "1",
                     "--no-figures", "--out", str(out)])
    except SystemExit as stop:
        code = stop.code
    err = capsys.readouterr().err
    assert code == 2 and not out.exists() and not marker.exists()
    (line,) = [x for x in err.splitlines() if "error" in x]
    assert "pickled format" in line and "--trust-pickle" in line
