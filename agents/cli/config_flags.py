"""Flags made from a config dataclass: one flag per field, named after it
(``n_scenarios`` -> ``--n-scenarios``), its default the field's and its help the class
docstring's ``:param name:`` entry, so that each default and each description lives in one
place, the dataclass. The command module adds what only the command line knows: the
choices (the tuples the config validates against), a converter where the field's type
alone says too little, a shorter flag name, a command-line default."""

from __future__ import annotations

import argparse
import dataclasses
import re
from collections.abc import Iterable, Mapping

from .arg_types import int_tuple, listed, non_negative_int, positive_int, show, true_or_false

__all__ = ["TASK_FLAG", "add_config_flags", "add_flag", "add_listed_flags", "config_from_args",
           "config_helps", "flag_of"]

#: The configs' ``preset`` field is the task (:data:`uav_timewindow_env.TASKS`; every task
#: is a preset): its flag is ``--task``, and ``--preset`` the same flag's older spelling
#: (``renames=TASK_FLAG["renames"], aliases=TASK_FLAG["aliases"]``).
TASK_FLAG = {"renames": {"preset": "--task"}, "aliases": {"preset": ("--preset",)}}

_ROLE = re.compile(r":\w+:`~?(?:[\w.]*\.)?(\w+)`")  # :class:`~a.B` -> B
_NONE_CLAUSE = re.compile(r";\s*None [^;]*")  # "; None keeps ...": no list holds None
_CITED = re.compile(r"\s*\(:\w+:`[^`]*`\)")  # " (:mod:`a.b`)": a pointer into the code
_LITERAL = re.compile(r"``\"?([^`\"]*)\"?``")  # ``"paper"`` -> paper, ``x`` -> x


def config_helps(cls) -> dict[str, str]:
    """The ``:param name: text`` entries of ``cls``'s docstring, one line each, with the
    reST roles and literals reduced to their text."""
    doc = cls.__doc__ or ""
    found = re.findall(r":param (\w+): (.+?)(?=\n\s*:param|\n\s*\n|\n\s*$|\Z)", doc, re.S)
    def plain(text: str) -> str:
        text = _CITED.sub("", " ".join(text.split()))
        return _LITERAL.sub(r"\1", _ROLE.sub(r"\1", text)).rstrip(".")

    return {name: plain(text) for name, text in found}


def flag_of(name: str, renames: Mapping[str, str] | None = None) -> str:
    """The flag of field ``name``: ``--`` and the name with dashes, or its rename."""
    return (renames or {}).get(name) or "--" + name.replace("_", "-")


def _kind(name: str, default: object):
    """The converter and metavar a field's default implies: ``BOOL``, ``N,N`` integers,
    an integer (>= 0 for seeds, >= 1 otherwise), or the default's own type."""
    if isinstance(default, bool):
        return true_or_false, "BOOL"
    if isinstance(default, tuple):
        return int_tuple, "N,N"
    if isinstance(default, int):
        return (non_negative_int if name.endswith("seed") else positive_int), None
    return (str if default is None else type(default)), None


def add_flag(
    parser: argparse.ArgumentParser,
    name: str,
    default: object,
    text: str,
    *,
    renames: Mapping[str, str] | None = None,
    choices: Mapping[str, tuple] | None = None,
    types: Mapping[str, object] | None = None,
    aliases: Mapping[str, tuple[str, ...]] | None = None,
    note: str = "",
    suppress: bool = False,
    shown: str | None = None,
) -> None:
    """Add the flag of field ``name`` (see :func:`add_config_flags`); ``note`` goes before
    the default in the help (``sb3 only; ``); ``suppress`` leaves the field out of the
    namespace unless the flag is given; ``aliases`` other spellings of a field's flag
    (``{"preset": ("--preset",)}`` beside ``--task``); ``shown`` is the help's default
    where it is not ``default`` alone (``sb3 3, rllib 5``: ``default`` then sets only the
    flag's type)."""
    if isinstance(default, tuple):
        text += "; comma-separated"
    shown = show(default) if shown is None else shown
    help_text = f"{text} ({note}default: {shown})".replace("%", "%%")
    kwargs: dict = {"dest": name, "help": help_text,
                    "default": argparse.SUPPRESS if suppress else default}
    extra = tuple((aliases or {}).get(name, ()))
    if default is False:
        parser.add_argument(flag_of(name, renames), *extra, action="store_true", **kwargs)
        return
    kind, metavar = _kind(name, default)
    given = (types or {}).get(name)
    if given is not None:
        kind, metavar = given if isinstance(given, tuple) else (given, metavar)
    flag = flag_of(name, renames)
    if name in (choices or {}):
        kwargs["choices"] = choices[name]
    else:  # the flag's own name, not the field's, where they differ
        kwargs["metavar"] = metavar or flag[2:].upper().replace("-", "_")
    parser.add_argument(flag, *extra, type=kind, **kwargs)


def add_config_flags(
    parser: argparse.ArgumentParser,
    cls,
    *,
    skip: Iterable[str] = (),
    renames: Mapping[str, str] | None = None,
    choices: Mapping[str, tuple] | None = None,
    types: Mapping[str, object] | None = None,
    defaults: Mapping[str, object] | None = None,
    helps: Mapping[str, str] | None = None,
    aliases: Mapping[str, tuple[str, ...]] | None = None,
) -> list[str]:
    """Add one flag per field of ``cls`` but those in ``skip``; returns the fields added.

    :param renames: a flag name other than the field's (``{"n_waypoints": "--waypoints"}``).
    :param choices: the accepted values of a field (shown in the usage).
    :param types: a converter (``type=``) other than the one the field's default implies
        (``BOOL``, ``N,N`` integers, an integer >= 0 for seeds and >= 1 otherwise, or the
        default's type); a tuple ``(converter, metavar)`` sets the metavar too.
    :param defaults: a command-line default other than the field's (e.g. fewer runs).
    :param helps: a help text other than the docstring's (where the command line means
        something more specific).
    :param aliases: more flag names of a field (the old spelling beside a rename).

    A ``bool`` field whose default is ``False`` is a switch (``--trust-pickle``); one whose
    default is ``True`` takes ``BOOL``. Every help ends with ``(default: X)``.
    """
    docs = config_helps(cls)
    added = []
    for f in dataclasses.fields(cls):
        if f.name in skip:
            continue
        add_flag(parser, f.name, (defaults or {}).get(f.name, f.default),
                 (helps or {}).get(f.name, docs.get(f.name, "")),
                 renames=renames, choices=choices, types=types, aliases=aliases)
        added.append(f.name)
    return added


def add_listed_flags(
    parser: argparse.ArgumentParser,
    cls,
    names: Iterable[str],
    *,
    renames: Mapping[str, str] | None = None,
    choices: Mapping[str, tuple] | None = None,
    types: Mapping[str, object] | None = None,
    defaults: Mapping[str, tuple] | None = None,
) -> None:
    """Like :func:`add_config_flags` for the fields ``names``, each flag taking a
    comma-separated list of values (``uav-tw readings`` runs every combination); the
    default is the field's own value, or ``defaults``' tuple."""
    docs = config_helps(cls)
    by_name = {f.name: f for f in dataclasses.fields(cls)}
    for name in names:
        f = by_name[name]
        kind = (choices or {}).get(name) or (types or {}).get(name) or _kind(name, f.default)[0]
        default = (defaults or {}).get(name, (f.default,))
        parser.add_argument(
            flag_of(name, renames), dest=name, type=listed(kind), default=default,
            metavar="A,B",
            help=f"{_NONE_CLAUSE.sub('', docs.get(name, ''))}; comma-separated (default:"
                 f" {show(default)})".replace("%", "%%"))


def config_from_args(cls, args: argparse.Namespace, skip: Iterable[str] = (), **given):
    """``cls`` made from the fields ``args`` holds but ``skip``, and ``given`` (which win)."""
    values = {f.name: getattr(args, f.name) for f in dataclasses.fields(cls)
              if hasattr(args, f.name) and f.name not in skip}
    return cls(**{**values, **given})
