"""How a process that the orchestrator starts attaches to it (no rclpy).

The orchestrator starts its children from worker threads, where ``preexec_fn`` is not safe, so
a child does this itself, first thing: :func:`adopt_parent` restores SIGINT and SIGTERM to their
defaults (a shell's background job inherits SIGINT ignored, and the orchestrator stops its
children with SIGINT) and asks Linux for a signal when the parent dies, so that no node
outlives its orchestrator: SIGKILL while the process starts, SIGTERM once it has
(:func:`started`), which lets a host close its recording. The parent's pid comes in the
environment variable :data:`PARENT_PID`; a process started by hand, without it, is left as it
is. The orchestrator starts each child through this module (``python -m graph_common.process
MODULE ARGS…``, :func:`launch`) and spawns it with SIGINT and SIGTERM held
(:func:`signals_held`), so that this is done before the child can take a stop: a stop while
its interpreter starts, or during its imports (numba, rclpy take seconds on a loaded machine),
ends it as the signal's default does, never with a traceback.

Before any of that, a command makes sure the libraries that read their configuration from the
environment when they are imported can start (:func:`libraries_problem`, asked by
``scenarios.command.start``).
"""
from __future__ import annotations

import atexit
import contextlib
import ctypes
import faulthandler
import importlib
import os
import runpy
import signal
import sys
import typing

#: The environment variable holding the orchestrator's pid, for its children.
PARENT_PID = "PUMA_PPC_PARENT_PID"
_PR_SET_PDEATHSIG = 1
_PR_SET_CHILD_SUBREAPER = 36


def adopt_orphans() -> None:
    """Make this process the subreaper of everything below it (Linux): a process that one of
    its children started and that outlives its parent (a helper a plug-in law started in a
    session of its own) becomes this process's child instead of init's, so that the command
    can end it (``scenarios.command``); nothing elsewhere."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(_PR_SET_CHILD_SUBREAPER, 1)
    except (OSError, AttributeError):
        pass


def adopt_parent() -> None:
    """Default SIGINT / SIGTERM, and SIGKILL when the orchestrator of :data:`PARENT_PID` dies
    (Linux) until :func:`started`; if it has died already, that signal now. Nothing without
    :data:`PARENT_PID`. Python's faulthandler on stderr (the process's log) in any case: a
    crash names where it happened."""
    faulthandler.enable()
    if os.environ.get(PARENT_PID):
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        _on_parent_death(signal.SIGKILL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)    # held since the spawn


#: the signals a child is stopped with, held (blocked) from its spawn to :func:`adopt_parent`
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def signals_held():
    """Around the spawn of a child that :func:`launch` runs: SIGINT and SIGTERM blocked in the
    calling thread, whose signal mask the child inherits, so that a stop sent while the child's
    interpreter starts and imports this module stays pending until :func:`adopt_parent` has
    made it the default action (then it ends the child, never with a traceback)."""
    old = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


@contextlib.contextmanager
def spawning():
    """Around starting the workers of a ``multiprocessing`` pool (spawn context): the stop
    signals held as :func:`signals_held` holds them, a mask each worker inherits, so that a
    Ctrl-C to the process group while a worker's interpreter starts and imports its parent's
    main module (seconds on a loaded machine) never reaches it; its initializer
    :func:`worker_started` lets them in. multiprocessing's resource tracker is started first:
    starting it unblocks SIGINT and SIGTERM in the calling thread (bpo-33613), which would let
    them in here."""
    from multiprocessing import resource_tracker     # with a pool only: not at start-up
    resource_tracker.ensure_running()
    with signals_held():
        yield


def worker_started(interruptible: bool = False) -> None:
    """The initializer of a pool worker started in :func:`spawning`: a Ctrl-C that came while
    it started is dropped; from then on SIGINT is ignored (its parent stops the pool) or, when
    ``interruptible``, a KeyboardInterrupt as in any Python process; SIGTERM (a pool's
    terminate) ends it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)        # drops one pending, held or not
    if interruptible:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)


def killed_by(code: int) -> str | None:
    """'was killed by SIGKILL' for the return code of a process a signal ended (negative, as
    ``subprocess`` gives it), else None."""
    return f"was killed by {signal.Signals(-code).name}" if code < 0 else None


def started() -> None:
    """The process has started (its nodes are made, its kernels loaded): from now on the
    orchestrator's death sends SIGTERM, which its host handles by closing what it holds. Before,
    it is SIGKILL: a start-up stuck in a library's C code (where Python's own handlers never
    run) could otherwise outlive the orchestrator. Nothing without :data:`PARENT_PID`."""
    if os.environ.get(PARENT_PID):
        _on_parent_death(signal.SIGTERM)


def _on_parent_death(sig: int) -> None:
    """Ask Linux for ``sig`` when the parent of :data:`PARENT_PID` dies; ``sig`` now if it has
    died already."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(_PR_SET_PDEATHSIG, int(sig))
    except OSError:
        return
    if os.getppid() != int(os.environ[PARENT_PID]):   # it died before the request was made
        os.kill(os.getpid(), sig)


#: The libraries that read their configuration from the environment when they are imported,
#: with the prefixes of the variables each reads.
CONFIGURED_BY_ENVIRONMENT = {"numpy": ("NPY_", "OPENBLAS_", "OMP_", "MKL_"),
                             "numba": ("NUMBA_",)}


def environment_settings(prefixes: str | tuple[str, ...]) -> list[str]:
    """The environment variables whose names begin with one of ``prefixes``, as sorted
    ``NAME=value`` strings."""
    return [f"{k}={v}" for k, v in sorted(os.environ.items()) if k.startswith(prefixes)]


def libraries_problem() -> str | None:
    """What stops a library of :data:`CONFIGURED_BY_ENVIRONMENT` from being imported here
    (``NUMBA_NUM_THREADS=0``), in one line naming the library, its message and those of its
    variables that are set, with what to do; None when each is imported."""
    for name, prefixes in CONFIGURED_BY_ENVIRONMENT.items():
        try:
            importlib.import_module(name)
        except Exception as err:            # noqa: BLE001 (whatever its start-up raised)
            why = " ".join(f"{type(err).__name__}: {err}".split())
            set_ = environment_settings(prefixes)
            return f"{name} cannot start ({why})" + (
                f" with {' '.join(set_)}: unset or correct it" if set_
                else ": reinstall it (bash .ci/setup)")
    return None


def exit_now(code: int) -> typing.NoReturn:
    """End the process with ``code`` once its work is done, without the interpreter's teardown
    (freeing every module takes a loaded machine's second): the ``atexit`` functions run and
    the standard streams are flushed, then ``os._exit``; a thread still running is ended with
    the process, never waited for. Not for a process that holds DDS entities (their
    destructors release shared memory)."""
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError, AttributeError):
            pass
    os._exit(code)


def launch(argv: list[str]) -> None:
    """Run the module ``argv[0]`` as ``__main__`` with the arguments ``argv[1:]``, after
    :func:`adopt_parent`: what ``python -m graph_common.process MODULE ARGS…`` does."""
    if not argv:
        sys.exit("usage: python -m graph_common.process MODULE [ARGS...]")
    adopt_parent()
    sys.argv = list(argv)
    runpy.run_module(argv[0], run_name="__main__", alter_sys=True)


if __name__ == "__main__":
    launch(sys.argv[1:])
