"""What the two PPO trainers' configs share (:class:`agents.training.ppo.TrainConfig` for SB3,
:class:`agents.training.rllib_ppo.RLlibTrainConfig` for RLlib): the common fields and their
defaults, their validation and the JSON form stored in ``config.json``."""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any, ClassVar

__all__ = ["PPOSettings"]

_JSON_NAMES = {int: "integer", float: "number", str: "string", bool: "true or false",
               tuple: "list of integers"}


@dataclass(frozen=True)
class PPOSettings:
    """Base of the frozen dataclasses of PPO settings: the fields both engines have, with
    a default each that a subclass may override where its engine learns best with
    another (the SB3 trainer's ``total_steps``, ``n_epochs`` and ``learning_rate``); each
    subclass documents them in its own words and adds its own fields. Subclasses call
    :meth:`_validate` from ``__post_init__``.

    ``resume_may_change`` names the fields a ``--resume`` may give other values than the
    stored run (they do not change the learning problem); every other field must match.
    """

    resume_may_change: ClassVar[tuple[str, ...]] = ("total_steps",)
    #: fields added after runs of this config were first written, each with the value
    #: such a run was trained with: :meth:`from_json` fills them into a stored config
    #: that lacks them, so ``--resume`` continues an older run (a field whose old value
    #: differs from today's default must then be given as a flag, which the refusal
    #: names)
    added_fields: ClassVar[Mapping[str, Any]] = MappingProxyType({})
    #: whether ``preset`` may name a mixture of tasks (:mod:`agents.training.mixture`)
    trains_mixtures: ClassVar[bool] = False

    preset: str = "paper"
    total_steps: int = 5_000_000
    batch_size: int = 2048
    n_epochs: int = 5
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    net_arch: tuple[int, ...] = (128, 128)
    seed: int = 0
    checkpoint_every: int = 200_000
    torch_threads: int = 1

    def _validate(self, at_least_one: tuple[str, ...], non_negative: tuple[str, ...]) -> None:
        """Raise ``ValueError`` naming the first bad field: the preset, integer fields
        that are not integers, ``at_least_one`` fields below 1, ``non_negative`` fields
        below 0, and the PPO hyperparameters' ranges."""
        from uav_timewindow_env.scenario import PRESETS

        if self.trains_mixtures:
            from .mixture import check_training_task

            check_training_task(self.preset)
        elif self.preset not in PRESETS:
            raise ValueError(f"preset must be one of {PRESETS}, got {self.preset!r}"
                             + (" (a mixture of tasks trains with --engine sb3)"
                                if "," in str(self.preset) or self.preset == "mixture" else ""))
        for f in fields(self):  # the int fields (annotations are strings here)
            v = getattr(self, f.name)
            if f.type == "int" and (isinstance(v, bool) or not isinstance(v, int)):
                raise ValueError(f"{f.name} must be an integer, got {v!r}")
        for name in at_least_one:
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)!r}")
        for name in non_negative:
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if not self.seed < 2**32:  # numpy's global seeding, which SB3 calls, takes 32 bits
            raise ValueError(f"seed must be < 2**32, got {self.seed!r}")
        for name in ("learning_rate", "clip_range"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("gamma", "gae_lambda"):
            if not 0 < getattr(self, name) <= 1:
                raise ValueError(f"{name} must be in (0, 1], got {getattr(self, name)!r}")
        if not self.ent_coef >= 0:
            raise ValueError(f"ent_coef must be >= 0, got {self.ent_coef!r}")
        if not self.net_arch or any(int(h) < 1 for h in self.net_arch):
            raise ValueError(f"net_arch must be positive layer sizes, got {self.net_arch!r}")

    def _check_number(self, name: str, ok, want: str) -> None:
        """Raise ``ValueError("<name> must be <want>, got <value>")`` unless the field
        ``name`` is an int or float (not a bool) for which ``ok(value)`` holds."""
        v = getattr(self, name)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not ok(v):
            raise ValueError(f"{name} must be {want}, got {v!r}")

    def _check_log_std_init(self) -> None:
        """Raise ``ValueError`` unless the field ``log_std_init`` (of the configs that have
        one: SB3's and RLlib's) is a number in [-20, 2]."""
        self._check_number("log_std_init", lambda s: -20 <= s <= 2, "a number in [-20, 2]")

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["net_arch"] = list(self.net_arch)
        return d

    @classmethod
    def from_json(cls, d: Any):
        """The config stored by :meth:`to_json` (an ``"engine"`` key is ignored).

        :raises ValueError: ``d`` is not a JSON object holding exactly this class's fields
            (an unknown one comes from another version, a missing one, not in
            :attr:`added_fields`, from an older one), each of its field's JSON type; or a
            value out of range (named).
        """
        if not isinstance(d, dict):
            raise ValueError(f"expected a JSON object of settings, got {type(d).__name__}")
        d = {k: v for k, v in d.items() if k != "engine"}
        d = {**cls.added_fields, **d}
        types = {f.name: type(f.default) for f in fields(cls)}
        unknown, missing = sorted(set(d) - set(types)), sorted(set(types) - set(d))
        parts = [f"unknown field(s) {unknown}"] if unknown else []
        parts += [f"no field(s) {missing}"] if missing else []
        if parts:
            raise ValueError(f"it holds {'; '.join(parts)} (a run of another version?)")
        for name, kind in types.items():
            value = d[name]
            if kind is tuple:  # net_arch: a JSON list of integers
                ok = isinstance(value, list) and all(
                    isinstance(h, int) and not isinstance(h, bool) for h in value)
            elif kind is float:
                ok = isinstance(value, (int, float)) and not isinstance(value, bool)
            else:
                ok = isinstance(value, kind) and (kind is bool or not isinstance(value, bool))
            if not ok:
                raise ValueError(f"{name} must be a JSON {_JSON_NAMES[kind]}, got {value!r}")
        return cls(**{**d, "net_arch": tuple(d["net_arch"])})

    def check_run_folder(self, out: Path, resume: bool, engine: str, final: str) -> None:
        """Check that ``out`` can take this run: a new run needs a folder with no
        ``config.json`` and no final ``final`` output; ``resume`` needs the
        ``config.json`` of a run of the same ``engine`` whose config equals this one but
        for the fields in ``resume_may_change`` (``total_steps`` may grow, to train
        longer).

        :raises FileExistsError: a new run into a folder that holds one.
        :raises FileNotFoundError: ``resume`` with no ``config.json``.
        :raises ValueError: ``resume`` with another engine or another config, or a
            ``config.json`` that is not a config of this version (:meth:`from_json`).
        """
        cfg_path = out / "config.json"
        if not resume:
            if cfg_path.exists() or (out / final).exists():
                raise FileExistsError(
                    f"{out} already holds a training run; use --resume or another --out"
                )
            return
        if not cfg_path.is_file():
            raise FileNotFoundError(f"--resume {out}: no config.json there (nothing to resume)")

        def unreadable(exc: Exception) -> ValueError:
            return ValueError(f"--resume {out}: {cfg_path} is not a training config this"
                              f" version resumes: {exc}; train into another --out")

        try:
            stored_json = json.loads(cfg_path.read_text())
        except ValueError as exc:  # not JSON, or not UTF-8
            raise unreadable(exc) from None
        if isinstance(stored_json, dict) and stored_json.get("engine", "sb3") != engine:
            raise ValueError(f"--resume {out}: that run was not trained with --engine {engine}")
        try:
            stored = type(self).from_json(stored_json)
        except ValueError as exc:
            raise unreadable(exc) from None
        if replace(stored, **{k: getattr(self, k) for k in self.resume_may_change}) != self:
            given = self.to_json()
            diff = {k: (v, given[k]) for k, v in stored.to_json().items()
                    if given[k] != v and k not in self.resume_may_change}
            raise ValueError(
                f"--resume {out}: the stored config differs in settings that cannot change"
                f" on resume (stored, given): {diff}; only"
                f" {', '.join(self.resume_may_change)} may change")

    def write_config(self, out: Path, engine: str) -> None:
        """Write ``out/config.json``: ``{"engine": engine, **to_json()}``."""
        out.mkdir(parents=True, exist_ok=True)
        (out / "config.json").write_text(
            json.dumps({"engine": engine, **self.to_json()}, indent=2) + "\n")
