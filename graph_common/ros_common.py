"""ROS 2 glue shared by the three nodes: QoS, stamps, parameters, endings, ``main``.

This is plumbing, not a core: it imports rclpy. The names, exit codes and checks that need no
rclpy are in :mod:`graph_common.conventions` (re-exported here). The contract both implement is
``msgs_conventions.md``; change them together.
"""
from __future__ import annotations

import os
import sys
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import rclpy
from builtin_interfaces.msg import Time
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from rclpy.serialization import serialize_message
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from sensor_msgs.msg import JointState

from graph_common.conventions import (  # noqa: F401 (re-exported: the nodes' one import)
    JOINT_NAMES, LOOP_TOPICS, TOPIC_APPLIED_EFFORT, TOPIC_CLOCK, TOPIC_CONTROLLER_DIAGNOSTICS,
    TOPIC_EFFORT_COMMAND, TOPIC_FAULT_STATE, TOPIC_INERTIAL_PARAMETERS, TOPIC_JOINT_STATES,
    TOPIC_REFERENCE, QOS, TOPIC_ARM_MARKERS, TOPIC_MEASURED_STATES, TOPIC_REFERENCE_MARKERS,
    TOPIC_ROBOT_DESCRIPTION, TOPIC_PARAMETER_EVENTS, TOPIC_ROSOUT, TOPIC_TF, TOPIC_TF_STATIC,
    TOPIC_WRITERS, GRAPH_NODES, HISTORY_DEPTH, ExitCode, Outcome, STOP_FAILED, disk_full,
    disk_full_message, period_ns, read_vec3)
from graph_common import compiling
from graph_common.process import adopt_parent, started

def _profile(spec: dict) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy[spec["history"].upper()], depth=spec["depth"],
                      reliability=ReliabilityPolicy[spec["reliability"].upper()],
                      durability=DurabilityPolicy[spec["durability"].upper()])


#: The two profiles of :data:`graph_common.conventions.QOS` (why each: there).
QOS_LOCKSTEP = _profile(QOS["lockstep"])
QOS_LATCHED = _profile(QOS["latched"])
QOS_EVENTS = _profile(QOS["events"])
QOS_ROSOUT = _profile(QOS["rosout"])
QOS_TF = _profile(QOS["tf"])


class GraphPublisher:
    """A node's publisher of one topic of the graph, through which every message it publishes
    passes (rclpy's public API only).

    Without a tap it is the rclpy publisher. With taps (:meth:`add_tap`: the recorder of the
    same process, a composed host's sim clocks), :meth:`publish` hands every message to each
    tap as CDR, then to DDS. A tapped topic outside the lock-step round (not in
    :data:`LOOP_TOPICS`, not latched) is handed to DDS from the first message at which it has
    a matched subscription on, and before that not at all: meanwhile its last
    :data:`HISTORY_DEPTH` messages are kept, and published first if that subscription is
    transient-local. So the writer's DDS history always ends at the current message once
    anybody has subscribed, and a subscriber that joins at any time gets what a writer that
    had published every message would give it: a transient-local one the last messages up to
    the current one, then every message; a volatile one every message from its match on.
    A topic nobody ever reads costs only its taps. No write ever waits for a reader (the
    writer's history is keep-last, :data:`QOS`). The subscriptions it counts are the ones its
    publisher's matched events (DDS's own count, as ``get_subscription_count`` reads it) have
    told the node's executor of, so a match takes effect at the first message after the
    executor has taken its event: to a subscriber, a match a little later, never a gap after
    its first message.

    A lock-step topic whose subscribers share the process (:meth:`localize`: a composed host's
    in-process delivery) is handed to them as a tap and to DDS as a tapped topic, counting only
    the subscriptions outside the process."""

    def __init__(self, node: Node, msg_type: type, topic: str, qos: QoSProfile) -> None:
        self.topic = topic
        self._node = node
        self.publisher = node.create_publisher(
            msg_type, topic, qos, event_callbacks=PublisherEventCallbacks(matched=self._on_matched))
        self._matched = 0                 # subscriptions matched, as the events have told
        self._taps: list[Callable[[bytes], None]] = []
        self._always = topic in LOOP_TOPICS or qos == QOS_LATCHED
        self._backlog: deque | None = None         # kept while nobody has subscribed yet
        self._send = self.publisher.publish               # CDR bytes -> DDS
        self._count = self.publisher.get_subscription_count
        self._local = 0                 # subscriptions of this process, delivered in-process
        self._sent: Callable[[bytes], None] | None = None

    def add_tap(self, write: Callable[[bytes], None], backlog: int = HISTORY_DEPTH) -> None:
        """Hand every message published from now on to ``write`` (CDR bytes) as well, keeping
        the last ``backlog`` ones for the first subscriber while the topic has none."""
        self._taps.append(write)
        if not self._always and self._backlog is None:
            self._backlog = deque(maxlen=backlog)

    def bind(self, send: Callable[[bytes], None], count: Callable[[], int]) -> None:
        """Publish CDR bytes with ``send`` and ask the subscriber count with ``count`` instead
        of through the rclpy publisher (a host's speed path, same effect)."""
        self._send, self._count = send, count

    def localize(self, deliver: Callable[[bytes], None], local: int,
                 sent: Callable[[bytes], None]) -> None:
        """Hand every message to ``deliver`` (the ``local`` subscriptions of this process, which
        DDS counts too) and to DDS as a tapped topic's (above): from the first message at which
        a subscription outside the process is matched on. ``sent`` is told each message handed
        to DDS from then on (its DDS copies reach the local subscriptions as well)."""
        self.add_tap(deliver)
        self._always, self._local, self._sent = False, int(local), sent
        if self._backlog is None:
            self._backlog = deque(maxlen=HISTORY_DEPTH)

    def publish(self, msg: Any) -> None:
        """Publish ``msg`` (a message or its CDR bytes)."""
        if not self._taps:
            self.publisher.publish(msg)
            return
        raw = msg if isinstance(msg, bytes) else serialize_message(msg)
        for tap in self._taps:
            tap(raw)
        backlog = self._backlog
        if backlog is None:
            self._emit(raw)
        elif self._matched > self._local:
            self._backlog = None                      # from now on every message goes out
            if self._first_reader_wants_history():
                for kept in backlog:
                    self._emit(kept)
            self._emit(raw)
        else:
            backlog.append(raw)

    def _on_matched(self, status) -> None:
        self._matched = status.current_count

    def _emit(self, raw: bytes) -> None:
        self._send(raw)
        if self._sent is not None:
            self._sent(raw)

    def get_subscription_count(self) -> int:
        return self._count()

    @property
    def matched(self) -> int:
        """The subscriptions matched as the publisher's events have told its node so far (what
        :meth:`publish` goes by; ``get_subscription_count`` asks DDS now)."""
        return self._matched

    def _first_reader_wants_history(self) -> bool:
        """Whether a subscription outside the process is transient-local (with local ones,
        every transient-local subscription of the topic but ``_local`` of them)."""
        durable = sum(info.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                      for info in self._node.get_subscriptions_info_by_topic(self.topic))
        return durable > self._local


def graph_publishers(node: Node) -> list[GraphPublisher]:
    """The :class:`GraphPublisher` objects a node holds as attributes (its graph topics)."""
    return [v for v in vars(node).values() if isinstance(v, GraphPublisher)]


class Ending:
    """How a node's run ends: ``finished`` completes once, with ``exit_code`` and ``message``
    (the orchestrator and the composed host report a failing node by these)."""

    def __init__(self) -> None:
        self.finished = Future()
        self.exit_code = ExitCode.OK
        self.message = ""

    def end(self, node: Node, code: ExitCode, message: str = "") -> None:
        """Finish with ``code``; the first ending wins, a message is logged once."""
        if self.finished.done():
            return
        self.exit_code, self.message = code, message
        if message:
            (node.get_logger().info if code == ExitCode.OK else node.get_logger().error)(message)
        self.finished.set_result(int(code))


#: What rmw reports for an endpoint whose node it has not discovered yet.
_UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"


class Foreign(NamedTuple):
    """A publisher of a graph topic that is not the topic's writer: its node (``None`` while
    discovery has not named it), the topic and its endpoint GID (hex)."""
    node: str | None
    topic: str
    gid: str

    def __str__(self) -> str:
        who = self.node if self.node is not None else "a node not yet discovered"
        return f"{who} on {self.topic} (GID {self.gid})"


def foreign_publishers(node: Node, topics) -> list[Foreign]:
    """The publishers, seen from ``node``'s graph, of ``topics`` that are not the topic's writer
    (:data:`TOPIC_WRITERS`; a topic not in it has none to tell). A publisher whose node
    discovery has not named yet is one of them once its topic has more than the one writer
    (the graph's own writer, discovered by then, is never listed)."""
    out = []
    for topic in topics:
        writer = TOPIC_WRITERS.get(topic)
        infos = node.get_publishers_info_by_topic(topic) if writer else []
        for info in infos:
            gid = ".".join(f"{x:02x}" for x in info.endpoint_gid[:16])
            if info.node_name == _UNKNOWN_NODE:
                if len(infos) > 1:
                    out.append(Foreign(None, topic, gid))
                continue
            name = f"{info.node_namespace.rstrip('/')}/{info.node_name}"
            if name != writer:
                out.append(Foreign(name, topic, gid))
    return out


#: Why a foreign publisher stops the run (msgs_conventions.md, "Foreign publishers").
FOREIGN_REASON = ("not a node of the run's graph, so its messages would be taken for the "
                  "graph's own; the run is stopped")
#: How long a node that has seen a foreign publisher waits for discovery to name its node.
NAMING_WAIT_S = 1.0


def foreign_message(foreign: list[Foreign], detail: str = "", recorded: bool = True) -> str:
    """The one text of a run stopped for ``foreign`` publishers: ``foreign publisher <who>:
    [<detail>; ]<FOREIGN_REASON>…``; ``recorded=False`` (the recorder's: it drops every message
    of a topic that has a second writer) adds that none of their messages is in the record."""
    what = f"{detail}; " if detail else ""
    kept = "" if recorded else ", with none of its messages recorded"
    return (f"foreign publisher {'; '.join(map(str, foreign))}: {what}{FOREIGN_REASON}{kept} "
            "(msgs_conventions.md, foreign publishers)")


def protocol_refusal(node: Node, topic: str, detail: str) -> str:
    """The message by which a node of the graph ends the run (:data:`ExitCode.PROTOCOL`) for a
    message on ``topic`` that breaks the lock-step protocol (``detail``: what it was). A
    foreign publisher of the topic is what sends such a message: the graph is looked at for up
    to :data:`NAMING_WAIT_S` of wall time until it shows one with its node named (discovery
    lags the message), and the text is :func:`foreign_message`'s; with none seen,
    ``protocol: <detail> on <topic>``."""
    deadline = time.monotonic() + NAMING_WAIT_S
    while True:
        foreign = foreign_publishers(node, [topic])
        if any(f.node for f in foreign) or time.monotonic() >= deadline:
            break
        time.sleep(0.05)
    if foreign:
        return foreign_message(foreign, detail)
    return f"protocol: {detail} on {topic}"


def ns_to_stamp(t_ns: int) -> Time:
    """builtin_interfaces/Time from integer nanoseconds."""
    return Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def stamp_to_ns(stamp: Time) -> int:
    """Integer nanoseconds from builtin_interfaces/Time."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def joint_state(t_ns: int, position: Sequence[float] = (), velocity: Sequence[float] = (),
                effort: Sequence[float] = (), names: Sequence[str] = JOINT_NAMES) -> JointState:
    """A sensor_msgs/JointState stamped with sim time t_ns."""
    msg = JointState()
    msg.header.stamp = ns_to_stamp(t_ns)
    msg.name = list(names)
    msg.position = [float(x) for x in position]
    msg.velocity = [float(x) for x in velocity]
    msg.effort = [float(x) for x in effort]
    return msg


def declare_parameters(node: Node, spec: dict[str, tuple[Any, str]]) -> dict[str, Any]:
    """Declare every parameter of ``spec`` (name -> (default, description)); return their values."""
    out = {}
    for name, (default, description) in spec.items():
        node.declare_parameter(name, default, ParameterDescriptor(description=description))
        out[name] = node.get_parameter(name).value
    return out


#: Parameters of every node that must not change during a run: the lock-step runs on the
#: plant's simulation time, and a node whose clock left it would stamp its output in wall time.
LOCKSTEP_PARAMETERS = ("use_sim_time",)


def fixed_parameters(node: Node, names) -> None:
    """The parameters ``names`` (and :data:`LOCKSTEP_PARAMETERS`) are read once, at start: a
    later ``ros2 param set`` of any of them is refused with the reason in the reply (rather
    than accepted and never used, or accepted and breaking the lock-step). Registered last,
    so it is asked before every other callback of the node and a refused set changes nothing."""
    fixed_names = frozenset(names) | frozenset(LOCKSTEP_PARAMETERS)

    def refuse(params: list) -> SetParametersResult:
        fixed = [p.name for p in params if p.name in fixed_names]
        if not fixed:
            return SetParametersResult(successful=True)
        why = []
        read_once = [n for n in fixed if n not in LOCKSTEP_PARAMETERS]
        if read_once:
            why.append(f"{node.get_name()} reads {', '.join(read_once)} once, when it starts, "
                       "from the run's scenario (a new value takes a new run)")
        if len(read_once) < len(fixed):
            why.append("use_sim_time is always true: the lock-step runs on the plant's "
                       "simulation time")
        return SetParametersResult(successful=False, reason=(
            f"{', '.join(fixed)}: fixed for the run ({'; '.join(why)})"))
    node.add_on_set_parameters_callback(refuse)


def use_sim_time(node: Node) -> None:
    """Run the node's clock on /clock (the plant owns simulation time)."""
    if not node.has_parameter("use_sim_time"):
        node.declare_parameter("use_sim_time", True)
    node.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, True)])


def make_executor():
    """The executor every node process uses: rclpy's EventsExecutor (C++ event queue, several
    times less overhead per callback than the SingleThreadedExecutor), unless
    PUMA_PPC_EXECUTOR=single asks for the classic one."""
    if os.environ.get("PUMA_PPC_EXECUTOR", "events") == "single":
        return SingleThreadedExecutor()
    return EventsExecutor()


class Halt:
    """What a host process spins on, completed by a signal or by what it waits for.

    rclpy 7.1's EventsExecutor returns from a timed ``spin_until_future_complete`` only when
    it runs out of events or its future is done: in a lock-step run events never run out, so
    a flag set by a signal handler is never looked at. A signal handler (which Python runs
    between two callbacks) calls :meth:`signal` (:meth:`fail` for :data:`STOP_FAILED`), and
    the futures a host waits for call :meth:`wake`: all complete the future the executor
    spins on.
    """

    def __init__(self) -> None:
        self.signalled = False
        #: stopped by :data:`STOP_FAILED`: the run failed in another of its processes
        self.failed = False
        self._future = Future()

    def signal(self, *_) -> None:
        self.signalled = True
        self.wake()

    def fail(self, *_) -> None:
        self.failed = True
        self.signal()

    def wake(self, *_) -> None:
        if not self._future.done():
            self._future.set_result(None)

    def watch(self, future: Future) -> None:
        """Wake the spin when ``future`` completes."""
        future.add_done_callback(self.wake)

    def spin(self, executor, timeout_s: float) -> None:
        """Spin at most ``timeout_s`` if idle; returns at once after a signal or a wake."""
        if self.signalled:
            return
        if self._future.done():
            self._future = Future()
        executor.spin_until_future_complete(self._future, timeout_sec=timeout_s)


def spin_until(executor, future: Future, slice_s: float = 0.2) -> None:
    """Spin until ``future`` is done, returning to Python every ``slice_s`` so that signals are
    handled (rclpy 7.1's EventsExecutor never returns from an untimed spin_until_future_complete)."""
    while not future.done() and rclpy.ok():
        executor.spin_until_future_complete(future, timeout_sec=slice_s)


def run(make_node: Callable[[], Node], args: list[str] | None = None) -> int:
    """Init rclpy, spin one node in the executor of :func:`make_executor` until it finishes or
    is interrupted.

    A node may expose ``ending`` (:class:`Ending`); a ValueError raised while building the node
    (a bad parameter) exits with :attr:`ExitCode.BAD_PARAMETER`, an exception with an
    ``exit_code`` (a plug-in law's LawError) with that code. The node's kernels are loaded
    (or compiled) in its constructor, before it joins the graph; a stop signal (SIGINT,
    SIGTERM) during the construction ends the process quietly, as it does during the spin.
    """
    adopt_parent()
    compiling.prepare_cache()
    rclpy.init(args=args)
    node = None
    code = int(ExitCode.OK)
    try:
        try:
            node = make_node()
        except Exception as err:
            if not rclpy.ok():          # a stop signal came while it was being built: quiet
                return code
            if isinstance(err, ValueError):
                print(f"[error] bad parameter: {err}", file=sys.stderr, flush=True)
                return int(ExitCode.BAD_PARAMETER)
            if getattr(err, "exit_code", None) is None:  # else it says its code (a LawError)
                raise
            print(f"{getattr(err, 'details', '')}[error] {err}", file=sys.stderr, flush=True)
            return int(err.exit_code)
        started()                      # made: the orchestrator's death is now SIGTERM
        executor = make_executor()
        executor.add_node(node)
        ending = getattr(node, "ending", None)
        spin_until(executor, ending.finished if ending else Future())
        code = int(ending.exit_code if ending else ExitCode.OK)
        if hasattr(node, "flush") and not node.flush():
            print("[warn] not every subscriber acknowledged the last samples", file=sys.stderr)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
