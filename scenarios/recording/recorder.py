"""``recorder``: every project topic into one MCAP, serialized bytes as received (raw).

    python -m scenarios.recording.recorder --output FILE.mcap --samples N [--metadata FILE.json] --ros-args ...

Reports :class:`Ready` once every subscription whose publisher is not the plant is matched,
then :class:`Progress` about five times a second, and :class:`Done` when every per-sample topic
holds N messages (:mod:`scenarios.backends.status`: on the orchestrator's pipe, or stdout); it
closes the file (index and summary) when done, on SIGINT or on SIGTERM, so a
run that fails still leaves a readable recording up to its last sample.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.task import Future
from rcl_interfaces.msg import Log, ParameterEvent
from puma_ppc_msgs.msg import ControllerDiagnostics
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from graph_common import ros_common as rc
from graph_common.process import adopt_parent, started
from graph_common.formats.cdr import stamp_ns
from graph_common.formats.cdr import marker_array_stamp_ns
from scenarios.backends.host import RunHost
from scenarios.backends.status import Done, Progress, Ready, StatusWriter
from scenarios.recording.mcap_io import (PROJECT_TOPICS, McapSink, TfWriter, per_sample_topics,
                                         recorded_topics, run_topics)
from rclpy.parameter import parameter_value_to_python
from rclpy.serialization import deserialize_message

_TYPES = {"rosgraph_msgs/msg/Clock": ClockMsg, "sensor_msgs/msg/JointState": JointState,
          "std_msgs/msg/String": String, "visualization_msgs/msg/MarkerArray": MarkerArray,
          "rcl_interfaces/msg/ParameterEvent": ParameterEvent, "rcl_interfaces/msg/Log": Log,
          "puma_ppc_msgs/msg/ControllerDiagnostics": ControllerDiagnostics}
_PROFILES = {"latched": rc.QOS_LATCHED, "events": rc.QOS_EVENTS, "rosout": rc.QOS_ROSOUT}
_PLANT_TOPICS = {rc.TOPIC_CLOCK, rc.TOPIC_JOINT_STATES, rc.TOPIC_INERTIAL_PARAMETERS,
                 rc.TOPIC_ROBOT_DESCRIPTION, rc.TOPIC_ARM_MARKERS}


class RecorderNode(Node):
    """Raw subscriptions to :data:`PROJECT_TOPICS`, written to a :class:`McapSink`."""

    def __init__(self, sink: McapSink, samples: int, subscribe: frozenset[str] | set[str] | None = None,
                 measured: bool = False, status: StatusWriter | None = None) -> None:
        """Record ``subscribe`` (default: every topic of the run, :func:`run_topics`) through
        raw subscriptions; the other topics come from :meth:`tap` on the nodes of this process.
        ``measured``: the run has sensor faults, so /measured_joint_states is one of its
        per-sample topics; ``status``: where its status goes (default: a new
        :class:`StatusWriter`)."""
        super().__init__("recorder")
        self._sink = sink
        self._status = status or StatusWriter()
        self._samples = samples
        self._per_sample = per_sample_topics(measured)
        if subscribe is None:
            subscribe = set(run_topics(measured))
        self._last_state = None
        self._tf = TfWriter(sink)
        self.parameter_changes: list[dict] = []
        #: ends the run (PROTOCOL) when a publisher foreign to the graph is found
        self.ending = rc.Ending()
        self._watched = [t for t in run_topics(measured) if t in rc.TOPIC_WRITERS]
        self._foreign_since: float | None = None   # when a foreign publisher was first seen
        self.ready = False
        self._announced = False
        self._t0 = time.monotonic()
        self.finished = Future()
        self._subs = {}
        for topic, (type_name, qos) in PROJECT_TOPICS.items():
            if topic not in subscribe:
                continue
            write = self._progress_of(topic, self._writer_for(topic))
            if topic == rc.TOPIC_PARAMETER_EVENTS:
                write = self._changes_of(self._at_sim_time(topic))
            elif topic == rc.TOPIC_ROSOUT:
                write = self._at_sim_time(topic)
            else:
                write = self._only_from_the_graph(topic, write)
            self._subs[topic] = self.create_subscription(
                _TYPES[type_name], topic, write, _PROFILES.get(qos, rc.QOS_LOCKSTEP), raw=True)
        self.create_timer(0.2, self._on_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def tap(self, node: Node) -> None:
        """Record what ``node`` publishes on the project's topics as it publishes it (same
        process): the bytes handed to DDS, without a DDS round trip back into this process,
        through the tap of each of its :class:`ros_common.GraphPublisher` (which also decides
        when a message goes to DDS). Its per-sample messages are kept and written by blocks
        (:meth:`McapSink.appender`)."""
        for pub in rc.graph_publishers(node):
            topic = pub.topic
            if topic not in PROJECT_TOPICS or topic in self._subs:
                continue
            pub.add_tap(self._progress_of(topic, self._sink.appender(topic)
                                          if topic in self._per_sample
                                          else self._writer_for(topic)))

    def _progress_of(self, topic: str, write):
        """``write``, which also keeps the last /joint_states message for the progress reports
        and derives /tf from it (:class:`TfWriter`) (for that topic; any other topic's
        ``write`` as it is)."""
        if topic != rc.TOPIC_JOINT_STATES:
            return write

        def write_state(cdr: bytes) -> None:
            self._last_state = cdr
            write(cdr)
            self._tf(cdr)
        return write_state

    def _only_from_the_graph(self, topic: str, write):
        """``write`` for a subscribed topic of the graph, which drops every message while the
        topic has more than its one writer (:data:`TOPIC_WRITERS`): which of the two sent a
        message cannot be told from it. The tick names the foreign one and ends the run."""
        def write_own(cdr: bytes) -> None:
            if self.ending.finished.done():
                return
            if self._subs[topic].get_publisher_count() > 1:
                return
            write(cdr)
        return write_own

    def _refuse_foreign(self, foreign: list[rc.Foreign]) -> None:
        self.ending.end(self, rc.ExitCode.PROTOCOL, rc.foreign_message(foreign, recorded=False))

    def _changes_of(self, write):
        """``write`` for /parameter_events, which also keeps each parameter change accepted by
        a node of the run's graph (:data:`GRAPH_NODES`) for :meth:`close`."""
        def write_event(cdr: bytes) -> None:
            write(cdr)
            self.parameter_changes += parameter_changes(cdr)
        return write_event

    def _at_sim_time(self, topic: str):
        """The writer of a topic that every node writes with stamps of its own clock, the wall
        clock for some (/rosout, /parameter_events): each message as it is, logged at the
        simulation time of the last /joint_states recorded (0 before the first), so that a
        recording's timeline is the run's simulation time alone."""
        def write(cdr: bytes) -> None:
            t_ns = 0 if self._last_state is None else stamp_ns(self._last_state)
            self._sink.write(topic, cdr, t_ns)
        return write

    def _writer_for(self, topic: str):
        latched = PROJECT_TOPICS[topic][1] == "latched"
        stamp_of = (marker_array_stamp_ns if PROJECT_TOPICS[topic][0].endswith("MarkerArray")
                    else stamp_ns)

        def write(cdr: bytes) -> None:
            t_ns = 0 if latched else stamp_of(cdr)
            self._sink.write(topic, cdr, t_ns)
        return write

    def _complete(self) -> bool:
        return all(self._sink.counts[t] >= self._samples for t in self._per_sample)

    def _on_tick(self) -> None:
        if not self.ending.finished.done():
            foreign = rc.foreign_publishers(self, self._watched)
            if foreign and self._foreign_since is None:
                self._foreign_since = time.monotonic()
            if foreign and (any(f.node for f in foreign) or   # or discovery is given its time
                            time.monotonic() - self._foreign_since >= rc.NAMING_WAIT_S):
                self._refuse_foreign(foreign)
        if not self.ready and all(s.get_publisher_count() >= 1 for t, s in self._subs.items()
                                   if t not in _PLANT_TOPICS):
            self.ready = True
        if self.ready and not self._announced:
            self._announced = True
            self._status.send(Ready())
        last_t = 0 if self._last_state is None else stamp_ns(self._last_state)
        self._status.send(Progress(last_t, self._sink.counts[rc.TOPIC_JOINT_STATES]))
        if self._complete() and not self.finished.done():
            self._status.send(Done())
            self.finished.set_result(True)

    def count(self, topic: str) -> int:
        """Messages of ``topic`` recorded so far."""
        return self._sink.counts[topic]

    def recorded_topics(self) -> set[str]:
        """The topics this recording has a channel for."""
        return set(self._sink.counts)

    def close(self, status: str | None = None) -> None:
        """Write the recording's own metadata (``status``: how the run ended, if known), then
        index and summary; closes the file."""
        if self._sink.closed:
            return
        self._sink.flush()
        complete = self._complete()
        self._sink.metadata("parameter_changes", {"changes": self.parameter_changes})
        self._sink.metadata("recording", {
            "complete": complete,
            "status": status or (rc.Outcome.COMPLETED if complete else "unknown"),
            "counts": self._sink.recorded_counts(),
            "wall_s": round(time.monotonic() - self._t0, 3)})
        self._sink.finish()


def parameter_changes(cdr: bytes) -> list[dict]:
    """The changes of one /parameter_events message (CDR) made by a node of the run's graph,
    as ``{"time_s", "node", "name", "value"}`` (``time_s``: the event's stamp, the node's
    simulation time when it accepted the change; ``value`` None for a deleted parameter).
    Declarations (``new_parameters``) are not changes."""
    event = deserialize_message(cdr, ParameterEvent)
    if event.node not in rc.GRAPH_NODES:
        return []
    t_s = event.stamp.sec + event.stamp.nanosec * 1e-9
    out = [{"time_s": t_s, "node": event.node, "name": p.name,
            "value": _plain(parameter_value_to_python(p.value))}
           for p in event.changed_parameters]
    return out + [{"time_s": t_s, "node": event.node, "name": p.name, "value": None}
                  for p in event.deleted_parameters]


def _plain(value: object) -> object:
    """A parameter value as JSON data (array parameters arrive as array.array or numpy)."""
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    return [_plain(v) for v in value]  # type: ignore[union-attr]


def measured_run(metadata: dict) -> bool:
    """Whether the run of ``metadata`` (the recording's metadata documents; its ``scenario``
    is ``Resolved.record()``) has sensor faults, that is a /measured_joint_states topic."""
    if "scenario" not in metadata:
        return False
    # the scenario schema (numba's kernels with it) only to read a recording's metadata
    from scenarios.config import Resolved
    return not Resolved.from_record(metadata["scenario"], "scenario").sensors.is_pass_through()


def open_recording(output: str, meta: dict, measured: bool, library: str) -> McapSink:
    """A run's recording at ``output``: the topics it records (``measured``: with
    /measured_joint_states, :func:`measured_run`) and every metadata document of ``meta``;
    ``library`` names the writer. Raises the OSError of a write that failed (a full disk)."""
    sink = McapSink(output, recorded_topics(measured), library=library)
    for name, doc in meta.items():
        sink.metadata(name, doc)
    return sink


def main(argv: list[str] | None = None) -> int:
    """Console entry point ``python -m scenarios.recording.recorder``."""
    argv = sys.argv[1:] if argv is None else argv
    ros_args = argv[argv.index("--ros-args"):] if "--ros-args" in argv else []
    own = argv[:len(argv) - len(ros_args)]
    ap = argparse.ArgumentParser(prog="recorder", description=(__doc__ or "").partition("\n")[0])
    ap.add_argument("--output", required=True)
    ap.add_argument("--samples", type=int, required=True)
    ap.add_argument("--metadata", help="JSON file {name: document} written as MCAP metadata")
    args = ap.parse_args(own)
    adopt_parent()
    meta = json.loads(Path(args.metadata).read_text()) if args.metadata else {}
    measured = measured_run(meta)
    full: list[OSError] = []          # the write that found the disk full, if one did

    def keep_full(err: OSError) -> None:
        if not rc.disk_full(err):
            raise err
        full.append(err)
    try:
        sink = open_recording(args.output, meta, measured,
                              "puma-ppc recorder (rclpy raw subscriptions)")
    except OSError as err:
        keep_full(err)
        return _disk_full(args.output, err)
    rclpy.init(args=["recorder", *ros_args])
    node = RecorderNode(sink, args.samples, measured=measured)
    started()                          # made: the orchestrator's death is now SIGTERM
    try:
        ex = rc.make_executor()
        ex.add_node(node)
        done = Future()
        for f in (node.finished, node.ending.finished):
            f.add_done_callback(lambda _: done.done() or done.set_result(None))
        rc.spin_until(ex, done)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except OSError as err:
        keep_full(err)
    finally:
        RunHost.hold_signals()                            # a second signal must not cut the close
        try:
            node.close(rc.Outcome.FAILED if node.ending.finished.done() or full else None)
        except OSError as err:
            keep_full(err)
        node.destroy_node()
        rclpy.try_shutdown()
    return _disk_full(args.output, full[0]) if full else int(node.ending.exit_code)


def _disk_full(output: str, err: OSError) -> int:
    """Say in one line that the disk of ``output`` filled up (``err``); the exit code."""
    print(f"recorder: {rc.disk_full_message(output, err)}", file=sys.stderr)
    return int(rc.ExitCode.DISK_FULL)


if __name__ == "__main__":
    sys.exit(main())
