"""What every process that holds a run's recording shares (the composed host and the plant's
process of ``processes``, the in-process run, the stand-alone recorder): attaching to the
orchestrator, the status pipe, the last status and the exit code of an ending, a full disk
as an ending, a plug-in law that hangs while it is made, and the signals during the close.

Each host's ``main`` reads its :class:`RunSpec` (what the orchestrator wrote for the run, read
once), opens its recording, runs, and ends through one :class:`RunHost`: the ending's
vocabulary is :class:`~graph_common.conventions.ExitCode` (the exit code and the
reason of the :class:`~scenarios.backends.status.Ended` status) and
:class:`~graph_common.conventions.Outcome` (the recording's status), nothing else.
"""
from __future__ import annotations

import dataclasses
import json
import signal
import socket
import sys
import threading
from collections.abc import Callable
from pathlib import Path

from graph_common import schema
from graph_common.conventions import (HELD_BY, SAY_HOLDERS, STOP_FAILED, ExitCode, disk_full,
                                      disk_full_message)
from graph_common.process import adopt_parent
from ppc_controller_node.plugin import ON_START_HANG
from scenarios.backends.status import Ended, StatusWriter


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One run of one controller as the orchestrator hands it to the process that holds the
    run's recording (``logs/<law>/run.json``): written once by :meth:`write`, read once by
    :meth:`read`, every value typed (:mod:`graph_common.schema`)."""

    controller: str              # the law, as the scenario names it
    output: str                  # the recording's path
    samples: int                 # samples of the run
    measured: bool               # the run has sensor faults: /measured_joint_states is recorded
    metadata: dict[str, dict]    # the recording's metadata documents: scenario (the one
    #                              controller's Resolved.record()), versions
    live: int | None = None      # serve the run to Foxglove on this port
    live_fd: int | None = None   # the port's listening socket, inherited (None: bind it)
    rtf: float = 0.0             # pace to this real-time factor (0: unpaced)

    def live_server(self):
        """The run's live view (:class:`~scenarios.recording.live.LiveServer` on
        :attr:`live`, serving the recorded topics), or None for a run without one."""
        if self.live is None:
            return None
        # the live server (websockets) is loaded only for a live run
        from scenarios.recording.live import LiveServer
        from scenarios.recording.mcap_io import recorded_topics
        sock = None if self.live_fd is None else socket.socket(fileno=self.live_fd)
        return LiveServer(self.live, recorded_topics(self.measured), sock=sock)

    def write(self, path: Path) -> Path:
        """The spec as JSON at ``path``; returns it."""
        path.write_text(json.dumps(dataclasses.asdict(self)))
        return path

    @classmethod
    def read(cls, path: str | Path) -> RunSpec:
        """The spec of ``path``; SchemaError naming the field of one that is not one."""
        try:
            data = json.loads(Path(path).read_text())
        except ValueError as err:
            raise schema.SchemaError(f"{path}: not a run spec ({err})") from None
        if not isinstance(data, dict):
            raise schema.SchemaError(f"{path}: not a run spec (a mapping expected)")
        return schema.from_dict(cls, data, str(path))  # type: ignore[return-value]


def say_holders(*_) -> None:
    """One line on stderr (the host's log) per thread that keeps this process from exiting
    (alive, not a daemon, not the main one): :data:`~graph_common.conventions.HELD_BY`, its
    name, and what it runs (its innermost frame outside the threading module, or its
    target)."""
    frames = sys._current_frames()
    for t in threading.enumerate():
        if t is threading.main_thread() or t.daemon:
            continue
        frame, where = frames.get(t.ident), ""
        while frame is not None:
            code = frame.f_code
            if not code.co_filename.endswith("threading.py"):
                where = f"at {code.co_filename}:{frame.f_lineno} in {code.co_name}"
                break
            frame = frame.f_back
        if not where:
            target = getattr(t, "_target", None)          # threading.Thread's own field
            name = ".".join(x for x in (getattr(target, "__module__", None),
                                        getattr(target, "__qualname__", None)) if x)
            where = f"running {name or repr(target)}"
        print(f"{HELD_BY}{t.name!r} (not a daemon, {where})", file=sys.stderr, flush=True)


class RunHost:
    """One run process's ending: :meth:`ended` says it once on the status pipe and gives the
    exit code. Made first thing in a host's ``main`` (it adopts the orchestrator as parent:
    :func:`~graph_common.process.adopt_parent`)."""

    def __init__(self, output: str, status: StatusWriter | None = None) -> None:
        adopt_parent()
        self.output = output
        self.status = status or StatusWriter()
        signal.signal(SAY_HOLDERS, say_holders)

    def ended(self, node: str, code: int, message: str) -> int:
        """The last status of this process: the node whose ending ended the run, why
        (:attr:`ExitCode.reason`, or the number), and the message; returns ``code``."""
        self.status.send(Ended(node, ExitCode.reason_of(code), message))
        return int(code)

    def disk_full(self, err: OSError) -> int:
        """``err`` ended the run because the recording's disk is full (re-raised otherwise):
        said as the recorder's ending; the exit code."""
        if not disk_full(err):
            raise err
        return self.ended("recorder", ExitCode.DISK_FULL, disk_full_message(self.output, err))

    def law_hang_ends_the_run(self) -> None:
        """A plug-in law that hangs while it is imported or made ends the run as the
        controller's law error (:data:`~ppc_controller_node.plugin.ON_START_HANG`)."""
        ON_START_HANG.append(lambda message: self.ended("ppc_controller", ExitCode.LAW_ERROR,
                                                        message))

    @staticmethod
    def on_stop(stop: Callable[[], None], fail: Callable[[], None]) -> None:
        """SIGINT and SIGTERM call ``stop``, :data:`~graph_common.conventions.STOP_FAILED`
        (the orchestrator: the run failed in another of its processes) calls ``fail``; Python
        runs them between two callbacks or writes, never inside one."""
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop())
        signal.signal(STOP_FAILED, lambda *_: fail())

    @staticmethod
    def hold_signals() -> None:
        """From now on SIGINT and SIGTERM are ignored: a second one must not cut the close."""
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)

    @staticmethod
    def law_error(err) -> None:
        """A plug-in law's failure (a :class:`~ppc_controller_node.plugin.LawError`): its
        traceback and message to the log (stderr), as the controller node writes them."""
        print(f"{err.details}{err}", file=sys.stderr, flush=True)
