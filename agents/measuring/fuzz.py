"""A fuzz of the front doors (``uav-tw bench soak --fuzz N``): generated input, of the
wrong type, out of range, NaN, empty, huge or unknown, through every place where a user's
input enters, each case checked against one contract: it works, or it ends in one line
that names the input.

The doors:

- ``scenario``: :class:`~uav_timewindow_env.ScenarioConfig` fields (and its ``limits`` and
  ``terrain`` made from generated fields), then one draw of the recipe;
- ``make_config``: :func:`~uav_timewindow_env.make_config` presets and overrides (unknown
  keys included), then one draw;
- ``reset``: the PettingZoo env's ``reset(seed=, options=)`` and
  :class:`~uav_timewindow_env.BatchedEnv`'s ``reset(index, scenarios)``;
- ``actions``: the PettingZoo env's ``step(actions)`` and ``BatchedEnv.step(actions)``;
- ``cli``: argument lists for every ``uav-tw`` subcommand, run in this process with
  ``--out`` in a temporary folder.

At the API the contract is a ``ValueError`` or ``TypeError`` (``KeyError`` for an unknown
agent's action) whose one-line message names one of the parameters given; a draw that
finds a recipe impossible may say so with the ``RuntimeError`` it documents. At the CLI it
is exit status 0, or 2 with one line on stderr, ``uav-tw COMMAND: error: ...``, and then
nothing written. Anything else is a *finding*: a traceback (any other exception), a
message of several lines or that names none of the inputs, another exit status, files
left by a refused command, or a case that runs past its time limit (a hang).

Cases stay cheap by design: sizes (runs, episodes, generations, steps, seconds) are drawn
tiny when they are valid; a valid case of a command whose work is long (``train``,
``render``, ``readings``, ``bench``) runs every check the command makes before its work and
stops there (:func:`agents.cli.dispatch.main`'s ``stop_before_work``) unless
``full_cli``; ``--backend ray``, ``--engine rllib``, ``bench soak --faults`` and ``--fuzz``
are never drawn valid (they start clusters, kill processes or recurse).

Generated with hypothesis (the ``test`` extra), seeded, no example database, no shrinking:
each door's cases are drawn, run and recorded, never stopped at the first finding.
"""

from __future__ import annotations

import contextlib
import io
import os
import shlex
import signal
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

__all__ = ["DOORS", "Finding", "FuzzReport", "format_fuzz_report", "run_fuzz"]

DOORS = ("scenario", "make_config", "reset", "actions", "cli")
CASE_SECONDS = 60.0  # a case that runs longer is a hang


@dataclass(frozen=True)
class Finding:
    """One case that broke the contract: its door, the input and what happened."""

    door: str
    case: str
    what: str


@dataclass
class FuzzReport:
    """What a fuzz run tried and found.

    :param tried: cases run per door.
    :param findings: the cases that broke the contract.
    :param outcomes: every case as ``(door, input, outcome)``: ``"works"`` or the message
        it ended with.
    """

    tried: dict[str, int] = field(default_factory=dict)
    findings: list[Finding] = field(default_factory=list)
    outcomes: list[tuple[str, str, str]] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.findings


class _Hang(BaseException):
    """Raised by the alarm in a case that runs past :data:`CASE_SECONDS` (a BaseException,
    so that no ``except Exception`` in the code under test swallows it)."""


@contextlib.contextmanager
def _time_limit(seconds: float):
    def ring(signum, frame):
        raise _Hang

    old = signal.signal(signal.SIGALRM, ring)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _short(value: Any, limit: int = 160) -> str:
    text = value if isinstance(value, str) else repr(value)
    text = text.replace("\n", "\\n")
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _names(keys) -> list[str]:
    """How a message may name the parameter ``key``: ``max_tries``, ``max tries``."""
    found = []
    for key in keys:
        key = str(key)
        found += [key, key.replace("_", " ")]
    return found


# --------------------------------------------------------------------------- the values


def _strategies():
    """The value strategies (hypothesis is imported only when a fuzz runs)."""
    from hypothesis import strategies as st

    huge = st.sampled_from([10**30, -(10**30), 2**64, 1e308, -1e308, 10**6, 2**31])
    odd = st.one_of(
        st.none(), st.booleans(), huge,
        st.floats(allow_nan=True, allow_infinity=True),
        st.integers(-10, 10), st.text(max_size=4), st.just(""), st.just([]), st.just({}),
        st.lists(st.floats(-1e3, 1e3), max_size=4).map(tuple),
        st.lists(st.lists(st.floats(-200, 200), min_size=3, max_size=3), max_size=3),
        st.just(object()), st.just(b"\x00"),
    )
    return st, odd


def _near(st, default: Any):
    """Values around a field's default: the same kind, in and out of its range."""
    if isinstance(default, bool):
        return st.booleans()
    if isinstance(default, int):
        return st.integers(-3, max(8, 2 * default))
    if isinstance(default, float):
        return st.floats(-2 * abs(default) - 1, 2 * abs(default) + 1)
    if isinstance(default, tuple) and default and isinstance(default[0], tuple):
        return st.lists(st.tuples(*(st.floats(-20, 120) for _ in default[0])),
                        min_size=len(default) - 1, max_size=len(default) + 1).map(tuple)
    if isinstance(default, tuple):
        return st.tuples(*(st.floats(-20, 120) for _ in default))
    return st.nothing()


# --------------------------------------------------------------------------- API doors


class _Recorder:
    def __init__(self, report: FuzzReport, door: str):
        self.report, self.door, self.count = report, door, 0

    def api(self, case: str, call: Callable[[], Any], keys, *,
            errors: tuple[type[BaseException], ...] = (ValueError, TypeError),
            draw_errors: tuple[type[BaseException], ...] = ()) -> None:
        """Run ``call``; it must work or raise one of ``errors`` (or ``draw_errors``, a
        documented impossible draw) with a one-line message naming one of ``keys``."""
        self.count += 1
        try:
            with _time_limit(CASE_SECONDS):
                call()
        except _Hang:
            self._found(case, f"hang: still running after {CASE_SECONDS:g} s")
        except errors + draw_errors as exc:
            text = str(exc)
            self.report.outcomes.append((self.door, case, f"{type(exc).__name__}: {text}"))
            if "\n" in text:
                self._found(case, f"a message of several lines: {_short(text)}")
            elif keys and not any(n in text for n in _names(keys)):
                self._found(case, f"{type(exc).__name__} names none of {sorted(map(str, keys))}:"
                                  f" {_short(text)}")
        except Exception as exc:  # the contract's "traceback"
            self._found(case, f"{type(exc).__name__}: {_short(str(exc))}")
        else:
            self.report.outcomes.append((self.door, case, "works"))

    def _found(self, case: str, what: str) -> None:
        self.report.outcomes.append((self.door, case, f"FINDING {what}"))
        self.report.findings.append(Finding(self.door, case, what))


def _scenario_door(rec: _Recorder, n: int, seed: int) -> None:
    import numpy as np
    from hypothesis import given

    from uav_timewindow_env import ScenarioConfig, TerrainConfig, UAVLimits

    st, odd = _strategies()
    parts = {cls: {f.name: f.default for f in fields(cls) if not callable(f.default)}
             for cls in (ScenarioConfig, UAVLimits, TerrainConfig)}
    parts[ScenarioConfig].pop("terrain", None)
    parts[ScenarioConfig].pop("limits", None)

    def values(cls):
        return st.dictionaries(st.sampled_from(sorted(parts[cls])), st.one_of(
            odd, st.sampled_from(sorted(parts[cls])).flatmap(
                lambda k: _near(st, parts[cls][k]))), max_size=3)

    @_drive(n, seed)
    @given(values(ScenarioConfig), values(UAVLimits), values(TerrainConfig))
    def case(top, limits, terrain):
        def call():
            kwargs = dict(top)
            if limits:
                kwargs["limits"] = UAVLimits(**limits)
            if terrain:
                kwargs["terrain"] = TerrainConfig(**terrain)
            ScenarioConfig(**kwargs).sample(np.random.default_rng(0))

        text = f"ScenarioConfig({_short(top)}, limits={_short(limits)}, terrain={_short(terrain)})"
        rec.api(text, call, [*top, *limits, *terrain, "limits", "terrain"],
                draw_errors=(RuntimeError,))

    case()


def _make_config_door(rec: _Recorder, n: int, seed: int) -> None:
    import numpy as np
    from hypothesis import given

    from uav_timewindow_env import PRESETS, ScenarioConfig, make_config

    st, odd = _strategies()
    names = sorted({f.name for f in fields(ScenarioConfig)} | {"n_peaks", "bogus", ""})
    overrides = st.dictionaries(st.sampled_from(names), st.one_of(odd, st.integers(0, 12)),
                                max_size=3)

    @_drive(n, seed)
    @given(st.one_of(st.sampled_from(PRESETS), odd), overrides)
    def case(preset, kwargs):
        def call():
            make_config(preset, **kwargs).sample(np.random.default_rng(0))

        rec.api(f"make_config({_short(preset)}, **{_short(kwargs)})", call,
                ["preset", *kwargs], draw_errors=(RuntimeError,))

    case()


def _reset_door(rec: _Recorder, n: int, seed: int) -> None:
    import numpy as np
    from hypothesis import given

    from uav_timewindow_env import BatchedEnv, make_config, parallel_env

    st, odd = _strategies()
    env = parallel_env(preset="paper")
    scenario = make_config("paper").sample(np.random.default_rng(0))
    other = make_config("random", n_uavs=3).sample(np.random.default_rng(0))
    batch = BatchedEnv([scenario, scenario])
    things = st.one_of(odd, st.sampled_from([scenario, other]))
    options = st.one_of(odd, st.dictionaries(st.sampled_from(["scenario", "seed", "bogus"]),
                                             things, max_size=2))
    seeds = st.one_of(odd, st.integers(0, 2**70), st.just(np.int64(3)))

    @_drive(n, seed)
    @given(st.booleans(), seeds, options, st.one_of(odd, st.lists(st.integers(-3, 3))),
           st.one_of(st.none(), st.lists(things, max_size=3)))
    def case(pettingzoo, seed_value, opts, index, scenarios):
        if pettingzoo:
            rec.api(f"env.reset(seed={_short(seed_value)}, options={_short(opts)})",
                    lambda: env.reset(seed=seed_value, options=opts),
                    ["seed", "options"])
        else:
            rec.api(f"BatchedEnv.reset({_short(index)}, {_short(scenarios)})",
                    lambda: batch.reset(index, scenarios), ["index", "scenario"])

    case()


def _actions_door(rec: _Recorder, n: int, seed: int) -> None:
    import numpy as np
    from hypothesis import given

    from uav_timewindow_env import BatchedEnv, make_config, parallel_env

    st, odd = _strategies()
    env = parallel_env(preset="paper")
    scenario = make_config("paper").sample(np.random.default_rng(0))
    batch = BatchedEnv([scenario])
    batch.reset()
    shapes = st.sampled_from([(3,), (2,), (4, 3), (1, 4, 3), (), (0,), (1, 4, 2)])
    def filled(shape, dtype, value):
        with np.errstate(invalid="ignore", over="ignore"):  # NaN cast to int: on purpose
            return np.full(shape, value if dtype != "U2" else "a").astype(dtype)

    arrays = st.builds(filled, shapes, st.sampled_from(["float32", "float64", "int8", "bool",
                                                        "complex64", "U2", "object"]),
                       st.floats(allow_nan=True, allow_infinity=True))
    one = st.one_of(odd, arrays)
    agents = st.sampled_from(["uav_0", "uav_1", "uav_2", "uav_3", "uav_9", "", 0])
    joint = st.one_of(st.dictionaries(agents, one, max_size=5), odd, arrays)

    @_drive(n, seed)
    @given(st.booleans(), joint)
    def case(pettingzoo, actions):
        if pettingzoo:
            def call():
                if not env.agents:
                    env.reset(seed=0)
                env.step(actions)

            rec.api(f"env.step({_short(actions)})", call, ["actions", "agent"],
                    errors=(ValueError, TypeError, KeyError))
        else:
            rec.api(f"BatchedEnv.step({_short(actions)})", lambda: batch.step(actions),
                    ["actions"])

    case()


def _drive(n: int, seed: int):
    """Decorate a hypothesis test to run ``n`` generated cases, seeded, without a
    database or shrinking (the case functions record, they never fail)."""
    from hypothesis import HealthCheck, Phase, settings
    from hypothesis import seed as seeded

    def wrap(test):
        return seeded(seed)(settings(max_examples=max(1, n), deadline=None, database=None,
                                     phases=[Phase.generate],
                                     suppress_health_check=list(HealthCheck))(test))

    return wrap


# --------------------------------------------------------------------------- the CLI door

#: A tiny valid base per subcommand, so that a valid case is cheap.
_BASES = {
    "reproduce": ["--runs", "1", "--iterations", "1", "--pop-size", "4", "--algorithms", "ga",
                  "--workers", "1", "--no-figures"],
    "readings": ["--runs", "1", "--iterations", "1", "--pop-size", "4", "--algorithms", "ga",
                 "--workers", "1", "--speed-start", "carry", "--sync-rounds", "once"],
    "evaluate": ["--episodes", "1", "--agents", "straight", "--workers", "1",
                 "--planner-iterations", "1", "--planner-pop-size", "4", "--no-figures"],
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
#: Commands whose valid cases stop after their checks unless ``full_cli``.
_LONG = ("train", "render", "readings", "bench env", "bench rl", "bench optimizers",
         "bench soak")
#: Choices never drawn valid: they start clusters or recurse.
_NEVER = {"--backend": ("ray",), "--engine": ("rllib",)}
_NEVER_FLAGS = ("--faults", "--fuzz", "--ray-address", "--help")
_WEIRD = ["", "nan", "-nan", "inf", "-inf", "-1", "0", "-0", "1e308", "9" * 400, "abc", ",",
          "1,", "1,,2", "é", "--", "0.5", "1_000", "\uff13", " 7 ", "0x10", "1e-320", "None",
          "true", "\x00"]


def _leaves():
    """``(command words, parser)`` of every ``uav-tw`` subcommand."""
    import argparse

    from agents.cli import build_parser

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
    from agents.cli import arg_types as t

    flag = action.option_strings[-1]
    if action.nargs == 0:  # a switch
        return st.just([flag])
    weird = st.one_of(st.sampled_from(_WEIRD), st.text(max_size=6))
    kind = action.type
    dest = action.dest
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


def _cli_door(rec: _Recorder, n: int, seed: int, full_cli: bool) -> None:
    from hypothesis import given

    st, _ = _strategies()
    leaves = _leaves()
    unknown = st.sampled_from(["--bogus", "-x", "--runs=", "extra", "--seed=-1", "--out"])

    @_drive(n, seed)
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
            _cli_case(rec, argv, tmp, stop=not full_cli and " ".join(words) in _LONG)

    case()


def _cli_case(rec: _Recorder, argv: list[str], tmp: Path, stop: bool) -> None:
    from agents.cli.dispatch import main

    rec.count += 1
    case = "uav-tw " + shlex.join(argv) + (" [checks only]" if stop else "")
    before = sorted(p.relative_to(tmp) for p in tmp.rglob("*"))
    out, err = io.StringIO(), io.StringIO()
    here = os.getcwd()
    rc: Any
    try:
        os.chdir(tmp)  # default --out folders land in the temporary folder too
        with _time_limit(CASE_SECONDS), contextlib.redirect_stdout(out), \
                contextlib.redirect_stderr(err):
            try:
                rc = main(argv, stop_before_work=stop)
            except SystemExit as exc:  # argparse's refusals
                rc = exc.code
    except _Hang:
        rec._found(case, f"hang: still running after {CASE_SECONDS:g} s")
        return
    except Exception as exc:
        rec._found(case, f"traceback: {type(exc).__name__}: {_short(str(exc))}")
        return
    finally:
        os.chdir(here)
    lines = err.getvalue().strip().splitlines()
    left = sorted(p.relative_to(tmp) for p in tmp.rglob("*"))
    if rc == 0:
        rec.report.outcomes.append((rec.door, case, "works"))
    elif rc != 2:
        rec._found(case, f"exit status {rc}: {_short(err.getvalue()[-300:])}")
    elif len(lines) != 1 or not lines[0].startswith("uav-tw ") or "error:" not in lines[0]:
        rec._found(case, f"exit 2 without one error line: {_short(err.getvalue())}")
    elif left != before:
        new = sorted(set(map(str, left)) - set(map(str, before)))
        rec._found(case, f"refused but wrote {_short(new)}")
    else:
        rec.report.outcomes.append((rec.door, case, lines[0]))


# --------------------------------------------------------------------------- the run


def run_fuzz(n: int, seed: int = 0, doors: tuple[str, ...] = DOORS,
             full_cli: bool = False) -> FuzzReport:
    """Run ``n`` generated cases, shared out over ``doors`` (the remainder to the first
    ones), and return what was tried and found.

    :param seed: hypothesis's seed: the same ``n`` and seed draw the same cases.
    :param full_cli: run the valid cases of the long commands to the end too.
    :raises ImportError: hypothesis (the ``test`` extra) is not installed.
    """
    try:
        import hypothesis  # noqa: F401
    except ImportError as exc:
        raise ImportError(f"the fuzz needs hypothesis ({exc}): pip install"
                          " 'uav-timewindow[test]'") from exc
    unknown = [d for d in doors if d not in DOORS]
    if unknown:
        raise ValueError(f"unknown door(s) {unknown}; choose from {DOORS}")
    report = FuzzReport()
    share, extra = divmod(n, len(doors))
    for i, door in enumerate(doors):
        count = share + (i < extra)
        if count == 0:
            continue
        rec = _Recorder(report, door)
        if door == "cli":
            _cli_door(rec, count, seed, full_cli)
        else:
            {"scenario": _scenario_door, "make_config": _make_config_door,
             "reset": _reset_door, "actions": _actions_door}[door](rec, count, seed)
        report.tried[door] = rec.count
    return report


def format_fuzz_report(report: FuzzReport) -> str:
    """The count tried per door, every finding, and the verdict."""
    total = sum(report.tried.values())
    lines = [f"fuzz: {total} cases tried ("
             + ", ".join(f"{d} {k}" for d, k in report.tried.items()) + ")"]
    works = sum(1 for _, _, o in report.outcomes if o == "works")
    lines.append(f"{works} worked, {total - works - len(report.findings)} refused in one line"
                 f" naming the input, {len(report.findings)} finding(s)")
    lines += [f"  FINDING [{f.door}] {f.case}\n      -> {f.what}" for f in report.findings]
    lines.append("every case worked or ended in one line" if report.ok else
                 f"{len(report.findings)} case(s) broke the contract")
    return "\n".join(lines)
