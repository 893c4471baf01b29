"""The status messages a run's process sends the orchestrator: typed, one JSON object a line,
on a pipe of their own.

A run's process (the composed host, the plant's process of ``processes``, the in-process run,
the stand-alone recorder) writes each message as a line ``{"status": <kind>, <fields>}`` on the
file descriptor named by the environment variable :data:`STATUS_FD` (the orchestrator's pipe),
or on stdout when run by hand. Nothing else is written there, so whatever a node or a plug-in
law prints (on stdout or stderr, into the run's log) can never be taken for a status. The
orchestrator decodes each line with :func:`decode`, which checks it against the schema of its
kind and raises ValueError naming what is wrong.

=========  =========================================================================
kind       fields
=========  =========================================================================
ready      (none): the recorder is matched with every node it subscribes to
progress   ``t_ns`` (int, the last recorded /joint_states stamp), ``samples`` (int)
done       (none): every per-sample topic holds every sample
ended      ``node`` (str), ``reason`` (str: an ExitCode name in lower case, or a number),
           ``message`` (str): the node whose ending ended the run, and why; the last line
=========  =========================================================================
"""
from __future__ import annotations

import dataclasses
import json
import os
import sys
from dataclasses import dataclass
from typing import IO, Union

from graph_common import schema

#: The environment variable that names the status pipe's write end in a run's process.
STATUS_FD = "PUMA_PPC_STATUS_FD"


@dataclass(frozen=True)
class Ready:
    """The recorder is matched with every node it subscribes to: the plant may start."""


@dataclass(frozen=True)
class Progress:
    """How far the recording is: the last /joint_states stamp and the samples recorded."""

    t_ns: int
    samples: int


@dataclass(frozen=True)
class Done:
    """Every per-sample topic holds every sample."""


@dataclass(frozen=True)
class Ended:
    """The node whose ending ended the run, its exit reason and message."""

    node: str
    reason: str
    message: str = ""


Status = Union[Ready, Progress, Done, Ended]
KINDS: dict[str, type] = {"ready": Ready, "progress": Progress, "done": Done, "ended": Ended}
_NAMES = {cls: name for name, cls in KINDS.items()}


def encode(msg: Status) -> str:
    """The line of ``msg`` (without its newline)."""
    return json.dumps({"status": _NAMES[type(msg)], **dataclasses.asdict(msg)})


def decode(line: str) -> Status:
    """The status of one line; ValueError naming what is wrong with it."""
    try:
        doc = json.loads(line)
    except ValueError:
        raise ValueError(f"status line is not JSON: {line[:120]!r}") from None
    if not isinstance(doc, dict) or doc.get("status") not in KINDS:
        raise ValueError(f"status line names no known status ({sorted(KINDS)}): "
                         f"{line[:120]!r}")
    kind = doc.pop("status")
    try:
        return schema.from_dict(KINDS[kind], doc, f"status {kind}")  # type: ignore[return-value]
    except schema.SchemaError as err:
        raise ValueError(str(err)) from None


class StatusWriter:
    """Where a run's process sends its status: the pipe of :data:`STATUS_FD`, else stdout."""

    def __init__(self, out: IO[str] | None = None) -> None:
        fd = os.environ.get(STATUS_FD)
        if out is not None:
            self._out = out
        elif fd:
            self._out = os.fdopen(int(fd), "w", buffering=1, closefd=False)  # open till exit
        else:
            self._out = sys.stdout

    def send(self, msg: Status) -> None:
        """Write ``msg`` as one line, at once."""
        self._out.write(encode(msg) + "\n")
        self._out.flush()
