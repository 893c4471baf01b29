"""The running graph served to the Foxglove app over the Foxglove WebSocket protocol, with
Foxglove's own SDK (``foxglove-sdk``): the same channels, schemas (``ros2msg``) and CDR
payloads as the recording, stamped in simulation time.

``run.py --live [PORT]`` opens one server in the process that records (the plant's process, the
composed host, or the in-process loop) and mirrors every message the recording gets; the
server's time is the simulation time of /joint_states. Connect the Foxglove app to
``ws://127.0.0.1:PORT`` (*Open connection → Foxglove WebSocket*); ``--rtf 1`` paces the run to
real time for watching.
"""
from __future__ import annotations

import foxglove
from foxglove import Capability, Channel, Context, Schema

from puma_sim_node import conventions as rc
from scenarios.recording.mcap_io import PROJECT_TOPICS
from puma_sim_node.formats.msg_definitions import message_definition


class _Latch:
    """Server listener: a client that subscribes to a latched topic (the robot description,
    the inertial parameters) gets its message again, as a transient-local subscriber would."""

    def __init__(self, live: "LiveServer") -> None:
        self._live = live

    def on_subscribe(self, client, channel) -> None:
        self._live.resend(channel.topic)


class LiveServer:
    """A Foxglove WebSocket server with one channel per recorded topic; :meth:`write` logs a
    message to it (a no-op for a topic nobody subscribed to, inside the SDK)."""

    def __init__(self, port: int, topics: dict[str, tuple[str, str]] = PROJECT_TOPICS,
                 host: str = "127.0.0.1") -> None:
        self._context = Context()
        schemas = {t: Schema(name=t, encoding="ros2msg", data=message_definition(t).encode())
                   for t in {full for full, _ in topics.values()}}
        self._channels = {topic: Channel(topic, schema=schemas[full], message_encoding="cdr",
                                         context=self._context)
                          for topic, (full, _) in topics.items()}
        self._latched_topics = {t for t, (_, kind) in topics.items() if kind == "latched"}
        self._latched: dict[str, tuple[bytes, int]] = {}
        self.server = foxglove.start_server(name="puma-ppc", host=host, port=port,
                                            capabilities=[Capability.Time],
                                            server_listener=_Latch(self),
                                            context=self._context)

    @property
    def port(self) -> int:
        return self.server.port

    def write(self, topic: str, cdr: bytes, t_ns: int) -> None:
        """Log one message of ``topic`` (CDR) at simulation time ``t_ns`` [ns]."""
        channel = self._channels.get(topic)
        if channel is None:
            return
        channel.log(cdr, log_time=int(t_ns))
        if topic in self._latched_topics:
            self._latched[topic] = (cdr, int(t_ns))
        if topic == rc.TOPIC_JOINT_STATES:
            self.server.broadcast_time(int(t_ns))

    def resend(self, topic: str) -> None:
        """Log the last message of latched ``topic`` again (for a client that just subscribed)."""
        if topic in self._latched:
            cdr, t_ns = self._latched[topic]
            self._channels[topic].log(cdr, log_time=t_ns)

    def close(self) -> None:
        """Stop the server (connected clients are disconnected)."""
        self.server.stop()
