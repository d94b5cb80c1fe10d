"""Running a sweep's tasks on local worker processes, and stopping them on a signal.

- :func:`run_local` runs the tasks in this process (one worker) or on a
  ``ProcessPoolExecutor`` and yields the results as they finish. However it is left
  (exhausted, an exception, closed early), nothing pending runs on: queued tasks are
  cancelled and the workers are killed, never waited for.
- :func:`die_with_parent` is the pool's initializer: on Linux the worker asks the kernel
  for SIGKILL when its parent dies (``prctl(PR_SET_PDEATHSIG)`` through ctypes); elsewhere
  a daemon thread watches the parent pid and exits the worker when it changes. So a
  ``kill -9`` of the sweep leaves no worker behind. Workers ignore SIGINT: a terminal's
  Ctrl-C reaches the whole process group, and the parent decides what stops.
- :class:`StopSignals` turns the first SIGINT or SIGTERM in the main thread into
  :class:`SweepInterrupted`, except inside :meth:`StopSignals.deferred` (writing a record),
  where it is raised as that block ends; a second signal exits the process at once
  (``os._exit``, status ``128 +`` the first signal), so cleaning up can never hang. A signal that
  was ignored when the sweep began (``nohup``, a background job) stays ignored.
  :func:`signals_deferred` defers them around a wait in an extension that cannot take an
  exception from a handler (Ray's).
- A handler runs in whatever Python frame is executing, and some frames swallow what it
  raises: a finalizer (``__del__``: "Exception ignored in"), a ctypes callback (llvmlite
  calls numba's object cache that way while a kernel compiles or loads), or a library's
  ``except Exception``. Seen here: a Ctrl-C landing in numba's first compile of a kernel
  was swallowed and the sweep ran to its end with exit status 0, or it cut an llvmlite
  object's construction short and its finalizer printed a traceback after the resume
  line. So a signal whose frame stack holds a finalizer or numba's or llvmlite's code is
  deferred, and the sweep's loop calls :meth:`StopSignals.check` after every record: the
  stop then comes at the next record, and a swallowed raise can never lose it.
- :func:`ctrl_c_outside_compiles` does the same for a command that is not a sweep (it has
  no records to wait for): a Ctrl-C landing in such a frame is sent again 0.1 s later,
  until it lands where ``KeyboardInterrupt`` reaches the command.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import AbstractContextManager, contextmanager, nullcontext
from pathlib import Path
from typing import Any

__all__ = ["StopSignals", "SweepInterrupted", "ctrl_c_outside_compiles", "die_with_parent",
           "run_local", "signals_deferred"]

_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
_WATCH_SECONDS = 0.5  # how often the portable watch looks at the parent pid


class SweepInterrupted(Exception):
    """A sweep stopped by SIGINT or SIGTERM; what finished is kept.

    :param signum: the signal.
    """

    def __init__(self, signum: int) -> None:
        self.signum = signum
        self.exit_code = 128 + signum  # the shell's convention: 130 for SIGINT
        # set by baselines.runs.sweep.run_resumable: records in the file, tasks, the file
        self.kept: int = 0
        self.total: int = 0
        self.path: Path | None = None
        super().__init__(f"interrupted by {signal.Signals(signum).name}")


def die_with_parent(parent: int, use_prctl: bool = True) -> None:
    """Pool initializer: end this worker when the sweep's process (pid ``parent``) ends.

    The worker's own parent is ``parent`` (fork, spawn) or a fork server that exits with
    it (forkserver); the signal, or the watch, follows that process.

    :param use_prctl: on Linux, use the parent-death signal (``False``: the portable watch
        instead, to test it)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not the parent's handler (fork)
    ppid = os.getppid()
    armed = False
    if use_prctl and sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            armed = libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
        except (OSError, AttributeError):
            armed = False
    if os.name == "posix" and (ppid == 1 or not _alive(parent)):
        os._exit(1)  # the parent died before the signal was armed
    if not armed:
        threading.Thread(target=_watch_parent, args=(ppid,), daemon=True,
                         name="watch-parent").start()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _watch_parent(ppid: int) -> None:
    while os.getppid() == ppid:
        time.sleep(_WATCH_SECONDS)
    os._exit(1)


def run_local(task: Callable[[Any], dict[str, Any]], tasks: Sequence[Any],
              workers: int | None) -> Iterator[dict[str, Any]]:
    """Yield ``task(t)`` for every ``t`` in ``tasks``, in the order they finish.

    :param workers: processes (``None``: all cores); 1 (or a single task) runs them here.
    :raises ValueError: ``workers < 1``.
    """
    if workers is None:
        workers = os.cpu_count() or 1
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if workers == 1 or len(tasks) <= 1:
        for t in tasks:
            yield task(t)
        return
    pool = ProcessPoolExecutor(max_workers=min(workers, len(tasks)),
                               initializer=die_with_parent, initargs=(os.getpid(),))
    finished = False
    try:
        futures = [pool.submit(task, t) for t in tasks]
        for fut in as_completed(futures):  # a signal handler may raise in its wait
            yield fut.result()
        finished = True
    finally:
        if finished:
            pool.shutdown(wait=True)
        else:
            _stop_pool(pool)


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel what is queued and kill the workers; returns once they are gone."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        try:
            p.kill()
        except (OSError, ValueError):  # already gone or already closed
            pass
    for p in procs:
        p.join(timeout=5)
    pool.shutdown(wait=True)  # the manager thread ends once the workers are dead


class StopSignals:
    """A context manager: SIGINT or SIGTERM raise :class:`SweepInterrupted` (see the
    module docstring). Installed only in the main thread (elsewhere it does nothing)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.signum: int | None = None
        self._deferring = False
        self._pending = False
        self._old: dict[int, Any] = {}
        self._outer: StopSignals | None = None

    def __enter__(self) -> StopSignals:
        global _ACTIVE
        if threading.current_thread() is threading.main_thread():
            for s in self.SIGNALS:
                old = signal.getsignal(s)
                if old is signal.SIG_IGN:
                    continue
                self._old[s] = old
                signal.signal(s, self._handle)
            self._outer, _ACTIVE = _ACTIVE, self
        return self

    def __exit__(self, *exc: object) -> None:
        global _ACTIVE
        for s, old in self._old.items():
            signal.signal(s, old)
        if _ACTIVE is self:
            _ACTIVE = self._outer
        self._old.clear()

    def _handle(self, signum: int, frame: object) -> None:
        if self.signum is not None:
            os.write(2, f"\n{signal.Signals(signum).name} again: stopping at once\n".encode())
            os._exit(128 + self.signum)
        self.signum = signum
        if self._deferring or _swallowing(frame):
            self._pending = True
            return
        raise SweepInterrupted(signum)

    def check(self) -> None:
        """Raise :class:`SweepInterrupted` if a signal came and was not raised yet (it was
        deferred, or a frame it was raised in swallowed it); call it between tasks."""
        if self.signum is not None:
            self._pending = False
            raise SweepInterrupted(self.signum)

    @contextmanager
    def deferred(self) -> Iterator[None]:
        """A block a signal does not cut short (it raises when the block ends)."""
        self._deferring = True
        try:
            yield
        finally:
            self._deferring = False
            if self._pending:
                self._pending = False
                raise SweepInterrupted(self.signum)  # type: ignore[arg-type]


_ACTIVE: StopSignals | None = None  # the innermost StopSignals in force

#: packages whose Python code runs under ctypes callbacks and broad ``except`` clauses
#: while numba compiles or loads a kernel (see the module docstring)
_SWALLOWING_PACKAGES = ("numba", "llvmlite")


def _swallowing(frame: Any) -> bool:
    """Whether an exception raised in ``frame`` may be swallowed on its way out: a frame
    on its stack is a finalizer, or lies in one of :data:`_SWALLOWING_PACKAGES` (looked
    up only among the modules already imported)."""
    roots = tuple(os.path.dirname(file) + os.sep for file in (
        getattr(sys.modules.get(name), "__file__", None) for name in _SWALLOWING_PACKAGES)
        if file)
    while frame is not None:
        code = frame.f_code
        if code.co_name == "__del__" or (roots and code.co_filename.startswith(roots)):
            return True
        frame = frame.f_back
    return False


_RESEND_SECONDS = 0.1  # a Ctrl-C that landed in a swallowing frame comes again this late


def _keyboard_interrupt(signum: int, frame: Any) -> None:
    if _swallowing(frame):
        timer = threading.Timer(_RESEND_SECONDS, os.kill, (os.getpid(), signum))
        timer.daemon = True
        timer.start()
        return
    raise KeyboardInterrupt


@contextmanager
def ctrl_c_outside_compiles() -> Iterator[None]:
    """Within the block, SIGINT raises ``KeyboardInterrupt`` as Python's default handler
    does, except in a frame that would swallow it (see the module docstring), where it is
    sent again a little later. Nothing changes outside the main thread or when SIGINT was
    not Python's default handler (ignored, or someone else's)."""
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
        yield
        return
    signal.signal(signal.SIGINT, _keyboard_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def signals_deferred() -> AbstractContextManager[None]:
    """:meth:`StopSignals.deferred` of the :class:`StopSignals` in force (nothing if none):
    for a wait inside a C extension that cannot take an exception from a signal handler
    (Ray's ``ray.wait``)."""
    return _ACTIVE.deferred() if _ACTIVE is not None else nullcontext()
