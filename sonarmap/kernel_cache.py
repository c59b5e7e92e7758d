"""numba's on-disk cache for kernels that inline code from other files of the package.

numba keys a cached kernel on the file that defines it, so it would replay the cone walker
(:mod:`sonarmap.sweep`) after an edit of the beam models or integrators it inlines.
:func:`cached_kernel` caches such kernels in a directory named after a digest of every
source file of the package, and the directories of earlier sources are removed once stale.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import shutil
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numba


@functools.cache
def _sources_digest(package: Path) -> str:
    """A digest of every source file of the package (read once per process)."""
    digest = hashlib.sha256()
    for source in sorted(package.rglob("*.py")):
        digest.update(source.read_bytes())
    return digest.hexdigest()[:16]


WALKER_CACHE_PREFIX = "sonarmap-walker-"
STALE_AFTER_S = 3600.0


def _remove_stale_walkers(pycache: Path) -> None:
    """Remove the walkers compiled for earlier sources of this package (an upgrade, or every edit
    of a working copy, leaves one more directory of them in its ``__pycache__``), best effort.

    Only the package's own ``__pycache__``: a directory given as ``$NUMBA_CACHE_DIR``, or the
    temporary one, may be shared with other installations, whose walkers are theirs to keep.
    A directory changed in the last :data:`STALE_AFTER_S` is left: a process started before
    the sources changed may still be writing its walker there.
    """
    now = time.time()
    for stale in pycache.glob(f"{WALKER_CACHE_PREFIX}*"):
        with contextlib.suppress(OSError):
            if now - stale.stat().st_mtime > STALE_AFTER_S:
                shutil.rmtree(stale, ignore_errors=True)


@contextlib.contextmanager
def _kernel_cache_dir() -> Iterator[None]:
    """Make numba cache the kernels decorated meanwhile in a directory named after the
    package's sources.

    numba reads its cache directory when a function is decorated, so setting it around the
    decoration affects only those kernels: under ``$NUMBA_CACHE_DIR`` if set, else the
    package's ``__pycache__`` if writable, else the system's temporary directory.
    """
    package = Path(__file__).resolve().parent
    digest = _sources_digest(package)
    base = os.environ.get("NUMBA_CACHE_DIR") or str(package / "__pycache__")
    if not (os.environ.get("NUMBA_CACHE_DIR") or os.access(package, os.W_OK)):
        base = os.path.join(tempfile.gettempdir(), "sonarmap-numba-cache")
    settings: Any = numba.config
    previous = settings.CACHE_DIR
    settings.CACHE_DIR = os.path.join(base, f"{WALKER_CACHE_PREFIX}{digest}")
    if base == str(package / "__pycache__") and not os.path.isdir(settings.CACHE_DIR):
        _remove_stale_walkers(Path(base))
    try:
        yield
    finally:
        settings.CACHE_DIR = previous


def cached_kernel(**options: Any) -> Callable[[Callable[..., Any]], Any]:
    """``numba.njit(cache=True, **options)`` with the walker's cache directory, named after the
    package's sources (:func:`_kernel_cache_dir`): for compiled code that inlines functions of
    other files, whose edits numba's own cache would not see."""
    def decorate(function: Callable[..., Any]) -> Any:
        with _kernel_cache_dir():
            return numba.njit(cache=True, **options)(function)
    return decorate
