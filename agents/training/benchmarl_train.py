"""MAPPO, IPPO and MASAC with BenchMARL on the batched core (``uav-tw train --engine
benchmarl``).

:func:`train_benchmarl` runs BenchMARL's ``Experiment`` on the task of
:mod:`agents.training.benchmarl_task` (the vectorised
:class:`~agents.training.torchrl_env.UAVTorchRLEnv`, ``num_envs`` scenarios stepped
together) with our settings mapped onto BenchMARL's
(:meth:`BenchMARLTrainConfig.experiment_config`). Counts are in agent-steps (UAV-steps),
as for the other engines; a BenchMARL frame is one step of one scenario (``U``
agent-steps, idle UAVs included), so ``total_steps`` is ``max_n_frames * U`` and
``train_batch_size`` is ``collected_frames_per_batch * U``.

The folder ``--out``:

- ``config.json``: the settings (``engine: benchmarl``);
- ``benchmarl/<experiment>/``: BenchMARL's own folder: its CSV scalars and
  ``checkpoints/checkpoint_<frames>.pt`` (every ``checkpoint_every`` agent-steps, rounded
  up to whole iterations, and at the end; the last 3 kept), and its ``config.pkl``, which
  nothing here reads;
- ``policy/``: the trained policy in data files (:mod:`agents.acting.benchmarl_folder`),
  what ``uav-tw evaluate --agents benchmarl=DIR`` flies, written at the end.

``--resume`` continues from the newest ``checkpoint_<frames>.pt`` (BenchMARL's
``restore_file``: networks, optimisers, the collector's policy and the frame counters;
with a larger ``total_steps``, a finished run goes on); a run with none yet starts again.
The scenario generator is not in BenchMARL's checkpoint: a resumed run draws its
scenarios from ``seed`` afresh, so a resumed run is not the bit-for-bit continuation of an
uninterrupted one (its networks and counters are).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from .ppo_settings import PPOSettings

__all__ = ["ALGORITHMS", "MAPPO_CRITICS", "REWARD_SCALINGS", "BenchMARLTrainConfig",
           "build_experiment", "env_transform", "last_checkpoint", "train_benchmarl"]

ALGORITHMS = ("mappo", "ippo", "masac")
"""``--algorithm``: BenchMARL's MAPPO (centralised critic), IPPO (a critic per UAV's own
observation) and MASAC (off-policy, centralised Q critics)."""
REWARD_SCALINGS = ("return_std", "none")
"""``reward_scaling``: the rewards divided by the running std of the discounted return
(:mod:`agents.training.torchrl_return_scaling`), or raw."""
MAPPO_CRITICS = ("per_uav", "team")
"""``mappo_critic``: a value per UAV of the joint observation, or one for the team."""


@dataclass(frozen=True)
class BenchMARLTrainConfig(PPOSettings):
    """Everything that defines a BenchMARL training run (``uav-tw train --engine
    benchmarl``).

    :param algorithm: mappo, ippo or masac.
    :param preset: scenario preset the training scenarios are drawn from.
    :param total_steps: agent-steps (UAV-steps, idle ones included) to train for (at least;
        whole iterations are run).
    :param num_envs: scenarios stepped together (the env's batch size, BenchMARL's
        n_envs_per_worker).
    :param train_batch_size: agent-steps collected per iteration.
    :param batch_size: minibatch size (agent-steps) of the PPO update (masac: of each
        optimiser step, from the replay buffer).
    :param n_epochs: passes over each iteration's batch (mappo, ippo; masac: optimiser
        steps per iteration = n_epochs x train_batch_size / batch_size).
    :param learning_rate: Adam step size.
    :param gamma: discount factor.
    :param gae_lambda: GAE lambda (mappo, ippo).
    :param clip_range: PPO clipping (mappo, ippo).
    :param ent_coef: entropy bonus (mappo, ippo).
    :param net_arch: hidden layer sizes of the actor and critic MLPs (parameters shared by
        all UAVs).
    :param seed: seeds BenchMARL (torch) and the scenario generator.
    :param checkpoint_every: agent-steps between BenchMARL checkpoints.
    :param torch_threads: ``torch.set_num_threads``.
    :param threads: numba threads of the batched kernels.
    :param reward_scaling: return_std: each UAV's reward divided by the running std of its
        discounted return, clipped to +-10, as SB3's VecNormalize (a TorchRL transform
        saved in BenchMARL's checkpoints); none: the raw rewards (BenchMARL's way).
    :param normalize_advantage: standardise the advantages of each minibatch in the PPO
        loss, as SB3 (mappo, ippo; BenchMARL builds TorchRL's ClipPPOLoss without it).
    :param grad_clip: the gradients' global-norm clip of each optimiser step (BenchMARL's
        clip_grad_val, its default 5; SB3: 0.5; 0: none).
    :param normalize_observations: observations through one running mean/std of all UAVs,
        clipped to +-10, as SB3's VecNormalize (a TorchRL transform saved in BenchMARL's
        checkpoints; the policy folder holds its statistics, applied frozen).
    :param mappo_critic: per_uav: MAPPO's critic gives each UAV its own value of the joint
        observation (one MLP per UAV, BenchMARL's share_param_critic off); team: one value
        of the joint observation for all UAVs (BenchMARL's default, made for a team
        reward; ours is per UAV). IPPO's critic is per UAV in any case.
    """

    algorithm: str = "mappo"
    num_envs: int = 128
    train_batch_size: int = 16_384
    threads: int = 1
    reward_scaling: str = "return_std"
    normalize_advantage: bool = True
    grad_clip: float = 0.5
    normalize_observations: bool = True
    mappo_critic: str = "per_uav"

    resume_may_change: ClassVar[tuple[str, ...]] = ("total_steps", "checkpoint_every",
                                                    "torch_threads", "threads")

    def __post_init__(self) -> None:
        self._validate(("total_steps", "num_envs", "train_batch_size", "batch_size",
                        "n_epochs", "checkpoint_every", "torch_threads", "threads"),
                       ("seed",))
        if self.algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm must be one of {ALGORITHMS}, got {self.algorithm!r}")
        u = self.n_uavs()
        for name in ("train_batch_size", "batch_size"):
            if getattr(self, name) % u:
                raise ValueError(f"{name} must be a multiple of the {u} UAVs of"
                                 f" {self.preset!r}, got {getattr(self, name)}")
        if self.train_batch_size // u % self.num_envs:
            raise ValueError(f"train_batch_size / {u} UAVs must be a multiple of num_envs"
                             f" ({self.num_envs}), got {self.train_batch_size}")
        if self.batch_size > self.train_batch_size:
            raise ValueError(f"batch_size must be <= train_batch_size, got {self.batch_size}")
        if self.reward_scaling not in REWARD_SCALINGS:
            raise ValueError(f"reward_scaling must be one of {REWARD_SCALINGS}, got"
                             f" {self.reward_scaling!r}")
        for name in ("normalize_advantage", "normalize_observations"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be true or false, got {getattr(self, name)!r}")
        self._check_number("grad_clip", lambda v: math.isfinite(v) and v >= 0,
                           "a finite number >= 0")
        if self.mappo_critic not in MAPPO_CRITICS:
            raise ValueError(f"mappo_critic must be one of {MAPPO_CRITICS}, got"
                             f" {self.mappo_critic!r}")

    def n_uavs(self) -> int:
        from uav_timewindow_env import make_config

        return int(make_config(self.preset).n_uavs)

    def frames(self, agent_steps: int) -> int:
        """BenchMARL frames (scenario steps) of ``agent_steps``, rounded up."""
        return math.ceil(agent_steps / self.n_uavs())

    def experiment_config(self, save_folder: Path, restore_file: Path | None = None):
        """BenchMARL's ``ExperimentConfig``: its YAML defaults with our settings."""
        from benchmarl.experiment import ExperimentConfig

        c = ExperimentConfig.get_from_yaml()
        per_iter = self.frames(self.train_batch_size)
        minibatch = self.frames(self.batch_size)
        c.sampling_device = c.train_device = c.buffer_device = "cpu"
        c.share_policy_params = True
        c.prefer_continuous_actions = True
        c.gamma, c.lr = self.gamma, self.learning_rate
        c.clip_grad_norm, c.clip_grad_val = True, self.grad_clip or None
        iters = math.ceil(self.frames(self.total_steps) / per_iter)
        c.max_n_frames, c.max_n_iters = iters * per_iter, None
        c.on_policy_collected_frames_per_batch = c.off_policy_collected_frames_per_batch = (
            per_iter)
        c.on_policy_n_envs_per_worker = c.off_policy_n_envs_per_worker = self.num_envs
        c.on_policy_minibatch_size = c.off_policy_train_batch_size = minibatch
        # BenchMARL's on-policy loop runs n_minibatch_iters passes over the whole batch
        # (each train_batch_size / minibatch_size steps): our epochs; off-policy, each of
        # its n_optimizer_steps is one minibatch
        c.on_policy_n_minibatch_iters = self.n_epochs
        c.off_policy_n_optimizer_steps = self.n_epochs * per_iter // minibatch
        c.evaluation = False  # uav-tw evaluate flies the held-out scenarios
        c.render = False
        c.loggers = ["csv"]
        c.create_json = True
        c.save_folder = str(save_folder)
        c.restore_file = None if restore_file is None else str(restore_file)
        c.checkpoint_interval = math.ceil(self.frames(self.checkpoint_every) / per_iter
                                          ) * per_iter
        c.checkpoint_at_end = True
        c.keep_checkpoints_num = 3
        return c

    def algorithm_config(self):
        """BenchMARL's algorithm config: its YAML defaults with our settings."""
        from benchmarl.algorithms import IppoConfig, MappoConfig, MasacConfig

        cls = {"mappo": MappoConfig, "ippo": IppoConfig, "masac": MasacConfig}[self.algorithm]
        a = cls.get_from_yaml()
        if self.algorithm != "masac":
            a.clip_epsilon, a.entropy_coef, a.lmbda = (self.clip_range, self.ent_coef,
                                                        self.gae_lambda)
        if self.algorithm == "mappo":
            a.share_param_critic = self.mappo_critic == "team"
        return a

    def task(self):
        """BenchMARL's task of ``preset`` with ``threads``, ``reward_scaling``, ``gamma``
        and ``normalize_observations``
        (:class:`~agents.training.benchmarl_task.UAVTaskConfig`)."""
        from .benchmarl_task import UAVTask

        return UAVTask[self.preset.upper()].get_task({
            "preset": self.preset, "threads": self.threads,
            "reward_scaling": self.reward_scaling, "gamma": self.gamma,
            "normalize_observations": self.normalize_observations})

    def model_config(self):
        """BenchMARL's ``MlpConfig`` of ``net_arch`` (tanh activations)."""
        from benchmarl.models.mlp import MlpConfig

        m = MlpConfig.get_from_yaml()
        m.num_cells = list(self.net_arch)
        return m


def last_checkpoint(out: Path) -> Path | None:
    """The BenchMARL checkpoint with the most frames under ``out/benchmarl``, if any."""
    found = []
    for p in (Path(out) / "benchmarl").glob("*/checkpoints/checkpoint_*.pt"):
        try:
            found.append((int(p.stem.split("_")[1]), p))
        except (IndexError, ValueError):
            continue
    return max(found)[1] if found else None


def _actor_network(experiment):
    """The trained actor's MLP as the state dict of a ``torch.nn.Sequential``
    (:mod:`agents.acting.benchmarl_folder`): BenchMARL's ``Mlp`` with shared parameters
    holds them as ``mlp.params.<layer>.<weight|bias>``, the layer indices those of the
    sequence of ``Linear`` and activation layers."""
    from benchmarl.models.mlp import Mlp
    from tensordict.nn import NormalParamExtractor

    mlps = [m for m in experiment.policy.modules() if isinstance(m, Mlp)]
    extractors = [m for m in experiment.policy.modules()
                  if isinstance(m, NormalParamExtractor)]
    if len(mlps) != 1 or len(extractors) != 1:
        raise RuntimeError(f"expected one Mlp and one NormalParamExtractor in BenchMARL's"
                           f" policy, found {len(mlps)} and {len(extractors)}")
    state = mlps[0].state_dict()
    prefix = "mlp.params."
    weights = {k[len(prefix):]: v for k, v in state.items()
               if k.startswith(prefix) and not k.rsplit(".", 1)[-1].startswith("__")}
    return weights


def env_transform(experiment, cls):
    """The transform of class ``cls`` on the env of ``experiment``'s collector, or
    ``None`` (ask before ``run()``: BenchMARL's ``close()`` drops the collector's env)."""
    found = [t for t in experiment.collector.env.transform if isinstance(t, cls)]
    return found[0] if found else None


def _write_policy(experiment, config: BenchMARLTrainConfig, folder: Path,
                  obs_norm=None) -> None:
    """Write the policy folder of ``experiment``; ``obs_norm``: its
    :class:`~agents.training.torchrl_obs_norm.ObservationMeanStd`, if any."""
    from ..acting.benchmarl_folder import write_benchmarl_policy

    algo = experiment.algorithm_config
    spec = {
        "algorithm": config.algorithm, "preset": config.preset,
        "observation_size": int(experiment.observation_spec["uavs", "observation"].shape[-1]),
        "action_size": 3, "hidden": [int(h) for h in config.net_arch],
        "activation": "tanh",
        "distribution": "tanh_normal" if getattr(algo, "use_tanh_normal", True) else "normal",
        "scale_mapping": str(algo.scale_mapping),
        "observation_normalization": None if obs_norm is None else obs_norm.state(),
    }
    write_benchmarl_policy(folder, spec, _actor_network(experiment))


def build_experiment(config: BenchMARLTrainConfig, save_folder: Path,
                     restore_file: Path | None = None):
    """BenchMARL's ``Experiment`` of ``config`` saving into ``save_folder`` (restored from
    ``restore_file``), not yet run; torch on ``torch_threads`` threads. BenchMARL's
    MAPPO and IPPO build TorchRL's ``ClipPPOLoss`` with ``normalize_advantage=False`` and
    no setting for it, so ``normalize_advantage`` is set on the loss built here (it reads
    the attribute on each minibatch)."""
    import torch
    from benchmarl.experiment import Experiment

    torch.set_num_threads(config.torch_threads)
    experiment = Experiment(
        task=config.task(), algorithm_config=config.algorithm_config(),
        model_config=config.model_config(), critic_model_config=config.model_config(),
        seed=config.seed, config=config.experiment_config(save_folder, restore_file))
    if config.algorithm != "masac":
        for loss in experiment.losses.values():
            loss.normalize_advantage = config.normalize_advantage
    return experiment


def train_benchmarl(config: BenchMARLTrainConfig, out: str | Path, *, resume: bool = False
                    ) -> Path:
    """Train (or, with ``resume``, continue) ``config.algorithm`` into ``out``; returns
    ``out`` (the folder of the module docstring). BenchMARL shows its own progress bar.

    :raises FileExistsError: ``out`` already holds a run and ``resume`` is not set.
    :raises FileNotFoundError: ``resume`` on a folder with no ``config.json``.
    :raises ValueError: ``resume`` with a config that differs from the stored one in a
        field that changes the learning problem.
    :raises ImportError: BenchMARL or TorchRL is not installed.
    """
    out = Path(out)
    config.check_run_folder(out, resume, "benchmarl", "policy")
    restore = last_checkpoint(out) if resume else None
    config.write_config(out, "benchmarl")
    (out / "benchmarl").mkdir(parents=True, exist_ok=True)
    experiment = build_experiment(config, out / "benchmarl", restore)
    from .torchrl_obs_norm import ObservationMeanStd

    obs_norm = env_transform(experiment, ObservationMeanStd)
    experiment.run()
    _write_policy(experiment, config, out / "policy", obs_norm)
    return out

