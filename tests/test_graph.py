"""The three nodes as separate processes over real DDS: lock-step counts, graph, parameters."""
from __future__ import annotations

import select
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rcl_interfaces.srv import GetParameters, SetParameters
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from graph_common import ros_common as rc

PY = sys.executable
LOCKSTEP_TOPICS = [rc.TOPIC_JOINT_STATES, rc.TOPIC_EFFORT_COMMAND, rc.TOPIC_APPLIED_EFFORT,
                   rc.TOPIC_REFERENCE, rc.TOPIC_CONTROLLER_DIAGNOSTICS, rc.TOPIC_FAULT_STATE]


def msg_type(topic: str) -> type:
    """The message type of a per-sample topic of the graph."""
    from puma_ppc_msgs.msg import ControllerDiagnostics
    return ControllerDiagnostics if topic == rc.TOPIC_CONTROLLER_DIAGNOSTICS else JointState


class Probe(Node):
    def __init__(self) -> None:
        super().__init__("probe")
        self.stamps: dict[str, list[int]] = defaultdict(list)
        self.last: dict[str, JointState] = {}
        self.subs = {t: self.create_subscription(msg_type(t), t, self._cb(t), rc.QOS_LOCKSTEP)
                     for t in LOCKSTEP_TOPICS}
        self.forward: list[list[float]] = []
        self.subs["fwd"] = self.create_subscription(
            Float64MultiArray, "/forward_effort_controller/commands",
            lambda m: self.forward.append(list(m.data)), rc.QOS_LOCKSTEP)

    def matched_upstream(self) -> bool:
        """Every subscription but /joint_states (its publisher starts last) has a publisher."""
        return all(s.get_publisher_count() >= 1 for t, s in self.subs.items()
                   if t != rc.TOPIC_JOINT_STATES)

    def _cb(self, topic):
        def on(msg):
            self.stamps[topic].append(rc.stamp_to_ns(msg.header.stamp))
            self.last[topic] = msg
        return on


def node_cmd(module: str, **params) -> list[str]:
    args = [PY, "-m", module, "--ros-args"]
    for k, v in params.items():
        args += ["-p", f"{k}:={v}"]
    return args


def call(ex, node, srv_type, name, request):
    client = node.create_client(srv_type, name)
    assert client.wait_for_service(timeout_sec=10), name
    fut = client.call_async(request)
    ex.spin_until_future_complete(fut, timeout_sec=10)
    return fut.result()


def _wait_for_status(p, kind: type, timeout_s: float) -> bool:
    """Whether process ``p`` (started by hand: its status on stdout) reports ``kind``."""
    from scenarios.backends.status import decode
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        ready, _, _ = select.select([p.stdout], [], [], 0.1)
        if ready and isinstance(decode(p.stdout.readline()), kind):
            return True
    return False


def test_three_process_lock_step_graph(procs, rclpy_ctx, tmp_path):
    from scenarios.recording.mcap_io import PER_SAMPLE_TOPICS
    from graph_common.formats.mcap_reader import topic_counts
    probe = Probe()
    ex = SingleThreadedExecutor()
    ex.add_node(probe)
    ctrl = procs.start(node_cmd("ppc_controller_node.node", controller="pid",
                                forward_command_topic="/forward_effort_controller/commands"))
    inj = procs.start(node_cmd("fault_injector_node.node", **{
        "joint_2.effectiveness.enabled": "true", "joint_2.effectiveness.start_s": 0.1,
        "joint_2.effectiveness.b": 0.5, "joint_2.effectiveness.a": 1000.0}))
    wait = time.monotonic() + 30       # every probe subscription matched before sample 0
    while time.monotonic() < wait and not probe.matched_upstream():
        ex.spin_once(timeout_sec=0.05)
    assert probe.matched_upstream()
    # the stand-alone recorder (every topic by subscription), as for a graph started by hand
    rec = procs.start([PY, "-m", "scenarios.recording.recorder", "--output", str(tmp_path / "r.mcap"),
                       "--samples", "300"])
    from scenarios.backends.status import Ready
    assert _wait_for_status(rec, Ready, 30.0)
    sim = procs.start(node_cmd("puma_sim_node.node", control_rate_hz=1000.0, duration_s=0.3,
                               min_state_subscribers=4, min_clock_subscribers=3))
    deadline = time.monotonic() + 60
    while sim.poll() is None and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    drain = time.monotonic() + 120                       # the probe handles what is in flight
    while time.monotonic() < drain and (min(len(probe.stamps[t]) for t in LOCKSTEP_TOPICS) < 300
                                        or len(probe.forward) < 300):
        ex.spin_once(timeout_sec=0.05)
    _, err = sim.communicate(timeout=10)
    assert sim.returncode == 0, err
    expected = [k * 1_000_000 for k in range(300)]
    for topic in LOCKSTEP_TOPICS:
        assert probe.stamps[topic] == expected, (topic, {t: len(v) for t, v in probe.stamps.items()})
    assert len(probe.forward) == 300
    # the fault: joint 2 gets half of the commanded effort once the loss is complete
    cmd, applied = probe.last[rc.TOPIC_EFFORT_COMMAND], probe.last[rc.TOPIC_APPLIED_EFFORT]
    assert applied.effort[1] == pytest.approx(0.5 * cmd.effort[1], rel=1e-9)
    assert applied.effort[0] == cmd.effort[0]
    fault_state = probe.last[rc.TOPIC_FAULT_STATE]
    assert list(fault_state.name[:3]) == ["gamma1_1", "gamma1_2", "gamma1_3"]
    assert fault_state.position[1] == pytest.approx(0.5)
    diag = probe.last[rc.TOPIC_CONTROLLER_DIAGNOSTICS]        # typed, with named fields
    assert diag.law == "pid" and np.isnan(diag.kappa_hat) and np.isfinite(diag.norm_e1)
    assert (diag.bound_gamma1, diag.bound_settling_time_s) == (0.1, 5.0)   # for every law

    # what `ros2 node list` / `ros2 topic list -t` / `ros2 param get|set` see
    names = probe.get_node_names()
    assert "ppc_controller" in names and "fault_injector" in names
    topics = dict(probe.get_topic_names_and_types())
    for topic in LOCKSTEP_TOPICS[1:]:
        assert topics[topic] == [msg_type(topic).__module__.split(".")[0] + "/msg/"
                                 + msg_type(topic).__name__], topic
    got = call(ex, probe, GetParameters, "/ppc_controller/get_parameters",
               GetParameters.Request(names=["controller", "ppc.k1", "pid.kp"]))
    assert got.values[0].string_value == "pid" and got.values[1].double_value == 200.0
    assert list(got.values[2].double_array_value) == [800.0, 1500.0, 500.0]
    ok = call(ex, probe, SetParameters, "/ppc_controller/set_parameters", SetParameters.Request(
        parameters=[Parameter("pid.kd", value=[90.0, 160.0, 45.0]).to_parameter_msg()]))
    assert ok.results[0].successful
    bad = call(ex, probe, SetParameters, "/ppc_controller/set_parameters", SetParameters.Request(
        parameters=[Parameter("pid.kp", value=[-1.0, 1.0, 1.0]).to_parameter_msg()]))
    assert not bad.results[0].successful and "kp" in bad.results[0].reason
    # checked against the gains' schema whether saturation is on or not, for any law
    for name, value, why in (("ppc.torque_limits", [1.0, 2.0], "ppc.torque_limits: expected "
                              "a list of 3 values, got 2"),
                             ("ppc.torque_limits", [1.0, 2.0, -3.0], "must be finite and > 0"),
                             ("smpid.lambda1", [1.0], "smpid.lambda1: expected a list of 3"),
                             ("ppc.k1", float("nan"), "ppc.k1: must be finite")):
        bad = call(ex, probe, SetParameters, "/ppc_controller/set_parameters",
                   SetParameters.Request(parameters=[Parameter(name, value=value)
                                                     .to_parameter_msg()]))
        assert not bad.results[0].successful and why in bad.results[0].reason, (name, bad)
    got = call(ex, probe, GetParameters, "/ppc_controller/get_parameters",
               GetParameters.Request(names=["ppc.torque_limits"]))
    assert len(got.values[0].double_array_value) == 3         # nothing of a refusal applied
    fixed = call(ex, probe, SetParameters, "/fault_injector/set_parameters",
                 SetParameters.Request(parameters=[Parameter(
                     "joint_2.effectiveness.b", value=0.9).to_parameter_msg()]))
    assert not fixed.results[0].successful and "fixed for the run" in fixed.results[0].reason
    ex.remove_node(probe)
    probe.destroy_node()
    assert ctrl.poll() is None and inj.poll() is None     # still serving; the fixture reaps them
    rec.wait(timeout=300)                                 # done: it closes the file and exits
    counts = topic_counts(tmp_path / "r.mcap")
    assert all(counts[t] == 300 for t in PER_SAMPLE_TOPICS), counts
    assert counts[rc.TOPIC_INERTIAL_PARAMETERS] == 1


def test_a_composed_plant_sets_the_sim_clocks_of_the_nodes_beside_it(rclpy_ctx):
    """scenarios.backends._rclpy_internals (the one module on rclpy internals): the nodes' clocks
    follow each /clock publication without /clock subscriptions of their own, use_sim_time
    stays true, and any other rclpy than the one it was written for is refused in one line."""
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock as ClockMsg

    from graph_common.formats import cdr
    from scenarios.backends import _rclpy_internals
    plant_node, a, b = Node("clock_owner"), Node("sim_a"), Node("sim_b")
    for n in (a, b):
        rc.use_sim_time(n)
    assert a.count_subscribers(rc.TOPIC_CLOCK) >= 2        # their TimeSources subscribed
    pub = rc.GraphPublisher(plant_node, ClockMsg, rc.TOPIC_CLOCK, rc.QOS_LOCKSTEP)
    _rclpy_internals.drive_sim_clocks(pub, [a, b])
    for t_ns in (0, 200_000, 1_234_567_891):
        pub.publish(cdr.encode_clock(t_ns))
        assert a.get_clock().now().nanoseconds == b.get_clock().now().nanoseconds == t_ns
    assert not any(info.node_name in ("sim_a", "sim_b")
                   for info in a.get_subscriptions_info_by_topic(rc.TOPIC_CLOCK))
    assert a.get_parameter("use_sim_time").value is True
    plain = Node("wall_clock_node")
    with pytest.raises(RuntimeError, match="use_sim_time"):
        _rclpy_internals.drive_sim_clocks(pub, [plain])
    _rclpy_internals.check_rclpy(_rclpy_internals.WRITTEN_FOR)
    with pytest.raises(RuntimeError, match=r"rclpy 7\.2\.0 is installed.*--backend processes"):
        _rclpy_internals.check_rclpy("7.2.0")
    for n in (plant_node, a, b, plain):
        n.destroy_node()


@pytest.mark.parametrize("direct", [False, True])
def test_a_tapped_publisher_gives_a_late_subscriber_what_a_writer_history_would(rclpy_ctx,
                                                                               direct):
    """ros_common.GraphPublisher with a tap (the recorder of its process): the tap gets every
    message; an auxiliary topic goes to DDS only once subscribed, and its subscriber first gets
    the kept backlog in order, as from a transient-local history; a loop topic and a latched
    one are always handed over; without a tap it is a plain rclpy publisher. The same with the
    composed host's direct path (``_rclpy_internals.go_direct``)."""
    from rclpy.node import Node

    from graph_common.formats import cdr
    from graph_common import ros_common as rc
    writer, reader = Node("writer_node"), Node("reader_node")
    ex = SingleThreadedExecutor()
    for n in (writer, reader):
        ex.add_node(n)
    aux = rc.GraphPublisher(writer, JointState, rc.TOPIC_REFERENCE, rc.QOS_LOCKSTEP)
    loop = rc.GraphPublisher(writer, JointState, rc.TOPIC_EFFORT_COMMAND, rc.QOS_LOCKSTEP)
    plain = rc.GraphPublisher(writer, JointState, rc.TOPIC_FAULT_STATE, rc.QOS_LOCKSTEP)
    tapped: dict[str, list[int]] = defaultdict(list)
    keep = 20                                  # the backlog kept (WRITER_BACKLOG in a run)
    for p in (aux, loop):
        p.add_tap(lambda raw, t=p.topic: tapped[t].append(cdr.stamp_ns(raw)), keep)
    if direct:
        from scenarios.backends._rclpy_internals import go_direct
        go_direct([aux, loop])
    got: dict[str, list[int]] = defaultdict(list)

    def sub(topic):
        return reader.create_subscription(JointState, topic, lambda m: got[topic].append(
            rc.stamp_to_ns(m.header.stamp)), rc.QOS_LOCKSTEP)
    sub(rc.TOPIC_EFFORT_COMMAND)
    sub(rc.TOPIC_FAULT_STATE)
    _spin_until(ex, lambda: loop.get_subscription_count() and plain.get_subscription_count(), 20)
    n = keep + 10
    for k in range(n):                         # nobody reads the auxiliary topic yet
        for p in (aux, loop, plain):
            p.publish(cdr.encode_joint_state(k, rc.JOINT_NAMES, effort=(0.0, 0.0, 0.0)))
    assert aux.get_subscription_count() == 0
    sub(rc.TOPIC_REFERENCE)
    _spin_until(ex, lambda: aux.matched > 0, 20)       # the writer's node has taken its event
    aux.publish(cdr.encode_joint_state(n, rc.JOINT_NAMES, effort=(0.0, 0.0, 0.0)))
    expected_aux = list(range(n - keep, n + 1))   # the backlog, then live
    _spin_until(ex, lambda: len(got[rc.TOPIC_REFERENCE]) >= len(expected_aux)
                and len(got[rc.TOPIC_EFFORT_COMMAND]) >= n
                and len(got[rc.TOPIC_FAULT_STATE]) >= n, 60)
    assert got[rc.TOPIC_REFERENCE] == expected_aux
    assert got[rc.TOPIC_EFFORT_COMMAND] == list(range(n))          # a loop topic: every one
    assert got[rc.TOPIC_FAULT_STATE] == list(range(n))            # untapped: rclpy's own
    assert tapped[rc.TOPIC_REFERENCE] == list(range(n + 1))       # the tap: every one
    assert tapped[rc.TOPIC_EFFORT_COMMAND] == list(range(n))
    for node in (writer, reader):
        ex.remove_node(node)
        node.destroy_node()


def test_composed_topics_serve_a_subscriber_that_joins_mid_run_every_sample_from_then_on(
        rclpy_ctx, ros_env, tmp_path):
    """The composed host hands a tapped topic to DDS only while it has a subscriber; the
    recording has every sample regardless, the topics are listed all along, and a subscriber
    that joins mid-run (as ``ros2 topic echo`` would, volatile) gets the samples from then on
    without a gap. (Not necessarily to the last: a reader slower than the run, on a loaded
    machine, may still be behind when the host exits, and nothing waits for it.)"""
    import threading

    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile

    from scenarios.backends.orchestrator import run_one
    from scenarios.config import Scenario, resolve
    from scenarios.recording.mcap_io import PER_SAMPLE_TOPICS
    from graph_common.formats.mcap_reader import topic_counts
    # ppc_deadzone: the paper's PC at 1 kHz loses its sampled loop after ~2 s (docs/findings.md)
    r = resolve(Scenario(name="late", duration_s=4.0, control_rate_hz=1000.0,
                         controllers=("ppc_deadzone",)), output_dir=str(tmp_path))
    progress: list[int] = []
    outcome: list = []
    def run_it() -> None:
        try:
            outcome.append(run_one(r, "ppc_deadzone", tmp_path, ros_env, "composed",
                                   lambda t, k, n: progress.append(k), rtf=0.5))
        except Exception as err:          # RunFailed: its message says why
            outcome.append(err)
    run = threading.Thread(target=run_it)
    probe = Node("late_probe")          # in the graph before the run: discovery has settled
    ex = SingleThreadedExecutor()
    ex.add_node(probe)
    run.start()
    try:
        deadline = time.monotonic() + 120
        while (time.monotonic() < deadline and run.is_alive()
               and (not progress or progress[-1] < 300)):
            ex.spin_once(timeout_sec=0.05)
        assert run.is_alive(), outcome             # the run ended before it got under way
        late = [rc.TOPIC_CONTROLLER_DIAGNOSTICS, rc.TOPIC_FAULT_STATE, rc.TOPIC_REFERENCE]
        listed = late + [rc.TOPIC_CLOCK, rc.TOPIC_ARM_MARKERS, rc.TOPIC_REFERENCE_MARKERS]
        while time.monotonic() < deadline and not set(listed) <= set(
                dict(probe.get_topic_names_and_types())):        # ros2 topic list
            ex.spin_once(timeout_sec=0.05)
        assert set(listed) <= set(dict(probe.get_topic_names_and_types()))
        assert progress and progress[-1] < r.samples - 500, progress[-3:]   # joins mid-run
        # ``ros2 topic echo --qos-history keep_all --qos-durability volatile``: a reader that
        # wants every sample from its match on (its history holds what it has not read yet)
        echo = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1,
                          reliability=rc.QOS_LOCKSTEP.reliability,
                          durability=DurabilityPolicy.VOLATILE)
        stamps: dict[str, list[int]] = defaultdict(list)
        for t in late:
            probe.create_subscription(msg_type(t), t, lambda m, t=t: stamps[t].append(
                rc.stamp_to_ns(m.header.stamp)), echo)
        while run.is_alive() and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        quiet = time.monotonic()                               # what is still in flight
        while time.monotonic() - quiet < 1.0 and time.monotonic() < deadline:
            before = sum(map(len, stamps.values()))
            ex.spin_once(timeout_sec=0.05)
            if sum(map(len, stamps.values())) != before:
                quiet = time.monotonic()
    finally:
        run.join(timeout=300)
        ex.remove_node(probe)
        probe.destroy_node()
    assert outcome and getattr(outcome[0], "status", None) == "completed", outcome
    last = (r.samples - 1) * 1_000_000
    for t in late:
        got = stamps[t]
        assert len(got) >= 100, t
        assert got == list(range(got[0], got[-1] + 1, 1_000_000)), (t, got[:3], got[-3:])
        assert 0 < got[0] and got[-1] <= last, t               # nothing from before it joined
    counts = topic_counts(tmp_path / "ppc_deadzone.mcap")
    assert all(counts[t] == r.samples for t in PER_SAMPLE_TOPICS), counts


def _run_in_thread(r, backend: str, out, ros_env, rtf: float):
    """run_one of ``r``'s only controller in a thread: (thread, progress list, outcome list)."""
    import threading

    from scenarios.backends.orchestrator import run_one
    progress: list[int] = []
    outcome: list = []

    def run_it() -> None:
        try:
            outcome.append(run_one(r, r.controllers[0], out, ros_env, backend,
                                   lambda t, k, n: progress.append(k), rtf=rtf))
        except Exception as err:          # RunFailed: its message says why
            outcome.append(err)
    return threading.Thread(target=run_it), progress, outcome


def _spin_until(ex, cond, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not cond():
        ex.spin_once(timeout_sec=0.05)


def test_a_parameter_change_mid_run_is_in_the_record_and_lock_step_ones_are_refused(
        rclpy_ctx, ros_env, tmp_path):
    """``ros2 param set /ppc_controller ppc_deadzone.k2 400`` mid-run (composed): accepted, recorded
    on /parameter_events and in the recording's metadata with its simulation time, and in the
    summary row; use_sim_time (every node) and the plant's rate are refused with a reason."""
    from mcap.reader import make_reader

    from scenarios.analysis.scoring import score_file
    from scenarios.config import Scenario, resolve
    from graph_common.formats.mcap_reader import read_metadata
    r = resolve(Scenario(name="live_gain", duration_s=3.0, control_rate_hz=1000.0,
                         controllers=("ppc_deadzone",)), output_dir=str(tmp_path))
    run, progress, outcome = _run_in_thread(r, "composed", tmp_path, ros_env, rtf=0.5)
    probe = Node("param_probe")
    ex = SingleThreadedExecutor()
    ex.add_node(probe)
    run.start()
    try:
        _spin_until(ex, lambda: not run.is_alive() or (progress and progress[-1] >= 500), 120)
        assert run.is_alive(), outcome
        k_set = progress[-1]
        ok = call(ex, probe, SetParameters, "/ppc_controller/set_parameters",
                  SetParameters.Request(parameters=[Parameter("ppc_deadzone.k2", value=400.0)
                                                    .to_parameter_msg()]))
        assert ok.results[0].successful, ok
        for node in ("ppc_controller", "fault_injector", "puma_sim"):
            bad = call(ex, probe, SetParameters, f"/{node}/set_parameters",
                       SetParameters.Request(parameters=[Parameter("use_sim_time", value=False)
                                                         .to_parameter_msg()]))
            assert not bad.results[0].successful, node
            assert "use_sim_time: fixed for the run" in bad.results[0].reason, node
        bad = call(ex, probe, SetParameters, "/puma_sim/set_parameters",
                   SetParameters.Request(parameters=[Parameter("control_rate_hz", value=2000.0)
                                                     .to_parameter_msg()]))
        assert not bad.results[0].successful and "control_rate_hz" in bad.results[0].reason
        got = call(ex, probe, GetParameters, "/ppc_controller/get_parameters",
                   GetParameters.Request(names=["use_sim_time", "ppc_deadzone.k2"]))
        assert got.values[0].bool_value is True and got.values[1].double_value == 400.0
        _spin_until(ex, lambda: False, 0.6)       # progress is reported every 0.2 s of wall time
        k_after = progress[-1]
        _spin_until(ex, lambda: not run.is_alive(), 300)
    finally:
        run.join(timeout=300)
        ex.remove_node(probe)
        probe.destroy_node()
    assert outcome and getattr(outcome[0], "status", None) == "completed", outcome
    mcap = tmp_path / "ppc_deadzone.mcap"
    changes = read_metadata(mcap)["parameter_changes"]["changes"]
    assert [(c["node"], c["name"], c["value"]) for c in changes] == [
        ("/ppc_controller", "ppc_deadzone.k2", 400.0)]            # the refusals changed nothing
    # stamped in simulation time, between the samples seen before and after the call
    h = r.period_ns * 1e-9
    assert (k_set - 1) * h <= changes[0]["time_s"] <= (k_after + 1) * h, (changes, k_set)
    with open(mcap, "rb") as f:
        events = [m for _, c, m in make_reader(f).iter_messages(topics=[rc.TOPIC_PARAMETER_EVENTS])]
    # recorded when the recorder saw it: on the run's clock, at or after the change's stamp
    # (the event reaches the recorder a few samples later under load), within the run
    from rclpy.serialization import deserialize_message
    from rcl_interfaces.msg import ParameterEvent
    (seen,) = [m.log_time for m in events if deserialize_message(
        m.data, ParameterEvent).changed_parameters]
    assert round(changes[0]["time_s"] * 1e9) <= seen <= (r.samples - 1) * r.period_ns
    assert score_file(mcap)["parameter_changes"] == changes


class _Graph:
    """A node's graph view for :func:`ros_common.foreign_publishers`: the publishers of each
    topic as (node name or None while undiscovered, GID byte), changed by ``views`` one per
    look."""

    def __init__(self, *views: dict[str, list]) -> None:
        self.views = list(views)

    def get_publishers_info_by_topic(self, topic):
        from types import SimpleNamespace
        view = self.views.pop(0) if len(self.views) > 1 else self.views[0]
        return [SimpleNamespace(node_name=n.rsplit("/", 1)[1] if n else "_NODE_NAME_UNKNOWN_",
                                node_namespace="/", endpoint_gid=[g] * 24)
                for n, g in view.get(topic, [])]


def test_foreign_publishers_are_every_publisher_of_a_graph_topic_but_its_one_writer():
    """Named, or by GID alone while discovery has not named its node; a lone undiscovered
    publisher (the writer itself, early) and topics outside the graph are nobody's."""
    js = rc.TOPIC_JOINT_STATES
    assert rc.foreign_publishers(_Graph({js: [("/puma_sim", 1)]}), [js]) == []
    assert rc.foreign_publishers(_Graph({js: [(None, 1)]}), [js]) == []
    assert rc.foreign_publishers(_Graph({"/mine": [("/a", 1), ("/b", 2)]}), ["/mine"]) == []
    named = rc.foreign_publishers(_Graph({js: [("/puma_sim", 1), ("/intruder", 2)]}), [js])
    assert [str(f) for f in named] == [f"/intruder on {js} (GID {'.'.join(['02'] * 16)})"]
    unnamed = rc.foreign_publishers(_Graph({js: [("/puma_sim", 1), (None, 3)]}), [js])
    assert [str(f) for f in unnamed] == [
        f"a node not yet discovered on {js} (GID {'.'.join(['03'] * 16)})"]
    # the writer of one topic publishing another is foreign there
    cmd = rc.TOPIC_EFFORT_COMMAND
    assert [f.node for f in rc.foreign_publishers(
        _Graph({cmd: [("/ppc_controller", 1), ("/puma_sim", 4)]}), [js, cmd])] == ["/puma_sim"]


def test_a_protocol_refusal_waits_for_discovery_to_name_the_foreign_node(monkeypatch):
    """The node is named once the graph shows it (within NAMING_WAIT_S); until then, or with
    no foreign publisher at all, the message says what it can, and names the topic."""
    cmd = rc.TOPIC_EFFORT_COMMAND
    late = _Graph({cmd: [("/ppc_controller", 1), (None, 2)]},
                  {cmd: [("/ppc_controller", 1), (None, 2)]},
                  {cmd: [("/ppc_controller", 1), ("/intruder", 2)]})
    text = rc.protocol_refusal(late, cmd, "command stamped 0 ns")
    assert text.startswith(f"foreign publisher /intruder on {cmd} (GID 02.")
    assert "command stamped 0 ns; not a node of the run's graph" in text
    monkeypatch.setattr(rc, "NAMING_WAIT_S", 0.2)
    never = _Graph({cmd: [("/ppc_controller", 1), (None, 2)]})
    assert rc.protocol_refusal(never, cmd, "x").startswith(
        f"foreign publisher a node not yet discovered on {cmd}")
    alone = _Graph({cmd: [("/ppc_controller", 1)]})
    assert rc.protocol_refusal(alone, cmd, "command stamped 0 ns") == (
        f"protocol: command stamped 0 ns on {cmd}")


_ROUNDS = {   # messages the fault injector gets, (kind, t in ms); whether it ends the run
    "in turn": ([("s", 0), ("c", 0), ("c", 1), ("s", 1), ("s", 2)], False),
    "a command before its state": ([("c", 0), ("s", 0), ("c", 1), ("s", 1)], False),
    "a command of an answered sample": ([("s", 0), ("c", 0), ("s", 1), ("c", 0)], True),
    "a state of an answered sample": ([("s", 0), ("c", 0), ("s", 0)], True),
    "a second command waiting": ([("c", 0), ("c", 5)], True),
    "a second state waiting": ([("s", 0), ("s", 1)], True),
}


@pytest.mark.parametrize("case", list(_ROUNDS))
def test_the_fault_injector_refuses_a_state_or_command_out_of_turn(rclpy_ctx, monkeypatch,
                                                                    case):
    """One sample is in flight in the lock-step round: a state or command stamped at or before
    the last answered sample, or while another of its kind waits, ends the run (protocol)
    naming the topic; every message in turn is answered."""
    from fault_injector_node.node import FaultInjectorNode
    from graph_common.formats import cdr
    monkeypatch.setattr(rc, "NAMING_WAIT_S", 0.0)
    node = FaultInjectorNode()
    try:
        sent, refused = _ROUNDS[case]
        for kind, ms in sent:
            t_ns = ms * 1_000_000
            if kind == "s":
                node._on_state(cdr.encode_joint_state(t_ns, rc.JOINT_NAMES, (0.1,) * 3,
                                                      (0.0,) * 3))
            else:
                node._on_command(cdr.encode_joint_state(t_ns, rc.JOINT_NAMES, effort=(1.0,) * 3))
        assert node.ending.finished.done() is refused, node.ending.message
        if refused:
            assert node.ending.exit_code == rc.ExitCode.PROTOCOL
            topic = rc.TOPIC_JOINT_STATES if "state" in case else rc.TOPIC_EFFORT_COMMAND
            assert node.ending.message.startswith("protocol: ") and "out of turn" in (
                node.ending.message) and node.ending.message.endswith(f" on {topic}")
        else:
            assert node._answered == max(ms for kind, ms in sent if kind == "c") * 1_000_000
    finally:
        node.destroy_node()


def _foreign_message(topic: str):
    """An intruder's message for ``topic``, unlike any of the graph's: its type's default,
    a clock at 999 s, a joint state stamped 0 with efforts of 50 N·m (``ros2 topic pub`` of a
    copied command)."""
    import importlib

    from scenarios.recording.mcap_io import PROJECT_TOPICS
    type_name, kind = PROJECT_TOPICS[topic]
    pkg, _, name = type_name.split("/")
    msg = getattr(importlib.import_module(f"{pkg}.msg"), name)()
    if isinstance(msg, JointState):
        msg = rc.joint_state(0, (0.0,) * 3, (0.0,) * 3, (50.0,) * 3)
    elif hasattr(msg, "clock"):
        msg.clock.sec = 999
    return msg, rc.QOS_LATCHED if kind == "latched" else rc.QOS_LOCKSTEP


#: Every topic of the graph on composed; on processes again the commands, which the plant's
#: and the injector's processes refuse (the controller's refusal is the composed one's code).
_FOREIGN_CASES = ([("composed", t) for t in rc.TOPIC_WRITERS]
                  + [("processes", t) for t in (rc.TOPIC_EFFORT_COMMAND, rc.TOPIC_APPLIED_EFFORT)])


@pytest.mark.parametrize("backend,topic", _FOREIGN_CASES)
def test_a_foreign_publisher_on_any_graph_topic_stops_the_run_naming_it_and_is_not_recorded(
        rclpy_ctx, ros_env, tmp_path, backend, topic):
    """What ``ros2 topic pub --qos-durability transient_local --qos-reliability reliable <topic>
    …`` does mid-run, on every topic of the graph: the run fails with the one protocol message
    naming the topic and the foreign publisher, whichever node sees it first; no traceback in
    any node's log; the recording is closed, and no message of the intruder is in it."""
    import dataclasses

    from mcap.reader import make_reader
    from rclpy.serialization import serialize_message

    from scenarios.config import Scenario, load_scenario, resolve
    from graph_common.formats.mcap_reader import read_metadata
    if topic == rc.TOPIC_MEASURED_STATES:       # only a run with sensor faults has it
        sensor_noise = Path(__file__).parents[1] / "scenarios" / "sensor_noise.yaml"
        sc = dataclasses.replace(load_scenario(sensor_noise), name="foreign", duration_s=3.0,
                                 control_rate_hz=1000.0, controllers=("pid",))
    else:
        sc = Scenario(name="foreign", duration_s=3.0, control_rate_hz=1000.0,
                      controllers=("pid",))
    r = resolve(sc, output_dir=str(tmp_path))
    run, progress, outcome = _run_in_thread(r, backend, tmp_path, ros_env, rtf=0.5)
    intruder = Node("intruder")
    ex = SingleThreadedExecutor()
    ex.add_node(intruder)
    msg, qos = _foreign_message(topic)
    run.start()
    try:
        _spin_until(ex, lambda: not run.is_alive() or (progress and progress[-1] >= 200), 120)
        assert run.is_alive(), outcome
        pub = intruder.create_publisher(type(msg), topic, qos)
        for _ in range(20):
            pub.publish(msg)
            ex.spin_once(timeout_sec=0.05)
        _spin_until(ex, lambda: not run.is_alive(), 120)
    finally:
        run.join(timeout=300)
        ex.remove_node(intruder)
        intruder.destroy_node()
    assert outcome and getattr(outcome[0], "outcome", None) is not None, outcome
    failed = outcome[0].outcome
    assert failed.status == "failed", failed
    assert "(protocol): foreign publisher " in failed.message, failed.message
    assert (f"/intruder on {topic} (GID " in failed.message
            or f"a node not yet discovered on {topic} (GID " in failed.message), failed.message
    assert "msgs_conventions.md, foreign publishers" in failed.message
    logs = "".join(f.read_text(errors="replace") for f in tmp_path.rglob("*.log"))
    assert "Traceback" not in logs, logs[-3000:]
    mcap = tmp_path / "pid.mcap"
    assert read_metadata(mcap)["recording"]["status"] == "failed"
    foreign = serialize_message(msg)
    with open(mcap, "rb") as f:
        recorded = [m.data for _, _, m in make_reader(f).iter_messages(topics=[topic])]
    assert foreign not in recorded
    if topic in rc.LOOP_TOPICS | {rc.TOPIC_CLOCK}:
        assert len(recorded) > 0


def test_the_recorder_records_every_nodes_log_lines_at_the_simulation_time_it_has_reached(
        rclpy_ctx, tmp_path):
    """/rosout (rclpy's, stamped by the wall clock) is recorded as sent, logged at the
    simulation time of the last /joint_states recorded: 0 before the first sample."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rclpy.node import Node

    from scenarios.recording.mcap_io import McapSink, recorded_topics
    from scenarios.recording.recorder import RecorderNode
    sink = McapSink(tmp_path / "r.mcap", recorded_topics(False))
    recorder = RecorderNode(sink, samples=10)
    talker = Node("talker")
    ex = rc.make_executor()
    ex.add_node(recorder)
    talker.get_logger().warning("a line of the talker")
    deadline = time.monotonic() + 20
    while sink.counts[rc.TOPIC_ROSOUT] == 0 and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.1)
    recorder.close()
    for n in (recorder, talker):
        n.destroy_node()
    with open(tmp_path / "r.mcap", "rb") as f:
        lines = [(m.log_time, msg.name, msg.msg) for _, _, m, msg in make_reader(
            f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                topics=[rc.TOPIC_ROSOUT])]
    assert (0, "talker", "a line of the talker") in lines
