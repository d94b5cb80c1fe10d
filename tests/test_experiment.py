"""uav-tw reproduce: every output written, resume after a kill, corrupt files reported.

The results file's identity, its refused lines, the folder lock and extending a sweep are
in ``test_results_store.py``; signals in ``test_interrupts.py``."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from agents.cli import main
from baselines.paper.experiment import (
    ExperimentConfig,
    holm,
    load_runs,
    run_experiment,
    summarise,
)

TINY = ["--runs", "2", "--iterations", "3", "--pop-size", "8", "--algorithms", "gwo,pso,ga"]


def _rows(records, algorithms):
    rows = summarise(records, algorithms)
    for r in rows:
        r.pop("wall_time")  # the only column that depends on the machine
    return rows


def test_reproduce_writes_every_output(tmp_path, capsys):
    out = tmp_path / "rep"
    assert main(["reproduce", *TINY, "--workers", "1", "--out", str(out)]) == 0
    for name in ("config.json", "runs.jsonl", "table3.md", "table3.csv", "stats.md",
                 "fig3_fitness.png", "fig4_flight_time.png", "fig5_paths.png",
                 "fig6_boxplots.png"):
        assert (out / name).stat().st_size > 0, name
    lines = (out / "runs.jsonl").read_text().splitlines()
    assert len(lines) == 1 + 2 * 3  # the header, then one line per (run, algorithm)
    assert json.loads(lines[0])["identity"]["command"] == "reproduce"
    assert not (out / "sweep.lock").exists()  # released
    table = (out / "table3.md").read_text()
    assert "| gwo | 2 |" in table and "The paper's Table 3" in table
    assert (out / "fig3_fitness.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "p (Holm)" in (out / "stats.md").read_text()
    assert "wrote" in capsys.readouterr().out


def test_rerun_resumes_without_redoing_and_parallel_equals_serial(tmp_path):
    cfg = ExperimentConfig(runs=2, algorithms=("pso", "ga"), iterations=3, pop_size=8)
    serial = run_experiment(cfg, tmp_path / "a", workers=1, progress=False)
    parallel = run_experiment(cfg, tmp_path / "b", workers=2, progress=False)
    assert _rows(serial, cfg.algorithms) == _rows(parallel, cfg.algorithms)
    before = (tmp_path / "a" / "runs.jsonl").read_bytes()
    again = run_experiment(cfg, tmp_path / "a", workers=1, progress=False)
    assert (tmp_path / "a" / "runs.jsonl").read_bytes() == before  # nothing redone
    assert len(again) == 4


def test_resume_refuses_other_arguments(tmp_path):
    cfg = ExperimentConfig(runs=1, algorithms=("ga",), iterations=2, pop_size=8)
    run_experiment(cfg, tmp_path, workers=1, progress=False)
    other = ExperimentConfig(runs=1, algorithms=("ga",), iterations=3, pop_size=8)
    with pytest.raises(ValueError, match="other arguments"):
        run_experiment(other, tmp_path, workers=1, progress=False)


def test_interrupted_last_line_is_dropped_and_redone(tmp_path, capsys):
    cfg = ExperimentConfig(runs=2, algorithms=("ga",), iterations=2, pop_size=8)
    full = run_experiment(cfg, tmp_path / "full", workers=1, progress=False)
    out = tmp_path / "cut"
    run_experiment(cfg, out, workers=1, progress=False)
    path = out / "runs.jsonl"
    lines = path.read_text().splitlines(keepends=True)
    path.write_text(lines[0] + lines[1][: len(lines[1]) // 2])  # a kill mid-write
    with pytest.raises(ValueError, match="line 2 is incomplete"):
        load_runs(path)
    resumed = run_experiment(cfg, out, workers=1, progress=False)
    assert "line 2 is incomplete" in capsys.readouterr().err
    assert _rows(resumed, cfg.algorithms) == _rows(full, cfg.algorithms)
    assert len(path.read_text().splitlines()) == 3


def test_corrupt_line_is_reported_with_its_number(tmp_path):
    cfg = ExperimentConfig(runs=2, algorithms=("ga",), iterations=2, pop_size=8)
    run_experiment(cfg, tmp_path, workers=1, progress=False)
    path = tmp_path / "runs.jsonl"
    head, first, second = path.read_text().splitlines(keepends=True)
    path.write_text(head + first + "not json\n" + second)
    with pytest.raises(ValueError, match="line 3 is corrupt"):
        load_runs(path, repair=True)


def test_sigkill_then_resume_gives_the_uninterrupted_table(tmp_path):
    args = ["--runs", "4", "--iterations", "4", "--pop-size", "10", "--algorithms",
            "gwo,ga", "--workers", "1", "--no-figures"]
    whole = tmp_path / "whole"
    assert main(["reproduce", *args, "--out", str(whole)]) == 0
    out = tmp_path / "killed"
    # The child kills itself with SIGKILL as its third run starts, so the kill lands
    # after exactly two records however fast the machine is (a poll-then-kill came too
    # late once the runs took milliseconds).
    code = (
        "import os, signal, sys\n"
        "import baselines.paper.experiment as ex\n"
        "from agents.cli import main\n"
        "real, calls = ex.run_one, [0]\n"
        "def run_one(*a, **k):\n"
        "    calls[0] += 1\n"
        "    if calls[0] == 3:\n"
        "        os.kill(os.getpid(), signal.SIGKILL)\n"
        "    return real(*a, **k)\n"
        "ex.run_one = run_one\n"
        "sys.exit(main(sys.argv[1:]))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, "reproduce", *args, "--out", str(out)],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, timeout=300,
    )
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()[-2000:]
    runs = out / "runs.jsonl"
    partial = load_runs(runs, repair=True)
    assert len(partial) == 2
    assert main(["reproduce", *args, "--out", str(out)]) == 0
    records = load_runs(runs)
    keys = [(r["run"], r["algorithm"]) for r in records]
    assert len(keys) == len(set(keys)) == 8  # nothing lost, nothing counted twice
    assert (out / "table3.csv").read_text().splitlines()[0] == (
        whole / "table3.csv").read_text().splitlines()[0]
    want = _rows(load_runs(whole / "runs.jsonl"), ("gwo", "ga"))
    assert _rows(records, ("gwo", "ga")) == want


def test_holm_adjustment_by_hand():
    # p sorted: 0.01 (x3) -> 0.03, 0.02 (x2) -> 0.04, 0.04 (x1) -> max(0.04, 0.04)
    assert holm([0.04, 0.01, 0.02]) == pytest.approx([0.04, 0.03, 0.04])
    assert holm([0.5, 0.9]) == pytest.approx([1.0, 1.0])


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["reproduce", "--runs", "0"], "expected an integer >= 1"),
        (["reproduce", "--algorithms", "gwo,nope"], "unknown algorithm"),
        (["reproduce", "--budget", "lots"], "invalid choice"),
        (["plan", "--algorithm", "zzz"], "unknown algorithm"),
        (["reproduce", "--speed-start", "late"], "invalid choice"),
        (["reproduce", "--waypoints", "0"], "expected an integer >= 1"),
        (["plan", "--goal-slot-radius", "-2"], "expected a finite number >= 0"),
        (["readings", "--speed-start", "carry,late"], "invalid choice(s) ['late']"),
        (["readings", "--waypoints", "1,x"], "expected an integer"),
    ],
)
def test_bad_cli_input(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_config_validation():
    with pytest.raises(ValueError, match="runs must be an integer >= 1"):
        ExperimentConfig(runs=0)
    with pytest.raises(ValueError, match="unknown algorithm"):
        ExperimentConfig(algorithms=("gwo", "x"))
    with pytest.raises(ValueError, match="budget must be"):
        ExperimentConfig(budget="big")


def test_plan_command_writes_its_figures(tmp_path):
    out = tmp_path / "plan"
    assert main(["plan", "--algorithm", "ga", "--iterations", "3", "--pop-size", "8",
                 "--out", str(out)]) == 0
    record = json.loads((out / "plan.json").read_text())
    assert record["algorithm"] == "ga" and len(record["flight_times"]) == 4
    for name in ("fig3_fitness.png", "fig4_flight_time.png", "fig5_paths.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    assert not Path(out / "fig6_boxplots.png").exists()


def test_cli_startup_and_planning_do_not_import_torch():
    code = (
        "import sys; from agents.cli import build_parser, main; build_parser();"
        "from baselines.planner import plan;"
        "from baselines.paper.experiment import scenario_for_run;"
        "plan(scenario_for_run(0, 0), 'ga', iterations=2, pop_size=8);"
        "heavy = [m for m in ('torch', 'stable_baselines3') if m in sys.modules];"
        "assert not heavy, heavy"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
