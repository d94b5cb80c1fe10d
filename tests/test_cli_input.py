"""The CLI explains itself and refuses bad input in one line (issue 15, "The CLI").

Every option of every subcommand has a help line that shows its default; every refusal
is one line on stderr, exit status 2, and nothing written.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import pytest

from agents.cli import _HelpFormatter, build_parser, main
from uav_timewindow_env import PRESETS, parallel_env

ROOT = Path(__file__).resolve().parents[1]


def all_parsers() -> list[tuple[str, argparse.ArgumentParser]]:
    """Every (sub)parser of ``uav-tw``, depth first, with its command line."""
    found = []

    def walk(name: str, parser: argparse.ArgumentParser) -> None:
        found.append((name, parser))
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub_name, sub in action.choices.items():
                    walk(f"{name} {sub_name}", sub)

    walk("uav-tw", build_parser())
    return found


def options(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    return [a for a in parser._actions
            if a.option_strings and not isinstance(a, argparse._HelpAction)]


PARSERS = all_parsers()
LEAVES = [(n, p) for n, p in PARSERS if options(p)]


def test_every_subcommand_is_covered():
    names = {n for n, _ in LEAVES}
    assert {"uav-tw reproduce", "uav-tw train", "uav-tw evaluate", "uav-tw plan",
            "uav-tw render", "uav-tw bench env", "uav-tw bench rl",
            "uav-tw bench optimizers", "uav-tw bench soak"} <= names


@pytest.mark.parametrize("name, parser", LEAVES, ids=[n for n, _ in LEAVES])
def test_every_option_has_help_that_shows_its_default(name, parser):
    fmt = _HelpFormatter(name)
    for action in options(parser):
        flag = action.option_strings[-1]
        assert action.help, f"{name} {flag} has no help"
        text = fmt._get_help_string(action)
        assert "default" in text, f"{name} {flag}: no default in {text!r}"
        if action.choices:  # listed in the metavar of the help line
            assert all(str(c) in parser.format_help() for c in action.choices)
    parser.format_help()  # every %(...)s in the help texts formats


def test_help_shows_defaults_as_typed():
    text = dict(PARSERS)["uav-tw reproduce"].format_help()
    assert "(default: gwo,wpa,pso,afsa,ga)" in " ".join(text.split())
    assert "(default: 20)" in text
    train = " ".join(dict(PARSERS)["uav-tw train"].format_help().split())
    assert "--task {paper,random,staggered," in train and "--lr-schedule {constant,linear}" in train
    assert "(default: 128,128)" in train


def test_one_name_for_the_scenario_preset():
    """The CLI's ``--preset`` and the env's ``preset=`` take the same names."""
    for name, parser in LEAVES:
        for action in options(parser):
            if "--preset" in action.option_strings and action.choices is None:
                # train: a task, or a mixture of them (agents.training.mixture)
                assert [action.type(p) for p in PRESETS] == list(PRESETS), name
                assert action.type("mixture") == "mixture", name
            elif "--preset" in action.option_strings:
                assert tuple(action.choices) == PRESETS, name
    for preset in PRESETS:
        assert parallel_env(preset=preset).config.name == preset


def run_cli(argv: list[str], capsys) -> tuple[int, str]:
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse's refusals
        rc = exc.code
    captured = capsys.readouterr()
    return rc, captured.err


def assert_one_line_refusal(rc: int, err: str, *needles: str) -> None:
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err and lines[0].startswith("uav-tw ")
    for needle in needles:
        assert needle in lines[0], lines[0]


def tree(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


@pytest.mark.parametrize("command", ["reproduce", "evaluate"])
@pytest.mark.parametrize("value", ["-3", "0"])
def test_runs_and_episodes_say_what_is_accepted(command, value, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    flag = "--runs" if command == "reproduce" else "--episodes"
    rc, err = run_cli([command, flag, value], capsys)
    assert_one_line_refusal(rc, err, f"argument {flag}: expected an integer >= 1, got {value}")
    assert tree(tmp_path) == []


def test_train_counts_say_what_is_accepted(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    rc, err = run_cli(["train", "--total-steps", "0"], capsys)
    assert_one_line_refusal(rc, err, "--total-steps: expected an integer >= 1, got 0")
    rc, err = run_cli(["train", "--seed", "-1"], capsys)
    assert_one_line_refusal(rc, err, "--seed: expected an integer >= 0, got -1")
    rc, err = run_cli(["train", "--engine", "rllib", "--num-envs-per-env-runner", "0"], capsys)
    assert_one_line_refusal(rc, err, "--num-envs-per-env-runner: expected an integer >= 1,"
                                     " got 0")
    rc, err = run_cli(["train", "--engine", "rllib", "--num-env-runners", "-1"], capsys)
    assert_one_line_refusal(rc, err, "--num-env-runners: expected an integer >= 0, got -1")
    assert tree(tmp_path) == []


@pytest.mark.parametrize("value", ["gwo,wpa", "gwo,pso,ga"])
def test_plan_takes_one_algorithm(value, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    rc, err = run_cli(["plan", "--algorithm", value, "--iterations", "1", "--pop-size", "5"],
                      capsys)
    assert_one_line_refusal(rc, err, "plan takes one algorithm", f"got {value!r}",
                            "reproduce --algorithms")
    assert tree(tmp_path) == []


FOLDER_COMMANDS = [
    ["reproduce", "--runs", "1", "--iterations", "1", "--pop-size", "5"],
    ["evaluate", "--episodes", "1", "--agents", "straight"],
    ["plan", "--iterations", "1", "--pop-size", "5"],
    ["train", "--total-steps", "8"],
]


@pytest.mark.parametrize("argv", FOLDER_COMMANDS, ids=[a[0] for a in FOLDER_COMMANDS])
@pytest.mark.parametrize("under", [False, True], ids=["file", "under-file"])
def test_out_naming_a_file_is_refused(argv, under, tmp_path, capsys):
    blocker = tmp_path / "results.txt"
    blocker.write_text("keep me\n")
    out = blocker / "sub" if under else blocker
    rc, err = run_cli([*argv, "--out", str(out)], capsys)
    want = "lies under" if under else "is an existing file, not a folder"
    assert_one_line_refusal(rc, err, f"uav-tw {argv[0]}: error: --out {out}", want)
    assert tree(tmp_path) == ["results.txt"] and blocker.read_text() == "keep me\n"


def test_render_out_naming_a_folder_or_under_a_file(tmp_path, capsys):
    rc, err = run_cli(["render", "--out", str(tmp_path)], capsys)
    assert_one_line_refusal(rc, err, "is a folder; name the file to write")
    blocker = tmp_path / "f"
    blocker.write_text("x")
    rc, err = run_cli(["render", "--out", str(blocker / "a.gif")], capsys)
    assert_one_line_refusal(rc, err, "lies under")
    assert tree(tmp_path) == ["f"]


NO_TORCH = """
import sys
for name in ("torch", "stable_baselines3"):
    sys.modules[name] = None  # as if the rl extra were not installed
from agents.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_train_without_the_rl_extra_names_it(tmp_path):
    out = tmp_path / "run"
    res = subprocess.run([sys.executable, "-c", NO_TORCH, "train", "--total-steps", "8",
                          "--out", str(out)], capture_output=True, text=True, cwd=ROOT,
                         timeout=300)
    assert_one_line_refusal(res.returncode, res.stderr, "uav-tw train: error:",
                            'pip install -e ".[rl]"')
    assert not out.exists()


def test_argparse_errors_are_one_line(capsys):
    rc, err = run_cli(["evaluate", "--preset", "mars"], capsys)
    assert_one_line_refusal(rc, err, "invalid choice: 'mars'", "(see uav-tw evaluate --help)")
