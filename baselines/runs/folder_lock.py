"""One process at a time per output folder: the lock file ``DIR/sweep.lock``.

:class:`FolderLock` creates ``DIR/sweep.lock``, writes the owner's pid, host and command
into it and holds an exclusive ``fcntl.flock`` on it while the sweep runs. A second
process on the same folder finds the flock taken and is refused with a message naming
the owner. The kernel drops a flock when its process ends, however it ends (SIGKILL
included), and the lock file is removed on every exit the process survives (return,
exception, the signals :mod:`baselines.runs.worker_pool` turns into exceptions); so a lock
file whose flock is free was left by a process that died, and is taken over with a
message naming that process. Where ``fcntl`` is missing (Windows) the file is created
exclusively instead, and a leftover file is refused with the owner's pid and the advice
to delete it once that process is gone.
"""

from __future__ import annotations

import json
import os
import socket
import sys
import time
from pathlib import Path
from types import TracebackType

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

__all__ = ["FolderLock", "FolderLocked"]

LOCK_NAME = "sweep.lock"


class FolderLocked(ValueError):
    """Another live process holds the folder's lock."""


class FolderLock:
    """An exclusive lock on ``folder`` for this process (a context manager).

    :param folder: the output folder (must exist).
    :param command: what the owner runs, shown to a process that is refused.
    """

    def __init__(self, folder: str | Path, command: str) -> None:
        self.path = Path(folder) / LOCK_NAME
        self.command = command
        self._fd: int | None = None

    def _owner_text(self, text: str) -> str:
        try:
            owner = json.loads(text)
            return (f"pid {owner['pid']} on {owner['host']} since {owner['started']}"
                    f" ({owner['command']})")
        except (ValueError, KeyError, TypeError):
            return "an unknown process"

    def acquire(self) -> None:
        """Take the lock (taking over a stale one, with a message on stderr).

        :raises FolderLocked: a live process holds it.
        """
        if fcntl is None:  # pragma: no cover - Windows
            self._acquire_exclusive()
            return
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                owner = self._owner_text(_read_all(fd))
                os.close(fd)
                raise FolderLocked(
                    f"{self.path.parent} is in use by {owner}: wait for it to finish, or use"
                    " another --out"
                ) from None
            except OSError as exc:  # e.g. a file system without locks
                os.close(fd)
                raise ValueError(f"{self.path}: cannot take the lock ({exc})") from None
            try:  # the file may have been removed (and re-created) by its last owner
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        left = _read_all(fd)
        if left.strip():
            print(f"{self.path}: taking over the lock of {self._owner_text(left)}, which"
                  " ended without releasing it", file=sys.stderr)
        os.ftruncate(fd, 0)
        os.lseek(fd, 0, os.SEEK_SET)
        os.write(fd, self._owner_json().encode())
        os.fsync(fd)
        self._fd = fd

    def _acquire_exclusive(self) -> None:  # pragma: no cover - Windows
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            owner = self._owner_text(self.path.read_text(errors="replace"))
            raise FolderLocked(
                f"{self.path.parent} is in use by {owner}; if that process is gone, delete"
                f" {self.path}"
            ) from None
        os.write(fd, self._owner_json().encode())
        self._fd = fd

    def _owner_json(self) -> str:
        return json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                           "started": time.strftime("%Y-%m-%d %H:%M:%S"),
                           "command": self.command}) + "\n"

    def release(self) -> None:
        """Remove the lock file and drop the lock (nothing if not held)."""
        if self._fd is None:
            return
        try:
            self.path.unlink()
        except FileNotFoundError:
            pass
        os.close(self._fd)  # closing drops the flock
        self._fd = None

    def __enter__(self) -> FolderLock:
        self.acquire()
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.release()


def _read_all(fd: int) -> str:
    os.lseek(fd, 0, os.SEEK_SET)
    chunks = []
    while chunk := os.read(fd, 65536):
        chunks.append(chunk)
    return b"".join(chunks).decode(errors="replace")
