"""In-process delivery of the composed backend (``scenarios/backends/delivery.py``): the queue's
order, the DDS copies the local subscriptions drop, and a topic that goes to DDS only once a
subscription outside the process is matched, with the history a writer would give it."""
from __future__ import annotations

import time
from collections import defaultdict

import pytest
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState

from graph_common import ros_common as rc
from graph_common.formats import cdr
from scenarios.backends import delivery


def _msg(k: int) -> bytes:
    return cdr.encode_joint_state(k, rc.JOINT_NAMES, effort=(0.0, 0.0, 0.0))


def test_the_queue_delivers_first_in_first_out_after_the_publishing_callback_in_batches():
    """A message published from a callback is delivered after every message queued before it
    (as an executor would: never inside the callback that published it); a drain ends when
    its slice of wall time is over (looked at every CHECK messages) or the queue is empty; the
    host is woken when a message comes to an empty queue, once, and never during a drain."""
    wakes, log = [], []
    now = [0.0]                                  # a clock that the test moves
    local = delivery.LocalDelivery(lambda: wakes.append(len(log)), slice_s=1.0,
                                   clock=lambda: now[0])
    second = local.to([lambda raw: log.append(("b", cdr.stamp_ns(raw)))])

    def first_cb(raw: bytes) -> None:
        k = cdr.stamp_ns(raw)
        log.append(("a", k))
        second(_msg(100 + k))            # published from a callback: queued behind the rest
        log.append(("a-returned", k))
    first = local.to([first_cb, lambda raw: log.append(("a2", cdr.stamp_ns(raw)))])
    for k in range(3):
        first(_msg(k))
    assert wakes == [0] and log == []    # nothing runs inside a publish
    assert local.drain() == 6
    assert log == [("a", 0), ("a-returned", 0), ("a2", 0), ("a", 1), ("a-returned", 1),
                   ("a2", 1), ("a", 2), ("a-returned", 2), ("a2", 2),
                   ("b", 100), ("b", 101), ("b", 102)]
    assert local.drain() == 0
    for k in range(3 * delivery.CHECK + 5):
        second(_msg(k))
    assert len(wakes) == 2
    assert local.drain() == 3 * delivery.CHECK + 5         # within its slice: all of them
    late = local.to([lambda raw: now.__setitem__(0, now[0] + 0.3)])   # 0.3 s a message
    for k in range(3 * delivery.CHECK + 5):
        late(_msg(k))
    assert [local.drain() for _ in range(5)] == [delivery.CHECK] * 3 + [5, 0]
    woken, hops = len(wakes), []

    def hop(raw: bytes) -> None:             # a ring of one message: the queue is empty here
        hops.append(cdr.stamp_ns(raw))
        if len(hops) < 10:
            ring(_msg(len(hops)))
    ring = local.to([hop])
    ring(_msg(0))
    assert len(wakes) == woken + 1
    assert local.drain() == 10 and hops == list(range(10)) and len(wakes) == woken + 1


def test_a_local_subscription_drops_the_dds_copies_of_what_it_had_and_takes_anything_else():
    """The DDS copies of sent messages are dropped in order, a copy that never came (a late
    match) is passed over at the next one that does, and a message that was never sent (a
    foreign publisher's) reaches the callback."""
    got = []
    from_dds, sent = delivery._copies_dropped(got.append)
    for k in range(5):
        sent(_msg(k))
    from_dds(_msg(0))
    from_dds(_msg(1))
    from_dds(_msg(77))                   # foreign, between the copies
    from_dds(_msg(3))                    # the copy of 2 never came
    from_dds(_msg(4))
    from_dds(_msg(4))                    # a second 4 was never sent: foreign
    assert [cdr.stamp_ns(r) for r in got] == [77, 4]


def test_a_latest_tap_applies_each_message_outside_a_drain_and_the_last_one_as_a_drain_ends():
    """``LocalDelivery.latest`` (the composed host's sim-time clocks): outside a drain each
    message is applied at once; during one, only the last message is applied, once, after the
    last delivery and before the drain returns, so that whatever runs between two drains sees
    the state a call per message would leave; each such tap keeps its own last message."""
    applied: list[tuple[str, int]] = []
    local = delivery.LocalDelivery(lambda: None)
    clock = local.latest(lambda raw: applied.append(("clock", cdr.stamp_ns(raw))))
    other = local.latest(lambda raw: applied.append(("other", cdr.stamp_ns(raw))))
    clock(_msg(1))
    assert applied == [("clock", 1)]
    seen_during: list[list] = []

    def step(raw: bytes) -> None:           # a lock-step callback that publishes the clock
        k = cdr.stamp_ns(raw)
        clock(_msg(10 + k))
        if k == 2:
            other(_msg(99))
        seen_during.append(list(applied))
        if k < 4:
            hop(_msg(k + 1))
    hop = local.to([step])
    hop(_msg(0))
    assert local.drain() == 5
    assert all(seen == [("clock", 1)] for seen in seen_during)   # nothing applied meanwhile
    assert sorted(applied[1:]) == [("clock", 14), ("other", 99)] and len(applied) == 3
    assert local.drain() == 0 and len(applied) == 3                # nothing held any more
    clock(_msg(20))
    assert applied[-1] == ("clock", 20)


def _spin_until(ex, cond, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not cond():
        ex.spin_once(timeout_sec=0.05)


@pytest.mark.parametrize("outside_qos", ["transient_local", "volatile"])
def test_a_connected_topic_goes_to_dds_only_for_a_subscriber_outside_and_each_message_once(
        rclpy_ctx, outside_qos):
    """A lock-step topic whose subscribers are nodes of the process (``delivery.connect``):
    delivered to them in-process, nothing on DDS while nobody else subscribes; a subscription
    outside then gets what a writer that had published every message would give it (its
    last HISTORY_DEPTH messages first if it is transient-local, every message from then on);
    the local subscriptions get every message exactly once though their DDS copies arrive
    too, and a foreign publisher's message through DDS. Every subscription stays in the ROS
    graph."""
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile
    writer, a, b, outside, foreign = (Node(n) for n in ("w", "a", "b", "outside", "foreign"))
    ex = SingleThreadedExecutor()
    for n in (writer, a, b, outside, foreign):
        ex.add_node(n)
    try:
        pub = writer.pub = rc.GraphPublisher(writer, JointState, rc.TOPIC_EFFORT_COMMAND,
                                             rc.QOS_LOCKSTEP)          # a node attribute
        got: dict[str, list[int]] = defaultdict(list)
        subs = [n.create_subscription(
            JointState, rc.TOPIC_EFFORT_COMMAND,
            lambda raw, who=n.get_name(): got[who].append(cdr.stamp_ns(raw)), rc.QOS_LOCKSTEP,
            raw=True) for n in (a, b)]
        local = delivery.LocalDelivery(lambda: None)
        assert delivery.connect(local, [writer, a, b]) == [rc.TOPIC_EFFORT_COMMAND]
        from_dds = defaultdict(int)       # what DDS brings the local subscriptions
        for s, who in zip(subs, "ab"):
            def counted(raw, dds=s.callback, who=who):
                from_dds[who] += 1
                dds(raw)
            s.callback = counted
        _spin_until(ex, lambda: pub.matched == 2, 20)
        n = 30
        for k in range(n):
            pub.publish(_msg(k))
        while local.drain():
            pass
        _spin_until(ex, lambda: False, 0.5)                   # any DDS copy would arrive now
        assert got["a"] == got["b"] == list(range(n)), dict(got)
        assert not from_dds                                   # nothing went to DDS
        profile = QoSProfile(depth=rc.HISTORY_DEPTH,
                             durability=DurabilityPolicy[outside_qos.upper()])
        outside.create_subscription(JointState, rc.TOPIC_EFFORT_COMMAND,
                                    lambda raw: got["outside"].append(cdr.stamp_ns(raw)),
                                    profile, raw=True)
        _spin_until(ex, lambda: pub.matched == 3, 20)     # its event taken
        for k in range(n, n + 10):
            pub.publish(_msg(k))
            while local.drain():
                pass
            ex.spin_once(timeout_sec=0.01)
        intruder = foreign.create_publisher(JointState, rc.TOPIC_EFFORT_COMMAND, rc.QOS_LOCKSTEP)
        _spin_until(ex, lambda: intruder.get_subscription_count() == 3, 20)
        intruder.publish(_msg(999))
        _spin_until(ex, lambda: 999 in got["a"] and 999 in got["b"]
                    and len(got["outside"]) >= (n + 11 if outside_qos == "transient_local" else 11),
                    20)
        _spin_until(ex, lambda: False, 0.5)
        assert got["a"] == got["b"] == list(range(n + 10)) + [999]
        sent = n + 10 if outside_qos == "transient_local" else 10    # the backlog if wanted
        assert from_dds == {"a": sent + 1, "b": sent + 1}      # and the foreign message
        expected = list(range(n + 10)) if outside_qos == "transient_local" else list(range(n, n + 10))
        assert got["outside"] == expected + [999]
        assert sorted(i.node_name for i in writer.get_subscriptions_info_by_topic(
            rc.TOPIC_EFFORT_COMMAND)) == ["a", "b", "outside"]
    finally:
        for node in (writer, a, b, outside, foreign):
            ex.remove_node(node)
            node.destroy_node()


def test_a_topic_with_a_subscription_not_raw_stays_on_dds():
    """``connect`` leaves a topic alone unless every local subscription of it takes bytes."""
    class Sub:
        def __init__(self, topic, raw):
            self.topic_name, self.raw, self.callback = topic, raw, lambda m: None

    class FakeNode:
        def __init__(self, subs):
            self.subscriptions = subs

    taken = []

    class Pub(rc.GraphPublisher):
        def __init__(self, topic):       # no rclpy publisher needed for connect's choice
            self.topic = topic

        def localize(self, *a):
            taken.append(self.topic)
    js, ec = Pub(rc.TOPIC_JOINT_STATES), Pub(rc.TOPIC_EFFORT_COMMAND)
    plant = FakeNode([])
    plant.js, plant.ec = js, ec
    listener = FakeNode([Sub(rc.TOPIC_JOINT_STATES, True), Sub(rc.TOPIC_EFFORT_COMMAND, False)])
    assert delivery.connect(delivery.LocalDelivery(lambda: None), [plant, listener]) == [
        rc.TOPIC_JOINT_STATES]
    assert taken == [rc.TOPIC_JOINT_STATES]
