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
- ``cli`` (:mod:`agents.cli.fuzz_door`, which ``uav-tw bench soak --fuzz`` adds through
  :func:`run_fuzz`'s ``more``): argument lists for every ``uav-tw`` subcommand, run in
  this process with ``--out`` in a temporary folder.

At the API the contract is a ``ValueError`` or ``TypeError`` (``KeyError`` for an unknown
agent's action) whose one-line message names one of the parameters given; a draw that
finds a recipe impossible may say so with the ``RuntimeError`` it documents. At the CLI it
is exit status 0, or 2 with one line on stderr, ``uav-tw COMMAND: error: ...``, and then
nothing written. Anything else is a *finding*: a traceback (any other exception), a
message of several lines or that names none of the inputs, another exit status, files
left by a refused command, or a case that runs past its time limit (a hang).

Cases stay cheap by design: sizes are drawn tiny where valid, and the CLI door stops the
valid cases of the long commands after their checks (see :mod:`agents.cli.fuzz_door`).

Generated with hypothesis (the ``test`` extra), seeded, no example database, no shrinking:
each door's cases are drawn, run and recorded, never stopped at the first finding.
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any

__all__ = ["DOORS", "Finding", "FuzzReport", "Hang", "Recorder", "drive", "format_fuzz_report",
           "run_fuzz", "short", "strategies", "time_limit"]

DOORS = ("scenario", "make_config", "reset", "actions")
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


class Hang(BaseException):
    """Raised by the alarm in a case that runs past :data:`CASE_SECONDS` (a BaseException,
    so that no ``except Exception`` in the code under test swallows it)."""


@contextlib.contextmanager
def time_limit(seconds: float):
    def ring(signum, frame):
        raise Hang

    old = signal.signal(signal.SIGALRM, ring)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def short(value: Any, limit: int = 160) -> str:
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


def strategies():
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


class Recorder:
    """Runs and records one door's cases into ``report`` (``count``: cases run)."""

    def __init__(self, report: FuzzReport, door: str):
        self.report, self.door, self.count = report, door, 0

    def api(self, case: str, call: Callable[[], Any], keys, *,
            errors: tuple[type[BaseException], ...] = (ValueError, TypeError),
            draw_errors: tuple[type[BaseException], ...] = ()) -> None:
        """Run ``call``; it must work or raise one of ``errors`` (or ``draw_errors``, a
        documented impossible draw) with a one-line message naming one of ``keys``."""
        self.count += 1
        try:
            with time_limit(CASE_SECONDS):
                call()
        except Hang:
            self.found(case, f"hang: still running after {CASE_SECONDS:g} s")
        except errors + draw_errors as exc:
            text = str(exc)
            self.outcome(case, f"{type(exc).__name__}: {text}")
            if "\n" in text:
                self.found(case, f"a message of several lines: {short(text)}")
            elif keys and not any(n in text for n in _names(keys)):
                self.found(case, f"{type(exc).__name__} names none of {sorted(map(str, keys))}:"
                                  f" {short(text)}")
        except Exception as exc:  # the contract's "traceback"
            self.found(case, f"{type(exc).__name__}: {short(str(exc))}")
        else:
            self.outcome(case, "works")

    def outcome(self, case: str, text: str) -> None:
        """Record a case that kept the contract: ``"works"`` or its one-line message."""
        self.report.outcomes.append((self.door, case, text))

    def found(self, case: str, what: str) -> None:
        """Record a finding."""
        self.report.outcomes.append((self.door, case, f"FINDING {what}"))
        self.report.findings.append(Finding(self.door, case, what))


def _scenario_door(rec: Recorder, n: int, seed: int) -> None:
    import numpy as np
    from hypothesis import given

    from uav_timewindow_env import ScenarioConfig, TerrainConfig, UAVLimits

    st, odd = strategies()
    parts = {cls: {f.name: f.default for f in fields(cls) if not callable(f.default)}
             for cls in (ScenarioConfig, UAVLimits, TerrainConfig)}
    parts[ScenarioConfig].pop("terrain", None)
    parts[ScenarioConfig].pop("limits", None)

    def values(cls):
        return st.dictionaries(st.sampled_from(sorted(parts[cls])), st.one_of(
            odd, st.sampled_from(sorted(parts[cls])).flatmap(
                lambda k: _near(st, parts[cls][k]))), max_size=3)

    # limits and terrain are made first: mostly left default, so that the scenario's own
    # fields are reached
    @drive(n, seed)
    @given(values(ScenarioConfig), st.one_of(st.just({}), st.just({}), values(UAVLimits)),
           st.one_of(st.just({}), st.just({}), values(TerrainConfig)))
    def case(top, limits, terrain):
        def call():
            kwargs = dict(top)
            if limits:
                kwargs["limits"] = UAVLimits(**limits)
            if terrain:
                kwargs["terrain"] = TerrainConfig(**terrain)
            ScenarioConfig(**kwargs).sample(np.random.default_rng(0))

        text = f"ScenarioConfig({short(top)}, limits={short(limits)}, terrain={short(terrain)})"
        rec.api(text, call, [*top, *limits, *terrain, "limits", "terrain"],
                draw_errors=(RuntimeError,))

    case()


def _make_config_door(rec: Recorder, n: int, seed: int) -> None:
    import numpy as np
    from hypothesis import given

    from uav_timewindow_env import PRESETS, ScenarioConfig, make_config

    st, odd = strategies()
    names = sorted({f.name for f in fields(ScenarioConfig)} | {"n_peaks", "bogus", ""})
    overrides = st.dictionaries(st.sampled_from(names), st.one_of(odd, st.integers(0, 12)),
                                max_size=3)

    @drive(n, seed)
    @given(st.one_of(st.sampled_from(PRESETS), odd), overrides)
    def case(preset, kwargs):
        def call():
            make_config(preset, **kwargs).sample(np.random.default_rng(0))

        rec.api(f"make_config({short(preset)}, **{short(kwargs)})", call,
                ["preset", *kwargs], draw_errors=(RuntimeError,))

    case()


def _reset_door(rec: Recorder, n: int, seed: int) -> None:
    import numpy as np
    from hypothesis import given

    from uav_timewindow_env import BatchedEnv, make_config, parallel_env

    st, odd = strategies()
    env = parallel_env(preset="paper")
    scenario = make_config("paper").sample(np.random.default_rng(0))
    other = make_config("random", n_uavs=3).sample(np.random.default_rng(0))
    batch = BatchedEnv([scenario, scenario])
    things = st.one_of(odd, st.sampled_from([scenario, other]))
    options = st.one_of(odd, st.dictionaries(st.sampled_from(["scenario", "seed", "bogus"]),
                                             things, max_size=2))
    seeds = st.one_of(odd, st.integers(0, 2**70), st.just(np.int64(3)))

    @drive(n, seed)
    @given(st.booleans(), seeds, options, st.one_of(odd, st.lists(st.integers(-3, 3))),
           st.one_of(st.none(), st.lists(things, max_size=3)))
    def case(pettingzoo, seed_value, opts, index, scenarios):
        if pettingzoo:
            rec.api(f"env.reset(seed={short(seed_value)}, options={short(opts)})",
                    lambda: env.reset(seed=seed_value, options=opts),
                    ["seed", "options"])
        else:
            rec.api(f"BatchedEnv.reset({short(index)}, {short(scenarios)})",
                    lambda: batch.reset(index, scenarios), ["index", "scenario"])

    case()


def _actions_door(rec: Recorder, n: int, seed: int) -> None:
    import numpy as np
    from hypothesis import given

    from uav_timewindow_env import BatchedEnv, make_config, parallel_env

    st, odd = strategies()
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

    @drive(n, seed)
    @given(st.booleans(), joint)
    def case(pettingzoo, actions):
        if pettingzoo:
            def call():
                if not env.agents:
                    env.reset(seed=0)
                env.step(actions)

            rec.api(f"env.step({short(actions)})", call, ["actions", "agent"],
                    errors=(ValueError, TypeError, KeyError))
        else:
            rec.api(f"BatchedEnv.step({short(actions)})", lambda: batch.step(actions),
                    ["actions"])

    case()


def drive(n: int, seed: int):
    """Decorate a hypothesis test to run ``n`` generated cases, seeded, without a
    database or shrinking (the case functions record, they never fail)."""
    from hypothesis import HealthCheck, Phase, settings
    from hypothesis import seed as seeded

    def wrap(test):
        return seeded(seed)(settings(max_examples=max(1, n), deadline=None, database=None,
                                     phases=[Phase.generate],
                                     suppress_health_check=list(HealthCheck))(test))

    return wrap


# --------------------------------------------------------------------------- the run


def run_fuzz(n: int, seed: int = 0, doors: tuple[str, ...] = DOORS,
             more: dict[str, Callable[[Recorder, int, int], None]] | None = None
             ) -> FuzzReport:
    """Run ``n`` generated cases, shared out over ``doors`` and the doors of ``more`` (the
    remainder to the first ones), and return what was tried and found.

    :param seed: hypothesis's seed: the same ``n`` and seed draw the same cases.
    :param more: further doors by name, each called as ``door(recorder, n, seed)`` (the
        command line's: :func:`agents.cli.fuzz_door.cli_door`, which this package cannot
        import).
    :raises ImportError: hypothesis (the ``test`` extra) is not installed.
    :raises ValueError: a door that is not one of :data:`DOORS`.
    """
    try:
        import hypothesis  # noqa: F401
    except ImportError as exc:
        raise ImportError(f"the fuzz needs hypothesis ({exc}): pip install"
                          " 'uav-timewindow[test]'") from exc
    unknown = [d for d in doors if d not in DOORS]
    if unknown:
        raise ValueError(f"unknown door(s) {unknown}; choose from {DOORS}")
    runs = {"scenario": _scenario_door, "make_config": _make_config_door,
            "reset": _reset_door, "actions": _actions_door}
    runs = {**{d: runs[d] for d in doors}, **(more or {})}
    report = FuzzReport()
    share, extra = divmod(n, len(runs))
    for i, (door, run) in enumerate(runs.items()):
        count = share + (i < extra)
        if count == 0:
            continue
        rec = Recorder(report, door)
        run(rec, count, seed)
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
