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
import sys
from collections.abc import Callable
from pathlib import Path

from graph_common import schema
from graph_common.conventions import STOP_FAILED, ExitCode, disk_full, disk_full_message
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
    rtf: float = 0.0             # pace to this real-time factor (0: unpaced)

    def live_server(self):
        """The run's live view (:class:`~scenarios.recording.live.LiveServer` on
        :attr:`live`, serving the recorded topics), or None for a run without one."""
        if self.live is None:
            return None
        # the live server (websockets) is loaded only for a live run
        from scenarios.recording.live import LiveServer
        from scenarios.recording.mcap_io import recorded_topics
        return LiveServer(self.live, recorded_topics(self.measured))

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
