"""Test set-up shared by every test module."""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _numba_cache_dir() -> Path:
    """A numba cache directory that changes whenever the package's source does.

    numba keys a cached kernel on the file that defines it, but the cone walker
    inlines beam models and integrators from other modules; after editing those,
    a cache in ``__pycache__`` would replay stale code.  Keying the directory on
    a digest of all sources makes every cached kernel current.  ``make`` exports
    the same variable for every target; this covers running pytest directly.
    """
    sources = sorted((ROOT / "sonarmap").rglob("*.py"))
    digest = hashlib.sha256(b"".join(p.read_bytes() for p in sources)).hexdigest()[:16]
    base = ROOT / ".numba-cache"
    if base.is_dir():
        for old in base.iterdir():
            if old.name != digest:
                shutil.rmtree(old, ignore_errors=True)
    return base / digest


if "NUMBA_CACHE_DIR" not in os.environ:
    os.environ["NUMBA_CACHE_DIR"] = str(_numba_cache_dir())
