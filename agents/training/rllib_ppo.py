"""PPO with RLlib, and the agent that flies its policy.

``uav-tw train --engine rllib`` runs RLlib's PPO (new API stack: ``RLModule`` and
``Learner``) with **one shared policy** acting for every UAV, as in the SB3 trainer, on
one of two routes (``route``):

- ``batched`` (the default): :class:`agents.training.rllib_batched.BatchedEnvRunner`
  steps ``num_envs_per_env_runner`` scenarios through one ``BatchedEnv`` kernel call per
  step, one single-agent episode per UAV flight (module ``default_policy``); why this and
  not RLlib's vectorised env support is in that module's docstring;
- ``pettingzoo``: RLlib's multi-agent env runner on
  :class:`agents.training.rllib_env.RLlibUAVEnv` (RLlib's ``ParallelPettingZooEnv`` around
  our env, module ``"shared"``), ``num_envs_per_env_runner`` scenarios per runner.

Both give the same per-UAV episodes on the same seeds (tested). ``num_env_runners``
remote env runners sample in parallel (0: the driver samples itself); the learner runs in
the driver. Ray is started locally unless an address is given (``--ray-address``: an
existing cluster).

:func:`train_rllib` writes into ``out``:

- ``config.json``: ``{"engine": "rllib", **config}``;
- ``checkpoints/steps_<agent-steps>/``: a full RLlib algorithm checkpoint every
  ``checkpoint_every`` agent-steps (``resume=True`` restores the last one);
- ``checkpoint/``: the final algorithm checkpoint; every checkpoint also holds the policy
  in data files (:mod:`agents.acting.rllib_folder`: the module's spec and weights and the
  observation filter's statistics), which is what :class:`RLlibAgent` loads;
- ``progress.csv``: one row per training iteration (agent-steps, env-steps, mean episode
  return: of one UAV flight on the batched route, of one scenario, its UAVs' returns
  summed, on the pettingzoo route; agent-steps/s), written as it goes; each
  checkpoint's ``progress.json`` holds the agent-steps, env steps, iterations and
  ``wall_seconds`` (the training iterations' wall time so far, over resumes).

**Observations are normalised as the SB3 trainer's ``VecNormalize`` does**: one running
mean/std over every UAV, clipped to +-10 (:mod:`agents.training.rllib_obs_filter`, RLlib's
``MeanStdFilter`` connector with one filter for all agents); its state is part of every
checkpoint (restored by ``resume``) and :class:`RLlibAgent` applies it frozen.

**The settings where RLlib's PPO and the SB3 recipe differ** are each a field of
:class:`RLlibTrainConfig` (and so a ``train --engine rllib`` flag): ``learning_rate``,
``gae_lambda``, ``use_kl_loss``/``kl_coeff``, ``vf_clip_param``, ``grad_clip``,
``vf_share_layers``, ``reward_scaling`` (``return_std``: rewards divided by the running std
of the discounted return, as ``VecNormalize``; :mod:`agents.training.rllib_reward_norm`, a
connector whose state RLlib checkpoints and ``resume`` restores; batched route only),
``normalize_observations``, ``normalize_actions``, ``clip_actions``, the policy's
initialisation (``ortho_init``) and its log std (``free_log_std``, ``log_std_init``). The
defaults are the SB3 trainer's recipe where the two differ (no KL loss, no value
clipping, gradient clipping at 0.5, rewards scaled by the return's std on the batched
route, SB3's orthogonal initialisation, 3 epochs at lr 5e-4 over 2.2M agent-steps), with
which RLlib's PPO arrives on time as SB3's does (docs/cluster.md) and with RLlib's own
values of which it did not; ``agents/measuring/rllib_ablation.py`` moves each back alone.
On the batched route the learner's train batch is built by
:class:`~agents.training.rllib_learner_batch.FlightsToTrainBatch` (``learner_batch``).
No held-out evaluation during training (use ``uav-tw evaluate --agents rllib=DIR``).
``train_batch_size``, ``total_steps`` and ``checkpoint_every`` count agent-steps: steps
of UAVs still flying. SB3's timesteps also count the adapter's idle slots (UAVs that have
ended, waiting for their scenario's others), so the SB3 trainer's default 3M timesteps
hold 2.50-2.58M agent-steps (training seeds 0-2, measured 2026-12-24), 83-86% of them.
RLlib's default of 2.2M is where its on-time success on the tuning seed levels off
(docs/cluster.md). Runs
are seeded (``config.debugging(seed=...)``), but RLlib does not promise bit-identical
results with remote env runners.

Ray, RLlib and torch are imported inside the functions: ``pip install
'uav-timewindow[rllib]'``.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, ClassVar

import numpy as np

from ..acting.base import PolicyAgent
from .ppo_settings import PPOSettings

__all__ = [
    "LEARNER_BATCHES",
    "MODULE_ID",
    "REWARD_SCALINGS",
    "ROUTES",
    "RLlibAgent",
    "RLlibTrainConfig",
    "filter_dir",
    "is_rllib_run",
    "load_filter_state",
    "policy_files",
    "require_rllib",
    "train_rllib",
    "write_policy_files",
]

MODULE_ID = "shared"
_MODULE_PATH = ("learner_group", "learner", "rl_module", MODULE_ID)
# where RLlib saves the observation filter's state in an algorithm checkpoint: the local
# env runner's connector (it holds the merged statistics of all env runners), or, with
# remote env runners and no local one, the algorithm's own copy
_FILTER_PATHS = (("env_runner", "env_to_module_connector", "SharedMeanStdFilter"),
                 ("env_to_module_connector", "SharedMeanStdFilter"))


ROUTES = ("batched", "pettingzoo")
"""``route``: the batched core through :class:`~agents.training.rllib_batched.BatchedEnvRunner`,
or the PettingZoo env through RLlib's multi-agent env runner."""
LEARNER_BATCHES = ("auto", "flights", "rllib")
"""``learner_batch``: the train batch built by
:class:`~agents.training.rllib_learner_batch.FlightsToTrainBatch` (batched route only) or by
RLlib's default learner connector pipeline; ``auto`` is ``flights`` on the batched route and
``rllib`` on the pettingzoo route."""
REWARD_SCALINGS = ("auto", "none", "return_std")
"""``reward_scaling``: raw rewards, or divided by the running std of the discounted return
(:mod:`agents.training.rllib_reward_norm`); ``auto`` is ``return_std`` on the batched route
and ``none`` on the pettingzoo route (which has no scaler)."""


@dataclass(frozen=True)
class RLlibTrainConfig(PPOSettings):
    """Everything that defines an RLlib training run (``uav-tw train --engine rllib``).

    :param preset: scenario preset the training scenarios are drawn from.
    :param total_steps: agent-steps (steps of flying UAVs) to train for (at least; whole
        iterations are run); 2.2M, where the on-time success on the tuning seed levels off
        for training seeds 0 and 1 (docs/cluster.md; the SB3 trainer's 3M timesteps hold
        2.50-2.58M agent-steps once its idle slots are left out, module docstring).
    :param train_batch_size: agent-steps (UAV-steps) sampled per training iteration (the
        pettingzoo route samples train_batch_size / UAVs env steps, each serving every UAV
        still flying).
    :param batch_size: minibatch size of the PPO update (agent-steps).
    :param n_epochs: passes over each iteration's batch (3, as the SB3 trainer; 5 was
        needed before ortho_init).
    :param learning_rate: Adam step size (RLlib's default: 5e-5; the SB3 trainer's 5e-4).
    :param gamma: discount factor.
    :param gae_lambda: GAE lambda (RLlib's default: 1.0).
    :param clip_range: PPO clipping.
    :param ent_coef: entropy bonus.
    :param net_arch: hidden layer sizes of the policy and value MLPs.
    :param seed: seeds RLlib (the env runners' scenarios, the module, the sampling).
    :param num_env_runners: remote env runners (0 = the driver samples).
    :param num_envs_per_env_runner: scenarios each env runner (or the driver) steps
        together, one module forward pass for all their UAVs.
    :param checkpoint_every: agent-steps between checkpoints.
    :param torch_threads: ``torch.set_num_threads`` in the driver (the learner).
    :param route: batched (BatchedEnv, many scenarios in one kernel call per step, one
        single-agent episode per UAV flight) or pettingzoo (the PettingZoo env through
        RLlib's multi-agent env runner).
    :param use_kl_loss: PPO's KL penalty on top of the clipping (RLlib's default: on; SB3
        has none).
    :param kl_coeff: initial coefficient of the KL penalty (with use_kl_loss).
    :param vf_clip_param: clip of the value loss (RLlib's default 10; inf: no clipping, as
        SB3).
    :param grad_clip: global-norm gradient clipping (0: none, RLlib's default; SB3: 0.5).
    :param vf_share_layers: one MLP for the policy and the value function
        (DefaultModelConfig.vf_share_layers; SB3's MlpPolicy: separate).
    :param reward_scaling: none, or return_std: rewards divided by the running std of the
        discounted return, clipped to +-10, as SB3's VecNormalize (batched route only);
        auto: return_std on the batched route, none on pettingzoo (the stored config
        holds the one chosen).
    :param normalize_observations: observations through one running mean/std filter of
        all UAVs (as SB3's VecNormalize).
    :param normalize_actions: RLlib's normalize_actions: the sample is unsquashed into the
        action box before the env (on our [-1, 1] box: clipped).
    :param clip_actions: RLlib's clip_actions: the sample is clipped into the action box
        before the env (the env clips into [-1, 1] in any case).
    :param free_log_std: the Gaussian's log standard deviation is one learned parameter
        per action dimension, not an output of the policy network
        (DefaultModelConfig.free_log_std; SB3's MlpPolicy: a parameter).
    :param log_std_init: the starting value of the free log std (RLlib starts it at 0, a
        standard deviation of 1 on the [-1, 1] action box; SB3's trainer at -0.5); only
        with free_log_std.
    :param learner_batch: how the learner turns the sampled episodes into its train batch:
        flights, :class:`~agents.training.rllib_learner_batch.FlightsToTrainBatch` (the same
        batch as RLlib's default pipeline, bit for bit, in a few array operations; batched
        route only), or rllib, RLlib's default learner connector pipeline; auto: flights
        on the batched route, rllib on pettingzoo (the stored config holds the one chosen).
    :param bootstrap_rows: the train batch keeps RLlib's phantom row after every episode
        (one extra step for the value bootstrap, masked out of the loss: RLlib's batch);
        False: the batch holds only the agent-steps, the advantages standardised over
        them (:class:`~agents.training.rllib_learner_batch.FlightsToTrainBatch`; needs
        ``learner_batch="flights"``).
    :param ortho_init: initialise the MLPs as SB3's MlpPolicy does (orthogonal weights,
        zero biases; gain sqrt(2) for hidden layers, 0.01 for the policy head, 1 for the
        value) instead of torch's default uniform initialisation (RLlib's). Applied to a
        fresh run only (a resumed one restores its weights). With RLlib's initialisation
        the network's log-std outputs start at random per-state values and 3 epochs at
        lr 5e-4 never learned the window (0% on time); with this one they start near 0
        (a standard deviation of 1 everywhere) and the action means near 0
        (docs/cluster.md).
    """

    #: the batch is RLlib's either way (``learner_batch``), so a resume may switch it
    resume_may_change: ClassVar[tuple[str, ...]] = ("total_steps", "learner_batch")
    #: runs trained before 2026-12-24 had none of these: RLlib's initialisation and its
    #: default learner pipeline
    added_fields: ClassVar[Mapping[str, Any]] = MappingProxyType(
        {"free_log_std": False, "log_std_init": 0.0, "ortho_init": False,
         "learner_batch": "rllib", "bootstrap_rows": True})

    total_steps: int = 2_200_000
    n_epochs: int = 3
    learning_rate: float = 5e-4
    train_batch_size: int = 16_384
    num_env_runners: int = 0
    num_envs_per_env_runner: int = 64
    route: str = "batched"
    use_kl_loss: bool = False
    kl_coeff: float = 0.2
    vf_clip_param: float = math.inf
    grad_clip: float = 0.5
    vf_share_layers: bool = False
    reward_scaling: str = "auto"
    normalize_observations: bool = True
    normalize_actions: bool = True
    clip_actions: bool = False
    free_log_std: bool = False
    log_std_init: float = 0.0
    ortho_init: bool = True
    learner_batch: str = "auto"
    bootstrap_rows: bool = True

    def __post_init__(self) -> None:
        self._validate(("total_steps", "train_batch_size", "batch_size", "n_epochs",
                        "checkpoint_every", "torch_threads", "num_envs_per_env_runner"),
                       ("num_env_runners", "seed"))
        if self.route not in ROUTES:
            raise ValueError(f"route must be one of {ROUTES}, got {self.route!r}")
        self._route_choice("reward_scaling", REWARD_SCALINGS, batched="return_std",
                           pettingzoo="none")
        self._route_choice("learner_batch", LEARNER_BATCHES, batched="flights",
                           pettingzoo="rllib")
        for name in ("use_kl_loss", "vf_share_layers", "normalize_observations",
                     "normalize_actions", "clip_actions", "free_log_std", "ortho_init",
                     "bootstrap_rows"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be true or false, got {getattr(self, name)!r}")
        for name in ("kl_coeff", "grad_clip"):
            self._check_number(name, lambda v: math.isfinite(v) and v >= 0,
                               "a finite number >= 0")
        self._check_number("vf_clip_param", lambda v: v > 0, "a number > 0 (inf: no clipping)")
        self._check_log_std_init()
        if not self.bootstrap_rows and self.learner_batch != "flights":
            raise ValueError(f"bootstrap_rows=False needs learner_batch='flights', got"
                             f" learner_batch={self.learner_batch!r}")
        if self.log_std_init != 0 and not self.free_log_std:
            raise ValueError(f"log_std_init={self.log_std_init!r} sets the free log std"
                             " parameter: it needs free_log_std=True")

    def _route_choice(self, name: str, choices: tuple[str, ...], *, batched: str,
                      pettingzoo: str) -> None:
        """Check the field ``name``, a choice whose meaning depends on the route: one of
        ``choices``; ``auto`` becomes ``batched`` on the batched route and ``pettingzoo``
        on the pettingzoo route (stored so); any value but ``pettingzoo`` needs the
        batched route.

        :raises ValueError: naming the field and its value.
        """
        value = getattr(self, name)
        if value not in choices:
            raise ValueError(f"{name} must be one of {choices}, got {value!r}")
        if value == "auto":
            value = batched if self.route == "batched" else pettingzoo
            object.__setattr__(self, name, value)
        if value != pettingzoo and self.route != "batched":
            raise ValueError(f"{name}={value!r} needs route='batched', got"
                             f" route={self.route!r}")

    @property
    def module_id(self) -> str:
        """The id of the shared policy's module: ``default_policy`` on the batched route
        (single-agent episodes), :data:`MODULE_ID` on the pettingzoo route."""
        if self.route == "batched":
            from ray.rllib.core import DEFAULT_MODULE_ID

            return DEFAULT_MODULE_ID
        return MODULE_ID

    def _env_to_module(self, env=None, spaces=None, device=None) -> list:
        """``env_runners(env_to_module_connector=...)``: the observation filter and the
        reward scaler each env runner holds (their state is checkpointed by RLlib)."""
        from .rllib_obs_filter import make_obs_filter
        from .rllib_reward_norm import ReturnScaler

        pieces = [make_obs_filter()] if self.normalize_observations else []
        if self.reward_scaling == "return_std":
            pieces.append(ReturnScaler(gamma=self.gamma))
        return pieces

    def algorithm_config(self):
        """The RLlib ``PPOConfig`` this run trains with."""
        import functools

        import gymnasium as gym
        from ray.rllib.algorithms.ppo import PPOConfig
        from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
        from ray.rllib.core.rl_module.rl_module import RLModuleSpec

        from uav_timewindow_env import RewardWeights, make_config, parallel_env

        module = RLModuleSpec(model_config={"fcnet_hiddens": [int(h) for h in self.net_arch],
                                            "fcnet_activation": "tanh",
                                            "vf_share_layers": self.vf_share_layers,
                                            "free_log_std": self.free_log_std})
        env_config = {"preset": self.preset,
                      # the shaping potentials paid with the learner's own discount
                      "reward": RewardWeights(shaping_gamma=self.gamma)}
        connectors = (functools.partial(RLlibTrainConfig._env_to_module, self)
                      if self.normalize_observations or self.reward_scaling != "none"
                      else None)
        config = PPOConfig()
        if self.route == "batched":
            from .rllib_batched import BatchedEnvRunner

            probe = parallel_env(preset=self.preset)
            obs_space = probe.observation_space(probe.possible_agents[0])
            config = (
                config.environment(observation_space=obs_space,
                                   action_space=gym.spaces.Box(-1.0, 1.0, (3,), np.float32),
                                   env_config=env_config,
                                   normalize_actions=self.normalize_actions,
                                   clip_actions=self.clip_actions)
                .rl_module(rl_module_spec=module)
                .env_runners(env_runner_cls=BatchedEnvRunner,
                             num_env_runners=self.num_env_runners,
                             num_envs_per_env_runner=self.num_envs_per_env_runner,
                             env_to_module_connector=connectors)
            )
            batch = self.train_batch_size
            if self.learner_batch == "flights":
                from .rllib_learner_batch import FlightsToTrainBatch

                config = config.learners(
                    learner_connector=functools.partial(FlightsToTrainBatch, gamma=self.gamma,
                                                        lambda_=self.gae_lambda,
                                                        bootstrap_rows=self.bootstrap_rows),
                    add_default_connectors_to_learner_pipeline=False)
        else:
            from .rllib_env import exact_agent_ends, register

            config = (
                config.callbacks(on_episode_end=exact_agent_ends)
                .environment(register(), env_config=env_config,
                                   normalize_actions=self.normalize_actions,
                                   clip_actions=self.clip_actions)
                .multi_agent(policies={MODULE_ID}, policy_mapping_fn=_shared_policy)
                .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={MODULE_ID: module}))
                .env_runners(num_env_runners=self.num_env_runners,
                             num_envs_per_env_runner=self.num_envs_per_env_runner,
                             env_to_module_connector=connectors)
            )
            batch = math.ceil(self.train_batch_size / make_config(self.preset).n_uavs)
        return (
            config.framework("torch")
            .training(train_batch_size_per_learner=batch,
                      minibatch_size=self.batch_size, num_epochs=self.n_epochs,
                      lr=self.learning_rate, gamma=self.gamma, lambda_=self.gae_lambda,
                      clip_param=self.clip_range, entropy_coeff=self.ent_coef,
                      use_kl_loss=self.use_kl_loss, kl_coeff=self.kl_coeff,
                      vf_clip_param=self.vf_clip_param,
                      grad_clip=self.grad_clip or None, grad_clip_by="global_norm")
            .debugging(seed=self.seed, log_level="ERROR")
        )


def initialise_module(module, config: RLlibTrainConfig) -> None:
    """Set a freshly built ``DefaultPPOTorchRLModule``'s starting weights in place, as
    ``config`` asks: the free log std parameter to ``log_std_init`` (with
    ``free_log_std``), and, with ``ortho_init``, every linear layer to SB3's orthogonal
    initialisation (gain sqrt(2) in the encoders, 0.01 in the action head, 1 in the value
    head; biases 0). Without either it changes nothing."""
    import torch

    with torch.no_grad():
        if config.free_log_std:
            module.pi.log_std.fill_(config.log_std_init)
        if not config.ortho_init:
            return
        gains = (("encoder", math.sqrt(2.0)), ("pi", 0.01), ("vf", 1.0))
        for part, gain in gains:
            for layer in getattr(module, part).modules():
                if isinstance(layer, torch.nn.Linear):
                    torch.nn.init.orthogonal_(layer.weight, gain=gain)
                    torch.nn.init.zeros_(layer.bias)


def _initialise(algo, config: RLlibTrainConfig) -> None:
    """Apply :func:`initialise_module` to the learner's module and send its weights to
    every env runner (the local one included), so that the first sample already flies
    them."""
    if not (config.free_log_std or config.ortho_init):
        return
    module_id = config.module_id
    algo.learner_group.foreach_learner(
        lambda learner: initialise_module(learner.module[module_id], config))
    algo.env_runner_group.sync_weights(from_worker_or_learner_group=algo.learner_group,
                                       inference_only=True, timeout_seconds=None)


def require_rllib() -> None:
    """:raises ImportError: RLlib (or torch) is missing, naming the extra to install."""
    try:
        import ray.rllib  # noqa: F401
        import torch  # noqa: F401
    except ImportError as exc:
        raise ImportError(
            f"the RLlib engine needs ray[rllib] and torch ({exc}):"
            " pip install 'uav-timewindow[rllib]'"
        ) from exc


def _shared_policy(agent_id, episode=None, **kwargs) -> str:
    return MODULE_ID


def is_rllib_run(path: str | Path) -> bool:
    """Whether ``path`` is an RLlib training folder or checkpoint: one with the policy's
    data files (:mod:`agents.acting.rllib_folder`) or an older algorithm checkpoint with
    a ``shared`` module. Checks file names only, reads nothing."""
    from ..acting.rllib_folder import SPEC_FILE, checkpoint_root

    root = checkpoint_root(path)
    return root is not None and ((root / SPEC_FILE).is_file()
                                 or root.joinpath(*_MODULE_PATH).is_dir())


def filter_dir(checkpoint: Path) -> Path | None:
    """The observation filter's folder in an algorithm checkpoint (``None``: trained
    without one, by a version before observation normalisation)."""
    for parts in _FILTER_PATHS:
        found = checkpoint.joinpath(*parts)
        if (found / "state.pkl").is_file():
            return found
    return None


def policy_files(path: str | Path) -> tuple[Path, list[Path]] | None:
    """``(checkpoint, files)``: every file the policy :class:`RLlibAgent` flies is loaded
    from (the data files of :mod:`agents.acting.rllib_folder`, or, in an older
    checkpoint, the ``shared`` module and the observation filter's state), or ``None``
    when ``path`` holds no RLlib checkpoint."""
    from ..acting.rllib_folder import FILTER_FILE, SPEC_FILE, WEIGHTS_FILE, checkpoint_root

    root = checkpoint_root(path)
    if root is None:
        return None
    if (root / SPEC_FILE).is_file():
        return root, [root / n for n in (SPEC_FILE, WEIGHTS_FILE, FILTER_FILE)
                      if (root / n).is_file()]
    if not root.joinpath(*_MODULE_PATH).is_dir():
        return None
    dirs = [root.joinpath(*_MODULE_PATH), filter_dir(root)]
    return root, [p for d in dirs if d is not None for p in d.rglob("*") if p.is_file()]


def load_filter_state(checkpoint: Path) -> dict[str, Any] | None:
    """The observation filter's saved state (``get_state()`` of
    :class:`~agents.training.rllib_obs_filter.SharedMeanStdFilter`) in an algorithm
    checkpoint, or ``None`` when it has none. RLlib writes it with ``pickle`` (as it does
    the module's state, which :meth:`RLModule.from_checkpoint` unpickles too): load only
    checkpoints you trust.

    :raises ValueError: the ``state.pkl`` is truncated, garbled or holds no state dict
        (naming the checkpoint and the file).
    """
    import pickle

    found = filter_dir(checkpoint)
    if found is None:
        return None
    path = found / "state.pkl"
    damaged = f"RLlib checkpoint {checkpoint}: its observation filter's state {path}"
    try:
        with path.open("rb") as f:
            state = pickle.load(f)
    except ImportError:  # a library the state needs is missing: not damage
        raise
    except Exception as exc:  # truncated or garbled bytes fail in many ways
        raise ValueError(f"{damaged} cannot be read ({type(exc).__name__}: {exc}); the file"
                         " is damaged or truncated: train again, or restore the checkpoint"
                         " from a copy") from None
    if not isinstance(state, dict):
        raise ValueError(f"{damaged} holds a {type(state).__name__}, not the filter's state"
                         " (a dict): the file is not the one RLlib wrote")
    return state


# --------------------------------------------------------------------------- the agent


class RLlibAgent(PolicyAgent):
    """A policy trained with :func:`train_rllib` flying every live UAV; deterministic
    actions (the mean of the Gaussian, clipped to the action box). Use :meth:`load`.

    :param module: the ``shared`` RLModule.
    :param obs_filter: the frozen observation filter the module was trained behind
        (:func:`~agents.training.rllib_obs_filter.frozen_filter`), applied to every
        observation with ``update=False``; ``None`` for a run trained without one.
    """

    def __init__(self, module, obs_filter=None) -> None:
        self.module = module
        self.obs_filter = obs_filter
        self.obs_size = int(module.observation_space.shape[0])

    @classmethod
    def load(cls, path: str | Path, trust_pickle: bool = False) -> RLlibAgent:
        """Load the shared policy of a training ``--out`` folder (its ``checkpoint/``) or of
        one checkpoint folder, from the data files of :mod:`agents.acting.rllib_folder`
        (nothing unpickled).

        :param trust_pickle: also load a checkpoint of the older format (no
            ``rllib_policy.json``) through RLlib, which unpickles its files and so runs
            whatever code they carry: only for folders from a source you trust.
        :raises FileNotFoundError: ``path`` holds no RLlib checkpoint.
        :raises UnsafePolicyError: (a ``ValueError``) an older checkpoint without
            ``trust_pickle``.
        :raises ValueError: a corrupt or doctored file, naming it.
        """
        from ..acting.rllib_folder import check_rllib_folder, load_rllib_policy

        kind, root = check_rllib_folder(path, trust_pickle)
        if kind == "pickle":  # trusted; a damaged file is said before RLlib's start-up
            if not root.joinpath(*_MODULE_PATH).is_dir():
                raise FileNotFoundError(
                    f"{path}: no RLlib checkpoint with a {MODULE_ID!r} module")
            state = load_filter_state(root)
        require_rllib()
        if kind == "safe":
            return cls(*load_rllib_policy(root))
        from ray.rllib.core.rl_module.rl_module import RLModule

        from .rllib_obs_filter import frozen_filter

        return cls(RLModule.from_checkpoint(root.joinpath(*_MODULE_PATH)),
                   None if state is None else frozen_filter(state))

    def normalise(self, obs: np.ndarray) -> np.ndarray:
        """Observations as the module sees them: through the frozen filter (float32)."""
        obs = np.asarray(obs, dtype=np.float32)
        return obs if self.obs_filter is None else self.obs_filter(obs, update=False)

    def act_array(self, obs: np.ndarray) -> np.ndarray:
        """``(n, O)`` observations -> ``(n, 3)`` deterministic actions."""
        import torch

        self.check_size(obs.shape[-1])
        obs = self.normalise(obs)
        with torch.no_grad():
            out = self.module.forward_inference({"obs": torch.as_tensor(obs,
                                                                         dtype=torch.float32)})
            dist = self.module.get_inference_action_dist_cls().from_logits(
                out["action_dist_inputs"])
            actions = dist.to_deterministic().sample().numpy()
        return np.clip(actions, -1.0, 1.0).astype(np.float32)


# --------------------------------------------------------------------------- training


def _agent_steps(result: dict[str, Any]) -> int:
    """Agent-steps sampled in one iteration (RLlib reports them per agent id; an agent id
    that sampled nothing in the iteration is reported NaN, which counts 0)."""
    sampled = result.get("env_runners", {}).get("num_agent_steps_sampled", {})
    values = sampled.values() if isinstance(sampled, dict) else [sampled]
    return int(sum(v for v in map(float, values) if not math.isnan(v)))


def _last_checkpoint(out: Path) -> Path | None:
    """The checkpoint with the most agent-steps in ``out/checkpoints``, if any."""
    found = []
    for p in (out / "checkpoints").glob("steps_*"):
        try:
            steps = int(p.name.split("_")[1])
        except (IndexError, ValueError):
            continue
        if (p / "rllib_checkpoint.json").is_file() and (p / "progress.json").is_file():
            found.append((steps, p))
    return max(found)[1] if found else None


def write_policy_files(algo, checkpoint: Path, module_id: str = MODULE_ID) -> None:
    """Write the policy of ``algo`` into ``checkpoint`` (an algorithm checkpoint it has
    just saved) in the data formats of :mod:`agents.acting.rllib_folder`: the learner's
    module ``module_id`` and the observation filter's statistics, which are read from the
    filter state RLlib wrote into ``checkpoint`` (this process's own file)."""
    from ray.rllib.utils.filter import RunningStat

    from ..acting.rllib_folder import write_rllib_policy

    module = algo.get_module(module_id)
    state = load_filter_state(checkpoint)
    if state is None:
        write_rllib_policy(checkpoint, module, module.model_config)
        return
    (s,) = state.values()
    write_rllib_policy(checkpoint, module, module.model_config,
                       RunningStat.from_state(s["running_stats"][0]),
                       clip=float(s["clip_by_value"]), demean=bool(s["de_mean_to_zero"]),
                       destd=bool(s["de_std_to_one"]))


def _save(algo, path: Path, progress: dict[str, int], module_id: str) -> None:
    """Write a checkpoint to ``path`` through a temporary folder, so that a kill leaves
    either the old checkpoint or the new one, never half of one; the policy also in data
    formats (:func:`write_policy_files`)."""
    tmp = path.with_name(path.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    algo.save_to_path(str(tmp.resolve()))
    write_policy_files(algo, tmp, module_id)
    (tmp / "progress.json").write_text(json.dumps(progress) + "\n")
    shutil.rmtree(path, ignore_errors=True)
    tmp.rename(path)


_LOG_HEADER = ["iteration", "agent_steps", "env_steps", "episode_return_mean",
               "agent_steps_per_s"]


def _train_loop(algo, config: RLlibTrainConfig, out: Path, state: dict[str, int],
                progress: bool) -> None:
    """Train until ``total_steps`` agent-steps, logging each iteration to
    ``progress.csv`` and checkpointing every ``checkpoint_every`` agent-steps. Rows of
    iterations after the restored checkpoint (done before a kill, lost with it) are
    dropped first, so the log never counts an iteration twice."""
    log_path = out / "progress.csv"
    rows = []
    if log_path.exists():
        with log_path.open(newline="") as f:
            rows = [r for r in list(csv.reader(f))[1:]
                    if r and int(r[0]) <= state["iterations"]]
    with log_path.open("w", newline="") as log:
        writer = csv.writer(log)
        writer.writerows([_LOG_HEADER, *rows])
        log.flush()
        while state["agent_steps"] < config.total_steps:
            start = time.perf_counter()
            result = algo.train()
            steps = _agent_steps(result)
            rate = steps / max(time.perf_counter() - start, 1e-9)
            before = state["agent_steps"]
            state["wall_seconds"] = state.get("wall_seconds", 0.0) + (
                time.perf_counter() - start)
            state["agent_steps"] += steps
            state["env_steps"] += int(result["env_runners"].get("num_env_steps_sampled", 0))
            state["iterations"] += 1
            ret = float(result["env_runners"].get("episode_return_mean", float("nan")))
            writer.writerow([state["iterations"], state["agent_steps"], state["env_steps"],
                             f"{ret:.6g}", f"{rate:.1f}"])
            log.flush()
            if progress:
                print(f"iteration {state['iterations']}: {state['agent_steps']:,}/"
                      f"{config.total_steps:,} agent-steps, episode return {ret:.3g},"
                      f" {rate:,.0f} agent-steps/s", file=sys.stderr)
            every = config.checkpoint_every
            if state["agent_steps"] // every > before // every:
                _save(algo, out / "checkpoints" / f"steps_{state['agent_steps']}", state,
                      config.module_id)


def train_rllib(config: RLlibTrainConfig, out: str | Path, *, resume: bool = False,
                progress: bool = True, ray_address: str | None = None) -> Path:
    """Train (or, with ``resume``, continue) RLlib PPO into ``out``; returns ``out``.

    :raises FileExistsError: ``out`` already holds a run and ``resume`` is not set.
    :raises FileNotFoundError: ``resume`` on a folder with no ``config.json``. A run
        stopped before its first checkpoint trains from scratch on ``resume``.
    :raises ValueError: ``resume`` with a config that differs from the stored one in
        anything but ``total_steps``.
    :raises ImportError: RLlib is not installed.
    """
    require_rllib()
    import ray
    import torch

    from baselines.runs.ray_backend import start_ray

    out = Path(out)
    stored = out / "config.json"
    if resume and stored.is_file():
        old = json.loads(stored.read_text())
        if old.get("engine") == "rllib" and "route" not in old:
            raise ValueError(
                f"--resume {out}: that run was trained by a version before --route (on the"
                " PettingZoo env, its train_batch_size counting env steps), which this"
                " version cannot continue; train into another --out")
    config.check_run_folder(out, resume, "rllib", "checkpoint")
    last = _last_checkpoint(out) if resume else None
    if resume and last is None:  # stopped before its first checkpoint, as SB3's trainer
        print(f"no checkpoint in {out / 'checkpoints'} yet: training {out} from scratch",
              file=sys.stderr)
    if last is not None:
        if config.normalize_observations and filter_dir(last) is None:
            raise ValueError(
                f"--resume {out}: its checkpoint {last.name} has no observation filter (trained"
                " by a version before observation normalisation), which this version would"
                " start from scratch under the trained policy; train into another --out")
    config.write_config(out, "rllib")

    torch.set_num_threads(config.torch_threads)
    started = start_ray(ray_address, max(os.cpu_count() or 1, config.num_env_runners))
    try:
        algo = config.algorithm_config().build_algo()
        try:
            state = {"agent_steps": 0, "env_steps": 0, "iterations": 0}
            if last is not None:
                algo.restore_from_path(str(last.resolve()))
                state = json.loads((last / "progress.json").read_text())
            else:
                _initialise(algo, config)
            _train_loop(algo, config, out, state, progress)
            _save(algo, out / "checkpoint", state, config.module_id)
        finally:
            algo.stop()
    finally:
        if started:
            ray.shutdown()
    return out
