"""The checks on ``--out`` before a command starts: it must be a folder (a file for
``render``) that can be written, so that a bad ``--out`` is one line up front, not a
traceback from ``mkdir`` after the work, and a refused ``--out`` leaves nothing behind."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["out_problem"]


def out_problem(out: Path, is_file: bool) -> str | None:
    """Why ``--out`` cannot be written (``None`` when it can): a folder ``out`` must not be
    an existing file, a file ``out`` not an existing folder, nothing above it may be a
    file, and the folder (for a file: its folder) must exist writable or be creatable.
    A folder made to find that out is removed again."""
    try:
        if is_file and out.is_dir():
            return f"--out {out} is a folder; name the file to write"
        if not is_file and out.exists() and not out.is_dir():
            return f"--out {out} is an existing file, not a folder; name a folder"
        for parent in out.parents:
            if parent.exists() and not parent.is_dir():
                return f"--out {out} lies under {parent}, which is a file, not a folder"
        folder = out.parent if is_file else out
        reason = _unwritable(folder)
    except (OSError, ValueError) as exc:  # e.g. a name too long, an embedded NUL
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
    if reason is None:
        return None
    return f"--out {out} cannot be written ({reason}); name a folder you can write to"


def _unwritable(folder: Path) -> str | None:
    """Why files cannot be made in ``folder`` (``None``: they can): an existing folder
    must be writable on a writable filesystem; a missing one is made and removed again,
    which is the one test that special filesystems (``/proc``, ``/sys``) answer truly."""
    if folder.is_dir():
        if os.statvfs(folder).f_flag & os.ST_RDONLY:
            return f"{folder} is on a read-only filesystem"
        if not os.access(folder, os.W_OK | os.X_OK):
            return f"{folder}: permission denied"
        return None
    missing = []
    probe = folder
    while not probe.exists():
        missing.append(probe)
        if probe.parent == probe:
            break
        probe = probe.parent
    try:
        for path in reversed(missing):
            path.mkdir()
    except OSError as exc:
        return f"mkdir {exc.filename or path}: {exc.strerror or exc}"
    finally:
        for path in missing:  # deepest first; only the folders made here
            try:
                path.rmdir()
            except OSError:
                pass
    return None
