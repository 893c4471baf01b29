"""MCAP in the ROS 2 profile, the way rosbag2 writes it, and fast reading of JointState tapes.

Writing takes already-serialized CDR payloads (from a raw rclpy subscription or from
``rclpy.serialization.serialize_message``), so every backend stores byte-identical messages; the
file is written by the lean :class:`scenarios.recording._mcap_writer.McapWriter` and read back by the mcap
library (tests).
"""
from __future__ import annotations

import json
import os
import re
import struct
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import numpy as np
from mcap.reader import make_reader


from puma_sim_node import conventions as rc
from puma_sim_node.cdr import (decode_joint_state, joint_state_layout, row_stamps, stamp_ns,
                               template_rows)
from scenarios.recording._mcap_writer import (MESSAGE_HEADER_SIZE, McapWriter, chunk_body,
                                              parse_chunk)

SEPARATOR = "=" * 80

#: Samples an :meth:`McapSink.appender` group keeps in memory before it writes them (0.4 s of
#: simulation at 5 kHz; a process killed outright loses at most these and the writer's queue).
APPEND_BLOCK = 2000

#: Every topic the project records, with its type and QoS.
PROJECT_TOPICS: dict[str, tuple[str, str]] = {
    rc.TOPIC_CLOCK: ("rosgraph_msgs/msg/Clock", "lockstep"),
    rc.TOPIC_JOINT_STATES: ("sensor_msgs/msg/JointState", "lockstep"),
    rc.TOPIC_MEASURED_STATES: ("sensor_msgs/msg/JointState", "measured"),
    rc.TOPIC_EFFORT_COMMAND: ("sensor_msgs/msg/JointState", "lockstep"),
    rc.TOPIC_APPLIED_EFFORT: ("sensor_msgs/msg/JointState", "lockstep"),
    rc.TOPIC_REFERENCE: ("sensor_msgs/msg/JointState", "lockstep"),
    rc.TOPIC_CONTROLLER_DIAGNOSTICS: ("sensor_msgs/msg/JointState", "lockstep"),
    rc.TOPIC_FAULT_STATE: ("sensor_msgs/msg/JointState", "lockstep"),
    rc.TOPIC_INERTIAL_PARAMETERS: ("std_msgs/msg/String", "latched"),
    rc.TOPIC_ROBOT_DESCRIPTION: ("std_msgs/msg/String", "latched"),
    rc.TOPIC_ARM_MARKERS: ("visualization_msgs/msg/MarkerArray", "decimated"),
    rc.TOPIC_REFERENCE_MARKERS: ("visualization_msgs/msg/MarkerArray", "decimated"),
    rc.TOPIC_PARAMETER_EVENTS: ("rcl_interfaces/msg/ParameterEvent", "events"),
}
#: QoS of each kind of topic: "decimated" topics (a message every 20 ms of simulation time,
#: not every sample) and the "measured" one (per sample, in a run with sensor faults only)
#: travel like the lock-step ones.
KIND_QOS = {"lockstep": "lockstep", "decimated": "lockstep", "measured": "lockstep",
            "latched": "latched", "events": "events"}
def run_topics(measured: bool) -> dict[str, tuple[str, str]]:
    """The topics of a run: every project topic, /measured_joint_states only in a run with
    sensor faults (``measured``)."""
    return {t: v for t, v in PROJECT_TOPICS.items() if measured or v[1] != "measured"}


def per_sample_topics(measured: bool) -> list[str]:
    """The topics with exactly one message per sample in a run (``measured``: see
    :func:`run_topics`)."""
    return [t for t, (_, q) in run_topics(measured).items() if q in ("lockstep", "measured")]


#: Topics with exactly one message per sample in every run.
PER_SAMPLE_TOPICS = per_sample_topics(False)


_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
               "int32", "uint32", "int64", "uint64", "string", "wstring"}


def _msg_file(full_type: str) -> Path:
    """The installed .msg file: under $AMENT_PREFIX_PATH, or the environment's share/ (wheels)."""
    pkg, _, name = full_type.split("/")
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for prefix in prefixes + [sys.prefix]:
        candidate = Path(prefix) / "share" / pkg / "msg" / f"{name}.msg"
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f"no definition of {full_type} under {prefixes + [sys.prefix]}")


def _dependencies(pkg: str, text: str) -> list[str]:
    deps = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        base = re.sub(r"\[.*?\]|<=\d+", "", line.split()[0])
        if base in _PRIMITIVES or "=" in line.split()[1:2]:
            continue
        full = base if "/" in base else f"{pkg}/{base}"
        deps.append(full.replace("/", "/msg/", 1) if full.count("/") == 1 else full)
    return deps


def message_definition(full_type: str) -> str:
    """Full ``ros2msg`` text of ``pkg/msg/Type``: its .msg, then each dependency once, depth first."""
    seen: list[str] = []

    def visit(t: str) -> None:
        for d in _dependencies(t.split("/")[0], _msg_file(t).read_text()):
            if d not in seen:
                seen.append(d)
                visit(d)

    visit(full_type)
    parts = [_msg_file(full_type).read_text()]
    for d in seen:
        parts.append(f"{SEPARATOR}\nMSG: {d.replace('/msg/', '/')}\n{_msg_file(d).read_text()}")
    return "\n".join(parts)


def qos_yaml(kind: str) -> str:
    """``offered_qos_profiles`` in the Jazzy rosbag2 style for our two QoS profiles."""
    q = rc.QOS[KIND_QOS[kind]]
    inf = "\n    sec: 9223372036\n    nsec: 854775807"
    return (f"- history: {q['history']}\n  depth: {q['depth']}\n"
            f"  reliability: {q['reliability']}\n"
            f"  durability: {q['durability']}\n"
            f"  deadline:{inf}\n  lifespan:{inf}\n  liveliness: automatic\n"
            f"  liveliness_lease_duration:{inf}\n  avoid_ros_namespace_conventions: false")


class McapSink:
    """An MCAP writer with one channel per project topic; ``finish`` closes it properly."""

    def __init__(self, output: str | Path | IO[bytes], topics: dict[str, tuple[str, str]] = PROJECT_TOPICS,
                 library: str = "puma-ppc") -> None:
        self._file = open(output, "wb") if isinstance(output, (str, Path)) else None
        self._writer = McapWriter(self._file or output, profile="ros2", library=library)
        schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        for topic, (full_type, qos) in topics.items():
            if full_type not in schemas:
                schemas[full_type] = self._writer.register_schema(
                    full_type, "ros2msg", message_definition(full_type).encode())
            self.channels[topic] = self._writer.register_channel(
                topic, "cdr", schemas[full_type], {"offered_qos_profiles": qos_yaml(qos)})
            self.counts[topic] = 0
        self._closed = False
        #: a :class:`scenarios.recording.live.LiveServer` that gets every message too, or None
        self.live = None
        self._pending: dict[str, list[bytes]] = {}

    def write(self, topic: str, cdr: bytes, t_ns: int) -> None:
        """Store one serialized message at sim time t_ns (log and publish time)."""
        self._writer.add_message(self.channels[topic], t_ns, t_ns, self._handed(topic), cdr)
        self.counts[topic] += 1
        if self.live is not None:
            self.live.write(topic, cdr, t_ns)

    def appender(self, topic: str):
        """A function that stores one message of ``topic`` per call, stamped by its own first
        field (a Header or a Time), for a host that records the messages it publishes as it
        publishes them, one per sample on each such topic. The messages wait in memory and
        the samples every such topic has are written as one block (:meth:`write_block`: one
        compiled pass and one writer-thread task, not a Python record per message, which is
        most of what recording costs) once one of them holds :data:`APPEND_BLOCK`;
        ``counts`` includes the waiting messages, and :meth:`flush` (also called by
        :meth:`finish`) writes them all. With a live view each message is written at once."""
        if self.live is not None:
            return lambda cdr: self.write(topic, cdr, stamp_ns(cdr))
        pending = self._pending.setdefault(topic, [])
        counts, block = self.counts, APPEND_BLOCK

        def append(cdr: bytes) -> None:
            pending.append(cdr)
            counts[topic] += 1
            if len(pending) >= block:
                self.flush(whole_samples=True)
        return append

    def flush(self, whole_samples: bool = False) -> None:
        """Write the messages the appenders keep. ``whole_samples``: only the samples every
        appended topic has, as one block (if each topic's messages have one size and the
        samples' stamps agree; else every waiting message, one by one in the order of their
        stamps); else every waiting message."""
        group = [t for t in self.channels if t in self._pending]
        m = min((len(self._pending[t]) for t in group), default=0)
        if whole_samples and m:
            rows = []
            for t in group:
                sizes = {len(c) for c in self._pending[t][:m]}
                if len(sizes) != 1:
                    break
                rows.append(np.frombuffer(b"".join(self._pending[t][:m]),
                                          dtype=np.uint8).reshape(m, sizes.pop()))
            if len(rows) == len(group):
                stamps = [row_stamps(r) for r in rows]
                if all(np.array_equal(stamps[0], x) for x in stamps[1:]):
                    self._write_rows(group, rows, stamps[0])
                    for t in group:
                        del self._pending[t][:m]
                    return
        waiting = sorted(((stamp_ns(c), i, t, c) for t in group
                          for i, c in enumerate(self._pending[t])), key=lambda w: w[:2])
        for t in group:
            self.counts[t] -= len(self._pending[t])
            self._pending[t].clear()
        for t_ns, _, t, c in waiting:
            self.write(t, c, t_ns)

    def _handed(self, topic: str) -> int:
        """Messages of ``topic`` handed to the writer so far: the next one's sequence number
        (``counts`` less what the appenders keep)."""
        return self.counts[topic] - len(self._pending.get(topic, ()))

    def _write_rows(self, topics: list[str], payloads: list[np.ndarray],
                    t_ns: np.ndarray) -> None:
        self._writer.add_block([self.channels[t] for t in topics], payloads, t_ns,
                               [self._handed(t) for t in topics])

    def write_block(self, topics: list[str], payloads: list[np.ndarray], t_ns: np.ndarray) -> None:
        """Many samples at once: sample k stores ``payloads[i][k]`` (uint8 rows) on ``topics[i]``,
        in that order, at sim time t_ns[k]."""
        self._write_rows(topics, payloads, t_ns)
        for t in topics:
            self.counts[t] += len(t_ns)
        if self.live is not None:         # sample by sample, in the recording's order
            for k, stamp in enumerate(t_ns):
                for topic, rows in zip(topics, payloads):
                    self.live.write(topic, rows[k].tobytes(), int(stamp))

    def write_fields(self, topics: list[str], messages: list[tuple[bytes, list]],
                     t_ns: np.ndarray) -> None:
        """As :meth:`write_block`, with each topic's messages described by
        :func:`puma_sim_node.cdr.joint_state_fields` (encoded straight into the chunks)."""
        t_ns = np.asarray(t_ns, dtype=np.int64)
        if self.live is not None:               # the live view wants each message's bytes
            self.write_block(topics, [template_rows(t, t_ns, f) for t, f in messages], t_ns)
            return
        self._writer.add_fields_block([self.channels[t] for t in topics], messages, t_ns,
                                      [self._handed(t) for t in topics])
        for t in topics:
            self.counts[t] += len(t_ns)

    def recorded_counts(self) -> dict[str, int]:
        """Messages per topic in the file (what the Statistics record will count)."""
        written = self._writer.counts
        return {topic: written[cid] for topic, cid in self.channels.items()}

    def metadata(self, name: str, doc: object) -> None:
        """A metadata record ``name`` holding ``{"json": json.dumps(doc)}``."""
        self._writer.add_metadata(name, {"json": json.dumps(doc, sort_keys=True)})

    @property
    def closed(self) -> bool:
        return self._closed

    def finish(self) -> None:
        """Write index and summary and close; safe to call twice."""
        if not self._closed:
            self._closed = True
            try:
                self.flush()
            finally:
                self._writer.finish()
            if self._file is not None:
                self._file.close()


# ----------------------------------------------------------------------------- reading
@dataclass
class JointStateTape:
    """One JointState topic as arrays: t_ns (N,), names, position/velocity/effort (N, k)."""

    t_ns: np.ndarray
    names: list[str]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray

    def column(self, name: str, field: str = "position") -> np.ndarray:
        """The (N,) values of the joint (or diagnostics channel) ``name`` in ``field``."""
        return getattr(self, field)[:, self.names.index(name)]


def _rows(values: list[list[float]]) -> np.ndarray:
    width = max((len(v) for v in values), default=0)
    return np.array([v if len(v) == width else [np.nan] * width for v in values]).reshape(
        len(values), width)


def _payload_blocks(path: str | Path, topics: list[str]) -> dict[str, list]:
    """Payloads of ``topics`` in file order, as blocks: per chunk and channel, a uint8 array
    (n, size) when its messages have one size (the usual case), else a list of bytes.

    The mcap reader builds a Python object per message (~25 us each, about 35 s for one
    60 s recording at 5 kHz). Here each chunk is decompressed once and its messages are
    gathered with numpy at the offsets its MessageIndex records give; a chunk without message
    indexes is walked record by record. Files without a summary (not closed) fall back to the
    mcap stream reader.
    """
    from mcap.exceptions import EndOfFile
    from mcap.records import Message
    from mcap.stream_reader import StreamReader

    with open(path, "rb") as f:
        try:
            summary = make_reader(f).get_summary()
        except Exception:
            summary = None
        if summary is None or not summary.chunk_indexes:
            f.seek(0)
            want = {}
            out: dict[str, list] = {t: [] for t in topics}
            records = StreamReader(f).records
            while True:
                try:
                    rec = next(records)
                except (StopIteration, EndOfFile):   # a file cut short: what is complete
                    return {t: [v] if v else [] for t, v in out.items()}
                if hasattr(rec, "topic") and rec.topic in out:
                    want[rec.id] = rec.topic
                elif isinstance(rec, Message) and rec.channel_id in want:
                    out[want[rec.channel_id]].append(rec.data)
        ids = {cid: ch.topic for cid, ch in summary.channels.items() if ch.topic in topics}
        blocks: dict[int, list] = {cid: [] for cid in ids}
        for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            f.seek(ci.chunk_start_offset)
            raw = f.read(ci.chunk_length + ci.message_index_length)
            body = chunk_body(parse_chunk(memoryview(raw)[9:ci.chunk_length]))
            if ci.message_index_offsets:
                _gather(body, raw, ci, blocks)
            else:
                _walk(body, blocks)
    out = {t: [] for t in topics}
    for cid, items in blocks.items():
        out[ids[cid]].extend(items)
    return out


def _gather(body: bytes, raw: bytes, ci, blocks: dict[int, list]) -> None:
    """The messages of one chunk at the offsets its MessageIndex records give."""
    data = np.frombuffer(body, dtype=np.uint8)
    for cid, at in ci.message_index_offsets.items():
        if cid not in blocks:
            continue
        rel = at - ci.chunk_start_offset
        (nbytes,) = struct.unpack_from("<I", raw, rel + 9 + 2)
        if nbytes == 0:
            continue
        pairs = np.frombuffer(raw, dtype="<u8", count=nbytes // 8, offset=rel + 15)
        offs = np.sort(pairs[1::2]).astype(np.int64)
        lens = _rows_at(data, offs + 1, 8).copy().view("<u8")[:, 0]
        if np.all(lens == lens[0]):
            blocks[cid].append(_rows_at(data, offs + MESSAGE_HEADER_SIZE, int(lens[0]) - 22))
        else:
            blocks[cid].append([body[o + MESSAGE_HEADER_SIZE:o + 9 + int(n)]
                                for o, n in zip(offs, lens)])


def _rows_at(data: np.ndarray, starts: np.ndarray, size: int) -> np.ndarray:
    """Rows ``data[s:s + size]`` for each start: a strided view when the starts are evenly
    spaced (messages of fixed-size topics interleave at one stride), else gathered."""
    n = len(starts)
    stride = int(starts[1] - starts[0]) if n > 1 else size
    if stride >= size and (n == 1 or np.all(np.diff(starts) == stride)):
        base = data[int(starts[0]):]
        return np.lib.stride_tricks.as_strided(base, (n, size), (stride, 1), writeable=False)
    return data[starts[:, None] + np.arange(size)]


def _walk(body: bytes, blocks: dict[int, list]) -> None:
    """The messages of one chunk, record by record (a chunk written without indexes)."""
    unpack = struct.Struct("<BQ").unpack_from
    found: dict[int, list[bytes]] = {}
    pos, end = 0, len(body)
    while pos < end:
        op, n = unpack(body, pos)
        if op == 0x05:
            (cid,) = struct.unpack_from("<H", body, pos + 9)
            if cid in blocks:
                found.setdefault(cid, []).append(body[pos + MESSAGE_HEADER_SIZE:pos + 9 + n])
        pos += 9 + n
    for cid, items in found.items():
        blocks[cid].append(items)


def _message_payloads(path: str | Path, topics: list[str]) -> dict[str, list[bytes]]:
    """Payloads of ``topics`` in file order, one bytes object per message."""
    return {t: [bytes(row) if isinstance(block, np.ndarray) else row
                for block in blocks for row in block]
            for t, blocks in _payload_blocks(path, topics).items()}


def read_tapes(path: str | Path, topics: list[str]) -> dict[str, JointStateTape]:
    """Decode the JointState ``topics`` of an MCAP file into arrays, sorted by stamp.

    Messages that share one layout (the common case: fixed names and array sizes) are decoded
    at once with numpy; anything else message by message.
    """
    found = _payload_blocks(path, topics)
    tapes = {}
    for t in topics:
        blocks = found[t]
        if not blocks:
            tapes[t] = JointStateTape(np.zeros(0, dtype=np.int64), [], np.zeros((0, 0)),
                                      np.zeros((0, 0)), np.zeros((0, 0)))
            continue
        first = blocks[0][0] if not isinstance(blocks[0], np.ndarray) else blocks[0][0].tobytes()
        size = len(first)
        names, arrays = joint_state_layout(first)
        uniform = all(isinstance(b, np.ndarray) and b.shape[1] == size for b in blocks) and all(
            joint_state_layout(b[-1].tobytes())[1] == arrays for b in (blocks[len(blocks) // 2],
                                                                       blocks[-1]))
        if uniform:
            whole = np.concatenate(blocks)            # one copy of the strided chunk rows

            def column(lo: int, hi: int) -> np.ndarray:       # contiguous (N, hi - lo) bytes
                return np.ascontiguousarray(whole[:, lo:hi])
            stamps = row_stamps(whole)
            n = len(stamps)
            cols = [column(o, o + 8 * k).view("<f8") if k else np.zeros((n, 0)) for o, k in arrays]
        else:
            items = [bytes(r) if isinstance(b, np.ndarray) else r for b in blocks for r in b]
            rows = [decode_joint_state(x) for x in items]
            stamps = np.array([r[0] for r in rows], dtype=np.int64)
            cols = [_rows([list(r[i]) for r in rows]) for i in (2, 3, 4)]
        if len(stamps) > 1 and np.any(stamps[1:] < stamps[:-1]):
            order = np.argsort(stamps, kind="stable")
            stamps, cols = stamps[order], [c[order] for c in cols]
        tapes[t] = JointStateTape(stamps, names, *cols)
    return tapes


def read_metadata(path: str | Path) -> dict[str, object]:
    """Every metadata record of the file: name -> decoded JSON document."""
    with open(path, "rb") as f:
        return {m.name: json.loads(m.metadata["json"]) for m in make_reader(f).iter_metadata()}


def topic_counts(path: str | Path) -> dict[str, int]:
    """Messages per topic, from the summary (the file must have been closed properly)."""
    try:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
    except Exception as err:   # mcap raises its own EndOfFile / record errors on a cut file
        raise ValueError(f"{path}: no summary (the recording was not closed): {err}") from None
    if summary is None or summary.statistics is None:
        raise ValueError(f"{path}: no summary (the recording was not closed)")
    return {summary.channels[cid].topic: n
            for cid, n in summary.statistics.channel_message_counts.items()}
