"""What every process that holds a run's recording shares (the composed host and the plant's
process of ``processes``, the in-process run, the stand-alone recorder): attaching to the
orchestrator, the status pipe, the last status and the exit code of an ending, a full disk
as an ending, a plug-in law that hangs while it is made, and the signals during the close.

Each host's ``main`` opens its recording, runs, and ends through one :class:`RunHost`: the
ending's vocabulary is :class:`~graph_common.conventions.ExitCode` (the exit code and the
reason of the :class:`~scenarios.backends.status.Ended` status) and
:class:`~graph_common.conventions.Outcome` (the recording's status), nothing else.
"""
from __future__ import annotations

import signal
import sys

from ppc_controller_node.plugin import ON_START_HANG
from graph_common.conventions import ExitCode, disk_full, disk_full_message
from graph_common.process import adopt_parent
from scenarios.backends.status import Ended, StatusWriter


class RunHost:
    """One run process's ending: :meth:`ended` says it once on the status pipe and gives the
    exit code. Made first thing in a host's ``main`` (it adopts the orchestrator as parent:
    :func:`~graph_common.process.adopt_parent`)."""

    def __init__(self, output: str, status: StatusWriter | None = None) -> None:
        adopt_parent()
        self.output = output
        self.status = status or StatusWriter()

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
    def hold_signals() -> None:
        """From now on SIGINT and SIGTERM are ignored: a second one must not cut the close."""
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)

    @staticmethod
    def law_error(err) -> None:
        """A plug-in law's failure (a :class:`~ppc_controller_node.plugin.LawError`): its
        traceback and message to the log (stderr), as the controller node writes them."""
        print(f"{err.details}{err}", file=sys.stderr, flush=True)
