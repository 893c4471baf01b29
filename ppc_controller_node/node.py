"""``ppc_controller``: answers every /joint_states sample with the effort of the selected law.

(Behind the fault injector's sensor path it answers /measured_joint_states instead: parameter
``state_topic``.)
Publishes the command on /effort_command (stamp = the answered sample's stamp), the reference
and the diagnostics; optionally a std_msgs/Float64MultiArray in joint order for a ros2_control
forward_command_controller (effort interface). Contract: ``msgs_conventions.md``.
"""
from __future__ import annotations

import struct
import sys

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from puma_ppc_msgs.msg import ControllerDiagnostics
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import MarkerArray

from ppc_controller_node.base import EXTRA_COLUMNS, Diagnostics, diag_scalars
from ppc_controller_node.plugin import LawError
from ppc_controller_node.laws import (FIXED_PARAMETERS, LAWS, check_law, gain_overrides,
                                      make_gains, make_law, parameter_spec)
from puma_sim_node import visualization
from graph_common.formats import cdr
from graph_common import ros_common as rc



class ControllerNode(Node):
    """Decode the joint state, call the law, encode the effort and the diagnostics."""

    def __init__(self) -> None:
        super().__init__("ppc_controller")
        spec = parameter_spec()
        first = rc.declare_parameters(self, {"controller": spec.pop("controller")})
        self._name = first["controller"]
        check_law(self._name)                # a plug-in's module is imported here
        self._laws = (*LAWS, *(() if self._name in LAWS else (self._name,)))
        spec = {k: v for k, v in parameter_spec(self._laws[len(LAWS):]).items()
                if k != "controller"}
        self._p = {**first, **rc.declare_parameters(self, spec)}
        rc.use_sim_time(self)
        self._law = make_law(self._name, gain_overrides(self._name, self._p),
                             self._p["trajectory"])
        self._law.warm_up()        # compiled before the graph can see this node
        self.ending = rc.Ending()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)
        rc.fixed_parameters(self, FIXED_PARAMETERS)     # asked first: see its docstring
        self._cmd_pub = rc.GraphPublisher(self, JointState, rc.TOPIC_EFFORT_COMMAND,
                                          rc.QOS_LOCKSTEP)
        self._ref_pub = rc.GraphPublisher(self, JointState, rc.TOPIC_REFERENCE, rc.QOS_LOCKSTEP)
        self._ghost_pub = rc.GraphPublisher(self, MarkerArray, rc.TOPIC_REFERENCE_MARKERS,
                                                rc.QOS_LOCKSTEP)
        self._last_marker_ns = None
        self._diag_pub = rc.GraphPublisher(self, ControllerDiagnostics,
                                           rc.TOPIC_CONTROLLER_DIAGNOSTICS, rc.QOS_LOCKSTEP)
        self._messages = ControllerMessages(self._name, tuple(self._law.EXTRA),
                                            self._p["bound.gamma1"],
                                            self._p["bound.settling_time_s"])
        fwd = self._p["forward_command_topic"]
        self._fwd_pub = (self.create_publisher(Float64MultiArray, fwd, rc.QOS_LOCKSTEP)
                         if fwd else None)
        self.create_subscription(JointState, self._p["state_topic"], self._on_state,
                                 rc.QOS_LOCKSTEP, raw=True)
        self.get_logger().info(
            f"law {self._name}, trajectory {self._p['trajectory']}, answering "
            f"{self._p['state_topic']}; judged against the bound |e1| < "
            f"{self._p['bound.gamma1']:g} rad from {self._p['bound.settling_time_s']:g} s"
            + (f"; forwarding u on {fwd}" if fwd else ""))

    def _gains_with(self, params: list) -> object:
        """The running law's gains with ``params`` applied to the current parameters; every
        law's gains are checked (ValueError naming the parameter)."""
        values = {k: self.get_parameter(k).value for k in self._p}
        values.update({p.name: p.value for p in params})
        for law in self._laws:        # a law not running now is checked as well
            if law != self._name:
                gain_overrides(law, values)
        return make_gains(self._name, gain_overrides(self._name, values), self._name)

    def _on_set_parameters(self, params: list) -> SetParametersResult:
        """Gains of any law may change at run time; the whole set is checked against the
        gains' schema before any of it applies (a refusal says why and changes nothing)."""
        try:
            self._gains_with(params)
        except ValueError as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _on_parameters_set(self, params: list) -> None:
        """An accepted set applies from the next sample on (its /parameter_events message,
        stamped in simulation time, is what the recording keeps of it)."""
        self._law.gains = self._gains_with(params)

    @property
    def law(self):
        """The law this node runs (a built-in law, or a plug-in's :class:`PluginShell`)."""
        return self._law

    def _on_state(self, raw: bytes) -> None:
        try:
            t_ns, q, qd = cdr.decode_state(raw, "joint_states")
        except (ValueError, struct.error):
            return   # a diverged last sample: the plant is ending the run
        try:
            u, diag, ref = self._law.step(t_ns, q, qd)
        except LawError as err:      # a plug-in law's own failure: its traceback to the log
            print(err.details, file=sys.stderr, flush=True)
            self.ending.end(self, rc.ExitCode.LAW_ERROR, str(err))
            return
        except ValueError as err:    # the node fails at once, naming the sample
            self.ending.end(self, rc.ExitCode.PROTOCOL, rc.protocol_refusal(
                self, self._p["state_topic"], f"sample t={t_ns} ns not answered: {err}"))
            return
        cmd, ref_msg, diag_msg = self._messages(t_ns, u, diag, ref)
        self._cmd_pub.publish(cmd)
        self._ref_pub.publish(ref_msg)
        self._diag_pub.publish(diag_msg)
        if visualization.marker_due(t_ns, self._last_marker_ns):
            self._last_marker_ns = t_ns
            self._ghost_pub.publish(visualization.reference_markers(t_ns, ref[0]))
        if self._fwd_pub is not None:
            self._fwd_pub.publish(Float64MultiArray(data=list(u)))


class ControllerMessages:
    """The CDR of what the controller publishes for one sample: ``(t_ns, u, diag, ref)`` ->
    (/effort_command, reference, diagnostics). ``diag`` is a Diagnostics or a kernel's
    diagnostics tuple (``base.DIAG_FIELDS``), ``ref`` the reference sample the law was given
    (x_d, xd_d, xdd_d). The diagnostics are a ``puma_ppc_msgs/msg/ControllerDiagnostics`` of
    ``law``: its scalars, the scenario's bound (``bound_gamma1``, ``bound_settling_time_s``,
    the same for every law) and the law's ``extra_names`` (its EXTRA) with their values."""

    def __init__(self, law: str, extra_names: tuple[str, ...], bound_gamma1: float,
                 bound_settling_time_s: float) -> None:
        self._encode = cdr.diagnostics_encoder(law, extra_names)
        self._bound = (float(bound_gamma1), float(bound_settling_time_s))
        self._names = extra_names

    def __call__(self, t_ns: int, u, diag: Diagnostics | tuple, ref) -> tuple[bytes, ...]:
        if isinstance(diag, Diagnostics):
            scalars = diag.scalars()
            extras = tuple(float(diag.extra.get(n, float("nan"))) for n in self._names)
        else:
            scalars = diag_scalars(diag)
            extras = diag[EXTRA_COLUMNS][:len(self._names)]
        return (cdr.encode_joint_state(t_ns, rc.JOINT_NAMES, effort=u),
                _REFERENCE(t_ns, *ref),
                self._encode(t_ns, (*scalars, *self._bound), extras))


_REFERENCE = cdr.joint_state_encoder(rc.JOINT_NAMES, 3, 3, 3)


def main(args: list[str] | None = None) -> None:
    """Console entry point ``ppc_controller``."""
    sys.exit(rc.run(ControllerNode, args))


if __name__ == "__main__":
    main()
