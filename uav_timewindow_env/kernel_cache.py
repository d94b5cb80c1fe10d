"""The decorator every compiled kernel of the project is made with, :func:`kernel`, and
the on-disk cache it gives them, keyed on the source of every kernel module.

Numba keys a cached kernel on its own file only: a kernel that calls (or inlines) a kernel
of another file keeps its compiled code, callee included, when only the callee's file
changes, and then computes with the old callee, silently. Here every kernel's cache entry
carries one stamp instead, the SHA-256 of the sources of this module and of every kernel
module of the project (:func:`kernel_sources`): any edit to any of them makes every
cached entry stale, so every kernel is compiled again from the sources it now calls. A
kernel can only be defined in one of those modules (:func:`kernel` refuses others), so no
caller can depend on a file the stamp does not cover.

The kernel modules are the files whose names end in ``kernels.py`` in this package and in
the ``baselines`` package, wherever Python would import it from (no import happens here).
The cache directory is numba's choice, in numba's order: ``NUMBA_CACHE_DIR`` when set,
else the module's ``__pycache__``, else the user's cache directory. Where none can be
written (a read-only install without a writable home) the kernels compile at every start
instead, with a warning, rather than failing at import. With ``NUMBA_DISABLE_JIT=1`` the
kernels are their plain Python functions.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import inspect
import warnings
from pathlib import Path

from numba import config, njit
from numba.core.caching import (
    CompileResultCacheImpl,
    FunctionCache,
    InTreeCacheLocator,
    UserProvidedCacheLocator,
    UserWideCacheLocator,
)

__all__ = ["KERNEL_SUFFIX", "cache_enabled", "kernel", "kernel_sources", "sources_stamp"]

#: A kernel module's file name ends so (``kernels.py``, ``cost_kernels.py``).
KERNEL_SUFFIX = "kernels.py"

#: The packages whose kernel modules the stamp covers (this one first).
_PACKAGES = ("uav_timewindow_env", "baselines")

_cache_usable = True  # False once numba found no writable cache directory


def _package_dir(name: str) -> Path | None:
    """The directory package ``name`` is (or would be) imported from; ``None`` when it
    cannot be found. Finding it imports nothing."""
    if name == _PACKAGES[0]:
        return Path(__file__).resolve().parent
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(next(iter(spec.submodule_search_locations))).resolve()


@functools.cache
def kernel_sources() -> tuple[Path, ...]:
    """This module and every kernel module of :data:`_PACKAGES` (sorted, resolved)."""
    found = {Path(__file__).resolve()}
    for name in _PACKAGES:
        root = _package_dir(name)
        if root is not None:
            found.update(p.resolve() for p in root.rglob(f"*{KERNEL_SUFFIX}")
                         if "__pycache__" not in p.parts)
    return tuple(sorted(found))


@functools.cache
def sources_stamp() -> str:
    """SHA-256 (hex) of the names and contents of :func:`kernel_sources`: the stamp of
    every cached kernel."""
    digest = hashlib.sha256()
    for path in kernel_sources():
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


class _StampedBySources:
    """Locator mixin: the freshness stamp of a cached kernel is :func:`sources_stamp`, not
    the hash of its own file (numba's ``get_source_stamp``)."""

    def get_source_stamp(self) -> str:
        return sources_stamp()


class _UserProvidedLocator(_StampedBySources, UserProvidedCacheLocator):
    """``NUMBA_CACHE_DIR``."""


class _InTreeLocator(_StampedBySources, InTreeCacheLocator):
    """The module's ``__pycache__``."""


class _UserWideLocator(_StampedBySources, UserWideCacheLocator):
    """The user's cache directory."""


class _SourcesImpl(CompileResultCacheImpl):
    _locator_classes = (_UserProvidedLocator, _InTreeLocator, _UserWideLocator)  # numba's order


class _SourcesCache(FunctionCache):
    """Numba's per-function cache with the locators above."""

    _impl_class = _SourcesImpl


def cache_enabled() -> bool:
    """Whether the kernels made so far are cached on disk (``False`` once no cache
    directory was writable, and with ``NUMBA_DISABLE_JIT=1``)."""
    return _cache_usable and not config.DISABLE_JIT


def kernel(fn=None, **options):
    """``njit(error_model="numpy", **options)`` cached on disk under
    :func:`sources_stamp` (see the module docstring); ``@kernel`` or
    ``@kernel(inline="always")``.

    :raises ValueError: ``fn`` is not defined in a kernel module (its compiled code would
        escape the stamp).
    """
    global _cache_usable
    if fn is None:
        return lambda f: kernel(f, **options)
    source = Path(inspect.getfile(fn)).resolve()
    if source not in kernel_sources():
        raise ValueError(
            f"kernel {fn.__qualname__!r} is defined in {source}, which is not a kernel"
            f" module (a file named *{KERNEL_SUFFIX} in {' or '.join(_PACKAGES)}); the"
            " kernel cache's stamp covers only those")
    dispatcher = njit(error_model="numpy", **options)(fn)
    if config.DISABLE_JIT or not _cache_usable:
        return dispatcher
    try:
        # what Dispatcher.enable_caching() does, with the cache class above
        dispatcher._cache = _SourcesCache(dispatcher.py_func)
    except RuntimeError as exc:  # numba: "cannot cache function ...: no locator available"
        if "no locator available" not in str(exc):
            raise
        _cache_usable = False
        warnings.warn(
            "uav_timewindow_env: numba cannot cache the compiled kernels (the package"
            " directory, NUMBA_CACHE_DIR and the user cache directory are not writable);"
            " they compile at every start. Set NUMBA_CACHE_DIR to a writable directory.",
            RuntimeWarning, stacklevel=2,
        )
    return dispatcher
