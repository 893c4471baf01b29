"""``fault_injector``: turns the controller's command into the applied effort, sample by sample.

Subscribes /effort_command and /joint_states, and publishes /applied_effort for the same stamp
once both halves of a sample have arrived (in either order), plus the active Gamma1 diagonal and
Gamma2 values on /fault_injector/state. With sensor faults configured (``sensor.*``) it is also
the measurement path: each /joint_states sample goes out at once on /measured_joint_states as
the controller reads it (:mod:`fault_injector_node.sensors`). Contract: ``msgs_conventions.md``.
"""
from __future__ import annotations

import struct
import sys

from rclpy.node import Node
from sensor_msgs.msg import JointState

from fault_injector_node import sensors
from fault_injector_node.faults import FAULT_STATE_NAMES, FaultInjector, config_from_parameters
from graph_common.formats import cdr
from graph_common import ros_common as rc



class FaultInjectorNode(Node):
    """Pairs command and state by stamp, applies the faults, publishes the applied effort."""

    def __init__(self) -> None:
        super().__init__("fault_injector")
        spec = sensors.node_parameter_spec()
        values = rc.declare_parameters(self, spec)
        rc.use_sim_time(self)
        rc.fixed_parameters(self, spec)
        self._core = FaultInjector(config_from_parameters(values))
        self._core.warm_up()       # compiled before the graph can see this node
        self._sensors = sensors.SensorPath(sensors.config_from_parameters(values))
        self._sensors.warm_up()
        self._measured_pub = (None if self._sensors.constants.pass_through else
                              rc.GraphPublisher(self, JointState, rc.TOPIC_MEASURED_STATES,
                                                    rc.QOS_LOCKSTEP))
        self._states: dict[int, tuple] = {}
        self._commands: dict[int, tuple] = {}
        self._answered = -1        # stamp of the last sample answered on /applied_effort
        self.ending = rc.Ending()
        self._out_pub = rc.GraphPublisher(self, JointState, rc.TOPIC_APPLIED_EFFORT,
                                          rc.QOS_LOCKSTEP)
        self._state_pub = rc.GraphPublisher(self, JointState, rc.TOPIC_FAULT_STATE,
                                            rc.QOS_LOCKSTEP)
        self.create_subscription(JointState, rc.TOPIC_EFFORT_COMMAND, self._on_command,
                                 rc.QOS_LOCKSTEP, raw=True)
        self.create_subscription(JointState, rc.TOPIC_JOINT_STATES, self._on_state,
                                 rc.QOS_LOCKSTEP, raw=True)
        self.get_logger().info("faults: " + _stages(self._core.config.joints) + "; sensor path: "
                               + ("none" if self._sensors.constants.pass_through else
                                  _stages(self._sensors.config.joints)))

    def _fail(self, message: str) -> None:
        self.ending.end(self, rc.ExitCode.PROTOCOL, message)

    def _out_of_turn(self, topic: str, what: str, t_ns: int, pending: dict) -> bool:
        """Whether a message stamped ``t_ns`` on ``topic`` breaks the lock-step round (the run
        then ended naming it): one sample is in flight, so a state or command is newer than the
        last answered sample and is the only one of its kind waiting."""
        if t_ns > self._answered and not pending:
            return False
        waiting = f", while the one stamped {min(pending)} ns waits" if pending else ""
        self._fail(rc.protocol_refusal(self, topic, (
            f"{what} stamped {t_ns} ns out of turn: the last answered sample is "
            f"{self._answered} ns{waiting}")))
        return True

    def _on_state(self, raw: bytes) -> None:
        try:
            t_ns, *pair = cdr.decode_state(raw, "joint_states")
        except (ValueError, struct.error):
            return   # a diverged last sample: the plant is ending the run
        if self.ending.finished.done() or self._out_of_turn(
                rc.TOPIC_JOINT_STATES, "state", t_ns, self._states):
            return
        if self._measured_pub is not None:
            self._measured_pub.publish(measured_message(t_ns, *self._sensors.measure(t_ns, *pair)))
        self._states[t_ns] = pair
        self._try(t_ns)

    def _on_command(self, raw: bytes) -> None:
        try:
            t_ns, u = cdr.decode_effort(raw, "effort_command")
        except (ValueError, struct.error) as err:
            t_ns = cdr.stamp_ns(raw) if len(raw) >= 12 else -1
            self._fail(rc.protocol_refusal(self, rc.TOPIC_EFFORT_COMMAND,
                                           f"{err} at t={t_ns} ns"))
            return
        if self.ending.finished.done() or self._out_of_turn(
                rc.TOPIC_EFFORT_COMMAND, "command", t_ns, self._commands):
            return
        self._commands[t_ns] = u
        self._try(t_ns)

    def _try(self, t_ns: int) -> None:
        if self.ending.finished.done():
            return
        if t_ns not in self._states or t_ns not in self._commands:
            return
        (q, qd), u = self._states.pop(t_ns), self._commands.pop(t_ns)
        try:
            u_a, g1, g2 = self._core.apply(t_ns * 1e-9, q, qd, u)
        except ValueError as err:
            self._fail(f"fault model failed at t={t_ns * 1e-9:.6f} s: {err}")
            return
        self._answered = t_ns
        applied, state = injector_messages(t_ns, u_a, g1, g2)
        self._out_pub.publish(applied)
        self._state_pub.publish(state)


def injector_messages(t_ns: int, u_a, g1, g2) -> tuple[bytes, bytes]:
    """CDR of /applied_effort and /fault_injector/state of one sample (also used in-process)."""
    return _APPLIED(t_ns, (), (), u_a), _FAULT_STATE(t_ns, (*g1, *g2))


_APPLIED = cdr.joint_state_encoder(rc.JOINT_NAMES, 0, 0, 3)
_FAULT_STATE = cdr.joint_state_encoder(FAULT_STATE_NAMES, 6, 0, 0)


def measured_message(t_ns: int, q, qd) -> bytes:
    """CDR of /measured_joint_states of one sample (also used in-process)."""
    return cdr.encode_joint_state(t_ns, rc.JOINT_NAMES, q, qd)


def _stages(joints) -> str:
    """The enabled stages of each joint's faults, e.g. ``joint_2: effectiveness, bias``."""
    enabled = ([n for n, stage in vars(j).items() if stage is not None] for j in joints)
    on = [f"joint_{i}: {', '.join(names)}" for i, names in enumerate(enabled, start=1) if names]
    return "; ".join(on) or "none (a pass-through)"


def main(args: list[str] | None = None) -> None:
    """Console entry point ``fault_injector``."""
    sys.exit(rc.run(FaultInjectorNode, args))


if __name__ == "__main__":
    main()
