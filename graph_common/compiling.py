"""The one place that says how the float kernels are compiled, and where their cache lives.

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
compiled from the old model. So the cache lives in a folder named after a digest of the
kernels' sources (:func:`cache_dir`, :func:`kernel_sources`): every module that compiles a
kernel and every module of the project those import. An edit of any of them starts a fresh
cache, and nothing stale is ever loaded; an edit elsewhere (the MCAP writer, the harness)
compiles nothing.

Importing this module only points numba at that folder (numba creates it as it loads). The
housekeeping is an explicit call from the entry points, :func:`prepare_cache`: it marks the
folder as the project's and removes the project's own folders of other digests that have not
been used for a week, and only inside the project's default cache root; under a user-set
``NUMBA_CACHE_DIR`` nothing is ever removed.

Compilation never happens inside the lock-step protocol: every process loads (or, the first
time, compiles) the kernels it needs before it takes part in the graph (the cores'
``warm_up`` methods); :func:`compiled_count` tells whether a warm-up had to compile.
"""
from __future__ import annotations

import hashlib
import os
import re
import shutil
import time
from pathlib import Path

import numpy as np
from numba import njit, types
from numba.core import config
from graph_common.conventions import disk_full

_ROOT = Path(__file__).resolve().parents[1]
#: Where the kernels may be: the sources read to find them (:func:`kernel_sources`).
CORE_SOURCES = ("graph_common/*.py", "graph_common/formats/*.py", "puma_sim_node/*.py",
                "ppc_controller_node/*.py", "fault_injector_node/*.py", "scenarios/backends/_loop.py",
                "scenarios/backends/continuous.py")
#: The project's packages, whose modules the kernels' modules may import.
_PACKAGES = ("graph_common", "puma_sim_node", "ppc_controller_node", "fault_injector_node", "scenarios")
#: A module that compiles a kernel: it uses a decorator of this module (a mention in prose
#: counts too: a module too many costs a compilation, never a stale kernel).
_COMPILES = re.compile(r"@(?:compiling\.)?jit|\bjit(?:_numpy_errors|_nogil|_shared)?\(")
#: An import of a project module, at a module's top or inside a function.
_IMPORTS = re.compile(r"^[ \t]*(?:from[ \t]+([\w.]+)[ \t]+import[ \t]+(\([^)]*\)|[^\n#]+)"
                      r"|import[ \t]+([\w.]+))", re.M)
#: The file that marks a digest folder as created by this project (only such are pruned).
MARKER = "puma-ppc-kernel-cache"
PRUNE_AFTER_S = 7 * 86400
_KERNELS: list = []


def _module_file(root: Path, name: str) -> Path | None:
    base = os.path.join(root, *name.split("."))
    for f in (base + ".py", os.path.join(base, "__init__.py")):
        if os.path.isfile(f):
            return Path(f)
    return None


def kernel_sources(root: Path = _ROOT) -> list[Path]:
    """The files a compiled kernel may depend on, under the checkout ``root``: every module of
    :data:`CORE_SOURCES` that compiles one (uses ``jit``, ``jit_numpy_errors``, ``jit_nogil``
    or ``jit_shared``; the compiled loop), and every module of the project they import, at the
    top or in a function, directly or not (the constants, types and functions a kernel reads).
    Sorted; a module that no kernel reaches (the MCAP writer, the process helpers) is not
    among them."""
    texts = {p: p.read_text() for pattern in CORE_SOURCES for p in root.glob(pattern)}
    found = {p for p, text in texts.items()
             if p.name != "compiling.py" and "jit" in text and _COMPILES.search(text)}
    todo = list(found)
    while todo:
        p = todo.pop()
        text = texts[p] if p in texts else p.read_text()
        for m in _IMPORTS.finditer(text):
            names = [m.group(3)] if m.group(3) else [
                m.group(1), *(f"{m.group(1)}.{n.strip()}" for n in
                              m.group(2).replace("(", "").replace(")", "").split(",") if n.strip())]
            for name in names:
                if name.split(".")[0] not in _PACKAGES:
                    continue
                f = _module_file(root, name)
                if f is not None and f not in found:
                    found.add(f)
                    todo.append(f)
    return sorted(found)


def source_digest(root: Path = _ROOT) -> str:
    """sha256 (16 hex digits) over the names and bytes of :func:`kernel_sources` under root."""
    h = hashlib.sha256()
    for p in kernel_sources(root):
        h.update(f"{p.relative_to(root)}\0".encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def _default_root(root: Path = _ROOT) -> Path:
    if os.access(root, os.W_OK):
        return root / ".numba_cache"
    return Path.home() / ".cache" / "puma_ppc" / "numba"


def cache_dir(root: Path = _ROOT) -> Path:
    """``<checkout>/.numba_cache/<digest>`` (checkout = root), or under
    ``~/.cache/puma_ppc/numba`` if the checkout is not writable; ``$NUMBA_CACHE_DIR/<digest>``
    when that variable is set."""
    user = os.environ.get("NUMBA_CACHE_DIR")
    return (Path(user) if user else _default_root(root)) / source_digest(root)


def prepare_cache(folder: Path | None = None, now: float | None = None) -> list[Path]:
    """Mark ``folder`` (default: the cache in use) as in use, and remove the project's own
    digest folders beside it that have not been used for :data:`PRUNE_AFTER_S`; only in the
    project's default root, never under a user-set ``NUMBA_CACHE_DIR``. ``now`` (default: the
    clock) is the time ages are measured from. Returns what it removed."""
    folder = Path(config.CACHE_DIR) if folder is None else folder
    folder.mkdir(parents=True, exist_ok=True)
    marker = folder / MARKER
    marker.write_text("kernel cache of puma-ppc; the folder is removed after a week unused\n")
    if os.environ.get("NUMBA_CACHE_DIR") or folder.parent != _default_root():
        return []
    cutoff = (time.time() if now is None else now) - PRUNE_AFTER_S
    removed = []
    for other in folder.parent.iterdir():
        mark = other / MARKER
        if other != folder and mark.is_file() and mark.stat().st_mtime < cutoff:
            shutil.rmtree(other, ignore_errors=True)
            removed.append(other)
    return removed


#: Free space [bytes] the kernel cache's disk must have for a first compilation.
CACHE_FREE_BYTES = 100 * 2 ** 20


def cache_problem(folder: Path | None = None) -> str | None:
    """What makes the kernel cache folder (default: the one in use) unusable, in one line
    with what to do, or None: it cannot be made or written, or its disk is (nearly) full."""
    folder = Path(config.CACHE_DIR) if folder is None else folder
    where = ("NUMBA_CACHE_DIR" if os.environ.get("NUMBA_CACHE_DIR") else "the kernel cache")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        return (f"{where} {folder}: cannot be made ({err.strerror or err}): point "
                f"NUMBA_CACHE_DIR at a writable folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        return f"{where} {folder}: not writable: point NUMBA_CACHE_DIR at a writable folder"
    free = shutil.disk_usage(folder).free
    if free < CACHE_FREE_BYTES:
        return (f"{where} {folder}: its disk has {free / 2 ** 20:.0f} MiB free, "
                f"{CACHE_FREE_BYTES / 2 ** 20:.0f} MiB are needed: free some space or point "
                f"NUMBA_CACHE_DIR at another disk")
    return None


class CacheFull(Exception):
    """The kernel cache could not take a compiled kernel for want of space (its disk filled,
    a quota, the file size limit); its message is one line with what to do."""


def cache_full(err: BaseException, folder: Path | None = None) -> CacheFull | None:
    """``err``, raised while kernels were loaded or compiled, as the :class:`CacheFull` of a
    cache write that failed for want of space (:func:`graph_common.conventions.disk_full`),
    or None; ``folder``: the cache it names (default: the one in use)."""
    if not disk_full(err):
        return None
    folder = Path(config.CACHE_DIR) if folder is None else folder
    return CacheFull(f"the kernel cache {folder}: a compiled kernel could not be saved "
                     f"({err.strerror}): free some space, raise the file size limit (ulimit -f) "
                     f"or point NUMBA_CACHE_DIR at another disk")


def is_cache_damage(err: BaseException) -> bool:
    """Whether ``err`` was raised while numba read a file of the kernel cache (an entry cut
    short by a full disk or a crash): then the entry is to be compiled again."""
    tb = err.__traceback__
    while tb is not None:
        if tb.tb_frame.f_code.co_filename.endswith(os.path.join("numba", "core", "caching.py")):
            return True
        tb = tb.tb_next
    return False


def clear_cache(folder: Path | None = None) -> None:
    """Remove every compiled kernel of the cache folder in use (its files, not the folder):
    the next load compiles them again."""
    folder = Path(config.CACHE_DIR) if folder is None else folder
    for p in folder.rglob("*"):
        if p.is_file() and p.suffix in (".nbi", ".nbc"):
            p.unlink(missing_ok=True)


def has_compiled_code() -> bool:
    """Whether the cache folder in use holds any compiled kernel yet (a first run has none)."""
    folder = Path(config.CACHE_DIR)
    return folder.is_dir() and any(folder.rglob("*.nbi"))


def compiled_count() -> int:
    """How many kernel specialisations this process compiled (not loaded from the cache)."""
    return sum(sum(d.stats.cache_misses.values()) for d in _KERNELS if hasattr(d, "stats"))


config.CACHE_DIR = str(cache_dir())    # read when a cache=True function is decorated, below


def _registered(decorate, what: str):
    def register(f):
        d = decorate(f)
        _KERNELS.append(d)
        return d
    register.__doc__ = (f"Compile ``f`` {what} (numba ``njit``, on-disk cache, no fast-math) "
                        f"and register it for :func:`compiled_count`.")
    return register


jit = _registered(njit(cache=True), "with Python's error model")
jit_numpy_errors = _registered(njit(cache=True, error_model="numpy"),
                               "with numpy's error model (x / 0 gives inf, never raises)")
jit_nogil = _registered(njit(cache=True, nogil=True),
                        "with Python's error model, releasing the GIL while it runs (a "
                        "closed loop: a recording thread compresses meanwhile)")


def jit_shared(f):
    """Compile ``f`` as :data:`jit` does but without an on-disk cache of its own: for a
    function that users' kernels call with types of their own modules (a law's diagnostics).
    A cache of ``f`` would name those types in its index, which a process without the user's
    module cannot load; compiled into each caller (whose own cache holds it), it needs none."""
    d = njit(cache=False)(f)
    _KERNELS.append(d)
    return d


def floats3(v) -> tuple[float, float, float]:
    """The 3-vector v as a tuple of Python floats: the kernels' argument type (an int or numpy
    scalar would make numba compile another specialisation)."""
    return (float(v[0]), float(v[1]), float(v[2]))


class Direct:
    """A kernel called per sample from Python, without numba's dispatch: the compiled entry
    point of the specialisation its arguments had the last time (about 4 us less a call for a
    kernel of NamedTuple arguments, where the dispatcher types every field of every argument).

    An entry point raises TypeError on a scalar or tuple argument that does not fit its
    signature, but unboxes any array as the signature's array, whatever its shape, dtype or
    strides; so each array argument is checked here against the specialisation's (its ndim,
    dtype, and C-contiguity where the signature's layout is C). A call that does not fit goes
    through the dispatcher (which may compile another specialisation), whose entry point is
    used from then on. The kernels are pure, so a call repeated that way gives the same
    result. Under ``NUMBA_DISABLE_JIT`` (a plain function) every call is the function's."""

    __slots__ = ("_dispatcher", "_entry", "_arrays")

    def __init__(self, dispatcher) -> None:
        self._dispatcher = dispatcher
        self._entry = None
        self._arrays: tuple = ()

    def _fits(self, args) -> bool:
        for i, ndim, dtype, contiguous in self._arrays:
            a = args[i]
            if not (isinstance(a, np.ndarray) and a.ndim == ndim and a.dtype == dtype
                    and (a.flags.c_contiguous or not contiguous)):
                return False
        return True

    def __call__(self, *args):
        entry = self._entry
        if entry is not None and (not self._arrays or self._fits(args)):
            try:
                return entry(*args)
            except TypeError:
                pass
        out = self._dispatcher(*args)
        overloads = getattr(self._dispatcher, "overloads", None)
        if overloads:
            sig = tuple(self._dispatcher.typeof_pyval(a) for a in args)
            cres = overloads.get(sig)
            self._entry = None if cres is None else cres.entry_point
            self._arrays = tuple((i, t.ndim, np.dtype(str(t.dtype)), t.layout == "C")
                                 for i, t in enumerate(sig) if isinstance(t, types.Array))
        return out
