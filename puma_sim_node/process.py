"""How a process that the orchestrator starts attaches to it (no rclpy).

The orchestrator starts its children from worker threads, where ``preexec_fn`` is not safe, so
a child does this itself, first thing: :func:`adopt_parent` restores SIGINT and SIGTERM to their
defaults (a shell's background job inherits SIGINT ignored, and the orchestrator stops its
children with SIGINT) and asks Linux for a signal when the parent dies, so that no node
outlives its orchestrator: SIGKILL while the process starts, SIGTERM once it has
(:func:`started`), which lets a host close its recording. The parent's pid comes in the
environment variable :data:`PARENT_PID`; a process started by hand, without it, is left as it
is.
"""
from __future__ import annotations

import ctypes
import faulthandler
import os
import signal

#: The environment variable holding the orchestrator's pid, for its children.
PARENT_PID = "PUMA_PPC_PARENT_PID"
_PR_SET_PDEATHSIG = 1


def adopt_parent() -> None:
    """Default SIGINT / SIGTERM, and SIGKILL when the orchestrator of :data:`PARENT_PID` dies
    (Linux) until :func:`started`; if it has died already, that signal now. Nothing without
    :data:`PARENT_PID`. Python's faulthandler on stderr (the process's log) in any case: a
    crash names where it happened."""
    faulthandler.enable()
    if not os.environ.get(PARENT_PID):
        return
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _on_parent_death(signal.SIGKILL)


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
