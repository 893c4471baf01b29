"""The one place that uses rclpy beyond its public API: the two speed paths of a composed
process (the plant's process of ``processes`` too), which rclpy does not offer publicly.

* :func:`drive_sim_clocks`: rclpy offers no public way to run a node on simulation time without
  its time source's own /clock subscription, and through that subscription every sample costs
  a DDS delivery back into the process, a Clock message object and a Time object per node. It
  removes those subscriptions and sets the clocks directly, with the C++ time point rclpy
  itself builds.
* :func:`go_direct`: a tapped :class:`ros_common.GraphPublisher` publishes and asks its
  subscriber count through the publisher's handle, without rclpy's hold on it per call (several
  calls a sample; figures in ``docs/benchmarks.md``). Safe here because the host destroys its
  nodes only after the executor that runs their callbacks has stopped.

Written for the rclpy of :data:`WRITTEN_FOR`; any other version is refused (:func:`check_rclpy`),
so a change of rclpy fails loudly at start-up, with what to do, and never silently
(``tests/test_graph.py``). Nothing else in the tree uses rclpy beyond its public API
(``tests/test_architecture.py``).
"""
from __future__ import annotations

import importlib.metadata

from graph_common import ros_common as rc
from graph_common.formats.cdr import stamp_ns

#: The rclpy release whose internals this module uses (``ros-jazzy-rclpy`` on PyPI).
WRITTEN_FOR = "7.1.6"


def check_rclpy(version: str | None = None) -> None:
    """RuntimeError unless the installed rclpy (or ``version``) is :data:`WRITTEN_FOR`."""
    version = version or importlib.metadata.version("ros-jazzy-rclpy")
    if version != WRITTEN_FOR:
        raise RuntimeError(
            f"rclpy {version} is installed; scenarios/backends/_rclpy_internals.py uses "
            f"internals of rclpy {WRITTEN_FOR} (Node._time_source, Clock.handle, "
            "rcl_time_point_t): adapt it to this version, or run with --backend processes "
            "meanwhile")


def drive_sim_clocks(clock_publisher: rc.GraphPublisher, nodes: list, through=None) -> None:
    """Set the sim-time clocks of ``nodes`` (in this process, ``use_sim_time`` true) from each
    message ``clock_publisher`` publishes, as it publishes it (a tap of the publisher), instead
    of through their time sources' /clock subscriptions, which are removed. /clock itself is
    still published for everyone else; each node's ``use_sim_time`` stays true. ``through``
    (default: none) wraps the function that sets them before it becomes the tap: the composed
    host's :meth:`~scenarios.backends.delivery.LocalDelivery.latest`, which sets them once per
    drain of its in-process messages, whose callbacks never read a node's clock."""
    check_rclpy()
    # after the version gate: rclpy 7.1.6's internals
    from rclpy.clock import ClockType
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    handles = []
    for n in nodes:
        if not n.get_clock().ros_time_is_active:
            raise RuntimeError(f"{n.get_name()}: use_sim_time is not set")
        ts = n._time_source
        if ts._clock_sub is not None:
            n.destroy_subscription(ts._clock_sub)
            ts._clock_sub = None
        handles.append(n.get_clock().handle)
    point, ros_time = _rclpy.rcl_time_point_t, ClockType.ROS_TIME

    def set_clocks(raw: bytes) -> None:
        t = point(stamp_ns(raw), ros_time)
        for h in handles:
            h.set_ros_time_override(t)
    clock_publisher.add_tap(set_clocks if through is None else through(set_clocks))


def go_direct(publishers) -> None:
    """Let each of ``publishers`` (:class:`ros_common.GraphPublisher`, in a host that destroys
    them only after its executor stopped) call its rclpy publisher's handle directly (see the
    module docstring)."""
    check_rclpy()
    for pub in publishers:
        handle = pub.publisher.handle
        pub.bind(handle.publish_raw, handle.get_subscription_count)
