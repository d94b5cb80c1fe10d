"""How many threads the batched kernels use (numba ``prange`` over the batch).

**Default: one thread, the serial kernels, always.** The SB3 trainer, process pools
(``--workers``) and several trainings side by side already give every core a process;
numba threads inside each of them would oversubscribe the machine. More threads are asked
for explicitly, in one of three ways (the later wins):

- ``UAV_TW_NUM_THREADS=n`` in the environment (read when the package is imported);
- :func:`set_num_threads` ``(n)``: this process's default;
- ``BatchedEnv(..., threads=n)`` (or ``BatchedCore``, ``UAVVecEnv``): one env only.

With ``n > 1``, a batch of at least :data:`PARALLEL_MIN_BATCH` scenarios runs the
``parallel=True`` twins of the world step, the observations and the reward parts
(:mod:`.kernels`: the batch loop as ``prange``) on ``n`` numba threads; smaller batches,
the PettingZoo env's ``B = 1`` among them, keep the serial kernels (no thread start-up or
scheduling cost). The numbers are the same to the bit with any ``n``: each scenario is
computed by the same code on its own rows, with no reduction across the batch.

``n`` may not exceed ``numba.config.NUMBA_NUM_THREADS`` (the number of cores unless
``NUMBA_NUM_THREADS`` says otherwise). Nothing here starts numba's thread pool until a
parallel kernel first runs.
"""

from __future__ import annotations

import os

import numba

__all__ = ["ENV_VAR", "PARALLEL_MIN_BATCH", "check_threads", "get_num_threads",
           "set_num_threads", "use_parallel"]

ENV_VAR = "UAV_TW_NUM_THREADS"
# below this batch size the parallel kernels are not used, whatever the thread count
PARALLEL_MIN_BATCH = 256


def check_threads(n: object, name: str = "threads") -> int:
    """``n`` as an int in ``[1, NUMBA_NUM_THREADS]``.

    :raises ValueError: anything else, naming ``name``.
    """
    limit = numba.config.NUMBA_NUM_THREADS
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= limit:
        raise ValueError(
            f"{name} must be an integer in [1, {limit}] (NUMBA_NUM_THREADS), got {n!r}"
        )
    return n


def _from_environment() -> int:
    value = os.environ.get(ENV_VAR, "").strip()
    if not value:
        return 1
    try:
        n = int(value)
    except ValueError:
        n = value  # reported below
    return check_threads(n, ENV_VAR)


_default = _from_environment()


def set_num_threads(n: int) -> None:
    """Set this process's default number of kernel threads (1: serial kernels)."""
    global _default
    _default = check_threads(n, "n")


def get_num_threads() -> int:
    """This process's default number of kernel threads."""
    return _default


def use_parallel(n_envs: int, threads: int | None) -> bool:
    """Whether a batch of ``n_envs`` scenarios runs the parallel kernels with ``threads``
    threads (``None``: :func:`get_num_threads`). When it does, numba's thread count (for
    the calling thread) is set to that number."""
    n = _default if threads is None else threads
    if n <= 1 or n_envs < PARALLEL_MIN_BATCH:
        return False
    if numba.get_num_threads() != n:
        numba.set_num_threads(n)
    return True
