"""The project's recordings: which topics, with which types and QoS, into one MCAP in the ROS 2
profile the way rosbag2 writes it (:class:`McapSink`).

Writing takes already-serialized CDR payloads (from a raw rclpy subscription or a tapped
publisher), so every backend stores byte-identical messages. The formats themselves (the CDR
codec, the MCAP writer, reader and recovery, the schemas) are in
:mod:`graph_common.formats`.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import IO

import numpy as np

from graph_common import conventions as rc
from puma_sim_node import visualization
from graph_common.formats.cdr import decode_joint_state, row_stamps, stamp_ns, template_rows
from graph_common.formats.mcap_writer import McapWriter
from graph_common.formats.msg_definitions import message_definition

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
    rc.TOPIC_CONTROLLER_DIAGNOSTICS: ("puma_ppc_msgs/msg/ControllerDiagnostics", "lockstep"),
    rc.TOPIC_FAULT_STATE: ("sensor_msgs/msg/JointState", "lockstep"),
    rc.TOPIC_INERTIAL_PARAMETERS: ("std_msgs/msg/String", "latched"),
    rc.TOPIC_ROBOT_DESCRIPTION: ("std_msgs/msg/String", "latched"),
    rc.TOPIC_ARM_MARKERS: ("visualization_msgs/msg/MarkerArray", "decimated"),
    rc.TOPIC_REFERENCE_MARKERS: ("visualization_msgs/msg/MarkerArray", "decimated"),
    rc.TOPIC_PARAMETER_EVENTS: ("rcl_interfaces/msg/ParameterEvent", "events"),
    rc.TOPIC_ROSOUT: ("rcl_interfaces/msg/Log", "rosout"),
}
#: The topics a recording computes itself from the graph's, with the function the plant
#: publishes them on DDS by (:func:`puma_sim_node.visualization.tf_message`), so that every
#: backend, the in-process one included, records the same bytes: the links' transforms, from
#: /joint_states at the markers' samples, and the fixed ones.
DERIVED_TOPICS: dict[str, tuple[str, str]] = {
    rc.TOPIC_TF: ("tf2_msgs/msg/TFMessage", "tf"),
    rc.TOPIC_TF_STATIC: ("tf2_msgs/msg/TFMessage", "latched"),
}
#: QoS of each kind of topic: "decimated" topics (a message every 20 ms of simulation time,
#: not every sample) and the "measured" one (per sample, in a run with sensor faults only)
#: travel like the lock-step ones.
KIND_QOS = {"lockstep": "lockstep", "decimated": "lockstep", "measured": "lockstep",
            "latched": "latched", "events": "events", "rosout": "rosout", "tf": "tf"}


def run_topics(measured: bool) -> dict[str, tuple[str, str]]:
    """The topics of a run: every project topic, /measured_joint_states only in a run with
    sensor faults (``measured``)."""
    return {t: v for t, v in PROJECT_TOPICS.items() if measured or v[1] != "measured"}


def recorded_topics(measured: bool) -> dict[str, tuple[str, str]]:
    """The topics of a run's recording: the graph's (:func:`run_topics`) and the derived ones
    (:data:`DERIVED_TOPICS`)."""
    return {**run_topics(measured), **DERIVED_TOPICS}


def per_sample_topics(measured: bool) -> list[str]:
    """The topics with exactly one message per sample in a run (``measured``: see
    :func:`run_topics`)."""
    return [t for t, (_, q) in run_topics(measured).items() if q in ("lockstep", "measured")]


#: Topics with exactly one message per sample in every run.
PER_SAMPLE_TOPICS = per_sample_topics(False)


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
    """An MCAP writer with one channel per project topic; ``finish`` closes it properly.
    ``chunk_size``: the uncompressed bytes of messages a chunk holds (at least). The header,
    schemas and channels are on disk when the constructor returns; an ``OSError`` of writing
    them (a full disk) is raised by it."""

    def __init__(self, output: str | Path | IO[bytes], topics: dict[str, tuple[str, str]] = PROJECT_TOPICS,
                 library: str = "puma-ppc", chunk_size: int = 1 << 20) -> None:
        self._file = open(output, "wb") if isinstance(output, (str, Path)) else None
        self._writer = McapWriter(self._file or output, profile="ros2", library=library,
                                  chunk_size=chunk_size)
        schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}
        self._written: dict[str, int] = {}        # messages handed to the writer, per topic
        for topic, (full_type, qos) in topics.items():
            if full_type not in schemas:
                schemas[full_type] = self._writer.register_schema(
                    full_type, "ros2msg", message_definition(full_type).encode())
            self.channels[topic] = self._writer.register_channel(
                topic, "cdr", schemas[full_type], {"offered_qos_profiles": qos_yaml(qos)})
            self._written[topic] = 0
        self._writer.sync()         # a file that cannot be written fails here, not later
        self._closed = False
        #: a :class:`scenarios.recording.live.LiveServer` that gets every message too, or None
        self.live = None
        self._pending: dict[str, list[bytes]] = {}
        self._paced = False                 # an appender checks its group's size

    @property
    def counts(self) -> dict[str, int]:
        """Messages stored per topic so far, those an appender keeps included."""
        return {t: n + len(self._pending.get(t, ())) for t, n in self._written.items()}

    def write(self, topic: str, cdr: bytes, t_ns: int) -> None:
        """Store one serialized message at sim time t_ns (log and publish time)."""
        self._writer.add_message(self.channels[topic], t_ns, t_ns, self._written[topic], cdr)
        self._written[topic] += 1
        if self.live is not None:
            self.live.write(topic, cdr, t_ns)

    def appender(self, topic: str):
        """A function that stores one message of ``topic`` per call, stamped by its own first
        field (a Header or a Time), for a host that records the messages it publishes as it
        publishes them, one per sample on each such topic. The messages wait in memory and
        the samples every such topic has are written as one block (:meth:`write_block`: one
        compiled pass and one writer-thread task, not a Python record per message, which is
        most of what recording costs) once the first topic given an appender holds
        :data:`APPEND_BLOCK` (it paces the group: the others' appenders are the bare
        ``list.append`` of their waiting messages, so the topics are to advance together);
        ``counts`` includes the waiting messages, and :meth:`flush` (also called by
        :meth:`finish`) writes them all. With a live view each message is written at once."""
        if self.live is not None:
            return lambda cdr: self.write(topic, cdr, stamp_ns(cdr))
        pending = self._pending.setdefault(topic, [])
        if self._paced:
            return pending.append
        self._paced = True
        block = APPEND_BLOCK

        def append(cdr: bytes) -> None:
            pending.append(cdr)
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
                        self._written[t] += m
                    return
        waiting = sorted(((stamp_ns(c), i, t, c) for t in group
                          for i, c in enumerate(self._pending[t])), key=lambda w: w[:2])
        for t in group:
            self._pending[t].clear()
        for t_ns, _, t, c in waiting:
            self.write(t, c, t_ns)

    def _write_rows(self, topics: list[str], payloads: list[np.ndarray],
                    t_ns: np.ndarray) -> None:
        self._writer.add_block([self.channels[t] for t in topics], payloads, t_ns,
                               [self._written[t] for t in topics])

    def write_block(self, topics: list[str], payloads: list[np.ndarray], t_ns: np.ndarray) -> None:
        """Many samples at once: sample k stores ``payloads[i][k]`` (uint8 rows) on ``topics[i]``,
        in that order, at sim time t_ns[k]."""
        self._write_rows(topics, payloads, t_ns)
        for t in topics:
            self._written[t] += len(t_ns)
        if self.live is not None:         # sample by sample, in the recording's order
            for k, stamp in enumerate(t_ns):
                for topic, rows in zip(topics, payloads):
                    self.live.write(topic, rows[k].tobytes(), int(stamp))

    def write_fields(self, topics: list[str], messages: list[tuple[bytes, list]],
                     t_ns: np.ndarray) -> None:
        """As :meth:`write_block`, with each topic's messages described by
        :func:`graph_common.formats.cdr.joint_state_fields` (encoded straight into the chunks)."""
        t_ns = np.asarray(t_ns, dtype=np.int64)
        if self.live is not None:               # the live view wants each message's bytes
            self.write_block(topics, [template_rows(t, t_ns, f) for t, f in messages], t_ns)
            return
        self._writer.add_fields_block([self.channels[t] for t in topics], messages, t_ns,
                                      [self._written[t] for t in topics])
        for t in topics:
            self._written[t] += len(t_ns)

    def recorded_counts(self) -> dict[str, int]:
        """Messages per topic in the file (what the Statistics record will count)."""
        written = self._writer.counts
        return {topic: written[cid] for topic, cid in self.channels.items()}

    def metadata(self, name: str, doc: object) -> None:
        """A metadata record ``name`` holding ``{"json": json.dumps(doc)}`` (on disk at once:
        :meth:`McapWriter.add_metadata`)."""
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


class TfWriter:
    """/tf and /tf_static into a sink as robot_state_publisher would publish them, from the
    /joint_states messages as they are recorded (:meth:`__call__`, in the order of their
    samples): /tf_static once at construction, then on each sample that carries markers
    (:func:`puma_sim_node.visualization.marker_due`) the revolute joints' transforms at its
    stamp. A sink without a /tf channel gets nothing."""

    def __init__(self, sink: McapSink) -> None:
        self._sink = sink
        self._previous_ns: int | None = None
        self.active = rc.TOPIC_TF in sink.channels
        if self.active:
            sink.write(rc.TOPIC_TF_STATIC, visualization.tf_static(), 0)

    def __call__(self, joint_state: bytes) -> None:
        if not self.active:
            return
        t_ns = stamp_ns(joint_state)
        if visualization.marker_due(t_ns, self._previous_ns):
            q = decode_joint_state(joint_state)[2]
            self._sink.write(rc.TOPIC_TF, visualization.tf_message(t_ns, q), t_ns)
        self._previous_ns = t_ns


# ----------------------------------------------------------------------------- reading
