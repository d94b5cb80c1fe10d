"""Checkpoints of the SB3 PPO trainer: the whole training state at a rollout boundary,
one file each, written atomically and read without unpickling.

:func:`capture` takes the state after a PPO update and before the next rollout (the
trainer's callback calls it from ``_on_rollout_start``, and once more when ``learn``
ends), so no collected step is left untrained: a run resumed from it takes the same
rollouts, the same updates and, on the same machine and thread count, the same weights
bit for bit as one that was never stopped. A checkpoint holds:

- the algorithm: ``num_timesteps``, ``_n_updates``, ``_episode_num``, the policy's and
  Adam's state dicts, the last (normalised and raw) observations and episode starts,
  and the episode-info buffer (JSON);
- ``VecNormalize``: the running statistics, the discounted returns and the last raw
  observations and rewards;
- the env: :meth:`agents.training.sb3_vec_env.UAVVecEnv.get_state`;
- the random generators SB3 draws from: torch's CPU generator (actions), numpy's global
  one (minibatch shuffling) and Python's;
- ``trainer``: the trainer's own bookkeeping (JSON), e.g. when it last evaluated and the
  best held-out score so far.

The file, ``checkpoints/step_<num_timesteps>.pt``, is ``torch.save`` of tensors,
numbers and strings only (numpy arrays go in as tensors), so ``torch.load(...,
weights_only=True)`` reads it without unpickling objects. It is written to a temporary
name and moved into place with ``os.replace``; the newest :data:`KEEP` are kept.
:func:`load_latest` reads the newest and falls back to the one before when it is
unreadable (e.g. truncated), saying so.
"""

from __future__ import annotations

import json
import random
import re
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..acting.policy_folder import write_atomic

__all__ = ["KEEP", "capture", "checkpoint_files", "legacy_checkpoints", "load_latest",
           "restore", "write_checkpoint"]

FORMAT = "uav-tw-sb3-checkpoint/1"
KEEP = 2
"""Checkpoints kept: the newest and, as a fallback, the one before."""

_NAME = re.compile(r"step_(\d+)\.pt")
_ENTRIES = {"num_timesteps", "n_updates", "episode_num", "policy", "optimizer", "rollout",
            "ep_info_buffer", "vecnormalize", "env", "rng", "trainer"}


def _tensors(arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    import torch

    return {k: torch.from_numpy(np.array(v, order="C")) for k, v in arrays.items()}


def _arrays(tensors: dict[str, Any]) -> dict[str, np.ndarray]:
    return {k: v.numpy().copy() for k, v in tensors.items()}


def capture(model, vec_normalize, env, trainer: dict[str, Any]) -> dict[str, Any]:
    """The training state now (see the module docstring), ready for
    :func:`write_checkpoint`.

    :param model: the SB3 ``PPO``; ``vec_normalize`` its ``VecNormalize``; ``env`` the
        :class:`~agents.training.sb3_vec_env.UAVVecEnv` inside it.
    :param trainer: JSON-serialisable bookkeeping of the trainer.
    """
    import torch

    vn = vec_normalize
    env_state = env.get_state()
    np_state = np.random.get_state()  # noqa: NPY002 - SB3 shuffles with the global one
    return {
        "format": FORMAT,
        "num_timesteps": int(model.num_timesteps),
        "n_updates": int(model._n_updates),
        "episode_num": int(model._episode_num),
        "policy": model.policy.state_dict(),
        "optimizer": model.policy.optimizer.state_dict(),
        "rollout": _tensors({
            "last_obs": model._last_obs, "last_episode_starts": model._last_episode_starts,
            "last_original_obs": model._last_original_obs,
        }),
        "ep_info_buffer": json.dumps(list(model.ep_info_buffer or [])),
        "vecnormalize": _tensors({
            "obs_mean": vn.obs_rms.mean, "obs_var": vn.obs_rms.var,
            "obs_count": np.float64(vn.obs_rms.count), "ret_mean": vn.ret_rms.mean,
            "ret_var": vn.ret_rms.var, "ret_count": np.float64(vn.ret_rms.count),
            "returns": vn.returns, "old_obs": vn.old_obs, "old_reward": vn.old_reward,
        }),
        "env": {"arrays": _tensors(env_state["arrays"]), "rng": json.dumps(env_state["rng"]),
                "any_waiver": env_state["any_waiver"]},
        "rng": {"torch": torch.get_rng_state(),
                "numpy": json.dumps([np_state[0], np_state[1].tolist(), *np_state[2:]]),
                "python": json.dumps(random.getstate())},
        "trainer": json.dumps(trainer),
    }


def restore(state: dict[str, Any], model, vec_normalize, env) -> dict[str, Any]:
    """Put a :func:`capture` state back into a freshly built ``model``, its
    ``vec_normalize`` and ``env`` (the same settings); returns the trainer's
    bookkeeping."""
    import torch

    model.policy.load_state_dict(state["policy"])
    model.policy.optimizer.load_state_dict(state["optimizer"])
    model.num_timesteps = state["num_timesteps"]
    model._n_updates = state["n_updates"]
    model._episode_num = state["episode_num"]
    rollout = _arrays(state["rollout"])
    model._last_obs = rollout["last_obs"]
    model._last_episode_starts = rollout["last_episode_starts"]
    model._last_original_obs = rollout["last_original_obs"]
    model.ep_info_buffer = deque(json.loads(state["ep_info_buffer"]),
                                 maxlen=model._stats_window_size)
    model.ep_success_buffer = deque(maxlen=model._stats_window_size)
    vn, s = vec_normalize, _arrays(state["vecnormalize"])
    vn.obs_rms.mean, vn.obs_rms.var, vn.obs_rms.count = (s["obs_mean"], s["obs_var"],
                                                         float(s["obs_count"]))
    vn.ret_rms.mean, vn.ret_rms.var, vn.ret_rms.count = (s["ret_mean"], s["ret_var"],
                                                         float(s["ret_count"]))
    vn.returns, vn.old_obs, vn.old_reward = s["returns"], s["old_obs"], s["old_reward"]
    env.set_state({"arrays": _arrays(state["env"]["arrays"]),
                   "rng": json.loads(state["env"]["rng"]),
                   "any_waiver": state["env"]["any_waiver"]})
    torch.set_rng_state(state["rng"]["torch"])
    name, keys, *rest = json.loads(state["rng"]["numpy"])
    np.random.set_state((name, np.array(keys, dtype=np.uint32), *rest))  # noqa: NPY002
    version, internal, gauss = json.loads(state["rng"]["python"])
    random.setstate((version, tuple(internal), gauss))
    return json.loads(state["trainer"])


def checkpoint_files(folder: Path) -> list[tuple[int, Path]]:
    """``(steps, path)`` of every checkpoint in ``folder``, oldest first."""
    found = []
    for p in folder.glob("step_*.pt"):
        m = _NAME.fullmatch(p.name)
        if m:
            found.append((int(m.group(1)), p))
    return sorted(found)


def legacy_checkpoints(folder: Path) -> list[Path]:
    """Checkpoints of the earlier pickled format (``ppo_<steps>_steps.zip``)."""
    return sorted(folder.glob("ppo_*_steps.zip"))


def write_checkpoint(folder: Path, state: dict[str, Any]) -> Path:
    """Write ``state`` to ``folder/step_<steps>.pt`` atomically; keep the newest
    :data:`KEEP`; returns the path."""
    import torch

    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"step_{state['num_timesteps']}.pt"
    write_atomic(path, lambda tmp: torch.save(state, tmp))
    for _, old in checkpoint_files(folder)[:-KEEP]:
        old.unlink(missing_ok=True)
    for stale in folder.glob("step_*.pt.tmp"):  # left by a kill inside an earlier save
        stale.unlink(missing_ok=True)
    return path


def load_latest(folder: Path, say: Callable[[str], None] = print
                ) -> tuple[Path, dict[str, Any]] | None:
    """The newest readable checkpoint in ``folder`` and its state, or ``None`` when there
    is none; an unreadable one (``say`` is told which and why) gives way to the one
    before.

    :raises ValueError: checkpoints exist but none is readable.
    """
    import torch

    files = checkpoint_files(folder)
    errors = []
    for _, path in reversed(files):
        try:
            state = torch.load(path, map_location="cpu", weights_only=True)
            if not isinstance(state, dict) or state.get("format") != FORMAT:
                raise ValueError(f"format is not {FORMAT!r}")
            missing = sorted(_ENTRIES - set(state))
            if missing:
                raise ValueError(f"entries {missing} missing")
        except Exception as exc:  # any unreadable file falls back to the one before
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            errors.append(f"{path.name}: {reason}")
            say(f"checkpoint {path} is unreadable ({reason}); falling back to the one before")
            continue
        return path, state
    if files:
        raise ValueError(f"no readable checkpoint in {folder}: {'; '.join(errors)}")
    return None
