"""How a process that the orchestrator starts attaches to it (no rclpy).

The orchestrator starts its children from worker threads, where ``preexec_fn`` is not safe, so
a child does this itself, first thing: :func:`adopt_parent` restores SIGINT and SIGTERM to their
defaults (a shell's background job inherits SIGINT ignored, and the orchestrator stops its
children with SIGINT) and asks Linux for SIGTERM when the parent dies, so that no node outlives
its orchestrator. The parent's pid comes in the environment variable :data:`PARENT_PID`; a
process started by hand, without it, is left as it is.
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
    """Default SIGINT / SIGTERM, and SIGTERM when the orchestrator of :data:`PARENT_PID` dies
    (Linux); if it has died already, SIGTERM now. Nothing without :data:`PARENT_PID`. Python's
    faulthandler on stderr (the process's log) in any case: a crash names where it happened."""
    faulthandler.enable()
    parent = os.environ.get(PARENT_PID)
    if not parent:
        return
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        return
    if os.getppid() != int(parent):    # the parent died before the request was made
        os.kill(os.getpid(), signal.SIGTERM)
