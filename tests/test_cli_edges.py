"""The CLI's last raw edges (issue 20): each ends in one line,
``uav-tw COMMAND: error: ...``, exit status 2, with nothing lost or half-written.

- ``train --resume`` over an old or odd ``config.json``;
- a missing extra (scipy for ``stats.md``, matplotlib for figures and GIFs, SB3 for
  ``bench rl``), found before any sweep or planning starts; ``--no-figures`` needs no
  matplotlib;
- ``plan`` with a scenario its readings make impossible;
- an ``--out`` that cannot be created or written, in every command that writes.

A missing extra is simulated by an import hook in a fresh process that makes the import
fail, as if the package were not installed.
"""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from test_cli_input import assert_one_line_refusal, run_cli, tree

from agents.training.ppo import TrainConfig

ROOT = Path(__file__).resolve().parents[1]

HIDE = """
import sys
from importlib.abc import MetaPathFinder

HIDDEN = set(sys.argv[1].split(","))

class Hide(MetaPathFinder):  # as if these packages were not installed
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in HIDDEN:
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None

sys.meta_path.insert(0, Hide())
from agents.cli import main
sys.exit(main(sys.argv[2:]))
"""

TINY_REPRODUCE = ["reproduce", "--runs", "1", "--iterations", "1", "--pop-size", "5",
                  "--algorithms", "ga", "--workers", "1"]
TINY_EVALUATE = ["evaluate", "--episodes", "1", "--agents", "straight", "--workers", "1"]
TINY_PLAN = ["plan", "--algorithm", "ga", "--iterations", "1", "--pop-size", "5"]


def run_without(hidden: str, argv: list[str]) -> subprocess.CompletedProcess:
    """``uav-tw ARGV`` in a fresh process in which the packages ``hidden`` (comma-separated)
    cannot be imported."""
    return subprocess.run([sys.executable, "-c", HIDE, hidden, *argv], capture_output=True,
                          text=True, cwd=ROOT, timeout=300)


# --------------------------------------------------------------------------- train --resume


def _stored_sb3_config(**extra) -> dict:
    return {"engine": "sb3", **TrainConfig().to_json(), **extra}


ODD_CONFIGS = {
    "unknown-and-missing": '{"engine": "sb3", "bogus": 1}',
    "a-list": "[]",
    "another-version": json.dumps(_stored_sb3_config(from_a_later_version=1)),
    "an-older-version": json.dumps({k: v for k, v in _stored_sb3_config().items()
                                    if k != "eval_seed"}),
    "net-arch-not-a-list": json.dumps(_stored_sb3_config(net_arch=5)),
    "string-rate": json.dumps(_stored_sb3_config(learning_rate="fast")),
    "reward-not-a-string": json.dumps(_stored_sb3_config(reward=3)),
    "not-json": "{engine: sb3",
    "not-utf8": b"\xff\xfe\x00",
}


@pytest.mark.parametrize("text", ODD_CONFIGS.values(), ids=ODD_CONFIGS.keys())
def test_resume_over_an_odd_config_is_one_line(text, tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    path = out / "config.json"
    (path.write_bytes if isinstance(text, bytes) else path.write_text)(text)
    before = path.read_bytes()
    rc, err = run_cli(["train", "--resume", "--total-steps", "8", "--out", str(out)], capsys)
    assert_one_line_refusal(rc, err, f"uav-tw train: error: --resume {out}: {path}",
                            "train into another --out")
    assert tree(out) == ["config.json"] and path.read_bytes() == before


def test_resume_names_the_unknown_and_the_missing_fields(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "config.json").write_text(ODD_CONFIGS["unknown-and-missing"])
    rc, err = run_cli(["train", "--resume", "--out", str(out)], capsys)
    assert_one_line_refusal(rc, err, "unknown field(s) ['bogus']", "no field(s) [",
                            "'net_arch'", "another version")


def test_an_older_run_lacking_an_added_field_resumes_with_its_old_value(tmp_path, capsys):
    """A config stored before ``log_std_init`` existed reads with the value that run was
    trained with (SB3's 0), so the refusal names the flag that resumes it, and with that
    flag the config is the stored one."""
    stored = {k: v for k, v in _stored_sb3_config().items() if k != "log_std_init"}
    assert TrainConfig.from_json(stored).log_std_init == 0.0
    out = tmp_path / "run"
    out.mkdir()
    (out / "config.json").write_text(json.dumps(stored))
    rc, err = run_cli(["train", "--resume", "--total-steps", "8", "--out", str(out)], capsys)
    assert_one_line_refusal(rc, err, "'log_std_init': (0.0, -0.5)", "may change")
    TrainConfig(log_std_init=0.0).check_run_folder(out, True, "sb3", "model.zip")


def test_from_json_refuses_what_is_not_a_config():
    with pytest.raises(ValueError, match="expected a JSON object of settings, got list"):
        TrainConfig.from_json([])
    with pytest.raises(ValueError, match="net_arch must be a JSON list of integers, got 5"):
        TrainConfig.from_json(_stored_sb3_config(net_arch=5))
    with pytest.raises(ValueError, match="seed must be a JSON integer, got True"):
        TrainConfig.from_json(_stored_sb3_config(seed=True))
    stored = _stored_sb3_config(checkpoint_minutes=2)  # an integer is a number
    assert TrainConfig.from_json(stored).checkpoint_minutes == 2


# --------------------------------------------------------------------------- missing extras


def test_reproduce_without_scipy_refuses_before_the_sweep(tmp_path):
    out = tmp_path / "rep"
    for argv in (TINY_REPRODUCE, [*TINY_REPRODUCE, "--no-figures"]):
        res = run_without("scipy", [*argv, "--out", str(out)])
        assert_one_line_refusal(res.returncode, res.stderr, "uav-tw reproduce: error:",
                                "stats.md", "scipy", "pip install 'uav-timewindow[paper]'")
        assert not out.exists()


def test_reproduce_without_matplotlib_refuses_before_the_sweep(tmp_path):
    out = tmp_path / "rep"
    res = run_without("matplotlib", [*TINY_REPRODUCE, "--out", str(out)])
    assert_one_line_refusal(res.returncode, res.stderr, "uav-tw reproduce: error:",
                            "each figure of reproduce needs matplotlib", "--no-figures")
    assert not out.exists()


def test_reproduce_no_figures_needs_no_matplotlib(tmp_path):
    out = tmp_path / "rep"
    res = run_without("matplotlib,PIL", [*TINY_REPRODUCE, "--no-figures", "--out", str(out)])
    assert res.returncode == 0, res.stderr
    assert {"table3.md", "table3.csv", "stats.md", "runs.jsonl"} <= set(tree(out))
    assert not list(out.glob("*.png"))


def test_evaluate_without_matplotlib_refuses_before_the_sweep(tmp_path):
    out = tmp_path / "ev"
    res = run_without("matplotlib", [*TINY_EVALUATE, "--out", str(out)])
    assert_one_line_refusal(res.returncode, res.stderr, "uav-tw evaluate: error:",
                            "matplotlib", "pip install 'uav-timewindow[plot]'", "--no-figures")
    assert not out.exists()
    res = run_without("matplotlib", [*TINY_EVALUATE, "--no-figures", "--out", str(out)])
    assert res.returncode == 0, res.stderr
    assert "comparison.md" in tree(out)


@pytest.mark.parametrize("hidden", ["matplotlib", "PIL"])
def test_render_without_its_extra_is_one_line(hidden, tmp_path):
    out = tmp_path / "e.gif"
    res = run_without(hidden, ["render", "--out", str(out)])
    assert_one_line_refusal(res.returncode, res.stderr, "uav-tw render: error:", hidden,
                            "pip install 'uav-timewindow[plot]'")
    assert tree(tmp_path) == []


def test_plan_without_matplotlib_refuses_before_planning(tmp_path):
    out = tmp_path / "plan"
    res = run_without("matplotlib", [*TINY_PLAN, "--out", str(out)])
    assert_one_line_refusal(res.returncode, res.stderr, "uav-tw plan: error:", "matplotlib",
                            "pip install 'uav-timewindow[plot]'")
    assert not out.exists()


def test_train_benchmarl_without_benchmarl_names_the_marl_extra(tmp_path):
    out = tmp_path / "bm"
    res = run_without("benchmarl", ["train", "--engine", "benchmarl", "--total-steps", "1024",
                                    "--out", str(out)])
    assert_one_line_refusal(res.returncode, res.stderr, "uav-tw train: error:", "benchmarl",
                            'pip install -e ".[marl]"')


def test_bench_rl_without_sb3_is_one_line():
    res = run_without("stable_baselines3", ["bench", "rl", "--steps", "8", "--n-envs", "1"])
    assert_one_line_refusal(res.returncode, res.stderr, "uav-tw bench rl: error:",
                            "stable_baselines3", "pip install 'uav-timewindow[rl]'")


def test_bench_rl_minibatch_larger_than_an_iteration_is_one_line(capsys):
    rc, err = run_cli(["bench", "rl", "--n-envs", "2", "--n-steps", "16"], capsys)
    assert_one_line_refusal(rc, err, "uav-tw bench rl: error: --batch-size 2048",
                            "--n-envs x --n-steps x 4 UAVs = 128 agent-steps")


# --------------------------------------------------------------------------- plan's scenario


def test_plan_with_an_impossible_scenario_is_one_line(tmp_path, capsys):
    out = tmp_path / "plan"
    rc, err = run_cli([*TINY_PLAN, "--goal-slot-radius", "1000", "--out", str(out)], capsys)
    assert_one_line_refusal(rc, err, "uav-tw plan: error:", "goal slot radius 1000")
    assert tree(tmp_path) == []


# --------------------------------------------------------------------------- --out


WRITERS = {
    "reproduce": TINY_REPRODUCE,
    "readings": ["readings", "--runs", "1", "--iterations", "1", "--pop-size", "5",
                 "--algorithms", "ga", "--speed-start", "carry", "--sync-rounds", "once"],
    "evaluate": TINY_EVALUATE,
    "plan": TINY_PLAN,
    "train": ["train", "--total-steps", "8"],
    "render": ["render"],
}


@pytest.mark.parametrize("argv", WRITERS.values(), ids=WRITERS.keys())
def test_out_on_a_special_filesystem_is_one_line(argv, capsys):
    out = "/proc/uav-tw-test/out" + (".gif" if argv[0] == "render" else "")
    rc, err = run_cli([*argv, "--out", out], capsys)
    assert_one_line_refusal(rc, err, f"uav-tw {argv[0]}: error: --out {out} cannot be written",
                            "No such file or directory")


@pytest.mark.parametrize("argv", WRITERS.values(), ids=WRITERS.keys())
@pytest.mark.parametrize("code", [errno.EACCES, errno.EROFS], ids=["denied", "read-only"])
def test_out_that_cannot_be_created_is_one_line(argv, code, tmp_path, monkeypatch, capsys):
    def refuse(self, *args, **kwargs):  # as a folder without write permission, or a
        raise OSError(code, os.strerror(code), str(self))  # read-only mount

    monkeypatch.setattr(Path, "mkdir", refuse)
    out = tmp_path / "new" / ("e.gif" if argv[0] == "render" else "out")
    rc, err = run_cli([*argv, "--out", str(out)], capsys)
    assert_one_line_refusal(rc, err, f"uav-tw {argv[0]}: error: --out {out} cannot be written",
                            os.strerror(code))
    assert tree(tmp_path) == []


def test_out_in_a_read_only_folder_is_one_line(tmp_path, monkeypatch, capsys):
    real = os.statvfs

    class ReadOnly:
        def __init__(self, path):
            self._stat = real(path)
            self.f_flag = self._stat.f_flag | os.ST_RDONLY

    monkeypatch.setattr(os, "statvfs", ReadOnly)
    rc, err = run_cli([*TINY_PLAN, "--out", str(tmp_path)], capsys)
    assert_one_line_refusal(rc, err, f"--out {tmp_path} cannot be written",
                            "read-only filesystem")
    assert tree(tmp_path) == []


def test_a_creatable_out_is_left_as_it_was_found(tmp_path, capsys):
    """The check makes the missing folders to see that it can, and removes them again:
    a run refused afterwards (here: by its arguments' scenario) leaves nothing."""
    out = tmp_path / "a" / "b"
    rc, err = run_cli([*TINY_PLAN, "--goal-slot-radius", "1000", "--out", str(out)], capsys)
    assert_one_line_refusal(rc, err, "uav-tw plan: error: goal slot radius")
    assert tree(tmp_path) == []


# --------------------------------------------------------------------------- found by the fuzz


def test_an_unknown_argument_is_refused_by_its_subcommand(capsys):
    rc, err = run_cli(["bench", "rl", "--steps", "8", "--bogus"], capsys)
    assert_one_line_refusal(rc, err, "uav-tw bench rl: error: unrecognized arguments: --bogus",
                            "(see uav-tw bench rl --help)")
    rc, err = run_cli(["reproduce", "-x", "3"], capsys)
    assert_one_line_refusal(rc, err, "uav-tw reproduce: error: unrecognized arguments: -x 3")


@pytest.mark.parametrize("argv", [
    [*TINY_REPRODUCE, "--no-figures", "--goal-slot-radius", "1000"],
    [*WRITERS["readings"], "--goal-slot-radius", "0,1000"],
], ids=["reproduce", "readings"])
def test_a_reading_no_scenario_can_take_is_refused_before_the_sweep(argv, tmp_path, capsys):
    out = tmp_path / "out"
    rc, err = run_cli([*argv, "--out", str(out)], capsys)
    assert_one_line_refusal(rc, err, "goal slot radius 1000", "a smaller goal_slot_radius")
    assert tree(tmp_path) == []


def test_a_separation_margin_no_scenario_can_keep_is_refused_before_the_sweep(tmp_path,
                                                                                capsys):
    out = tmp_path / "out"
    rc, err = run_cli(["evaluate", "--agents", "ga", "--episodes", "1", "--no-figures",
                       "--planner-separation-margin", "1e300", "--out", str(out)], capsys)
    assert_one_line_refusal(rc, err, "uav-tw evaluate: error: separation_margin=1e+300",
                            "cannot keep")
    assert tree(tmp_path) == []


@pytest.mark.parametrize("fps", ["1e-300", "0.001", "101", "nan"])
def test_render_fps_outside_what_a_gif_stores_is_one_line(fps, tmp_path, capsys):
    rc, err = run_cli(["render", "--fps", fps, "--out", str(tmp_path / "e.gif")], capsys)
    assert_one_line_refusal(rc, err, "argument --fps: expected frames per second from 0.01"
                                     f" to 100, got {fps}")
    assert tree(tmp_path) == []


def test_train_seed_beyond_32_bits_is_refused_before_anything_is_written(tmp_path, capsys):
    out = tmp_path / "run"
    rc, err = run_cli(["train", "--seed", str(2**32), "--out", str(out)], capsys)
    assert_one_line_refusal(rc, err, f"uav-tw train: error: seed must be < 2**32, got {2**32}")
    assert tree(tmp_path) == []


@pytest.mark.parametrize("name", ["e.png", "e", "out/"])
def test_render_out_that_is_not_a_gif_is_refused_before_the_episode(name, tmp_path, capsys):
    out = tmp_path / name
    rc, err = run_cli(["render", "--out", str(out)], capsys)
    assert_one_line_refusal(rc, err, f"uav-tw render: error: --out {out} does not end in .gif")
    assert tree(tmp_path) == []


def test_train_batch_size_sb3_cannot_take_is_one_line(tmp_path, capsys):
    out = tmp_path / "run"
    rc, err = run_cli(["train", "--batch-size", "1", "--out", str(out)], capsys)
    assert_one_line_refusal(rc, err, "uav-tw train: error: batch_size must be >= 2 for SB3,"
                                     " got 1")
    assert tree(tmp_path) == []


def test_bench_optimizers_population_an_algorithm_cannot_take_is_one_line(capsys):
    rc, err = run_cli(["bench", "optimizers", "--evals", "8", "--pop-size", "2", "--seeds", "1",
                       "--problems", "path", "--no-peers"], capsys)
    assert_one_line_refusal(rc, err, "uav-tw bench optimizers: error: pop_size must be >= 3")


@pytest.mark.parametrize("argv, want", [
    ([*TINY_REPRODUCE, "--algorithms", "ga,gwo", "--pop-size", "2"],
     "uav-tw reproduce: error: pop_size must be >= 3 for gwo, got 2"),
    ([*TINY_EVALUATE, "--agents", "straight,wpa", "--planner-pop-size", "2"],
     "uav-tw evaluate: error: planner_pop_size must be >= 3 for wpa, got 2"),
    ([*TINY_PLAN, "--algorithm", "gwo", "--pop-size", "1"],
     "uav-tw plan: error: pop_size must be >= 3 for gwo, got 1"),
], ids=["reproduce", "evaluate", "plan"])
def test_a_population_an_algorithm_cannot_take_is_refused_before_the_sweep(argv, want,
                                                                            tmp_path, capsys):
    rc, err = run_cli([*argv, "--out", str(tmp_path / "out")], capsys)
    assert_one_line_refusal(rc, err, want)
    assert tree(tmp_path) == []
