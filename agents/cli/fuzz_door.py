"""The command line's door of the front-door fuzz (:mod:`agents.measuring.fuzz`): argument
lists for every ``uav-tw`` subcommand, each run in this process with ``--out`` (and the
working folder) in a temporary folder. A case keeps the contract when it exits 0, or 2 with
one line ``uav-tw COMMAND: error: ...`` on stderr and nothing written; a traceback, another
exit status, several lines, files left by a refusal or a case past
:data:`~agents.measuring.fuzz.CASE_SECONDS` are findings.

Sizes are drawn tiny where valid; the valid cases of the long commands stop after their
checks (:func:`agents.cli.dispatch.main`'s ``stop_before_work``) unless ``full``;
``--backend ray``, ``--engine rllib``, ``--ray-address``, ``bench soak --faults`` and
``--fuzz`` are never drawn valid (they start clusters, kill processes or recurse).
"""

from __future__ import annotations

import contextlib
import io
import os
import shlex
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..measuring.fuzz import CASE_SECONDS, Hang, Recorder, drive, short, strategies, time_limit

__all__ = ["cli_door", "run_fuzz_command"]


#: A tiny valid base per subcommand, so that a valid case is cheap.
_BASES = {
    "reproduce": ["--runs", "1", "--iterations", "1", "--pop-size", "4", "--algorithms", "ga",
                  "--workers", "1", "--no-figures"],
    "readings": ["--runs", "1", "--iterations", "1", "--pop-size", "4", "--algorithms", "ga",
                 "--workers", "1", "--speed-start", "carry", "--sync-rounds", "once"],
    "evaluate": ["--episodes", "1", "--agents", "straight", "--workers", "1",
                 "--planner-iterations", "1", "--planner-pop-size", "4", "--no-figures"],
    "leaderboard": ["--tasks", "paper", "--episodes", "1", "--planner-episodes", "1",
                    "--planners", "ga", "--planner-iterations", "1", "--planner-pop-size", "4",
                    "--ppo", "", "--generalist", ""],
    "plan": ["--algorithm", "ga", "--iterations", "1", "--pop-size", "4"],
    "train": ["--total-steps", "8", "--n-scenarios", "1", "--n-steps", "8", "--batch-size",
              "8", "--eval-episodes", "1", "--eval-every", "8", "--no-progress"],
    "render": [],
    "bench env": ["--seconds", "0.01", "--rounds", "1", "--batch-sizes", "1", "--no-startup",
                  "--sb3-scenarios", "1", "--vmas-envs", "1"],
    "bench rl": ["--steps", "8", "--n-envs", "1"],
    "bench optimizers": ["--evals", "8", "--pop-size", "4", "--seeds", "1", "--problems",
                         "path", "--no-peers"],
    "bench soak": ["--batched-steps", "8", "--env-steps", "8"],
}
#: Commands whose valid cases stop after their checks unless ``full``.
_LONG = ("train", "render", "readings", "leaderboard", "bench env", "bench rl",
         "bench optimizers", "bench soak")
#: Choices never drawn valid: they start clusters or recurse.
_NEVER = {"--backend": ("ray",), "--engine": ("rllib",)}
_NEVER_FLAGS = ("--faults", "--fuzz", "--ray-address", "--help")
_TIMES = ("--seconds",)  # float flags that are sizes: how long a bench measures


def _long_job(text: str) -> bool:
    """Whether ``text``, as a size, is valid and large (``1_000``, ``9...9``): a long job,
    which is not drawn."""
    try:
        return max(float(part) for part in text.split(",")) > 2.5
    except ValueError:
        return False
_WEIRD = ["", "nan", "-nan", "inf", "-inf", "-1", "0", "-0", "1e308", "9" * 400, "abc", ",",
          "1,", "1,,2", "é", "--", "0.5", "1_000", "\uff13", " 7 ", "0x10", "1e-320", "None",
          "true", "\x00"]


def _leaves():
    """``(command words, parser)`` of every ``uav-tw`` subcommand."""
    import argparse

    from .parser import build_parser

    found = []

    def walk(words, parser):
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs:
            found.append((words, parser))
        for action in subs:
            for name, sub in action.choices.items():
                walk([*words, name], sub)

    walk([], build_parser())
    return found


def _flag_values(st, action, tmp: Path):
    """A strategy of argv pieces for one option: the flag and a valid or a weird value."""
    from . import arg_types as t

    flag = action.option_strings[-1]
    if action.nargs == 0:  # a switch
        return st.just([flag])
    kind = action.type
    dest = action.dest
    weird = st.one_of(st.sampled_from(_WEIRD), st.text(max_size=6))
    if flag in _TIMES or (kind in (t.positive_int, t.non_negative_int, t.batch_sizes,
                                   t.runner_counts, t.positive_ints)
                          and not dest.endswith("seed")):
        weird = weird.filter(lambda text: not _long_job(text))
    if flag == "--out":
        (tmp / "a-file").write_text("x")
        valid = st.sampled_from([str(tmp / "out"), str(tmp / "a-file"), str(tmp / "a-file" / "x"),
                                 "/proc/uav-tw-fuzz/out", "", "sub/out", "x" * 300])
    elif action.choices:
        valid = st.sampled_from([c for c in action.choices if c not in _NEVER.get(flag, ())])
    elif kind in (t.positive_int, t.non_negative_int) and dest.endswith("seed"):
        valid = st.integers(0, 2**70).map(str)
    elif kind in (t.positive_int, t.non_negative_int, int):
        valid = st.integers(0, 2).map(str)
    elif kind in (t.positive_float, t.non_negative_float, float):
        valid = st.sampled_from(["0.01", "0.5", "1", "2.5", "0", "1e-9"])
    elif kind is t.true_or_false:
        valid = st.sampled_from(["true", "false", "0", "yes"])
    elif kind in (t.int_tuple, t.batch_sizes, t.runner_counts, t.positive_ints):
        valid = st.sampled_from(["1", "1,2", "0", "2,1"])
    elif kind in (t.algorithms, t.one_algorithm):
        valid = st.sampled_from(["ga", "pso", "ga,pso", "gwo"])
    elif kind is t.agent_specs:
        valid = st.sampled_from(["straight", "random", "straight,random", "ga",
                                 f"ppo={tmp / 'none'}", "rllib=nowhere"])
    elif flag == "--problems":
        valid = st.sampled_from(["path", "rastrigin30", "path,path", "mars"])
    elif flag == "--reward":
        valid = st.sampled_from(["window=1", "bogus=1", "window=nan", "window"])
    elif getattr(kind, "__qualname__", "").startswith("listed"):
        choices = {"--speed-start": "carry,v_mid", "--sync-rounds": "once",
                   "--scenario": "fresh,fixed", "--goal-slot-radius": "0,5",
                   "--waypoints": "1,2"}
        valid = st.just(choices.get(flag, "1"))
    else:
        valid = st.sampled_from(["1", "x"])
    return st.tuples(st.just(flag), st.one_of(valid, weird)).map(list)


def cli_door(rec: Recorder, n: int, seed: int, *, main: Callable[..., int],
             full: bool = False) -> None:
    """Run ``n`` generated argument lists through ``main``
    (:func:`agents.cli.dispatch.main`, given, because it imports every command and so
    this module).

    :param full: run the valid cases of the long commands to the end too.
    """
    from hypothesis import given

    st, _ = strategies()
    leaves = _leaves()
    unknown = st.sampled_from(["--bogus", "-x", "--runs=", "extra", "--seed=-1", "--out"])

    @drive(n, seed)
    @given(st.data())
    def case(data):
        words, parser = data.draw(st.sampled_from(leaves))
        with tempfile.TemporaryDirectory(prefix="uav-tw-fuzz-") as name:
            tmp = Path(name)
            options = [a for a in parser._actions if a.option_strings
                       and a.option_strings[-1] not in _NEVER_FLAGS]
            chosen = data.draw(st.lists(st.sampled_from(options), max_size=3,
                                        unique_by=lambda a: a.dest)) if options else []
            argv = [*words, *_BASES[" ".join(words)]]
            for action in chosen:
                argv += data.draw(_flag_values(st, action, tmp))
            if data.draw(st.integers(0, 9)) == 0:
                argv.append(data.draw(unknown))
            has_out = any(a.option_strings[-1] == "--out" for a in parser._actions
                          if a.option_strings)
            if has_out and "--out" not in argv:
                argv += ["--out", str(tmp / ("e.gif" if words == ["render"] else "out"))]
            _cli_case(rec, main, argv, tmp, stop=not full and " ".join(words) in _LONG)

    case()


def _cli_case(rec: Recorder, main: Callable[..., int], argv: list[str], tmp: Path,
              stop: bool) -> None:
    rec.count += 1
    case = "uav-tw " + shlex.join(argv) + (" [checks only]" if stop else "")
    before = sorted(p.relative_to(tmp) for p in tmp.rglob("*"))
    out, err = io.StringIO(), io.StringIO()
    here = os.getcwd()
    rc: Any
    try:
        os.chdir(tmp)  # default --out folders land in the temporary folder too
        with time_limit(CASE_SECONDS), contextlib.redirect_stdout(out), \
                contextlib.redirect_stderr(err):
            try:
                rc = main(argv, stop_before_work=stop)
            except SystemExit as exc:  # argparse's refusals
                rc = exc.code
    except Hang:
        rec.found(case, f"hang: still running after {CASE_SECONDS:g} s")
        return
    except Exception as exc:
        rec.found(case, f"traceback: {type(exc).__name__}: {short(str(exc))}")
        return
    finally:
        os.chdir(here)
    lines = err.getvalue().strip().splitlines()
    left = sorted(p.relative_to(tmp) for p in tmp.rglob("*"))
    if rc == 0:
        rec.outcome(case, "works")
    elif rc != 2:
        rec.found(case, f"exit status {rc}: {short(err.getvalue()[-300:])}")
    elif len(lines) != 1 or not lines[0].startswith("uav-tw ") or "error:" not in lines[0]:
        rec.found(case, f"exit 2 without one error line: {short(err.getvalue())}")
    elif left != before:
        new = sorted(set(map(str, left)) - set(map(str, before)))
        rec.found(case, f"refused but wrote {short(new)}")
    else:
        rec.outcome(case, lines[0])


def run_fuzz_command(args, main: Callable[..., int]) -> int:
    """``uav-tw bench soak --fuzz N``: N cases over the API doors and this one; prints the
    count tried and every finding; returns 1 on a finding, else 0."""
    from functools import partial

    from ..measuring.fuzz import format_fuzz_report, run_fuzz

    report = run_fuzz(args.fuzz, args.seed,
                      more={"cli": partial(cli_door, main=main, full=args.fuzz_full)})
    print(format_fuzz_report(report))
    return 0 if report.ok else 1
