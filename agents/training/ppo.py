"""PPO with Stable-Baselines3 on the batched core: the trainer behind ``uav-tw train``.

One shared MLP policy acts for every UAV (parameter sharing) through
:class:`~agents.training.sb3_vec_env.UAVVecEnv`, wrapped in SB3's ``VecNormalize``
(observation and reward normalisation; the statistics are saved with the model and loaded
by :class:`~agents.acting.ppo_agent.PPOAgent`, which flies the trained policy).
:func:`train` reads a :class:`TrainConfig` (the ``uav-tw train`` flags are its fields) and
writes into ``out``:

- ``config.json`` (``{"engine": "sb3", **config}``) and the final policy: ``model.zip``,
  ``policy.json`` and ``vecnormalize.npz`` (:mod:`agents.acting.policy_folder`: data formats,
  loaded without unpickling);
- ``checkpoints/step_<steps>.pt`` (:mod:`agents.training.ppo_checkpoint`): the whole training
  state, taken between a PPO update and the next rollout whenever ``checkpoint_every``
  steps or ``checkpoint_minutes`` of wall time have passed since the last one, and when
  training ends; written atomically, the newest two kept;
- ``best/`` (``model.zip``, ``policy.json``, ``vecnormalize.npz`` and ``score.json``):
  the policy that did best on the held-out evaluation scenarios
  (:func:`evaluation_score`: on-time success first, then the share of UAVs inside their
  window, then the distance from the window centre), replaced as a whole folder; its
  score is also kept in every checkpoint;
- ``held_out.json``: the final and the best policy on the held-out scenarios
  (:func:`write_held_out_report`), which ``uav-tw train`` prints when it ends;
- ``tb/``: TensorBoard logs: the hyperparameters, SB3's losses, per-flight means of every
  reward part, the evaluation's on-time success, share of UAVs inside their window,
  distance from the window centre, success rate, arrival spread and flight-time error,
  and agent-steps per second.

**Resuming.** ``train(..., resume=True)`` (``uav-tw train --resume``) continues from the
newest readable checkpoint (an unreadable newest one gives way to the one before, with a
message) and ends where an uninterrupted run ends: the same steps, the same number of
updates and, on the same machine and thread count, the same weights. A run killed
before its first checkpoint restarts from scratch. A finished run is extended by a
larger ``total_steps``; the settings in :attr:`TrainConfig.resume_may_change` may also
change; the others (``preset``, ``reward``, ``gamma``, ``normalize_reward``,
``n_scenarios``, ``net_arch``, ``log_std_init``, ``seed``, ``eval_seed``,
``eval_episodes``) define the
learning problem, the state a checkpoint holds or what ``best/`` is ranked on, and are
refused. With ``lr_schedule="linear"`` a larger ``total_steps`` stretches the schedule
over the new total (the step size resumes at ``learning_rate * (1 - steps / total)``).

Steps are SB3 timesteps: one per slot per step, so one per UAV per step, counting the
idle slots of UAVs that have already ended (see :mod:`agents.training.sb3_vec_env`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, ClassVar

from ..acting.episodes import fly_policy_episodes, held_out_scenarios, summarise
from ..acting.policy_folder import LinearSchedule
from ..acting.ppo_agent import PPOAgent
from .ppo_settings import PPOSettings

__all__ = [
    "TrainConfig", "evaluate_policy_episodes", "evaluation_score", "train",
    "write_held_out_report",
]


@dataclass(frozen=True)
class TrainConfig(PPOSettings):
    """Everything that defines a training run (the ``uav-tw train`` flags).

    :param preset: the task the training scenarios are drawn from; ``mixture`` (every
        task) or two or more tasks separated by commas (``paper,swarm8``) train one
        generalist on all of them (:mod:`agents.training.mixture`: observations padded
        to the largest task's size; the evaluations fly each task and average).
    :param total_steps: SB3 timesteps to train for: one per UAV slot per step, the idle
        slots of UAVs that have ended included (the 3M default holds 2.50-2.58M steps of
        flying UAVs, training seeds 0-2).
    :param n_scenarios: scenarios stepped together (``B``; slots = ``B x U``).
    :param n_steps: rollout length per slot between updates.
    :param batch_size: minibatch size of the PPO update.
    :param n_epochs: passes over each rollout.
    :param learning_rate: Adam step size (at the start, see ``lr_schedule``).
    :param gamma: discount factor.
    :param gae_lambda: GAE lambda.
    :param clip_range: PPO clipping.
    :param ent_coef: entropy bonus.
    :param net_arch: hidden layer sizes of the policy and value MLPs.
    :param log_std_init: the policy's initial log standard deviation of its Gaussian
        actions (SB3's ``log_std_init``; the actions' range is ``[-1, 1]``, so 0, SB3's
        default, starts at a standard deviation as wide as the whole range; -0.5 starts at
        0.61).
    :param lr_schedule: ``linear`` (the step size falls linearly from ``learning_rate``
        to 0 over ``total_steps``, annealing as CleanRL's PPO does) or ``constant``.
    :param reward: overrides of the env's :class:`~uav_timewindow_env.RewardWeights` as
        comma-separated ``name=value`` pairs (e.g. ``window=1,window_estimate=speed``);
        empty for the defaults. ``shaping_gamma`` is always ``gamma``.
    :param normalize_reward: normalise rewards with ``VecNormalize`` (observations always).
    :param seed: seeds the scenarios, the policy and PPO.
    :param eval_every: steps between evaluations on the held-out scenarios.
    :param eval_episodes: held-out episodes per evaluation.
    :param eval_seed: seed of the held-out scenarios (disjoint from ``seed``'s stream).
    :param checkpoint_every: steps between checkpoints (sb3: or ``checkpoint_minutes``,
        whichever comes first; taken between a PPO update and the next rollout).
    :param checkpoint_minutes: wall-time minutes between checkpoints (whichever of this
        and ``checkpoint_every`` comes first), so that a kill loses at most this much
        plus one rollout and update.
    :param torch_threads: ``torch.set_num_threads`` (1 is fastest for small MLPs here).
    """

    total_steps: int = 3_000_000
    n_epochs: int = 3
    learning_rate: float = 5e-4
    n_scenarios: int = 64
    n_steps: int = 64
    log_std_init: float = -0.5
    lr_schedule: str = "constant"
    reward: str = ""
    normalize_reward: bool = True
    eval_every: int = 250_000
    eval_episodes: int = 50
    eval_seed: int = 1_000_003
    checkpoint_minutes: float = 3.0

    trains_mixtures: ClassVar[bool] = True
    #: runs trained before 2026-12-22 had no log_std_init: SB3's own 0
    added_fields: ClassVar[Mapping[str, Any]] = MappingProxyType({"log_std_init": 0.0})
    resume_may_change: ClassVar[tuple[str, ...]] = (
        "total_steps", "n_steps", "batch_size", "n_epochs", "learning_rate", "lr_schedule",
        "gae_lambda", "clip_range", "ent_coef", "eval_every", "checkpoint_every",
        "checkpoint_minutes", "torch_threads",
    )

    def __post_init__(self) -> None:
        self._validate(("total_steps", "n_scenarios", "n_steps", "batch_size", "n_epochs",
                        "eval_every", "eval_episodes", "checkpoint_every", "torch_threads"),
                       ("seed", "eval_seed"))
        if self.batch_size < 2:  # SB3 normalises each minibatch's advantages by their std
            raise ValueError(f"batch_size must be >= 2 for SB3, got {self.batch_size}")
        self._check_number("checkpoint_minutes", lambda m: 0 < m < math.inf,
                           "a finite number > 0")
        self._check_log_std_init()
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"lr_schedule must be one of {LR_SCHEDULES}, got"
                             f" {self.lr_schedule!r}")
        self.reward_weights()  # raises on a bad override

    @property
    def tasks(self) -> tuple[str, ...]:
        """The tasks trained on: ``(preset,)``, or a mixture's tasks."""
        from .mixture import mixture_tasks

        return mixture_tasks(self.preset) or (self.preset,)

    @property
    def is_mixture(self) -> bool:
        """Whether ``preset`` names a mixture of tasks."""
        return len(self.tasks) > 1

    def reward_weights(self):
        """The env's reward: :class:`RewardWeights` with the ``reward`` overrides and
        ``shaping_gamma = gamma``.

        :raises ValueError: an override that is not ``name=value``, names no weight,
            sets ``shaping_gamma``, or has a bad value.
        """
        from dataclasses import fields as dc_fields

        from uav_timewindow_env import RewardWeights

        text = {f.name: f.type for f in dc_fields(RewardWeights)}
        given: dict[str, Any] = {}
        for item in filter(None, (x.strip() for x in self.reward.split(","))):
            name, sep, value = item.partition("=")
            name = name.strip()
            if not sep or name not in text or name == "shaping_gamma":
                names = ", ".join(n for n in text if n != "shaping_gamma")
                raise ValueError(f"reward: {item!r} is not name=value with one of {names}"
                                 " (shaping_gamma is always gamma)")
            if text[name] == "str":
                given[name] = value.strip()
            else:
                try:
                    given[name] = float(value)
                except ValueError:
                    raise ValueError(f"reward: {name} must be a number, got {value!r}") from None
        try:
            return RewardWeights(**given, shaping_gamma=self.gamma)
        except ValueError as exc:
            raise ValueError(f"reward: {exc}") from None

    def learning_rate_schedule(self):
        """What SB3's ``PPO(learning_rate=...)`` takes: the constant, or a function of the
        progress remaining (1 at the start, 0 at ``total_steps``)."""
        if self.lr_schedule == "constant":
            return self.learning_rate
        return LinearSchedule(self.learning_rate)


LR_SCHEDULES = ("constant", "linear")


# --------------------------------------------------------------------------- evaluation


def evaluate_policy_episodes(agent: Any, scenarios) -> dict[str, float]:
    """Fly the policy ``agent`` on every scenario at once
    (:func:`agents.acting.episodes.fly_policy_episodes`: one batched env, one policy call
    per step for all of them); returns the on-time success rate
    (:mod:`uav_timewindow_env.metrics`), the share of all UAVs that arrive inside their
    window, the mean ``|arrival - window centre|`` of the arrived UAVs, the success rate
    (every UAV arrives, none fails, no separation violation), the mean arrival spread and
    the mean flight-time error (arrived UAVs)."""

    records = [{"agent": "policy", **r} for r in fly_policy_episodes(agent, scenarios)]
    (row,) = summarise(records, ["policy"])
    return {key: row[key] for key in ("on_time_rate", "in_window_share", "centre_error",
                                      "success_rate", "arrival_spread", "flight_time_error")}


def evaluate_tasks(agent: Any, scenarios_by_task: dict[str, list]) -> dict[str, float]:
    """:func:`evaluate_policy_episodes` on each task's scenarios, each figure averaged over
    the tasks (NaN-aware: a task where no UAV arrived adds nothing to the centre error);
    one task: its result."""
    results = [evaluate_policy_episodes(agent, s) for s in scenarios_by_task.values()]
    if len(results) == 1:
        return results[0]
    out = {}
    for key in results[0]:
        values = [r[key] for r in results if not math.isnan(r[key])]
        out[key] = sum(values) / len(values) if values else math.nan
    return out


def evaluation_scenarios(config: TrainConfig) -> dict[str, list]:
    """The held-out scenarios of a training's evaluations: ``eval_episodes`` of each task
    (``eval_seed``)."""
    return {t: held_out_scenarios(t, config.eval_seed, range(config.eval_episodes))
            for t in config.tasks}


def evaluation_score(result: dict[str, float]) -> tuple[float, float, float]:
    """How the trainer ranks held-out evaluations (higher is better): on-time success
    first, then the share of UAVs inside their window, then the smaller mean distance
    from the window centre (NaN, nobody arrived, ranks last)."""
    err = result["centre_error"]
    return (result["on_time_rate"], result["in_window_share"],
            -(1e9 if math.isnan(err) else err))


# --------------------------------------------------------------------------- training


def _callbacks(config: TrainConfig, out: Path, raw, trainer: dict[str, Any]):
    """SB3 callbacks of a run (:mod:`agents.training.ppo_callbacks`): the checkpoints,
    then telemetry with the held-out evaluations (``best/``); returns the callback list
    and the checkpoints (to save the last one). ``trainer`` is the bookkeeping kept in
    checkpoints (``last_eval``: steps of the last evaluation; ``best``: the best score so
    far and its steps; ``checkpoint_steps``: steps of the last checkpoint)."""
    from stable_baselines3.common.callbacks import CallbackList

    from .ppo_callbacks import Checkpoints, Telemetry

    scenarios = evaluation_scenarios(config)

    def evaluate(agent: PPOAgent) -> tuple[dict[str, float], list[float]]:
        result = evaluate_tasks(agent, scenarios)
        return result, list(evaluation_score(result))

    checkpoints = Checkpoints(config, out, raw, trainer)
    return CallbackList([checkpoints, Telemetry(config, out, trainer, evaluate)]), checkpoints


def _stored_best(out: Path) -> dict[str, Any] | None:
    """``best/score.json``'s score and steps, or ``None`` (no readable one)."""
    try:
        d = json.loads((out / "best" / "score.json").read_text())
        return {"score": [float(x) for x in d["score"]], "steps": int(d["steps"])}
    except (OSError, ValueError, KeyError, TypeError):
        return None


def train(config: TrainConfig, out: str | Path, *, resume: bool = False,
          progress: bool = True, say=print) -> Path:
    """Train (or, with ``resume``, continue) PPO into ``out``; returns ``out``. See the
    module docstring for what ``resume`` does; ``say`` gets its one-line messages.

    The stages: check the folder (and, resuming, find the checkpoint to go on from), write
    ``config.json``, build the env and the model, restore the checkpoint's state, learn
    the remaining steps, write the final policy and the held-out report.

    :raises FileExistsError: ``out`` already holds a run and ``resume`` is not set.
    :raises FileNotFoundError: ``resume`` on a folder that holds no run.
    :raises ValueError: ``resume`` with a setting that may not change (named), a
        ``total_steps`` below the stored one, a folder of checkpoints in the older
        pickled format, or checkpoints none of which is readable.
    """
    import stable_baselines3  # noqa: F401  (missing: raise before anything is written)
    import torch

    from ..acting.policy_folder import write_policy_folder

    out = Path(out)
    torch.set_num_threads(config.torch_threads)
    found = _checkpoint_to_resume(config, out, resume, say)
    config.write_config(out, "sb3")
    raw, venv, model = _build_model(config, out)
    trainer = _restore_trainer(out, found, model, venv, raw, say)
    _learn_remaining(config, out, model, raw, trainer, found is None, progress, say)
    write_policy_folder(out, model, venv, config.learning_rate, config.lr_schedule,
                        config.clip_range, pads_neighbour_slots=config.is_mixture)
    write_held_out_report(config, out)
    return out


def _checkpoint_to_resume(config: TrainConfig, out: Path, resume: bool, say
                          ) -> tuple[Path, dict[str, Any]] | None:
    """Check that ``out`` may be trained into (see :func:`train`'s errors); resuming, the
    newest readable checkpoint as ``(path, state)`` (``None``: none yet, train from
    scratch) and ``best/`` recovered from an interrupted replacement."""
    from ..acting.policy_folder import recover_folder
    from . import ppo_checkpoint

    try:
        config.check_run_folder(out, resume, "sb3", "model.zip")
    except FileExistsError as exc:
        raise FileExistsError(f"{exc} (--resume continues from its last checkpoint, or"
                              " restarts it when it was stopped before its first)") from None
    if not resume:
        return None
    stored = TrainConfig.from_json(json.loads((out / "config.json").read_text()))
    if config.total_steps < stored.total_steps:
        raise ValueError(f"--resume {out}: total_steps may only grow, stored"
                         f" {stored.total_steps}, given {config.total_steps}")
    legacy = ppo_checkpoint.legacy_checkpoints(out / "checkpoints") + [
        p for p in (out / "vecnormalize.pkl",) if p.exists()]
    if legacy:
        raise ValueError(
            f"--resume {out}: it was written in the older pickled format ({legacy[0]}),"
            " which this version does not resume (loading runs the files' code); train"
            " into another --out")
    found = ppo_checkpoint.load_latest(out / "checkpoints", say)
    if found is None:
        say(f"no checkpoint in {out / 'checkpoints'} yet: training {out} from scratch")
    recover_folder(out / "best")
    return found


def _build_model(config: TrainConfig, out: Path):
    """The run's env (:class:`~agents.training.sb3_vec_env.UAVVecEnv`), its
    ``VecNormalize`` and the PPO model on them, seeded from ``config``."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from .sb3_vec_env import MixtureVecEnv, UAVVecEnv

    if config.is_mixture:
        raw = MixtureVecEnv(config.tasks, config.n_scenarios, seed=config.seed,
                            reward=config.reward_weights())
    else:
        raw = UAVVecEnv(config.n_scenarios, preset=config.preset, seed=config.seed,
                        reward=config.reward_weights())
    venv = VecNormalize(raw, norm_obs=True, norm_reward=config.normalize_reward,
                        gamma=config.gamma)
    model = PPO(
        "MlpPolicy", venv, n_steps=config.n_steps, batch_size=config.batch_size,
        n_epochs=config.n_epochs, learning_rate=config.learning_rate_schedule(),
        gamma=config.gamma,
        gae_lambda=config.gae_lambda, clip_range=config.clip_range,
        ent_coef=config.ent_coef, seed=config.seed, device="cpu",
        policy_kwargs={"net_arch": list(config.net_arch),
                       "log_std_init": config.log_std_init},
        tensorboard_log=str(out / "tb"), verbose=0,
    )
    return raw, venv, model


def _restore_trainer(out: Path, found, model, venv, raw, say) -> dict[str, Any]:
    """The trainer's bookkeeping (see :func:`_callbacks`): fresh, or restored with the
    model's, the normaliser's and the env's state from the checkpoint ``found``; a
    ``best/`` on disk that scores higher than the checkpoint's best (written after it)
    stays the best."""
    from . import ppo_checkpoint

    trainer: dict[str, Any] = {"last_eval": 0, "best": None, "checkpoint_steps": 0}
    if found is not None:
        path, state = found
        trainer = ppo_checkpoint.restore(state, model, venv, raw)
        say(f"resuming {out} from {path.name} ({model.num_timesteps:,} steps,"
            f" {model._n_updates} updates)")
    on_disk = _stored_best(out)
    if on_disk is not None and (trainer["best"] is None
                                or on_disk["score"] > trainer["best"]["score"]):
        trainer["best"] = on_disk  # a best/ from after the checkpoint stays unless beaten
    return trainer


def _learn_remaining(config: TrainConfig, out: Path, model, raw, trainer: dict[str, Any],
                     fresh: bool, progress: bool, say) -> None:
    """Learn up to ``config.total_steps`` (``fresh``: the step count starts at 0) with the
    callbacks, and take a last checkpoint when steps were learnt since the one before;
    nothing to learn is said."""
    remaining = config.total_steps - model.num_timesteps
    if remaining <= 0:
        say(f"{out} is already trained to {model.num_timesteps:,} steps; pass a larger"
            " --total-steps to train longer")
        return
    callback, checkpoints = _callbacks(config, out, raw, trainer)
    model.learn(remaining, callback=callback, progress_bar=progress,
                reset_num_timesteps=fresh, tb_log_name="ppo")
    if model.num_timesteps > trainer["checkpoint_steps"]:
        checkpoints.save()


def write_held_out_report(config: TrainConfig, out: Path) -> dict[str, Any]:
    """Evaluate the final policy (``out``) and the best one (``out/best``, when there is
    one) on the trainer's held-out scenarios; write them to ``out/held_out.json`` and
    return them: ``{"episodes", "eval_seed", "final": {...}, "best": {...}}`` with the
    keys of :func:`evaluate_policy_episodes`."""
    import json


    scenarios = evaluation_scenarios(config)
    report: dict[str, Any] = {"episodes": config.eval_episodes, "eval_seed": config.eval_seed}
    if config.is_mixture:  # eval_episodes of each task, each figure averaged over them
        report["tasks"] = list(config.tasks)
    for name, folder in (("final", out), ("best", out / "best")):
        if (folder / "model.zip").is_file():
            report[name] = evaluate_tasks(PPOAgent.load(folder), scenarios)
    (out / "held_out.json").write_text(json.dumps(report, indent=2) + "\n")
    return report
