"""The one place that says how the float kernels are compiled.

``@jit`` is numba's ``njit`` with the on-disk cache on (compiled once per source version, then
loaded in every process) and without fast-math, so every kernel does IEEE double arithmetic in
the order written: compiled code and the same function run as plain Python
(``NUMBA_DISABLE_JIT=1``) give bit-identical results, which the tests check.
``jit_numpy_errors`` is the same with numpy's error model (x / 0 gives inf, no exception), for
code that must never raise inside a compiled loop. One rule keeps the two modes equal: numba
computes ``x ** 3`` as x*x*x where Python calls pow, so integer powers in kernels are written
as products (``c * c``) or as ``math.pow(x, 3.0)`` (libm's pow in both).

Cache and edits. numba keys a cached function on its own file only: after an edit of
``model.py``, a kernel of ``plant.py`` that calls into it would still load the machine code
compiled from the old model. So the cache lives in a folder named after a digest of every
source file of the three core packages (:func:`cache_dir`): any edit of any core file starts a
fresh cache, and nothing stale is ever loaded. Folders of other digests not used for a week are
removed.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import time
from pathlib import Path

from numba import njit
from numba.core import config

_ROOT = Path(__file__).resolve().parents[1]
CORE_PACKAGES = ("puma_sim_node", "ppc_controller_node", "fault_injector_node")


def source_digest(root: Path = _ROOT) -> str:
    """sha256 (16 hex digits) over the names and bytes of the core packages' ``*.py`` files."""
    h = hashlib.sha256()
    for pkg in CORE_PACKAGES:
        for p in sorted((root / pkg).glob("*.py")):
            h.update(f"{pkg}/{p.name}\0".encode())
            h.update(p.read_bytes())
    return h.hexdigest()[:16]


def cache_dir(root: Path = _ROOT) -> Path:
    """``<checkout>/.numba_cache/<digest>``, or under ``~/.cache/puma_ppc`` if the checkout is
    not writable; ``$NUMBA_CACHE_DIR/<digest>`` when that variable is set."""
    digest = source_digest(root)
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"]) / digest
    base = root / ".numba_cache"
    if not os.access(root, os.W_OK):
        base = Path.home() / ".cache" / "puma_ppc" / "numba"
    return base / digest


def _use(folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    os.utime(folder)                                  # in use: keeps it from being pruned
    week_ago = time.time() - 7 * 86400
    for other in folder.parent.iterdir():
        if other != folder and other.is_dir() and other.stat().st_mtime < week_ago:
            shutil.rmtree(other, ignore_errors=True)
    config.CACHE_DIR = str(folder)     # read when a cache=True function is decorated, below


_use(cache_dir())
jit = njit(cache=True)
jit_numpy_errors = njit(cache=True, error_model="numpy")


def floats3(v) -> tuple[float, float, float]:
    """A 3-vector as a tuple of Python floats: the kernels' argument type (an int or numpy
    scalar would make numba compile another specialisation)."""
    return (float(v[0]), float(v[1]), float(v[2]))
