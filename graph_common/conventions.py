"""The graph's conventions that need no rclpy: joint and topic names, exit codes, the sample
period, the check of an incoming 3-vector. The contract is ``msgs_conventions.md``; change both
together. :mod:`graph_common.ros_common` re-exports these for the nodes.
"""
from __future__ import annotations

import enum
import errno
import math
import signal
from collections.abc import Sequence

JOINT_NAMES: tuple[str, str, str] = ("joint_1", "joint_2", "joint_3")

TOPIC_CLOCK = "/clock"
TOPIC_JOINT_STATES = "/joint_states"
TOPIC_MEASURED_STATES = "/measured_joint_states"   # the sensor path's output (sensor faults)
TOPIC_EFFORT_COMMAND = "/effort_command"       # controller -> fault injector
TOPIC_APPLIED_EFFORT = "/applied_effort"       # fault injector -> plant
TOPIC_INERTIAL_PARAMETERS = "/puma_sim/inertial_parameters"
TOPIC_REFERENCE = "/ppc_controller/reference"
TOPIC_CONTROLLER_DIAGNOSTICS = "/ppc_controller/diagnostics"
TOPIC_FAULT_STATE = "/fault_injector/state"
TOPIC_ROBOT_DESCRIPTION = "/robot_description"            # URDF, latched
TOPIC_ARM_MARKERS = "/puma_sim/markers"                    # the arm, 50 Hz of sim time
TOPIC_REFERENCE_MARKERS = "/ppc_controller/reference_markers"   # x_d as a ghost arm
TOPIC_PARAMETER_EVENTS = "/parameter_events"    # rclpy's: every accepted parameter change
TOPIC_ROSOUT = "/rosout"                         # rclpy's: every node's log lines
#: The links' transforms as robot_state_publisher would publish them for the URDF: on DDS by
#: the plant, in recordings and the live view computed from /joint_states by the same function
#: (msgs_conventions.md, "/tf and /tf_static"; tf2_msgs is built at set-up).
TOPIC_TF = "/tf"
TOPIC_TF_STATIC = "/tf_static"
#: The nodes of a run's graph (their fully qualified names).
GRAPH_NODES = ("/puma_sim", "/ppc_controller", "/fault_injector", "/recorder")
#: The one node that writes each topic of the graph (fully qualified). A publisher of one of
#: these topics in any other node is foreign to the run (msgs_conventions.md, "Foreign
#: publishers"); /parameter_events has a writer in every node and is not listed.
TOPIC_WRITERS = {
    **dict.fromkeys((TOPIC_CLOCK, TOPIC_JOINT_STATES, TOPIC_INERTIAL_PARAMETERS,
                     TOPIC_ROBOT_DESCRIPTION, TOPIC_ARM_MARKERS), "/puma_sim"),
    **dict.fromkeys((TOPIC_EFFORT_COMMAND, TOPIC_REFERENCE, TOPIC_CONTROLLER_DIAGNOSTICS,
                     TOPIC_REFERENCE_MARKERS), "/ppc_controller"),
    **dict.fromkeys((TOPIC_APPLIED_EFFORT, TOPIC_FAULT_STATE, TOPIC_MEASURED_STATES),
                    "/fault_injector"),
}
#: The topics of the lock-step round itself: a node of the graph waits for each sample of them.
LOOP_TOPICS = frozenset({TOPIC_JOINT_STATES, TOPIC_MEASURED_STATES, TOPIC_EFFORT_COMMAND,
                         TOPIC_APPLIED_EFFORT})

#: The samples a writer of a per-sample topic keeps in its history (0.2 s at 5 kHz): what a
#: transient-local subscriber that joins mid-run gets first, and how far a reader of the graph
#: may fall behind before it loses a sample (in the lock-step round at most one sample is in
#: flight; the recorder of ``processes`` reads a few behind at most).
HISTORY_DEPTH = 1000

#: The graph's QoS profiles as plain data (``ros_common`` makes the rclpy profiles of them,
#: the recorder writes them as rosbag2's ``offered_qos_profiles``).
#: Lock-step data: reliable, so that no sample of the round is lost; keep-last
#: :data:`HISTORY_DEPTH`, so that no reader outside the graph (``ros2 topic echo``, a viewer
#: that stalls or dies) can ever block or fail a write: a reader more than that many samples
#: behind loses the oldest (its own message-lost event says so) while the run goes on;
#: transient-local so that a reader that matches a writer only after its first sample still
#: gets it (a match has two sides, and a volatile reader whose side comes late never gets
#: sample 0, on which the lock-step round waits). Latched: published once, kept for late
#: joiners (the recorder, ``ros2 topic echo``).
QOS = {
    "lockstep": {"history": "keep_last", "depth": HISTORY_DEPTH, "reliability": "reliable",
                 "durability": "transient_local"},
    "latched": {"history": "keep_last", "depth": 1, "reliability": "reliable",
                "durability": "transient_local"},
    # rcl's rosout profile, which every node's /rosout writer offers (its 10 s lifespan aside)
    "rosout": {"history": "keep_last", "depth": 1000, "reliability": "reliable",
               "durability": "transient_local"},
    # tf2_ros's DynamicBroadcasterQoS, which robot_state_publisher's /tf writer offers
    "tf": {"history": "keep_last", "depth": 100, "reliability": "reliable",
           "durability": "volatile"},
    # rclpy's qos_profile_parameter_events, which every node's /parameter_events writer offers
    "events": {"history": "keep_last", "depth": 1000, "reliability": "reliable",
               "durability": "volatile"},
}


class ExitCode(enum.IntEnum):
    """Process exit codes of the nodes (the orchestrator reports them by name)."""

    OK = 0
    BAD_PARAMETER = 2
    WATCHDOG = 3
    DIVERGED = 4
    PROTOCOL = 5
    LAW_ERROR = 6        # a plug-in law raised, exited, hung or returned what it must not
    DISK_FULL = 7        # the recording's disk filled up

    @property
    def reason(self) -> str:
        """The name a status message (``Ended.reason``) gives it: ``ok``, ``law_error``."""
        return self.name.lower()

    @classmethod
    def reason_of(cls, code: int) -> str:
        """:attr:`reason` of ``code``, or the number as text when it is none of these (a
        signal, a library's own exit)."""
        try:
            return cls(code).reason
        except ValueError:
            return str(code)

    @classmethod
    def of_reason(cls, reason: str) -> "ExitCode | None":
        """The code whose :attr:`reason` ``reason`` is, or None."""
        return next((c for c in cls if c.reason == reason), None)


class Outcome(enum.StrEnum):
    """How a run ended, in the one vocabulary of the recording's status, the orchestrator's
    outcome, the score table and ``summary.json``: a :class:`str`, so it is written as its
    value. The nodes' exit codes map onto it (:meth:`of_exit`)."""

    COMPLETED = "completed"      # every sample, closed complete
    DIVERGED = "diverged"        # the plant's state left the divergence bound (plant.healthy)
    FAILED = "failed"            # a node, a law, the disk or the host failed
    INTERRUPTED = "interrupted"  # stopped by a signal (Ctrl-C, SIGTERM) before its end
    INCOMPLETE = "incomplete"    # a recording read back that was not closed complete

    @classmethod
    def of_exit(cls, code: int) -> "Outcome":
        """The outcome of a run whose deciding node exited with ``code``."""
        return {ExitCode.OK: cls.COMPLETED, ExitCode.DIVERGED: cls.DIVERGED}.get(code,
                                                                                 cls.FAILED)

    @property
    def ended_by_itself(self) -> bool:
        """The run reached an end of its own (every sample, or the divergence bound)."""
        return self in (Outcome.COMPLETED, Outcome.DIVERGED)

    @classmethod
    def overall(cls, outcomes) -> "Outcome":
        """The outcome of several runs: the worst of failed, interrupted, incomplete among
        ``outcomes``, else completed (a diverged run is a finished run)."""
        present = set(outcomes)
        return next((o for o in (cls.FAILED, cls.INTERRUPTED, cls.INCOMPLETE) if o in present),
                    cls.COMPLETED)


#: The signal the orchestrator sends the process that holds a run's recording when it stops the
#: run because the run failed in another of its processes (one died, or ended with a failure):
#: the holder stops as it does on SIGINT and closes the recording with status ``failed``.
STOP_FAILED = signal.SIGUSR1
#: The signal the orchestrator sends a run's host that has said how the run ended but does not
#: exit: the host writes one line per thread that keeps it alive (:data:`HELD_BY`) to its log.
SAY_HOLDERS = signal.SIGUSR2
#: How each of those lines begins.
HELD_BY = "held by thread "


def disk_full(err: BaseException) -> bool:
    """Whether ``err`` is a write that failed for want of space: no space, over quota, or
    beyond the process's file size limit (``ulimit -f``)."""
    return isinstance(err, OSError) and err.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


def disk_full_message(recording: object, err: OSError) -> str:
    """The one line of a run whose ``recording`` could not be written for want of space
    (``err``, the failed write: :func:`disk_full`)."""
    what = ("reached the file size limit of its process (ulimit -f)" if err.errno == errno.EFBIG
            else "the disk filled up")
    return f"{recording}: {what} ({err.strerror}); the recording holds what was written before"


def period_ns(rate_hz: float) -> int:
    """Sample period [ns] of ``rate_hz``, which must divide 1 s into whole nanoseconds."""
    if not (rate_hz > 0.0 and math.isfinite(rate_hz)):
        raise ValueError(f"control_rate_hz must be finite and > 0, got {rate_hz!r}")
    if not 1.0 / (2 ** 63 - 1) <= rate_hz * 1e-9 <= 1.0:      # a period of 1 ns to int64 ns
        raise ValueError(f"control_rate_hz must be at most 1e9 Hz (a period of one "
                         f"nanosecond), got {rate_hz!r}")
    p = round(1e9 / rate_hz)
    if abs(p * rate_hz - 1e9) > 1e-3 * rate_hz:
        raise ValueError(f"control_rate_hz={rate_hz} does not give a whole-nanosecond period")
    return p


def read_vec3(values: Sequence[float], field: str) -> tuple[float, float, float]:
    """``values`` as a checked 3-vector: length 3 and finite, else ValueError naming ``field``."""
    if len(values) != 3:
        raise ValueError(f"{field}: expected 3 values, got {len(values)}")
    a, b, c = float(values[0]), float(values[1]), float(values[2])
    if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
        raise ValueError(f"{field}: non-finite value in {[a, b, c]}")
    return a, b, c
