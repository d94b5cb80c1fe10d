"""A trained SB3 PPO policy on disk: written in data formats, read without unpickling.

A policy folder (a ``uav-tw train --out`` folder, or its ``best/``) holds three files:

- ``model.zip``: SB3's own ``PPO.save`` archive. Its weights (``policy.pth``,
  ``policy.optimizer.pth``) are read with ``torch.load(weights_only=True)``. Its ``data``
  entry is JSON in which SB3 stores some objects cloudpickled (``:serialized:``: the
  policy and rollout-buffer classes, the spaces, the schedules, the last observations,
  the episode buffers). :func:`load_model` never unpickles them: it hands SB3 a
  replacement for every one through ``PPO.load(custom_objects=...)``, built from
  ``policy.json``, and refuses an archive holding any other pickled entry.
- ``policy.json``: the observation and action spaces (bounds, shape, dtype), the
  learning-rate (constant, or :class:`LinearSchedule`) and clip-range schedules, and the
  ``VecNormalize`` settings (``clip_obs``, ``clip_reward``, ``epsilon``, ``gamma``,
  ``norm_obs``, ``norm_reward``).
- ``vecnormalize.npz``: the ``VecNormalize`` running statistics (observation and return
  mean, variance and count), read with ``numpy.load(allow_pickle=False)``.

Every file is written under a temporary name and moved into place with ``os.replace``,
so a kill leaves either the old file or the new one; :func:`replace_folder` swaps a whole
folder the same way (``best/``).

Folders written before this format (``vecnormalize.pkl``, no ``policy.json``) can only
be read by unpickling, which runs whatever code the files hold: they are refused with
:class:`UnsafePolicyError` unless the caller passes ``trust_pickle=True``
(``uav-tw evaluate --trust-pickle``).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "FORMAT", "UnsafePolicyError", "check_policy_folder", "load_model", "load_policy",
    "pads_neighbour_slots",
    "read_format_json", "read_weights", "recover_folder", "replace_folder", "write_atomic",
    "write_policy_folder",
]

FORMAT = "uav-tw-sb3-policy/1"
"""The ``format`` entry of ``policy.json``."""

# model.zip's pickled entries, each replaced on loading (see _custom_objects)
_REPLACED = ("policy_class", "rollout_buffer_class", "observation_space", "action_space",
             "learning_rate", "lr_schedule", "clip_range", "clip_range_vf", "_last_obs",
             "_last_episode_starts", "_last_original_obs", "ep_info_buffer",
             "ep_success_buffer")
_STATS = ("obs_mean", "obs_var", "obs_count", "ret_mean", "ret_var", "ret_count")


@dataclass(frozen=True)
class LinearSchedule:
    """``lr(progress_remaining) = start * progress_remaining`` (a picklable callable)."""

    start: float

    def __call__(self, progress_remaining: float) -> float:
        return self.start * progress_remaining


class UnsafePolicyError(ValueError):
    """A policy folder that could only be read by unpickling (which runs code)."""


# --------------------------------------------------------------------------- writing


def write_atomic(path: Path, write) -> None:
    """Call ``write(tmp)`` on a temporary path next to ``path``, then move it into place
    (``os.replace``, atomic on one file system)."""
    tmp = path.with_name(path.name + ".tmp")
    write(tmp)
    os.replace(tmp, path)


def _box_json(space) -> dict[str, Any]:
    return {"low": space.low.tolist(), "high": space.high.tolist(),
            "shape": list(space.shape), "dtype": str(space.dtype)}


def write_policy_folder(folder: Path, model, vec_normalize, learning_rate: float,
                        lr_schedule: str, clip_range: float,
                        pads_neighbour_slots: bool = False) -> None:
    """Write ``model.zip``, ``policy.json`` and ``vecnormalize.npz`` into ``folder``.

    :param model: the SB3 ``PPO``.
    :param vec_normalize: its ``VecNormalize``.
    :param learning_rate: the step size at the start (``TrainConfig.learning_rate``).
    :param lr_schedule: ``"constant"`` or ``"linear"`` (``TrainConfig.lr_schedule``).
    :param clip_range: PPO's clipping (a constant).
    :param pads_neighbour_slots: the policy was trained on a mixture of tasks, its
        observations padded with unused nearest-neighbour slots
        (:mod:`agents.training.mixture`): written as ``policy.json``'s
        ``pads_neighbour_slots`` (only when true), so that its agent pads a smaller task's
        observations the same way.
    """
    folder.mkdir(parents=True, exist_ok=True)
    vn = vec_normalize
    meta = {
        "format": FORMAT,
        "observation_space": _box_json(model.observation_space),
        "action_space": _box_json(model.action_space),
        "learning_rate": float(learning_rate), "lr_schedule": lr_schedule,
        "clip_range": float(clip_range),
        "clip_obs": float(vn.clip_obs), "clip_reward": float(vn.clip_reward),
        "epsilon": float(vn.epsilon), "gamma": float(vn.gamma),
        "norm_obs": bool(vn.norm_obs), "norm_reward": bool(vn.norm_reward),
    }
    if pads_neighbour_slots:
        meta["pads_neighbour_slots"] = True
    stats = {"obs_mean": vn.obs_rms.mean, "obs_var": vn.obs_rms.var,
             "obs_count": np.float64(vn.obs_rms.count), "ret_mean": vn.ret_rms.mean,
             "ret_var": vn.ret_rms.var, "ret_count": np.float64(vn.ret_rms.count)}

    def save_npz(tmp: Path) -> None:
        with tmp.open("wb") as f:
            np.savez(f, **{k: np.asarray(v, dtype=np.float64) for k, v in stats.items()})

    write_atomic(folder / "vecnormalize.npz", save_npz)
    write_atomic(folder / "policy.json",
                 lambda tmp: tmp.write_text(json.dumps(meta, indent=2) + "\n"))

    def save_zip(tmp: Path) -> None:
        with tmp.open("wb") as f:
            model.save(f)

    write_atomic(folder / "model.zip", save_zip)


def replace_folder(staging: Path, target: Path) -> None:
    """Move the complete folder ``staging`` to ``target``, replacing it: ``target`` is
    first renamed ``<target>.old`` (removed at the end), so a kill leaves either folder
    whole (:func:`recover_folder` puts the old one back)."""
    old = target.with_name(target.name + ".old")
    if old.exists():
        shutil.rmtree(old)
    if target.exists():
        os.replace(target, old)
    os.replace(staging, target)
    shutil.rmtree(old, ignore_errors=True)


def recover_folder(target: Path) -> None:
    """Undo what a kill inside :func:`replace_folder` left: restore ``<target>.old`` when
    ``target`` is missing, and drop a half-written ``<target>.new``."""
    old = target.with_name(target.name + ".old")
    if old.exists() and not target.exists():
        os.replace(old, target)
    for stale in (old, target.with_name(target.name + ".new")):
        if stale.exists():
            shutil.rmtree(stale)


# --------------------------------------------------------------------------- reading


def check_policy_folder(folder: str | Path, trust_pickle: bool = False) -> str:
    """What ``folder`` holds: ``"safe"`` (this module's format) or ``"pickle"`` (the
    pickled format, allowed only with ``trust_pickle``).

    :raises FileNotFoundError: no ``model.zip``, or neither statistics file.
    :raises UnsafePolicyError: a pickled folder without ``trust_pickle``.
    """
    folder = Path(folder)
    if not (folder / "model.zip").is_file():
        raise FileNotFoundError(f"{folder / 'model.zip'} not found: not a trained PPO folder")
    if (folder / "policy.json").is_file() and (folder / "vecnormalize.npz").is_file():
        return "safe"
    if (folder / "vecnormalize.pkl").is_file():
        if trust_pickle:
            return "pickle"
        raise UnsafePolicyError(
            f"{folder} holds a policy in the pickled format (vecnormalize.pkl, no"
            " policy.json): loading it runs whatever code the files carry; refused. If you"
            " trust where it came from, pass --trust-pickle (uav-tw evaluate) or"
            " trust_pickle=True (PPOAgent.load)")
    raise FileNotFoundError(f"{folder / 'vecnormalize.npz'} not found: not a trained PPO"
                            " folder")


def _box(d: Any, name: str, path: Path):
    from gymnasium import spaces

    try:
        low = np.asarray(d["low"], dtype=np.float64)
        high = np.asarray(d["high"], dtype=np.float64)
        shape = tuple(int(n) for n in d["shape"])
        dtype = np.dtype(str(d["dtype"]))
        if low.shape != shape or high.shape != shape or dtype.kind != "f":
            raise ValueError("bounds, shape and dtype disagree")
        return spaces.Box(low.astype(dtype), high.astype(dtype), shape, dtype)
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: {name} is not a box space ({exc})") from None


def read_format_json(path: Path, fmt: str) -> dict[str, Any]:
    """The JSON object in ``path`` whose ``"format"`` is ``fmt`` (a policy folder's
    description file: ``policy.json`` here, ``rllib_policy.json`` for RLlib).

    :raises ValueError: the file is unreadable, not JSON, not an object or of another
        format, in one line naming it.
    """
    try:
        found = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not readable JSON ({str(exc).splitlines()[0]})") from None
    if not isinstance(found, dict) or found.get("format") != fmt:
        raise ValueError(f"{path}: format must be {fmt!r}")
    return found


def read_weights(path: Path) -> dict[str, Any]:
    """The ``{name: tensor}`` state dict in ``path`` (a policy folder's weights file),
    read with ``torch.load(weights_only=True)``: plain tensors only.

    :raises UnsafePolicyError: the file holds anything torch's safe loader refuses.
    :raises ValueError: an unreadable file, or not a dict of named tensors, naming it.
    """
    import pickle

    import torch

    try:
        weights = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        raise UnsafePolicyError(f"{path}: not plain tensors (torch.load weights_only refused"
                                f" it: {str(exc).splitlines()[0]})") from None
    except (OSError, RuntimeError, EOFError, ValueError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{path}: not readable weights ({str(exc).splitlines()[0]})"
                         ) from None
    if not isinstance(weights, dict) or not all(
            isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in weights.items()):
        raise ValueError(f"{path}: expected a dict of named tensors")
    return weights


def _read_meta(folder: Path) -> dict[str, Any]:
    path = folder / "policy.json"
    meta = read_format_json(path, FORMAT)
    for key in ("learning_rate", "clip_range", "clip_obs", "clip_reward", "epsilon", "gamma"):
        v = meta.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (
                v < 0):
            raise ValueError(f"{path}: {key} must be a finite number >= 0, got {v!r}")
    if meta.get("norm_obs") is not True:  # the trainer always normalises observations
        raise ValueError(f"{path}: norm_obs must be true")
    if meta.get("lr_schedule") not in ("constant", "linear"):
        raise ValueError(f"{path}: lr_schedule must be constant or linear")
    return meta


def _custom_objects(meta: dict[str, Any], path: Path) -> dict[str, Any]:
    """A replacement for every pickled entry of model.zip we write."""
    from stable_baselines3.common.buffers import RolloutBuffer
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.utils import FloatSchedule

    lr = (LinearSchedule(meta["learning_rate"]) if meta["lr_schedule"] == "linear"
          else meta["learning_rate"])
    return {
        "policy_class": ActorCriticPolicy, "rollout_buffer_class": RolloutBuffer,
        "observation_space": _box(meta.get("observation_space"), "observation_space", path),
        "action_space": _box(meta.get("action_space"), "action_space", path),
        "learning_rate": lr, "lr_schedule": FloatSchedule(lr),
        "clip_range": meta["clip_range"], "clip_range_vf": None,
        "_last_obs": None, "_last_episode_starts": None, "_last_original_obs": None,
        "ep_info_buffer": None, "ep_success_buffer": None,
    }


def load_model(folder: str | Path):
    """SB3's ``PPO`` from ``folder/model.zip`` without unpickling anything (see the module
    docstring).

    :raises UnsafePolicyError: an archive with a pickled entry we do not replace, or
        weights that ``torch.load(weights_only=True)`` refuses.
    :raises ValueError: an unreadable archive or ``policy.json``.
    """
    import pickle

    from stable_baselines3 import PPO

    folder = Path(folder)
    path = folder / "model.zip"
    meta = _read_meta(folder)
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data").decode())
    except (OSError, KeyError, ValueError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{path}: not a readable SB3 archive ({exc})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: its data entry is not a JSON object")
    pickled = sorted(k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v)
    unknown = [k for k in pickled if k not in _REPLACED]
    if unknown:
        raise UnsafePolicyError(
            f"{path}: pickled entries {unknown} that this package did not write; loading"
            " them would run their code; refused")
    try:
        model = PPO.load(path, device="cpu", custom_objects=_custom_objects(meta, path))
    except pickle.UnpicklingError as exc:
        raise UnsafePolicyError(f"{path}: its weights are not plain tensors (torch.load"
                                f" weights_only refused them: {str(exc).splitlines()[0]})"
                                ) from None
    except (RuntimeError, KeyError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise ValueError(f"{path}: cannot be loaded ({str(exc).splitlines()[0]})") from None
    return model


def load_statistics(folder: str | Path, observation_size: int) -> dict[str, np.ndarray]:
    """``folder/vecnormalize.npz`` (``allow_pickle=False``), checked against the
    observation size.

    :raises ValueError: a missing entry, an object array or a shape that does not fit.
    """
    path = Path(folder) / "vecnormalize.npz"
    try:
        with np.load(path, allow_pickle=False) as f:
            stats = {k: np.array(f[k], dtype=np.float64) for k in _STATS}
    except (OSError, KeyError, ValueError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{path}: not readable statistics ({exc})") from None
    for k in ("obs_mean", "obs_var"):
        if stats[k].shape != (observation_size,):
            raise ValueError(f"{path}: {k} has shape {stats[k].shape}, the model observes"
                             f" {observation_size} entries")
    if not (np.isfinite(stats["obs_mean"]).all() and (stats["obs_var"] >= 0).all()):
        raise ValueError(f"{path}: obs_mean must be finite and obs_var >= 0")
    return stats


def pads_neighbour_slots(folder: str | Path) -> bool:
    """Whether the policy in ``folder`` was trained on padded observations (a mixture of
    tasks: ``policy.json``'s ``pads_neighbour_slots``; a pickled folder never was).

    :raises ValueError: an entry that is not true or false.
    """
    path = Path(folder) / "policy.json"
    if not path.is_file():
        return False
    value = read_format_json(path, FORMAT).get("pads_neighbour_slots", False)
    if not isinstance(value, bool):
        raise ValueError(f"{path}: pads_neighbour_slots must be true or false, got {value!r}")
    return value


def load_policy(folder: str | Path, trust_pickle: bool = False):
    """``(model, obs_rms, clip_obs, epsilon)`` of a policy folder: what
    :class:`agents.acting.ppo_agent.PPOAgent` flies. The safe format is read without unpickling; the
    pickled one only with ``trust_pickle``.

    :raises FileNotFoundError, UnsafePolicyError: see :func:`check_policy_folder`.
    """
    folder = Path(folder)
    if check_policy_folder(folder, trust_pickle) == "pickle":
        import pickle

        from stable_baselines3 import PPO

        model = PPO.load(folder / "model.zip", device="cpu")
        with (folder / "vecnormalize.pkl").open("rb") as f:
            vn = pickle.load(f)
        return model, vn.obs_rms, vn.clip_obs, vn.epsilon
    from stable_baselines3.common.running_mean_std import RunningMeanStd

    meta = _read_meta(folder)
    model = load_model(folder)
    size = int(model.observation_space.shape[0])
    stats = load_statistics(folder, size)
    rms = RunningMeanStd(shape=(size,))
    rms.mean, rms.var, rms.count = stats["obs_mean"], stats["obs_var"], float(
        stats["obs_count"])
    return model, rms, meta["clip_obs"], meta["epsilon"]
