"""A bare rclpy lock-step ring of the graph's topology, the ceiling the backends are measured against.

Three nodes pass one sensor_msgs/JointState per sample around plant -> controller -> injector
-> plant with the same QoS and executor as the real graph, and nothing else (no physics, no
recording). ``python -m scenarios.backends._ring --role all|plant|controller|injector --samples N
[--raw]``; with ``--raw`` every hop sends serialised bytes (the floor, :class:`RingNode`).
"""
from __future__ import annotations

import argparse
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import JointState

from graph_common import ros_common as rc
from graph_common.formats.cdr import encode_joint_state

STALL_S = 20.0
HOPS = {"plant": ("/ring/a", "/ring/c"), "controller": ("/ring/b", "/ring/a"),
        "injector": ("/ring/c", "/ring/b")}   # role -> (publishes, subscribes)


class RingNode(Node):
    """One hop of the ring. ``raw``: the floor of a hop, what the composed backend's nodes
    send: serialised bytes in (``raw=True``), bytes out (``publish`` of bytes), the plant's
    messages serialised before the ring starts and the other hops passing each one on as it
    came, so that a sample costs the middleware alone."""

    def __init__(self, role: str, samples: int, subscribers_expected: int = 1,
                 raw: bool = False) -> None:
        super().__init__(f"ring_{role}")
        out, inp = HOPS[role]
        self.role, self.samples, self.k, self.raw = role, samples, 0, raw
        self.finished = Future()
        self.frames = ([encode_joint_state(k * 200_000, rc.JOINT_NAMES, (0.0,) * 3, (0.0,) * 3,
                                           (0.0,) * 3) for k in range(samples + 1)]
                       if raw and role == "plant" else [])
        self.pub = self.create_publisher(JointState, out, rc.QOS_LOCKSTEP)
        self.sub = self.create_subscription(JointState, inp,
                                            self.on_raw if raw else self.on_msg,
                                            rc.QOS_LOCKSTEP, raw=raw)
        self.t0 = 0.0
        self.last = time.monotonic()
        if role == "plant":
            self.timer = self.create_timer(0.05, self.try_start)
            self.create_timer(1.0, self.check_stall)

    def check_stall(self) -> None:
        """A ring that has stopped moving ends with STALL (the benchmark reports it)."""
        if not self.finished.done() and time.monotonic() - self.last > STALL_S:
            print(f"STALL at sample {self.k} ({STALL_S:.0f} s without a message; "
                  f"{'started' if self.t0 else 'not started: nothing matched'})", flush=True)
            self.finished.set_result(False)

    def try_start(self) -> None:
        # matched on this side, as the plant starts (transient-local: the other side may follow)
        if self.pub.get_subscription_count() >= 1 and self.sub.get_publisher_count() >= 1:
            self.timer.cancel()
            self.last = time.monotonic()
            self.t0 = time.perf_counter()
            self.pub.publish(self.frames[0] if self.raw else
                             rc.joint_state(0, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3))

    def _next_sample(self) -> bool:
        """The plant's count of a sample come round: whether the ring goes on (else its rate
        is taken and it is finished)."""
        self.k += 1
        self.last = time.monotonic()
        if self.k < self.samples:
            return True
        self.rate = self.samples / (time.perf_counter() - self.t0)
        self.finished.set_result(True)
        return False

    def on_raw(self, data: bytes) -> None:
        if self.role != "plant":
            self.pub.publish(data)
        elif self._next_sample():
            self.pub.publish(self.frames[self.k])

    def on_msg(self, msg: JointState) -> None:
        if self.role != "plant":
            self.pub.publish(rc.joint_state(rc.stamp_to_ns(msg.header.stamp), effort=msg.effort or (0.0,) * 3))
        elif self._next_sample():
            self.pub.publish(rc.joint_state(self.k * 200_000, (0.0,) * 3, (0.0,) * 3, msg.effort))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--role", default="all", choices=["all", *HOPS])
    ap.add_argument("--samples", type=int, default=5000)
    ap.add_argument("--raw", action="store_true",
                    help="serialised bytes through every hop (the floor; RingNode)")
    args, ros = ap.parse_known_args(argv)
    rclpy.init(args=["ring", *ros])
    ex = rc.make_executor()
    roles = list(HOPS) if args.role == "all" else [args.role]
    nodes = [RingNode(r, args.samples, raw=args.raw) for r in roles]
    for n in nodes:
        ex.add_node(n)
    try:
        plant = next((n for n in nodes if n.role == "plant"), None)
        rc.spin_until(ex, plant.finished if plant else Future())
        if plant and plant.finished.result():
            print(f"RATE {plant.rate:.1f}", flush=True)
        elif plant:
            return 1
    except KeyboardInterrupt:
        pass
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
