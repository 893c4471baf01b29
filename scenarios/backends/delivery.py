"""In-process delivery between the nodes of one process (the composed backend), as rclcpp's
intra-process communication does it: no serialisation back, no DDS hop, no executor wake-up per
message.

A lock-step topic whose publisher and subscriptions are all in this process
(:func:`connect`) is handed from the publisher (:meth:`ros_common.GraphPublisher.localize`) to
the subscriptions' callbacks in this process, through one first-in first-out queue: a message
is delivered after the callback that published it has returned and after every message
published before it, as the executor delivers them. The host drains the queue between turns
of its executor, for at most :data:`SLICE_S` of wall time at a time, so the executor still runs
everything else between two slices (timers, parameter services, DDS deliveries from outside
the process) and a stop is seen within a slice. The slice is scheduling only: what is delivered,
and in which order, does not depend on it. (rclpy 7.1's EventsExecutor
supports no guard conditions, the executor's own way to this.)

DDS carries such a topic only from the first message at which a subscription outside the
process is matched (:class:`~graph_common.ros_common.GraphPublisher`'s tapped topics), and then
with its full semantics: the writer's history ends at the current message. Its DDS copies also
reach the subscriptions of this process, which already had the message: each of them drops the
copies of what was sent (in order: DDS keeps a writer's order) and takes any other message, a
foreign publisher's, as before. Every node, topic, subscription and parameter stays in the ROS
graph as it was.
"""
from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable

from rclpy.node import Node

from graph_common import ros_common as rc

#: Wall time a drain delivers for at most before the executor's turn. A turn of the executor
#: costs about 0.1-1 ms whatever it has to do, so the slice is long against it (a batch of 256
#: messages, 7 ms, spent a tenth of a composed run in the executor) and short against what
#: waits for it (a parameter set, the watchdog's 50 Hz tick, a stop).
SLICE_S = 0.02
#: Messages delivered between two looks at the clock.
CHECK = 64

#: DDS copies a subscription keeps waiting for (a copy that never came is dropped at the next).
EXPECTED = 4 * rc.HISTORY_DEPTH


class LocalDelivery:
    """The queue of in-process messages of one process, drained by its host between turns of
    the executor (:meth:`drain`); ``wake`` is called when a message comes to an empty queue
    while no drain is under way (the host's spin then returns to drain it)."""

    def __init__(self, wake: Callable[[], None], slice_s: float = SLICE_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._queue: deque[tuple[tuple[Callable[[bytes], None], ...], bytes]] = deque()
        self._wake = wake
        self._slice_s, self._clock = slice_s, clock
        self._draining = [False]
        #: what :meth:`latest` taps got during the drain under way: apply -> the last message
        self._held: dict[Callable[[bytes], None], bytes] = {}

    def to(self, callbacks: list[Callable[[bytes], None]]) -> Callable[[bytes], None]:
        """A tap that delivers each message to ``callbacks``, in this order, through the
        queue."""
        queue, cbs, wake, draining = self._queue, tuple(callbacks), self._wake, self._draining

        def post(raw: bytes) -> None:
            if not queue and not draining[0]:
                wake()
            queue.append((cbs, raw))
        return post

    def latest(self, apply: Callable[[bytes], None]) -> Callable[[bytes], None]:
        """A tap that hands ``apply`` each message at once outside a drain, and during one only
        the last message it got, once, when the drain ends: for a state that only the latest
        message sets (the nodes' sim-time clocks) and that nothing the queue delivers reads,
        so that everything run between two drains sees it as a call per message would leave
        it."""
        held, draining = self._held, self._draining

        def tap(raw: bytes) -> None:
            if draining[0]:
                held[apply] = raw
            else:
                apply(raw)
        return tap

    def drain(self) -> int:
        """Deliver messages first in first out, the ones their callbacks publish included,
        until the queue is empty or the slice's wall time (``slice_s``, looked at every
        :data:`CHECK` messages) is over; how many."""
        queue, clock = self._queue, self._clock
        end = clock() + self._slice_s
        n = 0
        self._draining[0] = True
        try:
            while queue:
                cbs, raw = queue.popleft()
                for cb in cbs:
                    cb(raw)
                n += 1
                if not n % CHECK and clock() >= end:
                    break
        finally:
            self._draining[0] = False
            while self._held:
                apply, raw = self._held.popitem()
                apply(raw)
        return n


def _copies_dropped(callback: Callable[[bytes], None]):
    """(the subscription's new DDS callback, what the publisher tells of each message it sent
    to DDS): the callback drops a DDS copy of a message sent (already delivered in-process)
    and passes any other message to ``callback``."""
    expected: deque[bytes] = deque(maxlen=EXPECTED)

    def from_dds(raw: bytes) -> None:
        if expected:
            if expected[0] == raw:
                expected.popleft()
                return
            if raw in expected:         # copies before it never came (not matched yet)
                while expected.popleft() != raw:
                    pass
                return
        callback(raw)
    return from_dds, expected.append


def connect(delivery: LocalDelivery, nodes: list[Node]) -> list[str]:
    """Deliver in-process every lock-step topic that a node of ``nodes`` publishes
    (:func:`ros_common.graph_publishers`) and others of them subscribe to, every such
    subscription raw (a topic with any other subscription in the process stays on DDS alone);
    the topics so connected, sorted."""
    subs: dict[str, list] = {}
    for n in nodes:
        for s in n.subscriptions:
            subs.setdefault(s.topic_name, []).append(s)
    connected = []
    for n in nodes:
        for pub in rc.graph_publishers(n):
            local = subs.get(pub.topic, [])
            if pub.topic not in rc.LOOP_TOPICS or not local or not all(s.raw for s in local):
                continue
            callbacks, told = [], []
            for s in local:
                callbacks.append(s.callback)
                s.callback, tell = _copies_dropped(s.callback)
                told.append(tell)
            pub.localize(delivery.to(callbacks), len(local), _all(told))
            connected.append(pub.topic)
    return sorted(connected)


def _all(tells: list[Callable[[bytes], None]]) -> Callable[[bytes], None]:
    def tell(raw: bytes) -> None:
        for t in tells:
            t(raw)
    return tell
