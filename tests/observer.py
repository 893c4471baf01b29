"""An observer from outside the graph, as the ros2 CLI subscribes (``tests/test_observers.py``).

    python tests/observer.py TOPIC PROFILE MODE SECONDS

PROFILE is the QoS a ros2 CLI verb asks for on the graph's topics (their publishers offer
reliable and transient-local, so ``echo`` takes those with its keep-last 5; ``hz`` and ``bw``
take ``qos_profile_sensor_data``), or one a user can ask for with the ``--qos-*`` flags:

- ``echo``: reliable, keep-last 5, transient-local (``ros2 topic echo``)
- ``echo_volatile``: reliable, keep-last 5, volatile (``--qos-durability volatile``)
- ``sensor``: best effort, keep-last 5, volatile (``ros2 topic hz``, ``ros2 topic bw``)
- ``keep_all``: reliable, keep-all, transient-local (``--qos-history keep_all``)

MODE: ``once`` takes the first message and then goes on reading for SECONDS (what ``echo
--once`` printed, and what came live after it); ``read`` reads for SECONDS from its first
message, as a user watches ``echo`` or ``hz`` once output starts (discovery takes its own time
on a loaded machine); ``slow`` does so with a callback that takes 10 ms; all three wait at most
60 s for that first message. ``stall`` subscribes and never reads, for SECONDS, then is killed
by the test. The rclpy subscription is raw, as the CLI's (``echo --raw``) would be cheapest.
It prints ``{"ready": true}`` once imported and joins the graph (its participant, its node,
its subscription) when a line comes on its standard input, so that a wave of observers joins
together and the interpreter's start-up is not counted in the run's time. Prints one JSON line
at the end: ``{"first": stamp ns, "max": stamp ns, "count": n}`` (stamps of ``header.stamp``,
or ``clock`` for /clock); nothing received gives nulls.
"""
from __future__ import annotations

import json
import sys
import time

import rclpy
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
from puma_ppc_msgs.msg import ControllerDiagnostics
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from graph_common.formats.cdr import stamp_ns

PROFILES = {
    "echo": QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL),
    "echo_volatile": QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5,
                                reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.VOLATILE),
    "sensor": qos_profile_sensor_data,
    "keep_all": QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL),
}


def main() -> None:
    topic, profile, mode, seconds = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4])
    print(json.dumps({"ready": True}), flush=True)
    sys.stdin.readline()                     # the test's word that this observer's wave begins
    rclpy.init()
    node = rclpy.create_node("observer")
    stamps: list[int] = []

    def on(raw: bytes) -> None:
        stamps.append(stamp_ns(raw))
        if mode == "slow":
            time.sleep(0.01)
    kind = {"/clock": Clock, "/ppc_controller/diagnostics": ControllerDiagnostics}
    node.create_subscription(kind.get(topic, JointState), topic, on, PROFILES[profile], raw=True)
    print(json.dumps({"subscribed": True}), flush=True)
    start = time.monotonic()
    if mode == "stall":
        time.sleep(seconds)
    else:
        while not stamps and time.monotonic() - start < 60:
            rclpy.spin_once(node, timeout_sec=0.05)
        start = time.monotonic()             # up to the first message, then SECONDS more
        while time.monotonic() - start < seconds:
            rclpy.spin_once(node, timeout_sec=0.05)
    print(json.dumps({"first": stamps[0] if stamps else None,
                      "max": max(stamps) if stamps else None, "count": len(stamps)}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
