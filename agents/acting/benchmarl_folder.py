"""A BenchMARL-trained policy on disk in data formats, read without unpickling, and the
agent that flies it.

BenchMARL's own files are pickles (``config.pkl``: the task, the algorithm and model
configs, the callbacks) and whole-experiment checkpoints. So ``uav-tw train --engine
benchmarl`` also writes, into ``DIR/policy/``, the policy the agent flies in two data
files, and :func:`load_benchmarl_policy` reads only those:

- ``benchmarl_policy.json``: ``format`` (:data:`FORMAT`), the algorithm (``mappo``,
  ``ippo``, ``masac``), the preset, the observation and action sizes, the actor's MLP
  (``hidden``: layer sizes, ``activation``: ``tanh``, ``relu``...: BenchMARL's ``Mlp``
  with parameters shared by all UAVs) and its action distribution (``tanh_normal`` or
  ``normal``, with BenchMARL's ``scale_mapping``), and ``observation_normalization``:
  ``null``, or the frozen statistics the policy's observations were normalised with in
  training (``mean`` and ``var`` per entry, ``count``, ``clip``, ``epsilon``:
  :mod:`agents.training.torchrl_obs_norm`), applied to each observation first;
- ``benchmarl_policy.pt``: the MLP's ``state_dict()`` as a plain ``torch.nn.Sequential``
  of ``Linear`` and activation layers, read with ``torch.load(weights_only=True)`` (plain
  tensors only; anything else is refused).

The agent's action is BenchMARL's deterministic one (its evaluation's): the observation
normalised with the stored statistics, if any, then the MLP's output
split into ``loc`` and ``scale`` by ``NormalParamExtractor``, then the distribution's
``deterministic_sample`` (``tanh_normal``: TorchRL's ``TanhNormal`` on ``[-1, 1]``;
``normal``: ``loc``, clipped into the box). Tested equal to BenchMARL's own policy.

A corrupt or doctored file is a one-line ``ValueError`` naming it (a pickle in the
weights file an :class:`~agents.acting.policy_folder.UnsafePolicyError`).
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .base import PolicyAgent
from .policy_folder import read_format_json, read_weights, write_atomic

__all__ = ["ALGORITHMS", "FORMAT", "SPEC_FILE", "WEIGHTS_FILE", "BenchMARLAgent",
           "load_benchmarl_policy", "normalise", "policy_root", "write_benchmarl_policy"]

FORMAT = "uav-tw-benchmarl-policy/1"
"""The ``format`` entry of ``benchmarl_policy.json``."""
SPEC_FILE = "benchmarl_policy.json"
WEIGHTS_FILE = "benchmarl_policy.pt"
ALGORITHMS = ("mappo", "ippo", "masac")
_ACTIVATIONS = {"tanh": "Tanh", "relu": "ReLU", "elu": "ELU", "silu": "SiLU",
                "leakyrelu": "LeakyReLU"}
_DISTRIBUTIONS = ("tanh_normal", "normal")


def normalise(obs, mean, var, clip: float, epsilon: float):
    """``clip((obs - mean) / sqrt(var + epsilon), -clip, clip)`` (tensors or arrays): the
    observation normalisation of training (:mod:`agents.training.torchrl_obs_norm`)."""
    z = (obs - mean) / (var + epsilon) ** 0.5
    return z.clip(-clip, clip)


# --------------------------------------------------------------------------- writing


def write_benchmarl_policy(folder: Path, spec: dict[str, Any], weights: dict[str, Any]
                           ) -> None:
    """Write the two files of the module docstring into ``folder``.

    :param spec: ``algorithm``, ``preset``, ``observation_size``, ``action_size``,
        ``hidden``, ``activation``, ``distribution``, ``scale_mapping`` (checked as
        :func:`load_benchmarl_policy` checks them).
    :param weights: the ``state_dict()`` of the ``torch.nn.Sequential`` of the MLP.
    """
    import torch

    spec = {"format": FORMAT, **spec}
    _check_spec(spec, folder / SPEC_FILE)
    folder.mkdir(parents=True, exist_ok=True)
    tensors = {k: v.detach().cpu().clone() for k, v in weights.items()}

    def save_weights(tmp: Path) -> None:
        with tmp.open("wb") as f:
            torch.save(tensors, f)

    write_atomic(folder / WEIGHTS_FILE, save_weights)
    write_atomic(folder / SPEC_FILE,
                 lambda tmp: tmp.write_text(json.dumps(spec, indent=2) + "\n"))


# --------------------------------------------------------------------------- reading


def policy_root(path: str | Path) -> Path:
    """The folder holding the policy of ``path``: a training folder's ``policy/``, or
    ``path`` itself.

    :raises FileNotFoundError: neither holds ``benchmarl_policy.json``.
    """
    path = Path(path)
    for root in (path / "policy", path):
        if (root / SPEC_FILE).is_file():
            return root
    raise FileNotFoundError(f"{path}: no BenchMARL policy (expected DIR/policy/{SPEC_FILE}"
                            " from uav-tw train --engine benchmarl)")


def _check_spec(spec: Any, path: Path) -> dict[str, Any]:
    def positive_int(v) -> bool:
        return isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 65536

    if spec.get("algorithm") not in ALGORITHMS:
        raise ValueError(f"{path}: algorithm must be one of {ALGORITHMS}, got"
                         f" {spec.get('algorithm')!r}")
    if not isinstance(spec.get("preset"), str):
        raise ValueError(f"{path}: preset must be a preset name")
    for key in ("observation_size", "action_size"):
        if not positive_int(spec.get(key)):
            raise ValueError(f"{path}: {key} must be an integer >= 1, got {spec.get(key)!r}")
    if spec["action_size"] != 3:
        raise ValueError(f"{path}: action_size must be 3 (turn, climb, speed)")
    hidden = spec.get("hidden")
    if not isinstance(hidden, list) or not hidden or not all(positive_int(h) for h in hidden):
        raise ValueError(f"{path}: hidden must be layer sizes >= 1, got {hidden!r}")
    if spec.get("activation") not in _ACTIVATIONS:
        raise ValueError(f"{path}: activation must be one of {tuple(_ACTIVATIONS)}, got"
                         f" {spec.get('activation')!r}")
    if spec.get("distribution") not in _DISTRIBUTIONS:
        raise ValueError(f"{path}: distribution must be one of {_DISTRIBUTIONS}, got"
                         f" {spec.get('distribution')!r}")
    if not isinstance(spec.get("scale_mapping"), str):
        raise ValueError(f"{path}: scale_mapping must be a string")
    _check_normalization(spec.get("observation_normalization"), spec["observation_size"],
                         path)
    return spec


def _check_normalization(norm: Any, size: int, path: Path) -> None:
    """``None``, or the statistics of :meth:`ObservationMeanStd.state`: ``mean`` and
    ``var`` (``>= 0``) of ``size`` finite numbers, ``count > 0``, ``clip > 0`` and
    ``epsilon >= 0`` finite; else a ``ValueError`` naming the entry."""
    if norm is None:
        return
    if not isinstance(norm, dict) or set(norm) != {"count", "mean", "var", "clip", "epsilon"}:
        raise ValueError(f"{path}: observation_normalization must be null or hold count,"
                         " mean, var, clip and epsilon")

    def number(v) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)

    for key in ("mean", "var"):
        v = norm[key]
        if not (isinstance(v, list) and len(v) == size and all(number(x) for x in v)
                and (key == "mean" or min(v) >= 0)):
            raise ValueError(f"{path}: observation_normalization.{key} must be {size} finite"
                             f" numbers{' >= 0' if key == 'var' else ''}")
    for key, ok in (("count", lambda v: v > 0), ("clip", lambda v: v > 0),
                    ("epsilon", lambda v: v >= 0)):
        if not (number(norm[key]) and ok(norm[key])):
            raise ValueError(f"{path}: observation_normalization.{key} must be a finite"
                             f" number {'>= 0' if key == 'epsilon' else '> 0'},"
                             f" got {norm[key]!r}")


def _network(spec: dict[str, Any]):
    """The ``torch.nn.Sequential`` of the spec: ``Linear`` layers, the activation between
    them, ``2 * action_size`` outputs (``loc`` and ``scale``)."""
    import torch

    act = getattr(torch.nn, _ACTIVATIONS[spec["activation"]])
    sizes = [spec["observation_size"], *spec["hidden"]]
    layers: list[Any] = []
    for a, b in itertools.pairwise(sizes):
        layers += [torch.nn.Linear(a, b), act()]
    layers.append(torch.nn.Linear(sizes[-1], 2 * spec["action_size"]))
    return torch.nn.Sequential(*layers)


def load_benchmarl_policy(path: str | Path):
    """``(spec, network)`` of a policy folder in this module's format: the checked
    ``benchmarl_policy.json`` and the ``torch.nn.Sequential`` it describes with the weights
    of ``benchmarl_policy.pt``. Nothing is unpickled.

    :raises FileNotFoundError: see :func:`policy_root`.
    :raises UnsafePolicyError: the weights file holds more than plain tensors.
    :raises ValueError: a corrupt or doctored file, naming it.
    """
    import torch

    root = policy_root(path)
    spec = _check_spec(read_format_json(root / SPEC_FILE, FORMAT), root / SPEC_FILE)
    wpath = root / WEIGHTS_FILE
    weights = read_weights(wpath)
    net = _network(spec)
    try:
        net.load_state_dict(weights, strict=True)
    except RuntimeError as exc:
        raise ValueError(f"{wpath}: does not fit the network of {SPEC_FILE}"
                         f" ({' '.join(str(exc).split())[:200]})") from None
    if not all(bool(torch.isfinite(p).all()) for p in net.parameters()):
        raise ValueError(f"{wpath}: the weights must be finite")
    net.eval()
    return spec, net


class BenchMARLAgent(PolicyAgent):
    """A policy trained with ``uav-tw train --engine benchmarl`` flying every live UAV;
    BenchMARL's deterministic actions (module docstring). Use :meth:`load`.

    :param spec: the checked policy spec.
    :param network: its ``torch.nn.Sequential``.
    """

    def __init__(self, spec: dict[str, Any], network) -> None:
        from tensordict.nn import NormalParamExtractor

        self.spec = spec
        self.network = network
        self.extractor = NormalParamExtractor(scale_mapping=spec["scale_mapping"])
        self.obs_size = int(spec["observation_size"])
        norm = spec.get("observation_normalization")
        self.norm = None if norm is None else (
            np.asarray(norm["mean"], dtype=np.float64), np.asarray(norm["var"], dtype=np.float64),
            float(norm["clip"]), float(norm["epsilon"]))

    @classmethod
    def load(cls, path: str | Path) -> BenchMARLAgent:
        """The policy of a training ``--out`` folder (its ``policy/``) or of a policy
        folder (:func:`load_benchmarl_policy`; nothing unpickled)."""
        return cls(*load_benchmarl_policy(path))

    def act_array(self, obs: np.ndarray) -> np.ndarray:
        """``(n, O)`` observations -> ``(n, 3)`` deterministic actions."""
        import torch

        self.check_size(obs.shape[-1])
        obs = np.asarray(obs, dtype=np.float32)
        if self.norm is not None:  # frozen: what the policy saw in training
            obs = normalise(obs.astype(np.float64), *self.norm).astype(np.float32)
        with torch.no_grad():
            loc, scale = self.extractor(self.network(torch.as_tensor(obs)))
            if self.spec["distribution"] == "tanh_normal":
                from torchrl.modules import TanhNormal

                one = torch.ones(loc.shape[-1])
                actions = TanhNormal(loc, scale, low=-one, high=one).deterministic_sample
            else:
                actions = loc
        return np.clip(actions.numpy(), -1.0, 1.0).astype(np.float32)
