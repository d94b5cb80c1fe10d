"""The Monte-Carlo experiment that reproduces the paper's Table 3 (``uav-tw reproduce``).

Each *run* draws one ``paper`` scenario (random mountains) from
``SeedSequence([seed, run])`` (``scenario="fresh"``), or every run plans the one
:func:`fixed_scenario` (``scenario="fixed"``: runs then differ only by the optimisers'
seeds); every algorithm plans that same scenario (so comparisons are paired), seeded by
``SeedSequence([seed, run, crc32(name)])``. The readings of the paper's open points
(where the speeds start each generation, how often Eqs 18-20 run, the scenario, the goal
slots' radius, the free waypoints per UAV; :mod:`baselines.paper.open_points`) are fields of
:class:`ExperimentConfig`. The sweep is resumable
(:func:`baselines.runs.sweep.run_resumable`): runs go to a process pool (or Ray), the parent
appends one JSON line per (run, algorithm) to ``DIR/runs.jsonl`` as each finishes, under a
header naming the sweep (seed, budget, protocol, sync, the readings, algorithms, every
other argument but ``runs``, the scenario config, the package version), so a killed sweep
loses at most the runs in flight; a rerun with the same arguments runs only what is
missing, one with a larger ``runs`` only the new runs; a line of another sweep, a repeated
or out-of-range (run, algorithm) or a malformed line is refused naming its line number (a
last line cut short by a kill is dropped and redone). The tables depend only on the set
of lines, not their order.

Outputs (see :func:`write_outputs`): ``table3.md``/``table3.csv`` (the paper's form plus
median, std, spread, path length, violation rate and wall time, next to the paper's own
numbers), ``stats.md`` (a Friedman test over the algorithms paired by run with their mean
ranks, and pairwise Wilcoxon signed-rank tests with Holm's correction as its post-hoc), and
the figures ``fig3_fitness.png``, ``fig4_flight_time.png``, ``fig5_paths.png``,
``fig6_boxplots.png`` (:mod:`baselines.paper.figures`).
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from uav_timewindow_env.scenario import PRESETS, make_config
from uav_timewindow_env.terrain import Terrain

from ..optimizers.base import check_pop_size
from ..optimizers.minimize import OPTIMIZERS
from ..planning.planner import PAPER_BUDGET, PROTOCOLS, plan
from ..planning.time_sync import SYNC_PRESETS, resolve_sync
from ..runs.results_store import RecordSchema, read_results
from ..runs.sweep import Sweep, backend_map, run_resumable

__all__ = [
    "ALGORITHMS",
    "BUDGETS",
    "PAPER_TABLE3",
    "RUN_SCHEMA",
    "ExperimentConfig",
    "fixed_scenario",
    "friedman",
    "friedman_matrix",
    "load_runs",
    "run_experiment",
    "summarise",
    "write_outputs",
]

ALGORITHMS = ("gwo", "wpa", "pso", "afsa", "ga")
#: The optimisers' budgets: Table 1's, or the same evaluations for every algorithm.
BUDGETS = ("paper", "equal-evals")
#: Table 3 of the paper (400 runs): optimal, mean, worst, variance of the flight-time
#: error. The paper's "GWO" is the wolf-pack algorithm of its Eqs 13-17 (our ``wpa``).
PAPER_TABLE3 = {
    "PSO": (0.08, 0.382, 4.41, 0.146),
    "GWO": (0.017, 0.213, 2.57, 0.0453),
    "AFO": (0.05, 0.315, 5.19, 0.0992),
    "GA": (0.029, 0.825, 2.69, 0.703),
}
#: Evaluations per UAV of the ``equal-evals`` budget: Table 1's 100 x 100.
EQUAL_EVALS = PAPER_BUDGET["pop_size"] * PAPER_BUDGET["iterations"]
HISTORY_RUNS = 1  # runs whose per-generation histories and paths are kept (for figures)
SCENARIOS = ("fresh", "fixed")
#: The terrain of ``scenario="fixed"``: the peaks ``(x, y, h, sx, sy)`` of run 0 of seed 0
#: (``make_config("paper").sample(default_rng(SeedSequence([0, 0])))``) rounded to 0.1 and
#: frozen here, so that a change to the terrain sampler cannot move it. Base height 0.
FIXED_PEAKS = (
    (61.0, 31.6, 21.6, 6.1, 12.5),
    (83.0, 58.5, 49.2, 10.3, 13.5),
    (40.7, 89.8, 59.2, 11.5, 11.2),
    (65.1, 41.1, 25.4, 11.8, 10.2),
    (73.0, 29.2, 55.1, 6.5, 8.7),
    (22.0, 46.0, 51.9, 7.8, 6.4),
)


@dataclass(frozen=True)
class ExperimentConfig:
    """The arguments that define a sweep (copied to ``DIR/config.json``).

    :param runs: random scenarios (the paper: 400).
    :param algorithms: the optimisers, from gwo, wpa, pso, afsa, ga.
    :param budget: ``"paper"``: Table 1 (100 individuals, 100 generations);
        ``"equal-evals"``: the same evaluations per UAV (``evals``) for every algorithm.
    :param seed: master seed: run r draws its scenario and planner from
        ``SeedSequence([seed, r])``.
    :param iterations: generations of the ``paper`` budget (Table 1: 100).
    :param pop_size: individuals per UAV of the ``paper`` budget (Table 1: 100).
    :param evals: evaluations per UAV of the ``equal-evals`` budget.
    :param protocol: ``"paper"``: one iteration per UAV per generation, then the time
        adjustment (Section 3.3); ``"joint"``: one optimiser over all UAVs.
    :param sync: the paper protocol's speed adjustment, a preset of ``speed_start`` and
        ``sync_rounds``: ``"paper"`` (the paper's literal rule: carry, once) or
        ``"consensus"`` (on_time, fixed_point).
    :param speed_start: where each generation's speeds start before Eqs 18-20, overriding
        the ``sync`` preset's: ``"carry"`` (last generation's), ``"v_mid"`` or
        ``"on_time"`` (:mod:`baselines.planning.time_sync`); ``None`` keeps the preset's.
    :param sync_rounds: rounds of Eqs 18-20 per generation, overriding the ``sync``
        preset's: ``"once"`` or ``"fixed_point"``; ``None`` keeps the preset's.
    :param scenario: ``"fresh"``: random mountains per run; ``"fixed"``: one documented
        scenario (:func:`fixed_scenario`) in every run.
    :param goal_slot_radius: radius of the goal slots around the common goal (0: the
        paper's literal common goal point).
    :param n_waypoints: free waypoints per UAV.
    :param task: the task the scenarios are drawn from (a name of
        ``uav_timewindow_env.TASKS``): ``"paper"`` (the paper's experiment, the default)
        or another task, whose own config then sets the slots (``goal_slot_radius`` and
        ``scenario="fixed"`` are the paper task's only).

    ``sync``, ``speed_start`` and ``sync_rounds`` are stored in one canonical form (so one
    reading has one identity): ``sync`` is the preset the two parts make, or ``"paper"``,
    and a part is ``None`` where it equals that preset's. The readings' fields enter
    :meth:`to_json` only where they differ from their defaults, so a sweep stored before
    they existed still resumes.
    """

    runs: int = 400
    algorithms: tuple[str, ...] = ALGORITHMS
    budget: str = "paper"
    seed: int = 0
    iterations: int = PAPER_BUDGET["iterations"]
    pop_size: int = PAPER_BUDGET["pop_size"]
    evals: int = EQUAL_EVALS
    protocol: str = "paper"
    sync: str = "paper"
    speed_start: str | None = None
    sync_rounds: str | None = None
    scenario: str = "fresh"
    goal_slot_radius: float = 5.0
    n_waypoints: int = 4
    task: str = "paper"

    def __post_init__(self) -> None:
        for name in ("runs", "iterations", "pop_size", "evals", "n_waypoints"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or (
            self.seed < 0
        ):
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        if not self.algorithms:
            raise ValueError("algorithms must name at least one algorithm")
        unknown = [a for a in self.algorithms if a not in OPTIMIZERS]
        if unknown:
            raise ValueError(f"unknown algorithm(s) {unknown}; choose from {sorted(OPTIMIZERS)}")
        if len(set(self.algorithms)) != len(self.algorithms):
            raise ValueError(f"algorithms must not repeat, got {list(self.algorithms)}")
        for a in self.algorithms:  # before a sweep starts, not in its first task
            check_pop_size(self.pop_size, OPTIMIZERS[a].min_pop_size, a)
        if self.budget not in BUDGETS:
            raise ValueError(f"budget must be one of {BUDGETS}, got {self.budget!r}")
        if self.protocol not in PROTOCOLS:
            raise ValueError(f"protocol must be one of {PROTOCOLS}, got {self.protocol!r}")
        reading = resolve_sync(self.sync, self.speed_start, self.sync_rounds)
        preset = next((k for k, v in SYNC_PRESETS.items() if v == reading), "paper")
        parts = SYNC_PRESETS[preset]
        object.__setattr__(self, "sync", preset)
        object.__setattr__(self, "speed_start", None if reading[0] == parts[0] else reading[0])
        object.__setattr__(self, "sync_rounds", None if reading[1] == parts[1] else reading[1])
        if self.scenario not in SCENARIOS:
            raise ValueError(f"scenario must be one of {SCENARIOS}, got {self.scenario!r}")
        r = self.goal_slot_radius
        if isinstance(r, bool) or not isinstance(r, (int, float, np.integer, np.floating)) or (
            not np.isfinite(r) or r < 0
        ):
            raise ValueError(f"goal_slot_radius must be a finite number >= 0, got {r!r}")
        object.__setattr__(self, "goal_slot_radius", float(r))
        if self.task not in PRESETS:
            raise ValueError(f"task must be one of {PRESETS}, got {self.task!r}")
        if self.task != "paper" and (self.scenario != "fresh" or self.goal_slot_radius != 5.0):
            raise ValueError(f"task={self.task!r} draws its own scenarios and slots; scenario="
                             f"{self.scenario!r} and goal_slot_radius={self.goal_slot_radius:g}"
                             " are the paper task's (leave them at fresh and 5)")

    @property
    def reading(self) -> tuple[str, str]:
        """``(speed_start, sync_rounds)`` of the paper protocol's time adjustment."""
        return resolve_sync(self.sync, self.speed_start, self.sync_rounds)

    def scenario_of(self, run: int):
        """The scenario of run ``run`` (the same for every algorithm)."""
        return scenario_for_run(self.seed, run, scenario=self.scenario,
                                goal_slot_radius=self.goal_slot_radius, task=self.task)

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["algorithms"] = list(self.algorithms)
        for f in (*_READING_FIELDS, "task"):
            if d[f] == ExperimentConfig.__dataclass_fields__[f].default:
                del d[f]
        return d


_READING_FIELDS = ("speed_start", "sync_rounds", "scenario", "goal_slot_radius", "n_waypoints")


def fixed_scenario(goal_slot_radius: float = 5.0):
    """The one scenario of ``scenario="fixed"``: Section 4's starts and common goal (the
    ``paper`` preset) over the frozen terrain :data:`FIXED_PEAKS`. Its slots and window
    follow from ``goal_slot_radius`` as in the preset."""
    flat = make_config("paper", goal_slot_radius=goal_slot_radius,
                       terrain=replace(make_config("paper").terrain, n_peaks=0))
    # with fixed starts and goal and no peaks, sampling draws nothing from the generator
    scenario = flat.sample(np.random.default_rng(0))
    return replace(scenario, terrain=Terrain(base_height=0.0, peaks=np.array(FIXED_PEAKS)))


def scenario_for_run(seed: int, run: int, *, scenario: str = "fresh",
                     goal_slot_radius: float = 5.0, task: str = "paper"):
    """The scenario of one run (the same for every algorithm): the ``paper`` preset with
    the given slot radius, random mountains drawn from ``SeedSequence([seed, run])``
    (``"fresh"``) or :func:`fixed_scenario` (``"fixed"``, whatever the seed and run).
    Another ``task``: that task's config drawn from the same seed sequence."""
    if task != "paper":
        rng = np.random.default_rng(np.random.SeedSequence([seed, run]))
        return make_config(task).sample(rng)
    if scenario == "fixed":
        return fixed_scenario(goal_slot_radius)
    if scenario != "fresh":
        raise ValueError(f"scenario must be one of {SCENARIOS}, got {scenario!r}")
    rng = np.random.default_rng(np.random.SeedSequence([seed, run]))
    return make_config("paper", goal_slot_radius=goal_slot_radius).sample(rng)


def _algorithm_seed(seed: int, run: int, algorithm: str) -> np.random.SeedSequence:
    return np.random.SeedSequence([seed, run, zlib.crc32(algorithm.encode())])


def run_one(config: ExperimentConfig, run: int, algorithm: str) -> dict[str, Any]:
    """Plan one run with one algorithm; returns the JSON record."""
    scenario = config.scenario_of(run)
    budget = "paper" if config.budget == "paper" else config.evals
    start, rounds = config.reading
    result = plan(
        scenario, algorithm, protocol=config.protocol, budget=budget,
        pop_size=config.pop_size, iterations=config.iterations, n_waypoints=config.n_waypoints,
        sync=config.sync, speed_start=start, sync_rounds=rounds,
        seed=_algorithm_seed(config.seed, run, algorithm),
    )
    record: dict[str, Any] = {
        "run": run,
        "algorithm": algorithm,
        "flight_time_error": result.flight_time_error,
        "arrival_spread": result.arrival_spread,
        "flight_times": result.flight_times.tolist(),
        "speeds": result.speeds.tolist(),
        "miles": result.miles.tolist(),
        "fitness": result.fitness.tolist(),
        "violations": result.violations.tolist(),
        "feasible": result.feasible,
        "n_evals": result.n_evals,
        "generations": int(result.time_history.shape[0]),
        "wall_time": result.wall_time,
    }
    if run < HISTORY_RUNS:
        record["fitness_history"] = result.fitness_history.tolist()
        record["time_history"] = result.time_history.tolist()
        record["paths"] = result.paths.tolist()
    return record


def _task(args: tuple[dict[str, Any], int, str]) -> dict[str, Any]:
    config, run, algorithm = args
    return run_one(ExperimentConfig(**{**config, "algorithms": tuple(config["algorithms"])}),
                   run, algorithm)


# --------------------------------------------------------------------------- the file

#: The fields of a ``runs.jsonl`` record (:func:`run_one`); ``run`` 0 also keeps
#: ``fitness_history``, ``time_history`` and ``paths`` for the figures.
RUN_SCHEMA = RecordSchema(
    fields={
        "run": "int", "algorithm": "str", "flight_time_error": "number",
        "arrival_spread": "number", "flight_times": "list", "speeds": "list",
        "miles": "list", "fitness": "list", "violations": "list", "feasible": "bool",
        "n_evals": "int", "generations": "int", "wall_time": "number",
    },
    key=("run", "algorithm"),
)


def load_runs(path: Path, *, repair: bool = False) -> list[dict[str, Any]]:
    """Read and check a ``runs.jsonl`` (:func:`baselines.runs.results_store.read_results`
    against its own header).

    :param repair: drop (and truncate away) a last line cut short by a kill; otherwise
        such a line is an error too.
    :raises ValueError: a line that does not belong, naming its number.
    """
    return read_results(Path(path), RUN_SCHEMA, repair=repair)


def run_experiment(
    config: ExperimentConfig,
    out: Path,
    *,
    workers: int | None = None,
    progress: bool = True,
    backend: str = "local",
    ray_address: str | None = None,
) -> list[dict[str, Any]]:
    """Run (or resume, or extend to more runs) the sweep into ``out``; returns every
    record (:func:`baselines.runs.sweep.run_resumable`).

    :param workers: processes of the local pool (default: all cores); 1 runs in this
        process; with ``backend="ray"``, the CPUs of a local Ray instance.
    :param backend: ``"local"`` (a process pool) or ``"ray"`` (Ray tasks,
        :mod:`baselines.runs.ray_backend`); both append to the same resumable file.
    :param ray_address: the Ray cluster (``None``: start a local instance).
    :raises ValueError: ``out`` holds another sweep or a bad line, or is in use.
    :raises baselines.runs.worker_pool.SweepInterrupted: SIGINT or SIGTERM.
    """
    sweep = Sweep(
        command="reproduce", config=config.to_json(), extent="runs",
        file_name="runs.jsonl", schema=RUN_SCHEMA,
        tasks=[(run, alg) for run in range(config.runs) for alg in config.algorithms],
        tasks_hint=f"--runs {config.runs} asks for run 0-{config.runs - 1} of"
                   f" {', '.join(config.algorithms)}",
        extra={"scenario_config": make_config(config.task).to_json()},
    )
    return run_resumable(Path(out), sweep, _task, workers=workers, progress=progress,
                         label="runs", map_tasks=backend_map(backend, _task, ray_address,
                                                             workers))


# --------------------------------------------------------------------------- the tables


def summarise(records: Sequence[dict[str, Any]], algorithms: Sequence[str]) -> list[dict]:
    """One row per algorithm: Table 3's statistics and ours, over the runs."""
    rows = []
    for alg in algorithms:
        recs = sorted((r for r in records if r["algorithm"] == alg), key=lambda r: r["run"])
        if not recs:
            continue
        err = np.array([r["flight_time_error"] for r in recs])
        rows.append({
            "algorithm": alg,
            "runs": len(recs),
            "optimal": float(err.min()),
            "mean": float(err.mean()),
            "worst": float(err.max()),
            "variance": float(err.var(ddof=1)) if err.size > 1 else 0.0,
            "median": float(np.median(err)),
            "std": float(err.std(ddof=1)) if err.size > 1 else 0.0,
            "spread": float(np.mean([r["arrival_spread"] for r in recs])),
            "path_length": float(np.mean([np.mean(r["miles"]) for r in recs])),
            "violation_rate": float(np.mean([not r["feasible"] for r in recs])),
            "evals": float(np.mean([r["n_evals"] for r in recs])),
            "wall_time": float(np.mean([r["wall_time"] for r in recs])),
        })
    return rows


_COLUMNS = (
    ("algorithm", "algorithm", "{}"), ("runs", "runs", "{}"), ("optimal", "optimal", "{:.4g}"),
    ("mean", "mean", "{:.4g}"), ("worst", "worst", "{:.4g}"), ("variance", "variance", "{:.4g}"),
    ("median", "median", "{:.4g}"), ("std", "std", "{:.4g}"),
    ("spread", "mean spread (s)", "{:.4g}"), ("path_length", "mean path length", "{:.1f}"),
    ("violation_rate", "infeasible runs", "{:.0%}"), ("evals", "evaluations", "{:,.0f}"),
    ("wall_time", "wall time per run (s)", "{:.2f}"),
)


def reading_text(config: ExperimentConfig) -> str:
    """The sweep's reading of the paper in words (for the tables' captions)."""
    start, rounds = config.reading
    scenario = ("one fixed scenario" if config.scenario == "fixed"
                else "fresh random mountains per run")
    preset = f"sync {config.sync}: " if config.speed_start is None and (
        config.sync_rounds is None) else ""
    return (f"time adjustment {preset}speeds start {start}, Eqs 18-20 {rounds}, {scenario},"
            f" goal slot radius {config.goal_slot_radius:g},"
            f" {config.n_waypoints} free waypoint(s) per UAV")


def table3_markdown(rows: list[dict], config: ExperimentConfig) -> str:
    head = "| " + " | ".join(label for _, label, _ in _COLUMNS) + " |"
    sep = "|" + "|".join("---" if k == "algorithm" else "---:" for k, _, _ in _COLUMNS) + "|"
    body = ["| " + " | ".join(fmt.format(r[k]) for k, _, fmt in _COLUMNS) + " |" for r in rows]
    paper = ["| method | optimal | mean | worst | variance |", "|---|---:|---:|---:|---:|"]
    paper += [f"| {m} | {a} | {b} | {c} | {d} |" for m, (a, b, c, d) in PAPER_TABLE3.items()]
    budget = (
        f"Table 1 budget: {config.pop_size} individuals, {config.iterations} generations"
        if config.budget == "paper"
        else f"equal evaluations: {config.evals:,} per UAV"
    )
    return "\n".join([
        "# Table 3: flight-time error between UAVs",
        "",
        f"Flight-time error of a run = mean over UAV pairs of |t_i - t_j| (seconds), over"
        f" {config.runs} runs (seed {config.seed}); {budget};"
        f" protocol {config.protocol}, {reading_text(config)}.",
        "",
        "## Ours",
        "",
        head, sep, *body,
        "",
        "## The paper's Table 3 (400 runs)",
        "",
        "The paper's GWO is the wolf-pack algorithm of its Eqs 13-17 (our `wpa`).",
        "",
        *paper,
        "",
    ])


def table3_csv(rows: list[dict]) -> str:
    keys = [k for k, _, _ in _COLUMNS]
    lines = [",".join(keys)]
    lines += [",".join(str(r[k]) for k in keys) for r in rows]
    return "\n".join(lines) + "\n"


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm-Bonferroni adjusted p-values (same order as given)."""
    p = np.asarray(p_values, dtype=np.float64)
    m = p.size
    order = np.argsort(p, kind="stable")
    adjusted = np.empty(m)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p[i]))
        adjusted[i] = running
    return adjusted.tolist()


def _scipy_stats():
    try:
        import scipy.stats
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise ImportError(
            "the statistics need scipy: pip install 'uav-timewindow[paper]'"
        ) from exc
    return scipy.stats


def friedman(records, algorithms) -> dict[str, Any]:
    """Friedman test of the flight-time error over ``algorithms``, paired by run (the runs
    that every algorithm has), with each algorithm's mean rank (1: the smallest error of
    a run; ties share their mean rank). scipy's ``friedmanchisquare`` (with its tie
    correction) needs at least 3 algorithms and 2 runs; otherwise, or when every run ties
    every algorithm, ``statistic`` and ``p`` are NaN."""
    algorithms = list(algorithms)
    by = {a: {r["run"]: r["flight_time_error"] for r in records if r["algorithm"] == a}
          for a in algorithms}
    runs = sorted(set.intersection(*(set(v) for v in by.values()))) if algorithms else []
    x = np.array([[by[a][r] for a in algorithms] for r in runs]).reshape(len(runs),
                                                                          len(algorithms))
    return friedman_matrix(x, algorithms)


def friedman_matrix(x, names) -> dict[str, Any]:
    """Friedman test of ``x`` ``(blocks, treatments)`` (smaller is better: rank 1 is the
    smallest value of a block; ties share their mean rank), the treatments named
    ``names``: ``{"n": blocks, "k": treatments, "statistic", "p", "mean_ranks": {name:
    rank}}``. scipy's ``friedmanchisquare`` (with its tie correction) needs at least 3
    treatments and 2 blocks; otherwise, or when every block ties every treatment,
    ``statistic`` and ``p`` are NaN. :func:`friedman` (runs as blocks) and the task
    leaderboard (tasks as blocks, :mod:`agents.measuring.leaderboard`) use it."""
    stats = _scipy_stats()
    names = list(names)
    x = np.asarray(x, dtype=np.float64).reshape(-1, len(names))
    stat = p = float("nan")
    if len(names) >= 3 and len(x) >= 2 and not np.all(x == x[:, :1]):
        res = stats.friedmanchisquare(*x.T)
        stat, p = float(res.statistic), float(res.pvalue)
    mean_ranks = (stats.rankdata(x, axis=1).mean(axis=0) if len(x)
                  else np.full(len(names), np.nan))
    return {"n": len(x), "k": len(names), "statistic": stat, "p": p,
            "mean_ranks": {a: float(m) for a, m in zip(names, mean_ranks, strict=True)}}


def pairwise_wilcoxon(records, algorithms) -> list[dict[str, Any]]:
    """Wilcoxon signed-rank test of the flight-time error for every pair, paired by run,
    with Holm's correction over all pairs (the post-hoc of :func:`friedman`)."""
    wilcoxon = _scipy_stats().wilcoxon

    by = {a: {r["run"]: r["flight_time_error"] for r in records if r["algorithm"] == a}
          for a in algorithms}
    rows = []
    for i, a in enumerate(algorithms):
        for b in algorithms[i + 1:]:
            common = sorted(set(by[a]) & set(by[b]))
            x = np.array([by[a][r] for r in common])
            y = np.array([by[b][r] for r in common])
            if len(common) < 2 or np.all(x == y):
                p = 1.0
                stat = float("nan")
            else:
                res = wilcoxon(x, y)
                p, stat = float(res.pvalue), float(res.statistic)
            rows.append({"a": a, "b": b, "n": len(common), "statistic": stat, "p": p,
                         "median_diff": float(np.median(x - y)) if common else float("nan")})
    for row, adj in zip(rows, holm([r["p"] for r in rows]), strict=True):
        row["p_holm"] = adj
    return rows


def stats_markdown(rows: list[dict[str, Any]], ranks: dict[str, Any] | None = None) -> str:
    """``stats.md``: the Friedman test (``ranks``, from :func:`friedman`) and the pairwise
    tests (``rows``, from :func:`pairwise_wilcoxon`)."""
    lines = []
    if ranks is not None:
        order = sorted(ranks["mean_ranks"], key=ranks["mean_ranks"].get)
        verdict = ("not applicable (needs 3 algorithms, 2 runs and a run without a full tie)"
                   if ranks["p"] != ranks["p"] else
                   f"chi-square = {ranks['statistic']:.4g}, df = {ranks['k'] - 1},"
                   f" p = {ranks['p']:.3g}")
        lines += [
            "# Friedman test over the algorithms (flight-time error, paired by run)",
            "",
            f"{ranks['k']} algorithms over the {ranks['n']} runs that all of them have"
            f" (scipy.stats.friedmanchisquare): {verdict}. Mean rank per algorithm (1: the"
            " smallest error of a run; ties share their mean rank), best first:",
            "",
            "| algorithm | mean rank |",
            "|---|---:|",
            *(f"| {a} | {ranks['mean_ranks'][a]:.3f} |" for a in order),
            "",
            "Post-hoc: the pairwise Wilcoxon signed-rank tests below, Holm-corrected.",
            "",
        ]
    lines += [
        "# Pairwise Wilcoxon signed-rank tests (flight-time error, paired by run)",
        "",
        "Holm's correction over all pairs; `median diff` is the median of a - b (negative:"
        " a synchronises better).",
        "",
        "| a | b | runs | W | p | p (Holm) | median diff | significant at 0.05 |",
        "|---|---|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['a']} | {r['b']} | {r['n']} | {r['statistic']:.1f} | {r['p']:.3g} |"
            f" {r['p_holm']:.3g} | {r['median_diff']:.4g} |"
            f" {'yes' if r['p_holm'] < 0.05 else 'no'} |"
        )
    return "\n".join(lines) + "\n"


def write_outputs(records, config: ExperimentConfig, out: Path, figures: bool = True) -> dict:
    """Write the tables, the statistics and (with matplotlib) the figures; returns paths."""
    out = Path(out)
    algorithms = [a for a in config.algorithms if any(r["algorithm"] == a for r in records)]
    rows = summarise(records, algorithms)
    written = {}
    written["table3.md"] = out / "table3.md"
    written["table3.md"].write_text(table3_markdown(rows, config))
    written["table3.csv"] = out / "table3.csv"
    written["table3.csv"].write_text(table3_csv(rows))
    written["stats.md"] = out / "stats.md"
    written["stats.md"].write_text(stats_markdown(pairwise_wilcoxon(records, algorithms),
                                                  friedman(records, algorithms)))
    if figures:
        from .figures import write_figures

        written.update(write_figures(records, config, out))
    return written
