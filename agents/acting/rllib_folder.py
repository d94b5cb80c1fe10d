"""An RLlib-trained policy on disk in data formats, read without unpickling.

RLlib writes every part of an algorithm checkpoint with ``pickle`` (``state.pkl`` and
``class_and_ctor_args.pkl`` of every component, the module's weights included), and
loading one (``RLModule.from_checkpoint``, ``pickle.load``) runs whatever code the files
carry. So ``uav-tw train --engine rllib`` also writes, next to every checkpoint it saves
(``DIR/checkpoint/`` and ``DIR/checkpoints/steps_N/``), the policy the agent flies in
three data files, and :func:`load_rllib_policy` reads only those:

- ``rllib_policy.json``: ``format`` (:data:`FORMAT`), the module class (RLlib's
  ``DefaultPPOTorchRLModule``, the only one accepted), the observation and action spaces
  (bounds, shape, dtype) and the model config (``fcnet_hiddens``, ``fcnet_activation``,
  ``vf_share_layers`` and ``free_log_std``; a file without ``free_log_std``, written
  before that setting, means false);
- ``rllib_policy.pt``: the module's ``state_dict()``, read with
  ``torch.load(weights_only=True)`` (plain tensors only; anything else is refused);
- ``rllib_obs_filter.npz``: the observation filter's running statistics (RLlib's
  ``RunningStat``: ``num_pushes``, ``mean_array``, ``sum_sq_diff_array``) and its settings
  (``clip``, ``demean``, ``destd``), read with ``numpy.load(allow_pickle=False)``; absent
  for a policy trained without a filter.

Each file is written under a temporary name and moved into place.

A checkpoint written before this format (no ``rllib_policy.json``) can only be read by
unpickling: it is refused with :class:`~agents.acting.policy_folder.UnsafePolicyError`
unless the caller passes ``trust_pickle=True`` (``uav-tw evaluate --trust-pickle``). A
corrupt or doctored file is a one-line ``ValueError`` naming the file.
"""

from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from .policy_folder import (
    UnsafePolicyError,
    _box,
    _box_json,
    read_format_json,
    read_weights,
    write_atomic,
)

__all__ = [
    "FILTER_FILE",
    "FORMAT",
    "SPEC_FILE",
    "WEIGHTS_FILE",
    "check_rllib_folder",
    "checkpoint_root",
    "load_rllib_policy",
    "write_rllib_policy",
]

FORMAT = "uav-tw-rllib-policy/1"
"""The ``format`` entry of ``rllib_policy.json``."""
SPEC_FILE = "rllib_policy.json"
WEIGHTS_FILE = "rllib_policy.pt"
FILTER_FILE = "rllib_obs_filter.npz"
MODULE_CLASS = "DefaultPPOTorchRLModule"
_ACTIVATIONS = ("tanh", "relu", "linear", "swish", "silu", "elu")
_FILTER_ARRAYS = ("num_pushes", "mean_array", "sum_sq_diff_array", "clip", "demean", "destd")


# --------------------------------------------------------------------------- writing


def write_rllib_policy(folder: Path, module, model_config: dict[str, Any],
                       running_stats=None, clip: float = 10.0, demean: bool = True,
                       destd: bool = True) -> None:
    """Write the three files of the module docstring into ``folder``.

    :param module: the trained ``DefaultPPOTorchRLModule`` (an env runner's copy, with the
        learner's weights).
    :param model_config: its ``fcnet_hiddens``, ``fcnet_activation``,
        ``vf_share_layers`` and ``free_log_std`` (absent: false).
    :param running_stats: the observation filter's RLlib ``RunningStat`` (``None``: no
        filter; a stale ``rllib_obs_filter.npz`` is then removed).
    :param clip, demean, destd: the filter's settings.
    """
    import torch

    folder.mkdir(parents=True, exist_ok=True)
    spec = {
        "format": FORMAT, "module_class": MODULE_CLASS,
        "observation_space": _box_json(module.observation_space),
        "action_space": _box_json(module.action_space),
        "inference_only": bool(getattr(module, "inference_only", False)),
        "model_config": {"fcnet_hiddens": [int(h) for h in model_config["fcnet_hiddens"]],
                         "fcnet_activation": str(model_config["fcnet_activation"]),
                         "vf_share_layers": bool(model_config["vf_share_layers"]),
                         "free_log_std": bool(model_config.get("free_log_std", False))},
    }
    weights = {k: v.detach().cpu().clone() for k, v in module.state_dict().items()}

    def save_weights(tmp: Path) -> None:
        with tmp.open("wb") as f:
            torch.save(weights, f)

    write_atomic(folder / WEIGHTS_FILE, save_weights)
    if running_stats is None:
        (folder / FILTER_FILE).unlink(missing_ok=True)
    else:
        arrays = {"num_pushes": np.int64(running_stats.num_pushes),
                  "mean_array": np.asarray(running_stats.mean_array, dtype=np.float64),
                  "sum_sq_diff_array": np.asarray(running_stats.sum_sq_diff_array,
                                                  dtype=np.float64),
                  "clip": np.float64(clip), "demean": np.bool_(demean),
                  "destd": np.bool_(destd)}

        def save_npz(tmp: Path) -> None:
            with tmp.open("wb") as f:
                np.savez(f, **arrays)

        write_atomic(folder / FILTER_FILE, save_npz)
    write_atomic(folder / SPEC_FILE,
                 lambda tmp: tmp.write_text(json.dumps(spec, indent=2) + "\n"))


# --------------------------------------------------------------------------- reading


def checkpoint_root(path: str | Path) -> Path | None:
    """The folder holding the policy of ``path``: a training folder's ``checkpoint/``, or
    ``path`` itself; one with ``rllib_policy.json`` or an RLlib algorithm checkpoint
    (``rllib_checkpoint.json``). ``None`` when neither holds one."""
    path = Path(path)
    for root in (path / "checkpoint", path):
        if (root / SPEC_FILE).is_file() or (root / "rllib_checkpoint.json").is_file():
            return root
    return None


def check_rllib_folder(path: str | Path, trust_pickle: bool = False) -> tuple[str, Path]:
    """``(kind, root)``: ``"safe"`` (this module's files in ``root``) or ``"pickle"`` (an
    RLlib checkpoint of the older format, allowed only with ``trust_pickle``).

    :raises FileNotFoundError: ``path`` holds no RLlib policy.
    :raises UnsafePolicyError: an older checkpoint without ``trust_pickle``.
    """
    root = checkpoint_root(path)
    if root is None:
        raise FileNotFoundError(
            f"{path}: no RLlib checkpoint (expected DIR/checkpoint/{SPEC_FILE} from uav-tw"
            " train --engine rllib)")
    if (root / SPEC_FILE).is_file():
        return "safe", root
    if trust_pickle:
        return "pickle", root
    raise UnsafePolicyError(
        f"{root} holds an RLlib checkpoint in the pickled format (no {SPEC_FILE}): loading"
        " it runs whatever code its files carry; refused. If you trust where it came from,"
        " pass --trust-pickle (uav-tw evaluate) or trust_pickle=True (RLlibAgent.load)")


def _read_spec(root: Path) -> dict[str, Any]:
    path = root / SPEC_FILE
    spec = read_format_json(path, FORMAT)
    if spec.get("module_class") != MODULE_CLASS:
        raise ValueError(f"{path}: module_class must be {MODULE_CLASS!r}, got"
                         f" {spec.get('module_class')!r}")
    mc = spec.get("model_config")
    required = {"fcnet_hiddens", "fcnet_activation", "vf_share_layers"}
    if not isinstance(mc, dict) or not required <= set(mc) <= required | {"free_log_std"}:
        raise ValueError(f"{path}: model_config must hold fcnet_hiddens, fcnet_activation"
                         " and vf_share_layers, and may hold free_log_std")
    hiddens = mc["fcnet_hiddens"]
    if not isinstance(hiddens, list) or not hiddens or any(
            isinstance(h, bool) or not isinstance(h, int) or not 1 <= h <= 65536
            for h in hiddens):
        raise ValueError(f"{path}: fcnet_hiddens must be layer sizes >= 1, got {hiddens!r}")
    if mc["fcnet_activation"] not in _ACTIVATIONS:
        raise ValueError(f"{path}: fcnet_activation must be one of {_ACTIVATIONS}, got"
                         f" {mc['fcnet_activation']!r}")
    mc.setdefault("free_log_std", False)
    for name in ("vf_share_layers", "free_log_std"):
        if not isinstance(mc[name], bool):
            raise ValueError(f"{path}: {name} must be true or false")
    if not isinstance(spec.get("inference_only"), bool):
        raise ValueError(f"{path}: inference_only must be true or false")
    spec["observation_space"] = _box(spec.get("observation_space"), "observation_space", path)
    spec["action_space"] = _box(spec.get("action_space"), "action_space", path)
    if len(spec["observation_space"].shape) != 1 or spec["action_space"].shape != (3,):
        raise ValueError(f"{path}: expected a flat observation box and a 3-vector action box")
    return spec


def _read_weights(root: Path) -> dict[str, Any]:
    return read_weights(root / WEIGHTS_FILE)


def _read_filter(root: Path, size: int):
    """The frozen running filter of ``rllib_obs_filter.npz`` (``None`` when absent)."""
    from ray.rllib.utils.filter import MeanStdFilter, RunningStat

    path = root / FILTER_FILE
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as f:
            a = {k: np.array(f[k]) for k in _FILTER_ARRAYS}
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{path}: not readable statistics ({str(exc).splitlines()[0]})"
                         ) from None
    n, clip = int(a["num_pushes"]), float(a["clip"])
    for k in ("mean_array", "sum_sq_diff_array"):
        if a[k].shape != (size,) or a[k].dtype.kind != "f" or not np.isfinite(a[k]).all():
            raise ValueError(f"{path}: {k} must be {size} finite numbers, got"
                             f" {a[k].dtype}{list(a[k].shape)}")
    if n < 0 or (a["sum_sq_diff_array"] < 0).any() or not (math.isfinite(clip) and clip > 0):
        raise ValueError(f"{path}: num_pushes and sum_sq_diff_array must be >= 0 and clip a"
                         " finite number > 0")
    running = MeanStdFilter((size,), demean=bool(a["demean"]), destd=bool(a["destd"]),
                            clip=clip)
    stats = RunningStat((size,))
    stats.num_pushes = n
    stats.mean_array = a["mean_array"].astype(np.float64)
    stats.sum_sq_diff_array = a["sum_sq_diff_array"].astype(np.float64)
    running.running_stats = stats
    return running


def load_rllib_policy(path: str | Path):
    """``(module, obs_filter)`` of a policy folder in this module's format: the module
    rebuilt from ``rllib_policy.json`` with the weights of ``rllib_policy.pt``, and the
    frozen observation filter (RLlib's ``MeanStdFilter``, to be called with
    ``update=False``; ``None`` without one). Nothing is unpickled.

    :raises FileNotFoundError, UnsafePolicyError: see :func:`check_rllib_folder` (an older
        pickled checkpoint is refused here whatever the caller trusts: reading one is
        :meth:`agents.training.rllib_ppo.RLlibAgent.load`'s, with ``trust_pickle``).
    :raises ValueError: a corrupt or doctored file, naming it.
    """
    _, root = check_rllib_folder(path)
    from ray.rllib.algorithms.ppo.ppo_catalog import PPOCatalog
    from ray.rllib.algorithms.ppo.torch.default_ppo_torch_rl_module import (
        DefaultPPOTorchRLModule,
    )
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    spec = _read_spec(root)
    weights = _read_weights(root)
    module = RLModuleSpec(module_class=DefaultPPOTorchRLModule, catalog_class=PPOCatalog,
                          observation_space=spec["observation_space"],
                          action_space=spec["action_space"],
                          model_config=spec["model_config"],
                          inference_only=spec["inference_only"]).build()
    try:
        module.load_state_dict(weights, strict=True)
    except RuntimeError as exc:
        raise ValueError(f"{root / WEIGHTS_FILE}: does not fit the module of {SPEC_FILE}"
                         f" ({' '.join(str(exc).split())[:200]})") from None
    module.eval()
    size = int(spec["observation_space"].shape[0])
    return module, _read_filter(root, size)
