"""The resumable sweep behind ``uav-tw reproduce`` and ``uav-tw evaluate``.

A :class:`Sweep` names its command, its arguments (the JSON of its config dataclass), the
one argument that only counts the tasks (its *extent*: ``runs``, ``episodes``), its results
file, the file's :class:`~baselines.runs.results_store.RecordSchema` and its tasks.
:func:`run_resumable` then

1. takes the folder's lock (:class:`~baselines.runs.folder_lock.FolderLock`): a second process
   on the same folder is refused;
2. reads the results file and checks every line against the sweep's *identity*
   (:mod:`baselines.runs.results_store`): the command, the package version, every argument
   but the extent, and what the sweep adds (fingerprints of model files). Another sweep's
   file is refused with the arguments that differ; a line with a task the sweep does not
   ask for (e.g. a run beyond ``--runs``) is refused naming it;
3. writes ``config.json``: the sweep id, its identity and its extent, a copy to read (a
   ``config.json`` of another command in the folder is refused, so that e.g. a training
   run's folder is never overwritten);
4. runs the tasks not yet in the file, ``(config, *key)`` each, on the local pool
   (:func:`~baselines.runs.worker_pool.run_local`) or another executor (``--backend ray``:
   :func:`baselines.runs.ray_backend.ray_map`), appending each record as it finishes.

So a rerun with the same arguments resumes, and one with a larger extent (``--runs 400``
after 20) runs only the missing tasks. SIGINT or SIGTERM stop the sweep within a moment
(:class:`~baselines.runs.worker_pool.StopSignals`): queued tasks are cancelled, the workers
killed, and :class:`~baselines.runs.worker_pool.SweepInterrupted` says how many records the
file keeps.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import closing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from uav_timewindow_env import __version__

from .folder_lock import FolderLock
from .results_store import (
    RecordSchema,
    append_record,
    open_results,
    read_results,
    sweep_id,
    write_atomically,
)
from .worker_pool import StopSignals, SweepInterrupted, run_local

__all__ = ["BACKENDS", "Progress", "Sweep", "backend_map", "run_resumable"]

BACKENDS = ("local", "ray")


@dataclass(frozen=True)
class Sweep:
    """What defines a resumable sweep.

    :param command: the CLI command (``"reproduce"``), part of the identity.
    :param config: the arguments (``to_json()`` of the config dataclass), handed to every
        task.
    :param extent: the argument that only counts the tasks (left out of the identity).
    :param file_name: the results file in the output folder.
    :param schema: its records' fields and key.
    :param tasks: every task's key, in the order to run them.
    :param tasks_hint: what the tasks are, for the message refusing a line outside them.
    :param extra: more identity (the scenario config, ``{"models": {spec: fingerprint}}``).
    """

    command: str
    config: Mapping[str, Any]
    extent: str
    file_name: str
    schema: RecordSchema
    tasks: Sequence[tuple]
    tasks_hint: str = ""
    extra: Mapping[str, Any] = field(default_factory=dict)

    def identity(self) -> dict[str, Any]:
        """Everything that decides a record's value, as JSON reads it back (lists, not
        tuples)."""
        args = {k: v for k, v in self.config.items() if k != self.extent}
        clash = sorted(set(args) & set(self.extra))
        if clash:  # an extra entry would silently replace an argument
            raise ValueError(f"sweep identity: extra entries {clash} shadow arguments")
        return json.loads(json.dumps(
            {"command": self.command, "version": __version__, **args, **self.extra}))


class Progress:
    """A one-line progress bar on stderr: done/total, elapsed, time left."""

    def __init__(self, total: int, label: str, stream=None) -> None:
        self.total, self.label, self.done = total, label, 0
        self.stream = sys.stderr if stream is None else stream
        self.start = time.perf_counter()

    def update(self, n: int = 1) -> None:
        self.done += n
        elapsed = time.perf_counter() - self.start
        left = elapsed / self.done * (self.total - self.done) if self.done else 0.0
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        bar = "#" * filled + "-" * (width - filled)
        self.stream.write(
            f"\r{self.label} [{bar}] {self.done}/{self.total}  {elapsed:6.1f}s elapsed"
            f"  {left:6.1f}s left"
        )
        if self.done >= self.total:
            self.stream.write("\n")
        self.stream.flush()

    def end_line(self) -> None:
        """End the bar's line early (before a message)."""
        if 0 < self.done < self.total:
            self.stream.write("\n")
            self.stream.flush()


def backend_map(backend: str, task: Callable[[tuple], dict[str, Any]],
                ray_address: str | None, workers: int | None):
    """The executor for ``backend`` (``None``: the local process pool)."""
    if backend == "local":
        return None
    if backend == "ray":
        from .ray_backend import ray_map

        return ray_map(task, ray_address, workers)
    raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")


def _check_config_file(out: Path, command: str) -> None:
    path = out / "config.json"
    if not path.exists():
        return
    try:
        found = json.loads(path.read_text())
    except ValueError:
        found = None
    if not isinstance(found, dict) or found.get("command") != command:
        raise ValueError(
            f"{out} holds something else than a {command} sweep ({path} is another"
            " command's, or from before sweeps carried their identity): use another --out"
        )


def run_resumable(
    out: str | Path,
    sweep: Sweep,
    task: Callable[[tuple], dict[str, Any]],
    *,
    workers: int | None,
    progress: bool,
    label: str,
    map_tasks: Callable[[Iterable[tuple]], Iterator[dict]] | None = None,
) -> list[dict[str, Any]]:
    """Run (or resume, or extend) ``sweep`` into ``out``; returns every record.

    :param task: computes one record from ``(sweep.config, *key)``.
    :param workers: processes of the local pool (``None``: all cores; 1: this process).
    :param map_tasks: another executor (:func:`backend_map`).
    :raises ValueError: the folder holds another sweep, a bad line, or is in use.
    :raises SweepInterrupted: SIGINT or SIGTERM; ``kept``, ``total`` and ``path`` say what
        the results file keeps.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    identity = sweep.identity()
    sid = sweep_id(identity)
    path = out / sweep.file_name
    with FolderLock(out, f"uav-tw {sweep.command}"):
        _check_config_file(out, sweep.command)
        records = read_results(path, sweep.schema, identity=identity,
                               tasks=set(sweep.tasks), tasks_hint=sweep.tasks_hint,
                               repair=True)
        write_atomically(out / "config.json", json.dumps(
            {"sweep": sid, **identity, sweep.extent: sweep.config[sweep.extent]},
            indent=2) + "\n")
        done = {sweep.schema.key_of(r) for r in records}
        tasks = [(dict(sweep.config), *key) for key in sweep.tasks if tuple(key) not in done]
        bar = Progress(len(tasks), label) if progress and tasks else None
        with open_results(path, identity) as f:
            if not tasks:
                return records
            execute = map_tasks or (lambda ts: run_local(task, ts, workers))
            try:
                with StopSignals() as stop, closing(execute(tasks)) as results:
                    for record in results:
                        with stop.deferred():
                            records.append(append_record(f, record, sweep.schema, sid))
                        if bar is not None:
                            bar.update()
                        stop.check()  # a signal deferred, or swallowed where it landed
            except SweepInterrupted as exc:
                if bar is not None:
                    bar.end_line()
                exc.kept, exc.total, exc.path = len(records), len(sweep.tasks), path
                raise
    return records
