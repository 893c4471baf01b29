"""``puma_sim``: owns simulation time and steps the plant in lock-step with its command topic.

Per sample k it publishes /clock and /joint_states at t_k = k h, waits for the applied effort
stamped t_k, integrates to t_{k+1}, and repeats for ``round(duration_s * control_rate_hz)`` samples.
Protocol, topics and exit codes: ``msgs_conventions.md``.
"""
from __future__ import annotations

import math
import struct
import sys
import time

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from puma_sim_node import plant

from graph_common.formats import cdr
from graph_common import ros_common as rc
from puma_sim_node import visualization
from puma_sim_node.messages import parameters_json, sample_messages
from puma_sim_node.parameters import constants_from_json, parameter_spec
from rclpy.duration import Duration


class PumaSimNode(Node):
    """The plant node. ``ending`` (:class:`ros_common.Ending`) says when and how the run ended;
    ``blame`` (sample -> text), if set, names the late node in the watchdog message."""

    def __init__(self) -> None:
        super().__init__("puma_sim")
        p = rc.declare_parameters(self, parameter_spec())
        rc.fixed_parameters(self, parameter_spec())
        self._h_ns = rc.period_ns(p["control_rate_hz"])
        self._h_s = self._h_ns * 1e-9
        self._n_samples = int(round(p["duration_s"] * 1e9 / self._h_ns))
        if self._n_samples < 1:
            raise ValueError(f"duration_s={p['duration_s']} gives no sample")
        uncertain = None
        if p["uncertainty_enabled"] and p["uncertainty_constants"]:
            uncertain = constants_from_json(p["uncertainty_constants"])
        elif p["uncertainty_enabled"]:
            rng = np.random.default_rng(int(p["uncertainty_seed"]))
            uncertain = plant.draw_uncertain_params(rng, float(p["uncertainty_scale"]),
                                                    gravity=bool(p["uncertainty_gravity"]))
        self._config = plant.PlantConfig(
            friction=bool(p["friction"]), substeps=int(p["substeps"]), uncertain_params=uncertain,
            uncertainty_time_s=float(p["uncertainty_time_s"]) if uncertain else math.inf)
        self._state = plant.PlantState(0.0, rc.read_vec3(p["initial_position"], "initial_position"),
                                       rc.read_vec3(p["initial_velocity"], "initial_velocity"))
        plant.warm_up(self._config)   # compiled before the start gate can open
        self._p = p
        self._rtf = float(p["real_time_factor"])
        if not (math.isfinite(self._rtf) and self._rtf >= 0.0):
            raise ValueError(f"real_time_factor must be finite and >= 0, got {self._rtf}")
        self._wall0: float | None = None
        self._k = 0
        self._last_effort = (0.0, 0.0, 0.0)
        self._waiting_since = time.monotonic()
        self._started = False
        self.ending = rc.Ending()
        self.blame = None

        self._clock_pub = rc.GraphPublisher(self, ClockMsg, rc.TOPIC_CLOCK, rc.QOS_LOCKSTEP)
        self._state_pub = rc.GraphPublisher(self, JointState, rc.TOPIC_JOINT_STATES,
                                            rc.QOS_LOCKSTEP)
        self._params_pub = rc.GraphPublisher(self, String, rc.TOPIC_INERTIAL_PARAMETERS,
                                                 rc.QOS_LATCHED)
        self._description_pub = rc.GraphPublisher(self, String, rc.TOPIC_ROBOT_DESCRIPTION,
                                                      rc.QOS_LATCHED)
        self._markers_pub = rc.GraphPublisher(self, MarkerArray, rc.TOPIC_ARM_MARKERS,
                                                  rc.QOS_LOCKSTEP)
        # as robot_state_publisher would for the URDF of /robot_description
        self._tf_pub = rc.GraphPublisher(self, TFMessage, rc.TOPIC_TF, rc.QOS_TF)
        self._tf_static_pub = rc.GraphPublisher(self, TFMessage, rc.TOPIC_TF_STATIC,
                                                rc.QOS_LATCHED)
        self._last_marker_ns = None
        self._cmd_sub = self.create_subscription(JointState, p["command_topic"], self._on_command,
                                                 rc.QOS_LOCKSTEP, raw=True)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._tick = self.create_timer(0.02, self._on_tick, clock=steady)
        self.get_logger().info(
            f"{self._n_samples} samples at {p['control_rate_hz']:g} Hz ({self._h_ns} ns), "
            f"friction {'on' if self._config.friction else 'off'}, substeps "
            f"{self._config.substeps}, inertia uncertainty "
            + (f"from t = {self._config.uncertainty_time_s:g} s" if uncertain else "none")
            + (f", paced at {self._rtf:g}x real time" if self._rtf > 0 else ""))
        self._publish_parameters(uncertain)
        self._description_pub.publish(String(data=visualization.urdf()))
        self._tf_static_pub.publish(visualization.tf_static())

    @property
    def clock_publisher(self) -> rc.GraphPublisher:
        """The /clock publisher (a composed host sets its nodes' sim clocks from it)."""
        return self._clock_pub

    def _publish_parameters(self, uncertain: plant.PumaParams | None) -> None:
        text = parameters_json(self._config)
        self._params_pub.publish(String(data=text))
        if uncertain:
            self.get_logger().info(f"inertial constants: {text}")

    @property
    def sample(self) -> int:
        """The sample the plant is at (waiting for its command, or the last one)."""
        return self._k

    def _finish(self, code: rc.ExitCode, message: str) -> None:
        self._tick.cancel()
        self.ending.end(self, code, message)

    def flush(self, timeout_s: float = 10.0) -> bool:
        """Wait until every subscriber has acknowledged every sample (called after the run, so
        that a lagging recorder loses nothing when this process exits)."""
        wait = Duration(seconds=timeout_s)
        return all(pub.publisher.wait_for_all_acked(wait)
                   for pub in (self._state_pub, self._clock_pub))

    def _on_tick(self) -> None:
        """Wall-clock housekeeping only: start-up matching and the watchdog, never sim time."""
        waited = time.monotonic() - self._waiting_since
        if not self._started:
            if (self._state_pub.get_subscription_count() >= self._p["min_state_subscribers"]
                    and self._clock_pub.get_subscription_count() >= self._p["min_clock_subscribers"]
                    and self._cmd_sub.get_publisher_count() >= 1):
                # matched on this side; a subscriber whose own side of a match comes later
                # still gets sample 0 (lock-step topics are transient-local), so start now
                self._started = True
                self._publish_sample()
            elif waited > self._p["startup_timeout_s"]:
                self._finish(
                    rc.ExitCode.WATCHDOG, f"watchdog: no matched graph after {waited:.1f} s"
                    f" (subscribers on {rc.TOPIC_JOINT_STATES}: "
                    f"{self._state_pub.get_subscription_count()}, publishers on "
                    f"{self._p['command_topic']}: {self._cmd_sub.get_publisher_count()}, "
                    f"subscribers on {rc.TOPIC_CLOCK}: "
                    f"{self._clock_pub.get_subscription_count()})")
        elif waited > self._p["watchdog_timeout_s"]:
            self._finish(rc.ExitCode.WATCHDOG, f"watchdog: waited {waited:.1f} s for "
                         f"{self._p['command_topic']} at sample {self._k} "
                         f"(t={self._state.t_s:.6f} s): {self._late_node()}")

    def _late_node(self) -> str:
        if self.blame is not None:
            return self.blame(self._k)
        who = sorted({i.node_name for i in self.get_publishers_info_by_topic(
            self._p["command_topic"])}) or ["no publisher"]
        return f"not answered by {', '.join(who)} (or a node before it)"

    def _publish_sample(self) -> None:
        t_ns = self._k * self._h_ns
        if self._rtf > 0.0:             # pacing only delays a sample; it never changes one
            now = time.monotonic()
            if self._wall0 is None:
                self._wall0 = now - t_ns * 1e-9 / self._rtf
            wait = self._wall0 + t_ns * 1e-9 / self._rtf - now
            if wait > 0.0:
                time.sleep(wait)
        clock, state = sample_messages(t_ns, self._state, self._last_effort)
        self._clock_pub.publish(clock)
        self._state_pub.publish(state)
        if visualization.marker_due(t_ns, self._last_marker_ns):
            self._last_marker_ns = t_ns
            self._markers_pub.publish(visualization.arm_markers(t_ns, self._state.q))
            self._tf_pub.publish(visualization.tf_message(t_ns, self._state.q))
        self._waiting_since = time.monotonic()

    def _refused(self, raw: bytes, expected: int):
        """The command's effort if it is a valid answer to the sample, else None with the run
        ended naming what is wrong (its decoding, its stamp, its effort, in that order) and
        who sent it if that is a foreign publisher (:func:`ros_common.protocol_refusal`)."""
        topic = self._p["command_topic"]
        try:
            got, _, _, _, effort = cdr.decode_joint_state(raw)
        except (ValueError, struct.error) as err:
            return self._refuse(topic, f"undecodable command: {err}")
        if not self._started or got != expected:
            return self._refuse(topic, f"command stamped {got} ns, expected {expected} ns "
                                f"(sample {self._k})")
        try:
            return rc.read_vec3(effort, f"{topic}.effort")
        except ValueError as err:
            return self._refuse(topic, f"{err} at sample {self._k}")

    def _refuse(self, topic: str, detail: str) -> None:
        self._finish(rc.ExitCode.PROTOCOL, rc.protocol_refusal(self, topic, detail))

    def _on_command(self, raw: bytes) -> None:
        if self.ending.finished.done():
            return
        expected = self._k * self._h_ns
        try:
            got, tau = cdr.decode_effort(raw, self._p["command_topic"])   # the usual case
        except (ValueError, struct.error):
            got = None
        if got is None or not self._started or got != expected:
            tau = self._refused(raw, expected)
            if tau is None:
                return
        self._state = plant.step(self._state, tau, self._h_s, self._config)
        self._last_effort = tau
        self._k += 1
        if not plant.state_healthy(self._state, self._p["max_speed_rad_s"]):
            self._publish_sample()
            self._finish(rc.ExitCode.DIVERGED, f"diverged at t={self._k * self._h_s:.6f} s "
                         f"(q={self._state.q}, qd={self._state.qd})")
        elif self._k >= self._n_samples:
            self._finish(rc.ExitCode.OK, f"done: {self._n_samples} samples, "
                         f"t_end={self._k * self._h_s:.6f} s")
        else:
            self._publish_sample()


def main(args: list[str] | None = None) -> None:
    """Console entry point ``puma_sim``."""
    sys.exit(rc.run(PumaSimNode, args))


if __name__ == "__main__":
    main()
