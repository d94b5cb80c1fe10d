"""BenchMARL's custom task for our env: :class:`UAVTask` (the ``Task`` enum) and
:class:`UAVTaskClass` (its ``TaskClass``), a vectorised task on
:class:`~agents.training.torchrl_env.UAVTorchRLEnv`.

``UAVTask.PAPER.get_task()`` (or ``get_task(config={...})``) is what BenchMARL's
``Experiment(task=...)`` takes; ``RANDOM`` is the same for the ``random`` preset. The
task's config (:class:`UAVTaskConfig`, also what ``get_task()`` uses without a config;
no YAML file is read) holds ``preset`` (the enum member's name by default),
``threads`` (numba threads of the batched kernels) and ``reward_scaling``: ``return_std``
(the default) adds :class:`~agents.training.torchrl_return_scaling.ReturnStdScaling`
(discount ``gamma``) through ``get_env_transforms``, ``none`` hands the learner the raw
rewards; ``normalize_observations`` (default on) adds
:class:`~agents.training.torchrl_obs_norm.ObservationMeanStd` before it. The env is
vectorised: BenchMARL's ``n_envs_per_worker`` is its ``batch_size`` (the number of
scenarios ``B``), so BenchMARL wraps it in no ``SerialEnv``/``ParallelEnv``.

One group, ``"uavs"``; continuous actions only (``Box(-1, 1, (3,))`` per UAV); no
global state (a centralised critic, MAPPO's, reads the group's observations); no action
mask, no render. ``max_steps`` is the longest ``max_steps`` of the env's scenarios (the
length of BenchMARL's evaluation rollouts); ``log_info`` adds the number of UAV flights
that ended in a collected batch and the share of them truncated.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import torch
from benchmarl.environments.common import Task, TaskClass
from torchrl.data import Composite

from .torchrl_env import GROUP, UAVTorchRLEnv

__all__ = ["TASK_REWARD_SCALINGS", "UAVTask", "UAVTaskClass", "UAVTaskConfig"]

TASK_REWARD_SCALINGS = ("return_std", "none")
"""``UAVTaskConfig.reward_scaling`` (``BenchMARLTrainConfig.reward_scaling``'s choices too:
tested equal; the config module imports no torch, so it cannot import this one)."""


@dataclass(frozen=True)
class UAVTaskConfig:
    """The config of a :class:`UAVTask`.

    :param preset: the scenario preset the env draws from (``paper``, ``random``).
    :param threads: numba threads of the batched kernels (1: the serial kernels).
    :param reward_scaling: ``return_std`` (the rewards scaled by the running std of the
        discounted return) or ``none``.
    :param gamma: the discount of that return (the learner's).
    :param normalize_observations: normalise the observations by a running mean and std.
    """

    preset: str = "paper"
    threads: int = 1
    reward_scaling: str = "return_std"
    gamma: float = 0.99
    normalize_observations: bool = True

    def __post_init__(self) -> None:
        if self.reward_scaling not in TASK_REWARD_SCALINGS:
            raise ValueError(f"reward_scaling must be one of {TASK_REWARD_SCALINGS}, got"
                             f" {self.reward_scaling!r}")
        if isinstance(self.gamma, bool) or not isinstance(self.gamma, (int, float)) or not (
                0 < self.gamma <= 1):
            raise ValueError(f"gamma must be in (0, 1], got {self.gamma!r}")
        if not isinstance(self.normalize_observations, bool):
            raise ValueError(f"normalize_observations must be true or false, got"
                             f" {self.normalize_observations!r}")


class UAVTaskClass(TaskClass):
    """The BenchMARL ``TaskClass`` of our env (module docstring)."""

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: int | None,
                    device) -> Any:
        if not continuous_actions:
            raise ValueError("the uav_timewindow tasks have continuous actions only;"
                             " set prefer_continuous_actions=True")
        config = UAVTaskConfig(**self.config)
        return lambda: UAVTorchRLEnv(num_envs, preset=config.preset, seed=seed,
                                     threads=config.threads, device=device)

    def get_env_transforms(self, env) -> list:
        """``ObservationMeanStd`` with ``normalize_observations``, then
        ``ReturnStdScaling(gamma)`` with ``reward_scaling="return_std"``."""
        from .torchrl_obs_norm import ObservationMeanStd
        from .torchrl_return_scaling import ReturnStdScaling

        config = UAVTaskConfig(**self.config)
        transforms = []
        if config.normalize_observations:
            size = int(env.full_observation_spec[GROUP, "observation"].shape[-1])
            transforms.append(ObservationMeanStd(size))
        if config.reward_scaling == "return_std":
            transforms.append(ReturnStdScaling(gamma=config.gamma))
        return transforms

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_render(self, env) -> bool:
        return False

    def max_steps(self, env) -> int:
        """The longest ``max_steps`` of the env's scenarios (``paper``: the same for all)."""
        base = getattr(env, "base_env", env)
        return int(base.batch.core.max_steps.max())

    def group_map(self, env) -> dict[str, list[str]]:
        return env.group_map

    def observation_spec(self, env) -> Composite:
        return env.full_observation_spec_unbatched.clone()

    def info_spec(self, env) -> Composite | None:
        return None

    def state_spec(self, env) -> Composite | None:
        return None

    def action_spec(self, env) -> Composite:
        return env.full_action_spec_unbatched

    def action_mask_spec(self, env) -> Composite | None:
        return None

    @staticmethod
    def env_name() -> str:
        return "uav_timewindow"

    @staticmethod
    def log_info(batch) -> dict[str, float]:
        """The number of UAV flights that ended in ``batch`` (idle steps not counted) and
        the share of them truncated at ``max_steps``."""
        nxt = batch.get("next")
        ended = nxt.get((GROUP, "done")) & ~batch.get((GROUP, "done"), torch.zeros_like(
            nxt.get((GROUP, "done"))))
        n = int(ended.sum())
        truncated = int((nxt.get((GROUP, "truncated")) & ended).sum())
        return {"uav_ends": float(n),
                "uav_truncated_share": truncated / n if n else float("nan")}


class UAVTask(Task):
    """BenchMARL's enum of our tasks: one member per preset."""

    PAPER = None
    RANDOM = None

    @staticmethod
    def associated_class():
        return UAVTaskClass

    def get_task(self, config: dict[str, Any] | None = None) -> TaskClass:
        """The task with ``config`` (:class:`UAVTaskConfig` fields), by default this
        member's preset; no YAML file is read."""
        fields = asdict(UAVTaskConfig(preset=self.name.lower()))
        fields.update(config or {})
        UAVTaskConfig(**fields)  # an unknown or missing field is Python's one-line error
        return self.associated_class()(name=self.name, config=fields)
