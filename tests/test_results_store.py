"""The results files of reproduce/evaluate: the sweep's identity, every line that does not
belong refused (naming the file and line), the lock on the folder, extending a sweep."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import pytest

from agents.cli import main
from agents.measuring.evaluate import (
    EvaluationConfig,
    evaluation_sweep,
    model_fingerprint,
    run_evaluation,
)
from baselines.paper.experiment import ExperimentConfig, load_runs, run_experiment, summarise
from baselines.runs.folder_lock import FolderLock
from baselines.runs.results_store import open_results

CFG = ExperimentConfig(runs=2, algorithms=("gwo", "ga"), iterations=2, pop_size=8)


@pytest.fixture(scope="module")
def sweep_lines(tmp_path_factory):
    """The lines of a finished 2-run sweep (header first) and of one with another seed."""
    base = tmp_path_factory.mktemp("sweeps")
    run_experiment(CFG, base / "a", workers=1, progress=False)
    other = ExperimentConfig(**{**CFG.to_json(), "algorithms": CFG.algorithms, "seed": 1})
    run_experiment(other, base / "b", workers=1, progress=False)
    return ((base / "a" / "runs.jsonl").read_text().splitlines(keepends=True),
            (base / "b" / "runs.jsonl").read_text().splitlines(keepends=True))


def _folder_with(tmp_path, lines):
    out = tmp_path / "rep"
    out.mkdir()
    (out / "runs.jsonl").write_text("".join(lines))
    return out


def _refused(tmp_path, lines, message, capsys):
    """The CLI refuses the folder (exit 2, one line naming the file) and writes no table."""
    out = _folder_with(tmp_path, lines)
    argv = ["reproduce", "--runs", "2", "--algorithms", "gwo,ga", "--iterations", "2",
            "--pop-size", "8", "--workers", "1", "--no-figures", "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("uav-tw reproduce: error: ") and "\n" not in err, err
    assert f"{out / 'runs.jsonl'}: line" in err
    assert message in err, err
    assert not (out / "table3.md").exists() and not (out / "stats.md").exists()
    assert not (out / "sweep.lock").exists()  # released on the error too
    return err


def test_a_line_of_another_sweep_is_refused(tmp_path, sweep_lines, capsys):
    ours, theirs = sweep_lines
    _refused(tmp_path, [*ours, theirs[1]], "line 6 belongs to another sweep", capsys)


def test_a_second_header_is_refused(tmp_path, sweep_lines, capsys):
    ours, theirs = sweep_lines
    _refused(tmp_path, [*ours[:3], *theirs], "line 4 is a second sweep header", capsys)


def test_a_duplicate_line_is_refused(tmp_path, sweep_lines, capsys):
    ours, _ = sweep_lines
    _refused(tmp_path, [*ours, ours[2]],
             "line 6 repeats the task of line 3 (run=0, algorithm='ga')", capsys)


def test_a_run_beyond_the_sweep_is_refused(tmp_path, sweep_lines, capsys):
    ours, _ = sweep_lines
    rec = json.loads(ours[1])
    rec["run"] = 99
    _refused(tmp_path, [*ours, json.dumps(rec) + "\n"],
             "line 6: run=99, algorithm='gwo' is not a task of this sweep (--runs 2 asks for"
             " run 0-1 of gwo, ga)", capsys)


def test_a_key_only_line_is_refused(tmp_path, sweep_lines, capsys):
    ours, _ = sweep_lines
    sweep = json.loads(ours[0])["sweep"]
    line = json.dumps({"run": 1, "algorithm": "gwo", "sweep": sweep}) + "\n"
    _refused(tmp_path, [ours[0], line], "line 2: field 'flight_time_error' is missing",
             capsys)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [("run", "0", "line 2: field 'run' must be an integer, got '0'"),
     ("run", 0.0, "field 'run' must be an integer, got 0.0"),
     ("feasible", 1, "field 'feasible' must be true or false, got 1"),
     ("flight_time_error", None, "field 'flight_time_error' must be a number, got None")],
)
def test_a_wrongly_typed_field_is_refused(tmp_path, sweep_lines, capsys, field, value,
                                          message):
    ours, _ = sweep_lines
    rec = json.loads(ours[1])
    rec[field] = value
    _refused(tmp_path, [ours[0], json.dumps(rec) + "\n"], message, capsys)


def test_a_file_without_header_is_refused(tmp_path, sweep_lines, capsys):
    ours, _ = sweep_lines
    _refused(tmp_path, ours[1:], "line 1 is not a sweep header", capsys)


def test_an_interrupted_last_line_is_still_dropped_and_redone(tmp_path, sweep_lines):
    ours, _ = sweep_lines
    out = _folder_with(tmp_path, [*ours[:-1], ours[-1][:25]])
    records = run_experiment(CFG, out, workers=1, progress=False)
    assert (out / "runs.jsonl").read_text().splitlines(keepends=True)[:-1] == ours[:-1]
    assert len(records) == 4 and len(load_runs(out / "runs.jsonl")) == 4


def test_other_arguments_are_refused_naming_them(tmp_path):
    run_experiment(CFG, tmp_path, workers=1, progress=False)
    for changes, named in [({"seed": 3}, "seed (stored 0, asked 3)"),
                           ({"algorithms": ("gwo",)}, "algorithms (stored ['gwo', 'ga'],"
                                                      " asked ['gwo'])"),
                           ({"sync": "consensus"}, "sync (stored 'paper', asked 'consensus')")]:
        other = ExperimentConfig(**{**CFG.to_json(), "algorithms": CFG.algorithms, **changes})
        with pytest.raises(ValueError, match="other arguments") as exc:
            run_experiment(other, tmp_path, workers=1, progress=False)
        assert named in str(exc.value)


def test_the_header_holds_the_identity(tmp_path):
    run_experiment(CFG, tmp_path, workers=1, progress=False)
    head = json.loads((tmp_path / "runs.jsonl").read_text().splitlines()[0])
    ident = head["identity"]
    assert {"command", "version", "seed", "budget", "protocol", "sync", "algorithms",
            "scenario_config"} <= set(ident)
    assert "runs" not in ident  # the extent: extending keeps the identity
    assert ident["scenario_config"]["limits"]["safe_distance"] == 4.0
    config = json.loads((tmp_path / "config.json").read_text())
    assert config["runs"] == 2 and config["sweep"] == head["sweep"]


def test_extending_runs_only_the_missing_runs(tmp_path, capsys):
    args = ["reproduce", "--algorithms", "gwo,ga", "--iterations", "2", "--pop-size", "8",
            "--workers", "1", "--no-figures"]
    out = tmp_path / "grow"
    assert main([*args, "--runs", "2", "--out", str(out)]) == 0
    before = (out / "runs.jsonl").read_text()
    assert main([*args, "--runs", "3", "--out", str(out)]) == 0
    after = (out / "runs.jsonl").read_text()
    assert after.startswith(before)  # nothing redone
    new = [json.loads(x) for x in after[len(before):].splitlines()]
    assert sorted((r["run"], r["algorithm"]) for r in new) == [(2, "ga"), (2, "gwo")]
    assert main([*args, "--runs", "3", "--out", str(tmp_path / "fresh")]) == 0

    def rows(folder):
        got = summarise(load_runs(folder / "runs.jsonl"), ("gwo", "ga"))
        return [{k: v for k, v in r.items() if k != "wall_time"} for r in got]

    assert rows(out) == rows(tmp_path / "fresh")
    assert "over 3 runs" in (out / "table3.md").read_text()
    assert "| gwo | 3 |" in (out / "table3.md").read_text()
    assert "| gwo | ga | 3 |" in (out / "stats.md").read_text()  # the same records
    # fewer runs than the file holds: refused, naming the first line beyond
    capsys.readouterr()
    assert main([*args, "--runs", "2", "--out", str(out)]) == 2
    assert "run=2, algorithm='gwo' is not a task of this sweep" in capsys.readouterr().err


def test_extending_episodes_only_flies_the_missing_ones(tmp_path):
    small = EvaluationConfig(agents=("straight", "random"), episodes=2, seed=5)
    run_evaluation(small, tmp_path, workers=1, progress=False)
    before = (tmp_path / "episodes.jsonl").read_text()
    more = EvaluationConfig(agents=("straight", "random"), episodes=3, seed=5)
    records = run_evaluation(more, tmp_path, workers=1, progress=False)
    after = (tmp_path / "episodes.jsonl").read_text()
    assert after.startswith(before) and len(after.splitlines()) == 1 + 6
    assert sorted((r["episode"], r["agent"]) for r in records) == sorted(
        (k, a) for k in range(3) for a in ("straight", "random"))
    fresh = run_evaluation(more, tmp_path / "fresh", workers=1, progress=False)
    drop = {"compute_time", "sweep"}
    assert sorted([{k: v for k, v in r.items() if k not in drop} for r in records],
                  key=lambda r: (r["episode"], r["agent"])) == sorted(
        [{k: v for k, v in r.items() if k not in drop} for r in fresh],
        key=lambda r: (r["episode"], r["agent"]))


def test_a_changed_model_is_refused(tmp_path):
    model = tmp_path / "ppo_run"
    (model / "checkpoints").mkdir(parents=True)
    (model / "model.zip").write_bytes(b"weights v1")
    (model / "policy.json").write_text("{}")  # the safe format's files (only their bytes count)
    (model / "vecnormalize.npz").write_bytes(b"stats")
    first = model_fingerprint(f"ppo={model}")
    (model / "checkpoints" / "ppo_8_steps.zip").write_bytes(b"a checkpoint")
    assert model_fingerprint(f"ppo={model}") == first  # only the files it loads count
    assert model_fingerprint("gwo") is None
    cfg = EvaluationConfig(agents=("straight", f"ppo={model}"), episodes=1)
    out = tmp_path / "ev"
    out.mkdir()
    # the folder of an evaluation of the first model (its header only: nothing flown)
    open_results(out / "episodes.jsonl", evaluation_sweep(cfg).identity()).close()
    (model / "model.zip").write_bytes(b"weights v2")
    assert model_fingerprint(f"ppo={model}") != first
    with pytest.raises(ValueError, match=rf"other arguments: models\.ppo={model} \(stored"
                                         rf" '{first}', asked"):
        run_evaluation(cfg, out, workers=1, progress=False)


def test_a_folder_of_another_command_is_refused(tmp_path):
    (tmp_path / "config.json").write_text('{"engine": "sb3", "total_steps": 4096}\n')
    with pytest.raises(ValueError, match="holds something else than a reproduce sweep"):
        run_experiment(CFG, tmp_path, workers=1, progress=False)
    assert json.loads((tmp_path / "config.json").read_text())["engine"] == "sb3"
    assert not (tmp_path / "runs.jsonl").exists()


# ----------------------------------------------------------------------- the folder lock

_HOLD = ("import sys, time; from baselines.runs.folder_lock import FolderLock;"
         " FolderLock(sys.argv[1], 'uav-tw reproduce').acquire(); print('held', flush=True);"
         " time.sleep(120)")


def _holder(folder):
    proc = subprocess.Popen([sys.executable, "-c", _HOLD, str(folder)],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "held"
    return proc


def test_a_second_process_on_the_same_out_is_refused(tmp_path, capsys):
    out = tmp_path / "rep"
    out.mkdir()
    proc = _holder(out)
    try:
        argv = ["reproduce", "--runs", "1", "--algorithms", "ga", "--iterations", "2",
                "--pop-size", "8", "--workers", "1", "--no-figures", "--out", str(out)]
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert f"{out} is in use by pid {proc.pid}" in err and "uav-tw reproduce" in err
        assert not (out / "runs.jsonl").exists()
    finally:
        proc.kill()
        proc.wait()


def test_a_stale_lock_is_taken_over_with_a_message(tmp_path, capsys):
    out = tmp_path / "rep"
    out.mkdir()
    proc = _holder(out)
    proc.send_signal(signal.SIGKILL)  # dies holding it: the file stays, the flock goes
    proc.wait()
    assert (out / "sweep.lock").exists()
    run_experiment(ExperimentConfig(runs=1, algorithms=("ga",), iterations=2, pop_size=8),
                   out, workers=1, progress=False)
    err = capsys.readouterr().err
    assert f"taking over the lock of pid {proc.pid}" in err and "without releasing" in err
    assert not (out / "sweep.lock").exists()


def test_the_lock_is_released_on_an_exception(tmp_path):
    lock = FolderLock(tmp_path, "test")
    with pytest.raises(RuntimeError), lock:
        assert (tmp_path / "sweep.lock").exists()
        raise RuntimeError("boom")
    assert not (tmp_path / "sweep.lock").exists()
    with FolderLock(tmp_path, "again"):  # free again
        with pytest.raises(ValueError, match=f"in use by pid {os.getpid()}"):
            FolderLock(tmp_path, "third").acquire()


def test_an_rllib_fingerprint_covers_the_policy_module_and_filter_only(tmp_path):
    from agents.training.rllib_ppo import _FILTER_PATHS, _MODULE_PATH

    run = tmp_path / "rl"
    module = run.joinpath("checkpoint", *_MODULE_PATH)
    module.mkdir(parents=True)
    (run / "checkpoint" / "rllib_checkpoint.json").write_text("{}")
    (module / "module_state.pt").write_bytes(b"weights v1")
    first = model_fingerprint(f"rllib={run}")
    (run / "progress.csv").write_text("iteration\n1\n")  # not the policy
    (run / "checkpoint" / "env_runner").mkdir()
    (run / "checkpoint" / "env_runner" / "state.pkl").write_bytes(b"steps sampled")
    assert model_fingerprint(f"rllib={run}") == first
    (module / "module_state.pt").write_bytes(b"weights v2")
    second = model_fingerprint(f"rllib={run}")
    assert second != first
    obs_filter = run.joinpath("checkpoint", *_FILTER_PATHS[0])
    obs_filter.mkdir(parents=True)
    (obs_filter / "state.pkl").write_bytes(b"mean and std v1")
    third = model_fingerprint(f"rllib={run}")
    assert third != second
    (obs_filter / "state.pkl").write_bytes(b"mean and std v2")
    assert model_fingerprint(f"rllib={run}") != third
