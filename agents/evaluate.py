"""One evaluation for every agent: ``uav-tw evaluate``.

Every agent flies the same held-out scenarios (episode ``k`` is
``make_config(preset).sample`` from ``SeedSequence([seed, k])``: the same terrain, starts
and windows for everyone) in the PettingZoo env, acting deterministically (the random
agent is seeded per episode). Results are appended one JSON line per (episode, agent) to
``DIR/episodes.jsonl`` as they finish and resume like ``uav-tw reproduce``
(:mod:`baselines.experiment`). Agent specs: ``straight``, ``random``, an optimiser name
(``gwo``, ``wpa``, ``pso``, ``afsa``, ``ga``: a :class:`~agents.planner_agent.PlannerAgent`),
``ppo=DIR`` (a :class:`~agents.ppo.PPOAgent` trained into ``DIR``) and ``rllib=DIR`` (an
:class:`~agents.rllib_ppo.RLlibAgent` trained with ``uav-tw train --engine rllib``).

Per episode: ``on_time``, the headline (:func:`uav_timewindow_env.metrics.on_time_success`:
every UAV arrives inside its own window, none fails, no separation violation), the UAVs
inside their window (``in_window``) and the mean ``|arrival - window centre|`` of the arrived
UAVs (``centre_error``); every UAV's ``statuses``, ``arrival_times`` (``None`` where it did
not arrive), ``windows`` and ``min_separations``, so that any metric can be recomputed
from the records; ``success`` (every UAV arrives, none fails, no separation violation,
at any time), failures (crashed, collided or out of the box), separation violation (any pair closer
than the safe distance), window violations (arrivals outside the window), the arrival
spread and the flight-time error of the arrived UAVs (the paper's Table 3 metric on the
flown arrival times), mean path length and fitness, and the agent's compute time
(``reset``, i.e. planning, plus every ``act``).

Outputs: ``comparison.md`` and ``comparison.csv`` (one row per agent, on-time success
first with its 95% Wilson interval), ``comparison.png`` (box plots of every arrived UAV's
arrival minus its window centre, with the window shaded, and of the path length; the
on-time success of each agent in the title) and ``trajectories_<agent>.png`` (the
first episode's flown paths in 3D).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from baselines.experiment import backend_map, run_resumable
from baselines.minimize import OPTIMIZERS
from baselines.planner import SYNC_MODES
from baselines.time_sync import flight_time_error, flight_time_spread
from uav_timewindow_env.metrics import on_time_success, timing_summary, wilson_interval
from uav_timewindow_env.validation import non_negative

from .planner_agent import TIMINGS

__all__ = [
    "EvaluationConfig",
    "fly_episode",
    "held_out_scenarios",
    "make_agent",
    "run_evaluation",
]

BUILTIN = ("straight", "random")


def held_out_scenarios(preset: str, seed: int, episodes: Sequence[int]) -> list:
    """Episode ``k``'s scenario: ``make_config(preset).sample`` from
    ``SeedSequence([seed, k])``."""
    from uav_timewindow_env import make_config

    config = make_config(preset)
    return [config.sample(np.random.default_rng(np.random.SeedSequence([seed, k])))
            for k in episodes]


def check_agent_spec(spec: str) -> str:
    """Validate one ``--agents`` entry; returns it.

    :raises ValueError: unknown name, or ``ppo=DIR`` / ``rllib=DIR`` whose folder holds no
        trained model.
    """
    if spec in BUILTIN or spec in OPTIMIZERS:
        return spec
    if spec.startswith("ppo="):
        path = Path(spec[4:])
        for name in ("model.zip", "vecnormalize.pkl"):
            if not (path / name).is_file():
                raise ValueError(f"agent {spec!r}: {path / name} not found")
        return spec
    if spec.startswith("rllib="):
        from .rllib_ppo import is_rllib_run

        if not is_rllib_run(spec[6:]):
            raise ValueError(f"agent {spec!r}: no RLlib checkpoint in {spec[6:]}"
                             " (train one with uav-tw train --engine rllib)")
        return spec
    raise ValueError(
        f"unknown agent {spec!r}; choose from {', '.join(BUILTIN + tuple(OPTIMIZERS))}"
        ", ppo=DIR or rllib=DIR"
    )


def agent_label(spec: str) -> str:
    """The short name of an agent spec in figures and file names: the spec itself for a
    named agent, ``ppo:NAME`` for ``ppo=DIR`` (``NAME`` the folder's name, with its
    parent for a ``best`` folder: ``ppo=runs/ppo_s0/best`` -> ``ppo:ppo_s0-best``), so
    that several policies in one evaluation keep apart."""
    kind, sep, path = spec.partition("=")
    if not sep:
        return kind
    parts = Path(path).parts
    if len(parts) >= 2 and parts[-1] == "best":
        return f"{kind}:{parts[-2]}-best"
    return f"{kind}:{parts[-1]}" if parts else kind


def make_agent(spec: str, planner_options: dict[str, Any]):
    """The agent an ``--agents`` entry names."""
    from .reference import RandomAgent, StraightLineAgent

    if spec == "straight":
        return StraightLineAgent()
    if spec == "random":
        return RandomAgent()
    if spec in OPTIMIZERS:
        from .planner_agent import PlannerAgent

        return PlannerAgent(spec, **planner_options)
    if spec.startswith("rllib="):
        from .rllib_ppo import RLlibAgent

        return RLlibAgent.load(spec[6:])
    from .ppo import PPOAgent

    return PPOAgent.load(spec[4:])


@dataclass(frozen=True)
class EvaluationConfig:
    """The arguments that define an evaluation (stored in ``DIR/config.json``).

    :param agents: agent specs.
    :param episodes: held-out episodes per agent.
    :param seed: seed of the held-out scenarios.
    :param preset: scenario preset.
    :param planner_iterations: generations of the planner agents (Table 1: 100).
    :param planner_pop_size: their population size.
    :param planner_sync: the planners' time adjustment (:func:`baselines.planner.plan`):
        ``"consensus"`` by default, because with the paper's literal rule the speeds drift
        to ``v_min`` over the generations and the UAVs arrive late or time out in the env.
    :param planner_separation_margin: the planner agents'
        :class:`~agents.planner_agent.PlannerAgent` ``separation_margin``: 1.5 by
        default, because the plans' closest approaches sit right at the safe distance
        (the penalty starts there) and tracking deviates from the plan.
    :param planner_timing: their ``timing``: ``"window"`` by default, because the time
        adjustment only slows UAVs down and can leave a synchronised plan late.
    :param planner_repairs: their ``repair_rounds``: 2 by default, because the optimisers'
        best paths can break a constraint (too long for the window, a turn too sharp, too
        close to another UAV), and flown so they fail (:mod:`agents.plan_repair`).
    """

    agents: tuple[str, ...] = ("straight", "random", "gwo", "wpa", "pso", "afsa", "ga")
    episodes: int = 100
    seed: int = 2024
    preset: str = "paper"
    planner_iterations: int = 100
    planner_pop_size: int = 100
    planner_sync: str = "consensus"
    planner_separation_margin: float = 1.5
    planner_timing: str = "window"
    planner_repairs: int = 2

    def __post_init__(self) -> None:
        if not self.agents:
            raise ValueError("agents must name at least one agent")
        for spec in self.agents:
            check_agent_spec(spec)
        if len(set(self.agents)) != len(self.agents):
            raise ValueError(f"agents must not repeat, got {list(self.agents)}")
        v = self.planner_repairs
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise ValueError(f"planner_repairs must be an integer >= 0, got {v!r}")
        for name in ("episodes", "planner_iterations", "planner_pop_size"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        non_negative("planner_separation_margin", self.planner_separation_margin)
        if self.planner_timing not in TIMINGS:
            raise ValueError(f"planner_timing must be one of {TIMINGS}, got"
                             f" {self.planner_timing!r}")
        if self.planner_sync not in SYNC_MODES:
            raise ValueError(f"planner_sync must be one of {SYNC_MODES}, got {self.planner_sync!r}")

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["agents"] = list(self.agents)
        return d


_AGENTS: dict[tuple, Any] = {}  # per process: a PPO policy is loaded once


class _Timed:
    """An agent wrapper that adds up the seconds spent in ``reset`` and ``act``."""

    def __init__(self, agent: Any) -> None:
        self.agent = agent
        self.seconds = 0.0

    def reset(self, env: Any, seed: int | None = None) -> None:
        start = time.perf_counter()
        self.agent.reset(env, seed=seed)
        self.seconds += time.perf_counter() - start

    def act(self, observations):
        start = time.perf_counter()
        actions = self.agent.act(observations)
        self.seconds += time.perf_counter() - start
        return actions


def fly_episode(agent: Any, preset: str, scenario, seed: int | None = None,
                trajectory: bool = False) -> dict[str, Any]:
    """Fly ``agent`` on ``scenario`` in the PettingZoo env; the episode's metrics (see the
    module docstring), plus ``trajectory`` ``(T, U, 3)`` when asked."""
    from uav_timewindow_env import parallel_env

    from .reference import run_episode

    env = parallel_env(config=preset)
    timed = _Timed(agent)
    trail: list[np.ndarray] = []
    last = run_episode(env, timed, seed=seed, options={"scenario": scenario},
                       on_step=(lambda e: trail.append(e.unwrapped.core.pos[0].copy()))
                       if trajectory else None)
    flights = [last[a] for a in env.possible_agents]
    statuses = [f["status"] for f in flights]
    times = [f["arrival_time"] if f["status"] == "arrived" else None for f in flights]
    windows = scenario.windows.tolist()
    arrived = [t for t in times if t is not None]
    failed = sum(s in ("crashed", "collided", "out_of_bounds") for s in statuses)
    safe = scenario.limits.safe_distance
    separations = [float(f["min_separation"]) for f in flights]
    sep_violation = any(m < safe for m in separations)
    inside, centre_error = timing_summary(times, windows)
    record: dict[str, Any] = {
        "on_time": on_time_success(statuses, times, windows, separations, safe),
        "in_window": inside,
        "centre_error": centre_error,
        "success": len(arrived) == len(flights) and not sep_violation,
        "arrived": len(arrived),
        "failed": int(failed),
        "separation_violation": bool(sep_violation),
        "window_violations": int(sum(f["status"] == "arrived" and f["window_violation"] > 0
                                     for f in flights)),
        "arrival_spread": flight_time_spread(arrived) if len(arrived) >= 2 else None,
        "flight_time_error": flight_time_error(arrived) if len(arrived) >= 2 else None,
        "path_length": float(np.mean([f["path_length"] for f in flights])),
        "fitness": float(np.mean([f["fitness"] for f in flights])),
        "statuses": statuses,
        "arrival_times": times,
        "windows": windows,
        "min_separations": separations,
        "compute_time": timed.seconds,
    }
    if trajectory:
        record["trajectory"] = np.array(trail).round(3).tolist()
    return record


def run_episode_record(config: EvaluationConfig, episode: int, spec: str) -> dict[str, Any]:
    """Fly one held-out episode with one agent; returns its JSON record."""
    options = {"iterations": config.planner_iterations, "pop_size": config.planner_pop_size,
               "sync": config.planner_sync,
               "separation_margin": config.planner_separation_margin,
               "timing": config.planner_timing, "repair_rounds": config.planner_repairs}
    key = (spec, *options.values())
    if key not in _AGENTS:
        _AGENTS[key] = make_agent(spec, options)
    scenario = held_out_scenarios(config.preset, config.seed, [episode])[0]
    record = fly_episode(_AGENTS[key], config.preset, scenario, seed=episode,
                         trajectory=episode == 0)
    return {"episode": episode, "agent": spec, **record}


def _task(args):
    config, episode, spec = args
    return run_episode_record(EvaluationConfig(**{**config, "agents": tuple(config["agents"])}),
                              episode, spec)


def run_evaluation(config: EvaluationConfig, out: str | Path, *, workers: int | None = None,
                   progress: bool = True, backend: str = "local",
                   ray_address: str | None = None) -> list[dict[str, Any]]:
    """Run (or resume) the evaluation into ``out``; returns every record (``backend`` and
    ``ray_address`` as in :func:`baselines.experiment.run_experiment`)."""
    keys = [(k, a) for k in range(config.episodes) for a in config.agents]
    return run_resumable(
        Path(out), config.to_json(), "episodes.jsonl", ("episode", "agent"), keys, _task,
        workers=workers, progress=progress, label="episodes",
        map_tasks=backend_map(backend, _task, ray_address, workers),
    )


# --------------------------------------------------------------------------- outputs


def summarise(records: Sequence[dict[str, Any]], agents: Sequence[str]) -> list[dict]:
    rows = []
    for spec in agents:
        recs = [r for r in records if r["agent"] == spec]
        if not recs:
            continue
        n_uavs = len(recs[0]["statuses"])

        def mean_of(key, recs=recs):
            vals = [r[key] for r in recs if r[key] is not None]
            return float(np.mean(vals)) if vals else float("nan")

        arrived = sum(r["arrived"] for r in recs)
        on_time = sum(bool(r["on_time"]) for r in recs)
        lo, hi = wilson_interval(on_time, len(recs))
        rows.append({
            "agent": spec,
            "episodes": len(recs),
            "on_time_rate": on_time / len(recs),
            "on_time_low": lo,
            "on_time_high": hi,
            "in_window_share": float(sum(r["in_window"] for r in recs) / (n_uavs * len(recs))),
            "centre_error": mean_of("centre_error"),
            "success_rate": float(np.mean([r["success"] for r in recs])),
            "crash_rate": float(sum(r["failed"] for r in recs) / (n_uavs * len(recs))),
            "separation_violations": float(np.mean([r["separation_violation"] for r in recs])),
            "window_violations": (float(sum(r["window_violations"] for r in recs) / arrived)
                                  if arrived else float("nan")),
            "arrival_spread": mean_of("arrival_spread"),
            "flight_time_error": mean_of("flight_time_error"),
            "path_length": mean_of("path_length"),
            "fitness": mean_of("fitness"),
            "compute_time": mean_of("compute_time"),
        })
    return rows


_COLUMNS = (
    ("agent", "agent", "{}"), ("episodes", "episodes", "{}"),
    ("on_time_rate", "on-time success", "{:.0%}"),
    ("on_time_ci", "95% interval", "{}"),
    ("in_window_share", "UAVs inside their window", "{:.0%}"),
    ("centre_error", "abs(arrival - window centre) (s)", "{:.3g}"),
    ("success_rate", "success (any time)", "{:.0%}"), ("crash_rate", "UAV failures", "{:.0%}"),
    ("separation_violations", "episodes with a separation violation", "{:.0%}"),
    ("window_violations", "arrivals outside the window", "{:.0%}"),
    ("arrival_spread", "arrival spread (s)", "{:.3g}"),
    ("flight_time_error", "flight-time error (s)", "{:.3g}"),
    ("path_length", "path length", "{:.1f}"), ("fitness", "fitness", "{:.1f}"),
    ("compute_time", "compute per episode (s)", "{:.3g}"),
)


def _ci(row: dict[str, Any]) -> str:
    return f"{row['on_time_low']:.0%}-{row['on_time_high']:.0%}"


def _cell(fmt: str, value: Any) -> str:
    """A table cell; ``-`` where there is nothing to average (e.g. the spread of an agent
    none of whose UAVs arrived), NaN in the CSV."""
    if isinstance(value, float) and math.isnan(value):
        return "-"
    return fmt.format(value)


def write_outputs(records, config: EvaluationConfig, out: str | Path,
                  figures: bool = True) -> dict[str, Path]:
    out = Path(out)
    agents = [a for a in config.agents if any(r["agent"] == a for r in records)]
    rows = summarise(records, agents)
    head = "| " + " | ".join(label for _, label, _ in _COLUMNS) + " |"
    sep = "|" + "|".join("---" if k == "agent" else "---:" for k, _, _ in _COLUMNS) + "|"
    for r in rows:
        r["on_time_ci"] = _ci(r)
    body = ["| " + " | ".join(_cell(fmt, r[k]) for k, _, fmt in _COLUMNS) + " |" for r in rows]
    md = "\n".join([
        "# Every agent on the same held-out scenarios",
        "",
        f"{config.episodes} episodes of the `{config.preset}` preset (seed {config.seed})."
        " On-time success = every UAV arrives inside its own window, none fails, no"
        " separation violation (95% Wilson interval beside it); success (any time) drops"
        " the window; window centre distance, spread and flight-time error (mean pairwise"
        " |t_i - t_j|) are over the arrived UAVs.",
        "",
        head, sep, *body, "",
    ])
    written = {"comparison.md": out / "comparison.md", "comparison.csv": out / "comparison.csv"}
    written["comparison.md"].write_text(md)
    keys = [k for k, _, _ in _COLUMNS if k != "on_time_ci"]
    keys[3:3] = ["on_time_low", "on_time_high"]
    csv = [",".join(keys)] + [",".join(str(r[k]) for k in keys) for r in rows]
    written["comparison.csv"].write_text("\n".join(csv) + "\n")
    if figures:
        written.update(_figures(records, agents, config, out))
    return written


def _figures(records, agents, config, out: Path) -> dict[str, Path]:
    from baselines.figures import plot_paths
    from uav_timewindow_env.rendering import require_matplotlib

    plt = require_matplotlib()
    written = {}
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    # every arrived UAV's arrival time minus its own window's centre, against the window
    offsets = [[t - 0.5 * (lo + hi) for r in records if r["agent"] == x
                for t, (lo, hi) in zip(r["arrival_times"], r["windows"], strict=True)
                if t is not None] for x in agents]
    half = [0.5 * (hi - lo) for r in records for lo, hi in r["windows"]]
    length = [[r["path_length"] for r in records if r["agent"] == x] for x in agents]
    labels = [agent_label(x) for x in agents]
    if half and min(half) == max(half):
        a.axhspan(-half[0], half[0], color="tab:green", alpha=0.15,
                  label=f"the window (+-{half[0]:g} s)")
        a.legend(loc="upper right", fontsize=8)
    a.boxplot([o if o else [np.nan] for o in offsets], tick_labels=labels)
    a.set_title("arrival time minus window centre (arrived UAVs)")
    a.set_ylabel("seconds")
    b.boxplot(length, tick_labels=labels)
    b.set_title("mean path length")
    for ax in (a, b):
        ax.grid(alpha=0.3, axis="y")
        ax.tick_params(axis="x", labelrotation=20)
    on_time = [np.mean([r["on_time"] for r in records if r["agent"] == x]) for x in agents]
    fig.suptitle(f"{config.episodes} held-out episodes; on-time success: "
                 + ", ".join(f"{lab} {v:.0%}" for lab, v in zip(labels, on_time, strict=True)),
                 fontsize=9)
    written["comparison.png"] = out / "comparison.png"
    fig.savefig(written["comparison.png"], dpi=120)
    plt.close(fig)
    scenario = held_out_scenarios(config.preset, config.seed, [0])[0]
    for spec, label in zip(agents, labels, strict=True):
        rec = next((r for r in records if r["agent"] == spec and "trajectory" in r), None)
        if rec is None:
            continue
        fig = plt.figure(figsize=(6, 5), constrained_layout=True)
        ax = fig.add_subplot(projection="3d")
        paths = np.transpose(np.asarray(rec["trajectory"]), (1, 0, 2))
        plot_paths(ax, scenario, paths, f"{label}, episode 0: {', '.join(rec['statuses'])}")
        name = f"trajectories_{label.replace(':', '_')}.png"
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        written[name] = out / name
    return written
