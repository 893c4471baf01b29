"""puma_sim over real DDS: lock-step sample count, stamps, watchdog, graph and parameters."""
from __future__ import annotations

import sys
import time

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rcl_interfaces.srv import GetParameters
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from graph_common import ros_common as rc

PY = sys.executable


class Answerer(Node):
    """Answers every /joint_states sample with a zero-gravity-ish holding torque, same stamp."""

    def __init__(self, answer: bool = True) -> None:
        super().__init__("answerer")
        self.stamps: list[int] = []
        self.answer = answer
        self.pub = self.create_publisher(JointState, rc.TOPIC_APPLIED_EFFORT, rc.QOS_LOCKSTEP)
        self.create_subscription(JointState, rc.TOPIC_JOINT_STATES, self.on_state,
                                 rc.QOS_LOCKSTEP)

    def on_state(self, msg: JointState) -> None:
        t = rc.stamp_to_ns(msg.header.stamp)
        self.stamps.append(t)
        if self.answer:
            self.pub.publish(rc.joint_state(t, effort=(0.0, -36.95, 0.25)))


def spin_until_exit(node: Node, proc, timeout_s: float) -> None:
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    deadline = time.monotonic() + timeout_s
    while proc.poll() is None and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    ex.remove_node(node)


def sim_args(**params) -> list[str]:
    args = [PY, "-m", "puma_sim_node.node", "--ros-args"]
    for k, v in params.items():
        args += ["-p", f"{k}:={v}"]
    return args


def test_n_samples_for_n_steps_with_strictly_increasing_stamps(procs, rclpy_ctx):
    node = Answerer()
    p = procs.start(sim_args(control_rate_hz=1000.0, duration_s=0.5))
    spin_until_exit(node, p, 60)
    out, err = p.communicate(timeout=10)
    assert p.returncode == 0, err
    assert len(node.stamps) == 500
    assert node.stamps == [k * 1_000_000 for k in range(500)]   # t_k = k h, strictly increasing
    node.destroy_node()


def test_watchdog_fires_when_nobody_answers_and_names_the_topic(procs, rclpy_ctx):
    node = Answerer(answer=False)
    p = procs.start(sim_args(duration_s=1.0, watchdog_timeout_s=0.5))
    spin_until_exit(node, p, 30)
    _, err = p.communicate(timeout=10)
    assert p.returncode == rc.ExitCode.WATCHDOG
    assert rc.TOPIC_APPLIED_EFFORT in err and "watchdog" in err
    assert node.stamps == [0]          # it published sample 0 and never advanced
    node.destroy_node()


class LateAnswerer(Answerer):
    """Subscribes to /joint_states only once /clock sample 0 has arrived, i.e. after the plant
    published /joint_states sample 0: its side of that match comes late, as a loaded machine
    can make it come for any subscriber of the graph (seen in CI: the round waited for sample 0
    until the watchdog fired)."""

    def __init__(self) -> None:
        Node.__init__(self, "late_answerer")
        self.stamps: list[int] = []
        self.answer = True
        self.pub = self.create_publisher(JointState, rc.TOPIC_APPLIED_EFFORT, rc.QOS_LOCKSTEP)
        self.state_sub = None
        self.create_subscription(ClockMsg, rc.TOPIC_CLOCK, self.on_clock, rc.QOS_LOCKSTEP)

    def on_clock(self, msg) -> None:
        if self.state_sub is None:
            self.clock_at_subscription = rc.stamp_to_ns(msg.clock)
            self.state_sub = self.create_subscription(JointState, rc.TOPIC_JOINT_STATES,
                                                      self.on_state, rc.QOS_LOCKSTEP)


def test_a_subscriber_matched_after_sample_0_still_gets_it_and_the_run_completes(procs,
                                                                               rclpy_ctx):
    node = LateAnswerer()
    p = procs.start(sim_args(control_rate_hz=1000.0, duration_s=0.05, min_state_subscribers=0,
                             min_clock_subscribers=1, watchdog_timeout_s=10.0))
    spin_until_exit(node, p, 60)
    _, err = p.communicate(timeout=10)
    assert node.clock_at_subscription == 0          # it subscribed after sample 0 was out
    assert p.returncode == 0, err
    assert node.stamps == [k * 1_000_000 for k in range(50)]
    node.destroy_node()


def test_divergence_exits_with_its_own_code(procs, rclpy_ctx):
    node = Answerer()
    # the answerer's holding torque is wrong far from home; a tiny speed bound trips at once
    p = procs.start(sim_args(duration_s=1.0, max_speed_rad_s=0.01,
                             initial_position="[0.0, 1.0, 0.0]"))
    spin_until_exit(node, p, 30)
    _, err = p.communicate(timeout=10)
    assert p.returncode == rc.ExitCode.DIVERGED and "diverged at t=" in err
    node.destroy_node()


def test_bad_parameter_is_refused_with_its_name(procs):
    p = procs.start(sim_args(control_rate_hz=-5.0))
    _, err = p.communicate(timeout=300)
    assert p.returncode == rc.ExitCode.BAD_PARAMETER and "control_rate_hz" in err


def test_graph_and_parameter_services_as_the_ros2_cli_sees_them(procs, rclpy_ctx):
    node = Node("cli_probe")
    procs.start(sim_args(duration_s=1.0, startup_timeout_s=20.0, substeps=3))
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and "puma_sim" not in node.get_node_names():
        ex.spin_once(timeout_sec=0.1)
    assert "puma_sim" in node.get_node_names()
    while time.monotonic() < deadline:           # ros2 topic list -t
        topics = dict(node.get_topic_names_and_types())
        if rc.TOPIC_JOINT_STATES in topics:
            break
        ex.spin_once(timeout_sec=0.1)
    assert topics[rc.TOPIC_JOINT_STATES] == ["sensor_msgs/msg/JointState"]
    assert topics[rc.TOPIC_CLOCK] == ["rosgraph_msgs/msg/Clock"]
    client = node.create_client(GetParameters, "/puma_sim/get_parameters")   # ros2 param get
    assert client.wait_for_service(timeout_sec=10)
    fut = client.call_async(GetParameters.Request(names=["substeps", "control_rate_hz"]))
    ex.spin_until_future_complete(fut, timeout_sec=10)
    values = fut.result().values
    assert values[0].integer_value == 3 and values[1].double_value == 5000.0
    ex.remove_node(node)
    node.destroy_node()


def test_given_inertial_constants_are_used_as_they_are_and_not_drawn(procs, rclpy_ctx):
    """The orchestrator passes the draw it recorded (``uncertainty_constants``): the plant uses
    exactly those constants, whatever its seed would draw, and refuses a malformed set."""
    import json

    from puma_sim_node.model import NOMINAL
    given = {**NOMINAL.as_dict(), "I1": 1.2345, "g2": -40.5}
    node = Answerer()
    p = procs.start(sim_args(duration_s=0.05, uncertainty_enabled="true", uncertainty_seed=7,
                             uncertainty_constants=f"'{json.dumps(given)}'"))
    spin_until_exit(node, p, 60)
    _, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    published = json.loads(err.split("inertial constants: ", 1)[1].splitlines()[0])
    assert published["uncertain"] == given
    node.destroy_node()
    bad = procs.start(sim_args(uncertainty_enabled="true",
                               uncertainty_constants="'{\"I1\": 1.0}'"))
    _, err = bad.communicate(timeout=300)
    assert bad.returncode == rc.ExitCode.BAD_PARAMETER and "uncertainty_constants" in err
