"""The results files of the resumable sweeps (``runs.jsonl``, ``episodes.jsonl``).

A results file is JSON lines. Line 1 is the header ``{"sweep": ID, "identity": {...}}``:
the *identity* is everything that decides a record's value (the command, the package
version, the sweep's arguments except the one that only says how many tasks there are,
and fingerprints of model files), ``ID`` the first 16 hex digits of the SHA-256 of its
canonical JSON. Every later line is one record of one finished task and carries
``"sweep": ID``.

:func:`read_results` checks every line and refuses a file, with a one-line message naming
the file and the line number, where a line belongs to another sweep (another ``ID``, a
second header, a key outside the sweep's tasks), repeats the key of an earlier line, lacks
a field of the :class:`RecordSchema` or holds a value of the wrong type there, or is not
JSON. The one exception is the last line when it has no newline: that is what a kill in the
middle of a write leaves, so with ``repair`` it is reported, cut off the file and its task
runs again. :func:`append_record` writes one record as one ``write`` of a whole line,
flushed and fsynced, so a kill loses at most the line being written.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

__all__ = [
    "RecordSchema",
    "append_record",
    "describe_difference",
    "fingerprint_files",
    "open_results",
    "read_results",
    "sweep_id",
    "write_atomically",
]

#: The value kinds a schema field can have: ``int`` and ``number`` exclude ``bool``; a
#: trailing ``?`` also admits ``null``.
_KINDS = {
    "int": ("an integer", lambda v: isinstance(v, int) and not isinstance(v, bool)),
    "number": ("a number",
               lambda v: isinstance(v, (int, float)) and not isinstance(v, bool)),
    "bool": ("true or false", lambda v: isinstance(v, bool)),
    "str": ("a string", lambda v: isinstance(v, str)),
    "list": ("a list", lambda v: isinstance(v, list)),
}


@dataclass(frozen=True)
class RecordSchema:
    """The fields every record of a results file has, and which of them key it.

    :param fields: field name -> kind (``"int"``, ``"number"``, ``"bool"``, ``"str"``,
        ``"list"``, each with an optional ``"?"`` that admits ``null``); other fields are
        allowed (e.g. the histories kept for the figures).
    :param key: the fields that name the record's task (e.g. ``("run", "algorithm")``).
    """

    fields: Mapping[str, str]
    key: tuple[str, ...]

    def __post_init__(self) -> None:
        for name, kind in self.fields.items():
            if kind.rstrip("?") not in _KINDS:
                raise ValueError(f"field {name!r}: unknown kind {kind!r}")
        missing = [k for k in self.key if k not in self.fields]
        if missing:
            raise ValueError(f"key fields {missing} are not fields of the schema")

    def problem(self, record: Any) -> str | None:
        """What is wrong with ``record`` (``None``: nothing)."""
        if not isinstance(record, dict):
            return f"not a JSON object but {type(record).__name__}"
        for name, kind in self.fields.items():
            if name not in record:
                return f"field {name!r} is missing"
            value = record[name]
            if kind.endswith("?") and value is None:
                continue
            what, ok = _KINDS[kind.rstrip("?")]
            if not ok(value):
                return f"field {name!r} must be {what}, got {value!r:.40}"
        return None

    def key_of(self, record: dict[str, Any]) -> tuple:
        return tuple(record[k] for k in self.key)

    def show_key(self, key: tuple) -> str:
        return ", ".join(f"{k}={v!r}" for k, v in zip(self.key, key, strict=True))


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


def sweep_id(identity: Mapping[str, Any]) -> str:
    """The short id of an identity: 16 hex digits of the SHA-256 of its canonical JSON."""
    return hashlib.sha256(_canonical(identity).encode()).hexdigest()[:16]


def fingerprint_files(files: Iterable[Path], root: Path) -> str:
    """SHA-256 (16 hex digits) over the names (relative to ``root``) and bytes of
    ``files``, in sorted order: it changes when any of them is added, removed or edited."""
    digest = hashlib.sha256()
    for path in sorted(Path(f) for f in files):
        digest.update(path.relative_to(root).as_posix().encode() + b"\0")
        digest.update(hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()[:16]


def describe_difference(stored: Mapping[str, Any], asked: Mapping[str, Any],
                        prefix: str = "") -> list[str]:
    """``name (stored X, asked Y)`` for every entry that differs, nested dicts flattened
    as ``outer.inner``."""
    out = []
    for name in sorted(set(stored) | set(asked), key=str):
        a, b = stored.get(name), asked.get(name)
        if a == b:
            continue
        if isinstance(a, dict) and isinstance(b, dict):
            out += describe_difference(a, b, f"{prefix}{name}.")
        else:
            out.append(f"{prefix}{name} (stored {a!r}, asked {b!r})")
    return out


def write_atomically(path: Path, text: str) -> None:
    """Replace ``path`` with ``text`` (a temporary file, fsynced, renamed over it)."""
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", encoding="utf-8") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def read_results(
    path: Path,
    schema: RecordSchema,
    *,
    identity: Mapping[str, Any] | None = None,
    tasks: set[tuple] | None = None,
    tasks_hint: str = "",
    repair: bool = False,
) -> list[dict[str, Any]]:
    """Read and check a results file; its records (none for a missing or empty file).

    :param identity: the sweep's identity; the header must hold exactly it (``None``:
        the file's own header is taken as it is).
    :param tasks: the keys this sweep asks for; a record with another key is refused
        (``None``: any key).
    :param tasks_hint: what ``tasks`` are, for that message (e.g. ``--runs 6: run 0-5``).
    :param repair: cut off (with a message on stderr) a last line without newline;
        otherwise that is an error too.
    :raises ValueError: the first line that does not belong, naming ``path`` and its
        number.
    """
    path = Path(path)
    if not path.exists():
        return []
    data = path.read_bytes()
    lines = data.split(b"\n")
    complete, tail = lines[:-1], lines[-1]
    if tail.strip():
        number = len(complete) + 1
        if not repair:
            raise ValueError(f"{path}: line {number} is incomplete (an interrupted write)")
        print(f"{path}: line {number} is incomplete (an interrupted write); dropping it",
              file=sys.stderr)
        with path.open("r+b") as f:
            f.truncate(len(data) - len(tail))
    if not complete:
        return []
    header = _parse(path, 1, complete[0])
    if not (isinstance(header, dict) and set(header) == {"sweep", "identity"}
            and isinstance(header["identity"], dict)):
        raise ValueError(
            f"{path}: line 1 is not a sweep header ({{\"sweep\": ..., \"identity\": ...}});"
            " a results file from before sweeps carried their identity, or not a results"
            " file: use another --out"
        )
    found = header["identity"]
    if header["sweep"] != sweep_id(found):
        raise ValueError(f"{path}: line 1: the sweep id {header['sweep']!r} does not match"
                         " its identity (the header was edited)")
    if identity is not None and found != identity:
        diff = "; ".join(describe_difference(found, identity))
        raise ValueError(f"{path} holds a sweep with other arguments: {diff}; use another"
                         " --out, or the same arguments to resume")
    own = header["sweep"]
    records: list[dict[str, Any]] = []
    seen: dict[tuple, int] = {}
    for number, line in enumerate(complete[1:], start=2):
        if not line.strip():
            continue
        rec = _parse(path, number, line)
        if isinstance(rec, dict) and "identity" in rec:
            raise ValueError(f"{path}: line {number} is a second sweep header (two results"
                             " files joined?)")
        if isinstance(rec, dict) and rec.get("sweep", own) != own:
            raise ValueError(f"{path}: line {number} belongs to another sweep (sweep"
                             f" {rec['sweep']!r}, this file's is {own!r})")
        problem = schema.problem(rec) or (None if "sweep" in rec else "field 'sweep' is missing")
        if problem:
            raise ValueError(f"{path}: line {number}: {problem}")
        key = schema.key_of(rec)
        if key in seen:
            raise ValueError(f"{path}: line {number} repeats the task of line {seen[key]}"
                             f" ({schema.show_key(key)})")
        if tasks is not None and key not in tasks:
            raise ValueError(f"{path}: line {number}: {schema.show_key(key)} is not a task"
                             f" of this sweep ({tasks_hint})")
        seen[key] = number
        records.append(rec)
    return records


def _parse(path: Path, number: int, line: bytes) -> Any:
    try:
        return json.loads(line)
    except ValueError as exc:
        raise ValueError(f"{path}: line {number} is corrupt ({exc}): {line[:80]!r}") from None


def open_results(path: Path, identity: Mapping[str, Any]) -> IO[str]:
    """Open ``path`` for appending records, first writing the header of ``identity`` if
    the file is new or empty (call :func:`read_results` on it first)."""
    path = Path(path)
    f = path.open("a", encoding="utf-8")
    if f.tell() == 0:
        _write_line(f, {"sweep": sweep_id(identity), "identity": dict(identity)})
    return f


def append_record(f: IO[str], record: Mapping[str, Any], schema: RecordSchema,
                  sweep: str) -> dict[str, Any]:
    """Append one record, tagged with its ``sweep`` id, as one line: a single write,
    flushed and fsynced; returns the tagged record.

    :raises ValueError: the record does not fit ``schema`` (a bug in its producer).
    """
    record = {**record, "sweep": sweep}
    problem = schema.problem(record)
    if problem:
        raise ValueError(f"a record to append: {problem}: {record!r:.200}")
    _write_line(f, record)
    return record


def _write_line(f: IO[str], obj: Mapping[str, Any]) -> None:
    f.write(json.dumps(obj, separators=(",", ":")) + "\n")
    f.flush()
    os.fsync(f.fileno())
