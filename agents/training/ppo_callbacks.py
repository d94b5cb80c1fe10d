"""The SB3 callbacks of the PPO trainer (:func:`agents.training.ppo.train`), which
imports this module only when it trains (Stable-Baselines3 is imported here at import
time).

Both share the trainer's bookkeeping ``trainer``, the dict a checkpoint keeps:
``last_eval`` (steps of the last held-out evaluation), ``best`` (the best score so far
and its steps, or ``None``) and ``checkpoint_steps`` (steps of the last checkpoint).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import HParam

from ..acting.policy_folder import replace_folder, write_atomic, write_policy_folder
from ..acting.ppo_agent import PPOAgent
from . import ppo_checkpoint

__all__ = ["Checkpoints", "Telemetry"]


class Telemetry(BaseCallback):
    """Hyperparameters once; per-flight reward parts, agent-steps/s and, every
    ``config.eval_every`` steps, a held-out evaluation that replaces ``out/best`` when it
    scores higher than the best so far.

    :param config: the run's :class:`~agents.training.ppo.TrainConfig`.
    :param out: the run's folder.
    :param trainer: the trainer's bookkeeping (see the module docstring).
    :param evaluate: flies an agent on the held-out scenarios; returns the result (named
        figures, logged as ``eval/<name>``) and its score (higher is better).
    """

    def __init__(self, config: Any, out: Path, trainer: dict[str, Any],
                 evaluate: Callable[[PPOAgent], tuple[dict[str, float], list[float]]]
                 ) -> None:
        super().__init__()
        self.config, self.out, self.trainer, self.evaluate = config, out, trainer, evaluate
        self.t0 = time.perf_counter()
        self.steps0 = 0

    def _on_training_start(self) -> None:
        self.t0 = time.perf_counter()
        self.steps0 = self.num_timesteps
        hp = {k: (str(v) if isinstance(v, (tuple, list)) else v)
              for k, v in self.config.to_json().items()}
        self.logger.record("hparams", HParam(hp, {"eval/on_time_rate": 0.0,
                                                  "eval/in_window_share": 0.0}),
                           exclude=("stdout", "log", "json", "csv"))

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            ep = info.get("episode")
            if ep is not None and "parts" in ep:
                for name, value in ep["parts"].items():
                    self.logger.record_mean(f"reward_parts/{name}", value)
        if self.num_timesteps - self.trainer["last_eval"] >= self.config.eval_every:
            self.trainer["last_eval"] = self.num_timesteps
            self._evaluate()
        return True

    def _on_rollout_end(self) -> None:
        rate = (self.num_timesteps - self.steps0) / max(time.perf_counter() - self.t0, 1e-9)
        self.logger.record("time/agent_steps_per_s", rate)

    def _evaluate(self) -> None:
        """Fly the policy on the held-out scenarios, log the result, keep it if best."""
        vn = self.model.get_vec_normalize_env()
        result, score = self.evaluate(PPOAgent(self.model, vn.obs_rms, vn.clip_obs,
                                               vn.epsilon, self.config.is_mixture))
        for k, v in result.items():
            self.logger.record(f"eval/{k}", v)
        best = self.trainer["best"]
        if best is None or score > best["score"]:
            self.trainer["best"] = {"score": score, "steps": self.num_timesteps}
            self._write_best(result)

    def _write_best(self, result: dict[str, float]) -> None:
        """Replace ``out/best`` as a whole folder: the policy and its ``score.json``."""
        config, vn = self.config, self.model.get_vec_normalize_env()
        staging = self.out / "best.new"
        write_policy_folder(staging, self.model, vn, config.learning_rate,
                            config.lr_schedule, config.clip_range,
                            pads_neighbour_slots=config.is_mixture)
        write_atomic(staging / "score.json", lambda tmp: tmp.write_text(json.dumps(
            {**self.trainer["best"], "result": result}, indent=2) + "\n"))
        replace_folder(staging, self.out / "best")


class Checkpoints(BaseCallback):
    """A checkpoint (:mod:`agents.training.ppo_checkpoint`) between an update and the
    next rollout, when ``config.checkpoint_every`` steps or ``config.checkpoint_minutes``
    of wall time have passed since the last one.

    :param config: the run's :class:`~agents.training.ppo.TrainConfig`.
    :param out: the run's folder (checkpoints go to ``out/checkpoints``).
    :param raw: the run's :class:`~agents.training.sb3_vec_env.UAVVecEnv` (its state is
        checkpointed).
    :param trainer: the trainer's bookkeeping (see the module docstring).
    """

    def __init__(self, config: Any, out: Path, raw, trainer: dict[str, Any]) -> None:
        super().__init__()
        self.config, self.out, self.raw, self.trainer = config, out, raw, trainer
        self.last_steps = trainer["checkpoint_steps"]
        self.last_time = time.monotonic()

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        steps = self.model.num_timesteps
        due = (steps - self.last_steps >= self.config.checkpoint_every
               or time.monotonic() - self.last_time >= 60 * self.config.checkpoint_minutes)
        if steps > self.last_steps and due:
            self.save()

    def save(self) -> None:
        """Write a checkpoint of the whole training state now."""
        self.last_steps = self.trainer["checkpoint_steps"] = self.model.num_timesteps
        self.last_time = time.monotonic()
        state = ppo_checkpoint.capture(self.model, self.model.get_vec_normalize_env(),
                                       self.raw, self.trainer)
        ppo_checkpoint.write_checkpoint(self.out / "checkpoints", state)
