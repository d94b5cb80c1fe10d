"""One evaluation for every agent: ``uav-tw evaluate``.

Every agent flies the same held-out scenarios (episode ``k`` is
``make_config(preset).sample`` from ``SeedSequence([seed, k])``: the same terrain, starts
and windows for everyone) in the PettingZoo env, acting deterministically (the random
agent is seeded per episode). Results are appended one JSON line per (episode, agent) to
``DIR/episodes.jsonl`` as they finish and resume (or extend to more episodes) like
``uav-tw reproduce`` (:mod:`baselines.runs.sweep`; the file's identity also holds a fingerprint
of every ``ppo=DIR``/``rllib=DIR``/``benchmarl=DIR`` model). Agent specs: ``straight``,
``random``, an optimiser name (``gwo``, ``wpa``, ``pso``, ``afsa``, ``ga``: a
:class:`~agents.acting.planner_agent.PlannerAgent`), ``ppo=DIR`` (a
:class:`~agents.acting.ppo_agent.PPOAgent` trained into ``DIR``), ``rllib=DIR`` (an
:class:`~agents.training.rllib_ppo.RLlibAgent` trained with ``uav-tw train --engine
rllib``) and ``benchmarl=DIR`` (a :class:`~agents.acting.benchmarl_folder.BenchMARLAgent`
trained with ``uav-tw train --engine benchmarl``).

Per episode (:func:`agents.acting.episodes.fly_episode`): ``on_time``, the headline
(:func:`uav_timewindow_env.metrics.on_time_success`: every UAV arrives inside its own
window, none fails, no separation violation), the UAVs inside their window (``in_window``)
and the mean ``|arrival - window centre|`` of the arrived UAVs (``centre_error``); every
UAV's ``statuses``, ``arrival_times`` (``None`` where it did not arrive), ``windows`` and
``min_separations``, so that any metric can be recomputed from the records; ``success``
(every UAV arrives, none fails, no separation violation, at any time), failures (crashed,
collided or out of the box), separation violation (any pair closer than the safe distance),
window violations (arrivals outside the window), the arrival spread and the flight-time
error of the arrived UAVs (the paper's Table 3 metric on the flown arrival times), mean path
length and fitness, and the agent's compute time (``reset``, i.e. planning, plus every
``act``).

Outputs: ``comparison.md`` and ``comparison.csv`` (one row per agent, on-time success
first with its 95% Wilson interval), ``comparison.png`` (box plots of every arrived UAV's
arrival minus its window centre, with the window shaded, and of the path length; the
on-time success of each agent in the title) and ``trajectories_<agent>.png`` (the
first episode's flown paths: 3D, top view and clearance, a cross where a UAV failed).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from baselines.optimizers.minimize import OPTIMIZERS
from baselines.planner import SYNC_MODES
from baselines.runs.results_store import RecordSchema, fingerprint_files
from baselines.runs.sweep import Sweep, backend_map, run_resumable
from uav_timewindow_env.validation import non_negative

from ..acting.episodes import fly_episode, held_out_scenarios, summarise
from ..acting.planner_agent import REPAIR_ROUNDS, SEPARATION_MARGIN, SYNC, TIMING, TIMINGS

__all__ = [
    "EPISODE_SCHEMA",
    "EvaluationConfig",
    "evaluation_sweep",
    "make_agent",
    "model_fingerprint",
    "run_evaluation",
]

BUILTIN = ("straight", "random")


def check_agent_spec(spec: str) -> str:
    """Validate one ``--agents`` entry; returns it.

    :raises ValueError: unknown name, ``ppo=DIR`` / ``rllib=DIR`` whose folder holds no
        trained model (a folder in the pickled format passes here, unread; whether it may be
        loaded is :class:`EvaluationConfig`'s ``trust_pickle``).
    """
    if spec in BUILTIN or spec in OPTIMIZERS:
        return spec
    if spec.startswith("ppo="):
        from ..acting.policy_folder import check_policy_folder

        try:
            check_policy_folder(spec[4:], trust_pickle=True)
        except FileNotFoundError as exc:
            raise ValueError(f"agent {spec!r}: {exc}") from None
        return spec
    if spec.startswith("rllib="):
        from ..training.rllib_ppo import policy_files

        if policy_files(spec[6:]) is None:
            raise ValueError(f"agent {spec!r}: no RLlib checkpoint in {spec[6:]}"
                             " (train one with uav-tw train --engine rllib)")
        return spec
    if spec.startswith("benchmarl="):
        from ..acting.benchmarl_folder import policy_root

        try:
            policy_root(spec[10:])
        except FileNotFoundError as exc:
            raise ValueError(f"agent {spec!r}: {exc}") from None
        return spec
    raise ValueError(
        f"unknown agent {spec!r}; choose from {', '.join(BUILTIN + tuple(OPTIMIZERS))}"
        ", ppo=DIR, rllib=DIR or benchmarl=DIR"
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


def make_agent(spec: str, planner_options: dict[str, Any], trust_pickle: bool = False):
    """The agent an ``--agents`` entry names (``trust_pickle``: see
    :meth:`agents.acting.ppo_agent.PPOAgent.load`).

    A learned policy (``ppo=DIR``, ``rllib=DIR``, ``benchmarl=DIR``) sets this process's
    torch to one thread: a small MLP acts fastest so, and the evaluation's workers already
    take every core (with torch's default of one thread per core, two workers on two cores
    ran four threads, and a policy's compute per episode grew with the number of policies
    evaluated together)."""
    from ..acting.reference import RandomAgent, StraightLineAgent

    if spec.startswith(("ppo=", "rllib=", "benchmarl=")):
        import torch

        torch.set_num_threads(1)

    if spec == "straight":
        return StraightLineAgent()
    if spec == "random":
        return RandomAgent()
    if spec in OPTIMIZERS:
        from ..acting.planner_agent import PlannerAgent

        return PlannerAgent(spec, **planner_options)
    if spec.startswith("rllib="):
        from ..training.rllib_ppo import RLlibAgent

        return RLlibAgent.load(spec[6:], trust_pickle=trust_pickle)
    if spec.startswith("benchmarl="):
        from ..acting.benchmarl_folder import BenchMARLAgent

        return BenchMARLAgent.load(spec[10:])
    from ..acting.ppo_agent import PPOAgent

    return PPOAgent.load(spec[4:], trust_pickle=trust_pickle)


@dataclass(frozen=True)
class EvaluationConfig:
    """The arguments that define an evaluation (copied to ``DIR/config.json``).

    :param agents: agent specs: straight, random, gwo, wpa, pso, afsa, ga, ppo=DIR (a
        policy trained with ``uav-tw train``), rllib=DIR (``uav-tw train --engine rllib``),
        benchmarl=DIR (``uav-tw train --engine benchmarl``: its ``policy/`` data files,
        never BenchMARL's pickles).
    :param episodes: held-out scenarios, each flown by every agent.
    :param seed: seed of the held-out scenarios; None (the default): the task's own
        (``TASKS[preset].held_out_seed``: 2024 for paper and random), stored resolved.
    :param preset: the task (a name of ``uav_timewindow_env.TASKS``, the env's
        ``preset=``/``task=``; its flag is ``--task``, ``--preset`` the older spelling).
    :param planner_iterations: generations of the planner agents (Table 1: 100).
    :param planner_pop_size: individuals per UAV of the planner agents (Table 1: 100).
    :param planner_sync: the planners' time adjustment (:func:`baselines.planner.plan`):
        ``"consensus"`` by default, because with the paper's literal rule the speeds drift
        to ``v_min`` over the generations and the UAVs arrive late or time out in the env.
    :param planner_separation_margin: added to the safe distance when the planner agents
        plan (:class:`~agents.acting.planner_agent.PlannerAgent` ``separation_margin``):
        1.5 by default, because the plans' closest approaches sit right at the safe distance
        (the penalty starts there) and tracking deviates from the plan.
    :param planner_timing: their ``timing``: ``"plan"`` flies the plan's speeds,
        ``"window"`` re-times each planned path to arrive at its window's centre; window
        by default, because the time adjustment only slows UAVs down and can leave a
        synchronised plan late.
    :param trust_pickle: also load ``ppo=DIR`` folders of the older pickled format
        (``vecnormalize.pkl``) and ``rllib=DIR`` checkpoints of the older format (no
        ``rllib_policy.json``): this runs whatever code they carry, so only for folders
        you trust; refused otherwise.
    :param planner_repairs: rounds of re-planning the UAVs whose plan breaks a constraint
        as flown (0: fly the optimiser's plan; their ``repair_rounds``): 2 by default,
        because the optimisers' best paths can break a constraint (too long for the
        window, a turn too sharp, too close to another UAV), and flown so they fail
        (:mod:`agents.acting.plan_repair`).
    """

    agents: tuple[str, ...] = ("straight", "random", "gwo", "wpa", "pso", "afsa", "ga")
    episodes: int = 100
    seed: int | None = None
    preset: str = "paper"
    planner_iterations: int = 100
    planner_pop_size: int = 100
    planner_sync: str = SYNC
    planner_separation_margin: float = SEPARATION_MARGIN
    planner_timing: str = TIMING
    planner_repairs: int = REPAIR_ROUNDS
    trust_pickle: bool = False

    def __post_init__(self) -> None:
        from ..acting.policy_folder import check_policy_folder

        if not self.agents:
            raise ValueError("agents must name at least one agent")
        for spec in self.agents:
            check_agent_spec(spec)
            if spec.startswith("ppo="):
                try:
                    check_policy_folder(spec[4:], self.trust_pickle is True)
                except ValueError as exc:
                    raise ValueError(f"agent {spec!r}: {exc}") from None
            elif spec.startswith("rllib="):
                from ..acting.rllib_folder import check_rllib_folder
                from ..training.rllib_ppo import load_filter_state

                try:
                    kind, root = check_rllib_folder(spec[6:], self.trust_pickle is True)
                    if kind == "pickle":  # trusted: a damaged filter state is refused here,
                        load_filter_state(root)  # before any episode
                except ValueError as exc:
                    raise ValueError(f"agent {spec!r}: {exc}") from None
            elif spec.startswith("benchmarl="):  # read whole: a doctored file is refused
                from ..acting.benchmarl_folder import load_benchmarl_policy  # here

                try:
                    load_benchmarl_policy(spec[10:])
                except ImportError as exc:
                    raise ValueError(f"agent {spec!r}: {exc}; benchmarl=DIR needs the marl"
                                     ' extra: pip install -e ".[marl]"') from None
                except ValueError as exc:
                    raise ValueError(f"agent {spec!r}: {exc}") from None
        if len(set(self.agents)) != len(self.agents):
            raise ValueError(f"agents must not repeat, got {list(self.agents)}")
        v = self.planner_repairs
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise ValueError(f"planner_repairs must be an integer >= 0, got {v!r}")
        for name in ("episodes", "planner_iterations", "planner_pop_size"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        from uav_timewindow_env import TASKS

        if self.preset not in TASKS:
            raise ValueError(f"preset must be a task of {tuple(TASKS)}, got {self.preset!r}")
        if self.seed is None:
            object.__setattr__(self, "seed", TASKS[self.preset].held_out_seed)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        non_negative("planner_separation_margin", self.planner_separation_margin)
        if self.planner_timing not in TIMINGS:
            raise ValueError(f"planner_timing must be one of {TIMINGS}, got"
                             f" {self.planner_timing!r}")
        if self.planner_sync not in SYNC_MODES:
            raise ValueError(f"planner_sync must be one of {SYNC_MODES}, got {self.planner_sync!r}")
        for spec in self.agents:  # before the evaluation starts, not in its first episode
            least = OPTIMIZERS[spec].min_pop_size if spec in OPTIMIZERS else 1
            if self.planner_pop_size < least:
                raise ValueError(f"planner_pop_size must be >= {least} for {spec}, got"
                                 f" {self.planner_pop_size}")

    def to_json(self) -> dict[str, Any]:
        """The stored form; ``trust_pickle`` only when set (so folders written before it
        existed still resume)."""
        d = asdict(self)
        d["agents"] = list(self.agents)
        if not self.trust_pickle:
            del d["trust_pickle"]
        return d


_AGENTS: dict[tuple, Any] = {}  # per process: a PPO policy is loaded once


def _planner_options(config: EvaluationConfig) -> dict[str, Any]:
    return {"iterations": config.planner_iterations, "pop_size": config.planner_pop_size,
            "sync": config.planner_sync, "separation_margin": config.planner_separation_margin,
            "timing": config.planner_timing, "repair_rounds": config.planner_repairs}


def planning_scenarios(config: EvaluationConfig) -> list:
    """The first held-out scenario as each planner agent of ``config`` plans it (made
    before a sweep starts, so that a setting the scenarios cannot take is refused then).

    :raises ValueError: e.g. a ``planner_separation_margin`` no scenario can keep.
    """
    scenario = held_out_scenarios(config.preset, config.seed, [0])[0]
    return [make_agent(spec, _planner_options(config)).planning_scenario(scenario)
            for spec in config.agents if spec in OPTIMIZERS]


def run_episode_record(config: EvaluationConfig, episode: int, spec: str) -> dict[str, Any]:
    """Fly one held-out episode with one agent; returns its JSON record."""
    options = _planner_options(config)
    key = (spec, *options.values(), config.trust_pickle)
    if key not in _AGENTS:
        _AGENTS[key] = make_agent(spec, options, config.trust_pickle)
    scenario = held_out_scenarios(config.preset, config.seed, [episode])[0]
    record = fly_episode(_AGENTS[key], config.preset, scenario, seed=episode,
                         trajectory=episode == 0)
    return {"episode": episode, "agent": spec, **record}


def _task(args):
    config, episode, spec = args
    return run_episode_record(EvaluationConfig(**{**config, "agents": tuple(config["agents"])}),
                              episode, spec)


#: The fields of an ``episodes.jsonl`` record (:func:`run_episode_record`); episode 0
#: also keeps its ``trajectory`` for the figures.
EPISODE_SCHEMA = RecordSchema(
    fields={
        "episode": "int", "agent": "str", "on_time": "bool", "in_window": "int",
        "centre_error": "number?", "success": "bool", "arrived": "int", "failed": "int",
        "separation_violation": "bool", "window_violations": "int",
        "arrival_spread": "number?", "flight_time_error": "number?",
        "path_length": "number", "fitness": "number", "statuses": "list",
        "arrival_times": "list", "windows": "list", "min_separations": "list",
        "compute_time": "number",
    },
    key=("episode", "agent"),
)


def model_fingerprint(spec: str) -> str | None:
    """A fingerprint of the model files an agent spec loads (``None`` for a named
    agent): for ``ppo=DIR`` every file directly in ``DIR`` (model, normalisation
    statistics, config; not its ``checkpoints/``, ``best/`` or logs), for ``rllib=DIR``
    every file of the checkpoint's policy module and observation filter, for
    ``benchmarl=DIR`` the two files of its policy. An evaluation
    resumed after the model changed is refused."""
    kind, sep, folder = spec.partition("=")
    if not sep:
        return None
    root = Path(folder)
    if kind == "rllib":
        from ..training.rllib_ppo import policy_files

        found = policy_files(root)
        root, files = found if found else (root, [p for p in root.rglob("*") if p.is_file()])
    elif kind == "benchmarl":
        from ..acting.benchmarl_folder import policy_root

        root = policy_root(root)
        files = [p for p in root.iterdir() if p.is_file()]
    else:
        files = [p for p in root.iterdir() if p.is_file()]
    return fingerprint_files(files, root)


def evaluation_sweep(config: EvaluationConfig) -> Sweep:
    """The resumable sweep of ``config``: its identity holds the scenario preset's config
    and :func:`model_fingerprint` of every ``ppo=``/``rllib=``/``benchmarl=`` agent."""
    from uav_timewindow_env import make_config

    models = {spec: model_fingerprint(spec) for spec in config.agents if "=" in spec}
    return Sweep(
        command="evaluate", config=config.to_json(), extent="episodes",
        file_name="episodes.jsonl", schema=EPISODE_SCHEMA,
        tasks=[(k, a) for k in range(config.episodes) for a in config.agents],
        tasks_hint=f"--episodes {config.episodes} asks for episode 0-{config.episodes - 1}"
                   f" of {', '.join(config.agents)}",
        extra={"scenario_config": make_config(config.preset).to_json(), "models": models},
    )


def run_evaluation(config: EvaluationConfig, out: str | Path, *, workers: int | None = None,
                   progress: bool = True, backend: str = "local",
                   ray_address: str | None = None) -> list[dict[str, Any]]:
    """Run (or resume, or extend to more episodes) the evaluation into ``out``; returns
    every record (:func:`evaluation_sweep`; ``backend`` and ``ray_address`` as in
    :func:`baselines.paper.experiment.run_experiment`)."""
    return run_resumable(Path(out), evaluation_sweep(config), _task, workers=workers,
                         progress=progress, label="episodes",
                         map_tasks=backend_map(backend, _task, ray_address, workers))


# --------------------------------------------------------------------------- outputs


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
    from baselines.paper.figures import path_rows_figure
    from uav_timewindow_env.core import STATUS_NAMES
    from uav_timewindow_env.rendering import FAILED_STATUSES, require_matplotlib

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
        a.legend(loc="best", fontsize=8)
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
    failures = [STATUS_NAMES[c] for c in FAILED_STATUSES]
    for spec, label in zip(agents, labels, strict=True):
        rec = next((r for r in records if r["agent"] == spec and "trajectory" in r), None)
        if rec is None:
            continue
        paths = np.transpose(np.asarray(rec["trajectory"]), (1, 0, 2))
        fig = path_rows_figure(
            scenario, [(paths, label)],
            f"{label}: the flown paths of held-out episode 0 (seed {config.seed})",
            failed=[[s in failures for s in rec["statuses"]]],
            names=[f"UAV {i + 1}: {s}" for i, s in enumerate(rec["statuses"])])
        name = f"trajectories_{label.replace(':', '_')}.png"
        fig.savefig(out / name, dpi=100)
        plt.close(fig)
        written[name] = out / name
    return written
