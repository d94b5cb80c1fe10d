"""Running the sweeps' tasks as Ray tasks (``--backend ray``).

:func:`ray_map` is an executor for :func:`baselines.runs.sweep.run_resumable`: it submits
every task to a Ray cluster (``address`` given: an existing cluster, e.g.
``ray://head:10001`` or ``auto``; ``None``: a local Ray instance started for the sweep)
and yields the records as they finish, so the parent appends them to the same resumable
file in the same order-independent form as the local process pool. A sweep can therefore
be started with one backend, killed, and finished with the other. However the executor is
left (done, an exception such as the sweep's SIGINT/SIGTERM, closed early), the tasks not
yet collected are cancelled, and a Ray instance it started is shut down; the caller's
SIGINT/SIGTERM handlers are put back after Ray starts (Ray's core replaces SIGTERM's).
Ray is imported only here, lazily (the ``ray`` extra).
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from .worker_pool import signals_deferred

__all__ = ["ray_map", "start_ray"]

_WAIT_SECONDS = 0.5


def start_ray(address: str | None = None, num_cpus: int | None = None) -> bool:
    """Start Ray (``address`` None: a local instance with ``num_cpus``, default all) or join
    the cluster at ``address``, unless Ray is already running in this process; returns
    whether this call started it (and so should shut it down)."""
    import ray

    if ray.is_initialized():
        return False
    ray.init(address=address, num_cpus=num_cpus if address is None else None,
             include_dashboard=False, logging_level="ERROR", log_to_driver=False)
    return True


def _python_signal_handlers() -> dict[int, Callable]:
    """The Python-level SIGINT/SIGTERM handlers of this process (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    found = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    return {s: h for s, h in found.items() if callable(h)}


def ray_map(task: Callable[[tuple], dict[str, Any]], address: str | None = None,
            num_cpus: int | None = None) -> Callable[[Iterable[tuple]], Iterator[dict]]:
    """An executor that runs ``task`` on each task tuple as a Ray task.

    :param address: Ray cluster address; ``None`` starts a local instance.
    :param num_cpus: CPUs of the local instance (default: all).
    :raises ImportError: Ray is not installed (``pip install 'uav-timewindow[ray]'``).
    """
    try:
        import ray
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise ImportError("--backend ray needs Ray: pip install 'uav-timewindow[ray]'") from exc

    def run(tasks: Iterable[tuple]) -> Iterator[dict]:
        tasks = list(tasks)
        if not tasks:
            return
        handlers = _python_signal_handlers()
        started = False
        pending: list = []
        try:
            with signals_deferred():  # a signal while Ray starts is raised once it has
                started = start_ray(address, num_cpus)
                # Ray's core installs its own C-level SIGTERM handler (it aborts the
                # process); put the sweep's handlers (StopSignals) back over it
                for signum, handler in handlers.items():
                    signal.signal(signum, handler)
            # every call into Ray's core with signals deferred (raised as the block ends,
            # the wait's timeout apart): an exception from a handler inside it becomes a
            # SystemError
            with signals_deferred():
                remote = ray.remote(task)
                pending = [remote.remote(t) for t in tasks]
            while pending:
                with signals_deferred():
                    done, pending = ray.wait(pending, num_returns=1, timeout=_WAIT_SECONDS)
                    records = [ray.get(ref) for ref in done]
                yield from records
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)
            if started:
                ray.shutdown()

    return run
