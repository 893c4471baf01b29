"""The running graph served to Foxglove clients over the Foxglove WebSocket protocol
(https://github.com/foxglove/ws-protocol, v1): the same channels, schemas (``ros2msg``) and CDR
payloads as the recording, stamped in simulation time.

``run.py --live [PORT]`` opens one server in the process that records (the plant's process, the
composed host, or the in-process loop) and mirrors every message the recording gets; the
server's time is the simulation time of /joint_states. Connect the Foxglove app or Lichtblick
to ``ws://127.0.0.1:PORT`` (*Open connection → Foxglove WebSocket*); ``--rtf 1`` paces the run
to real time for watching.

The server speaks both subprotocols a client may offer, ``foxglove.websocket.v1`` (Lichtblick,
the open-source Studio, ``@foxglove/ws-protocol``) and ``foxglove.sdk.v1`` (the Foxglove app):
the operations used here are the same in both. It says ``ROS_DISTRO`` in its server info (the
app reads ``ros2msg`` schemas by it), advertises one channel per topic of the recording, and
gives a client that subscribes to a latched topic its message once, with the stamp it was
recorded at. A client never holds the run back: what it has not read yet waits in a buffer of
:data:`SEND_BUFFER_BYTES`, and what would overflow it is dropped, with a warning to the client
and one line on stderr, the run's log (foxglove_bridge's ``send_buffer_limit``, there 10 MB);
at the run's end a client that is behind is disconnected at once (:meth:`LiveServer.close`).

Every request is checked field by field before it changes anything (:func:`parse_request`:
subscription and channel ids are the protocol's uint32, lists are bounded, operations the
server does not serve are named as such); a request that is not one is answered with a status
message saying which field is at fault, and the connection goes on. Nothing a client sends
reaches the run's thread but a checked subscription.
"""
from __future__ import annotations

import json
import os
import socket
import struct
import sys
import threading
from collections import deque

from websockets.exceptions import ConnectionClosed
from websockets.sync.server import ServerConnection, serve

from graph_common import conventions as rc
from graph_common.schema import show
from graph_common.formats.msg_definitions import message_definition
from scenarios.recording.mcap_io import PROJECT_TOPICS

#: The subprotocols the server accepts, in its order of preference.
SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")
#: Bytes a client may have unread before messages to it are dropped.
SEND_BUFFER_BYTES = 16 * 1024 * 1024
#: Seconds the server waits for a client's answer to its closing handshake.
CLOSE_TIMEOUT_S = 2.0
#: Seconds a client has to complete its opening handshake (a half-open one is dropped then,
#: well inside the orchestrator's grace for a host that has ended).
OPEN_TIMEOUT_S = 2.0
#: The largest id of the protocol (subscription and channel ids are uint32).
UINT32_MAX = (1 << 32) - 1
#: Subscriptions, or subscription ids, one request may carry.
MAX_ITEMS = 4096
#: The protocol's client operations this server does not serve (it publishes the run and
#: nothing else: no client channels, parameters, services, connection graph or assets):
#: answered with a status, changing nothing.
UNSERVED = frozenset({"advertise", "unadvertise", "getParameters", "setParameters",
                      "subscribeParameterUpdates", "unsubscribeParameterUpdates",
                      "subscribeConnectionGraph", "unsubscribeConnectionGraph", "fetchAsset"})
_MESSAGE_DATA, _TIME = 0x01, 0x02
_ERROR, _WARNING = 2, 1
_HEADER = struct.Struct("<BIQ")
_TIME_FRAME = struct.Struct("<BQ")


class BadRequest(ValueError):
    """A client's text frame that is not a request of the protocol; str() says which field
    is at fault and why."""


def _uint32(value: object, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= UINT32_MAX:
        raise BadRequest(f"{where}: expected a whole number in 0..{UINT32_MAX}, got "
                         f"{show(value)}")
    return value


def _items(doc: dict, key: str) -> list:
    value = doc.get(key)
    if not isinstance(value, list):
        raise BadRequest(f"{key}: expected a list, got {show(value)}")
    if len(value) > MAX_ITEMS:
        raise BadRequest(f"{key}: {len(value)} items, at most {MAX_ITEMS}")
    return value


def parse_request(text: str) -> tuple[str, list]:
    """A client's text frame checked field by field: ``("subscribe", [(id, channel id),
    ...])``, ``("unsubscribe", [id, ...])`` or ``(op, [])`` for an operation of
    :data:`UNSERVED`; BadRequest naming the field at fault."""
    try:
        doc = json.loads(text)
    except (ValueError, RecursionError) as err:
        raise BadRequest(f"not JSON ({str(err)[:80]})") from None
    if not isinstance(doc, dict):
        raise BadRequest(f"a request is a JSON object, got {show(doc)}")
    op = doc.get("op")
    if not isinstance(op, str):
        raise BadRequest(f"op: expected the operation's name, got {show(op)}")
    if op == "subscribe":
        out = []
        for i, s in enumerate(_items(doc, "subscriptions")):
            if not isinstance(s, dict):
                raise BadRequest(f"subscriptions[{i}]: expected an object, got {show(s)}")
            out.append((_uint32(s.get("id"), f"subscriptions[{i}].id"),
                        _uint32(s.get("channelId"), f"subscriptions[{i}].channelId")))
        return op, out
    if op == "unsubscribe":
        return op, [_uint32(x, f"subscriptionIds[{i}]")
                    for i, x in enumerate(_items(doc, "subscriptionIds"))]
    if op in UNSERVED:
        return op, []
    raise BadRequest(f"op: unknown operation {show(op)}")


class _Client:
    """One connection: its subscriptions and the frames it has not been sent yet."""

    def __init__(self, conn: ServerConnection, name: str) -> None:
        self.conn = conn
        self.name = name
        self.subscriptions: dict[int, int] = {}     # channel id -> subscription id
        self._queue: deque[bytes | str] = deque()
        self._bytes = 0
        self._wake = threading.Condition()
        self.dropped = 0
        self.closed = False

    def offer(self, frame: bytes | str) -> bool:
        """Queue ``frame``; False (and nothing queued) if the buffer is full."""
        with self._wake:
            if self.closed:
                return True
            if self._bytes + len(frame) > SEND_BUFFER_BYTES:
                self.dropped += 1
                return False
            self._queue.append(frame)
            self._bytes += len(frame)
            self._wake.notify()
        return True

    def send_loop(self) -> None:
        """Send the queued frames in order until the connection ends."""
        while True:
            with self._wake:
                while not self._queue and not self.closed:
                    self._wake.wait()
                if self.closed:
                    return
                frame = self._queue.popleft()
                self._bytes -= len(frame)
            try:
                self.conn.send(frame)
            except (ConnectionClosed, OSError):
                self.close()
                return

    def behind(self) -> bool:
        """Whether frames wait for this client, or some were dropped."""
        with self._wake:
            return bool(self._queue) or self.dropped > 0

    def close(self) -> None:
        with self._wake:
            self.closed = True
            self._queue.clear()
            self._bytes = 0
            self._wake.notify()


class LiveServer:
    """A Foxglove WebSocket server with one channel per topic of ``topics`` (topic ->
    (type, kind), as :data:`PROJECT_TOPICS`) on ``host``:``port``, or on the listening socket
    ``sock`` (the command holds the port, a run's host serves on it); :meth:`write` sends a
    message of a topic to the clients subscribed to it."""

    def __init__(self, port: int, topics: dict[str, tuple[str, str]] = PROJECT_TOPICS,
                 host: str = "127.0.0.1", sock: socket.socket | None = None) -> None:
        self._lock = threading.Lock()
        self._clients: list[_Client] = []
        self._channels: dict[str, int] = {}
        advertised = []
        for cid, (topic, (full, kind)) in enumerate(topics.items(), start=1):
            self._channels[topic] = cid
            advertised.append({"id": cid, "topic": topic, "encoding": "cdr",
                               "schemaName": full, "schemaEncoding": "ros2msg",
                               "schema": message_definition(full)})
        self._advertise = json.dumps({"op": "advertise", "channels": advertised})
        self._latched_ids = {self._channels[t] for t, (_, kind) in topics.items()
                             if kind == "latched"}
        self._latched: dict[int, tuple[bytes, int]] = {}
        self._info = json.dumps({
            "op": "serverInfo", "name": "puma-ppc", "capabilities": ["time"],
            "supportedEncodings": ["cdr"],
            "metadata": {"ROS_DISTRO": os.environ.get("ROS_DISTRO", "jazzy")},
            "sessionId": f"{os.getpid()}"})
        where = {"sock": sock} if sock is not None else {"host": host, "port": port}
        self._server = serve(self._serve, **where, subprotocols=list(SUBPROTOCOLS),
                             compression=None, max_size=2 ** 20, open_timeout=OPEN_TIMEOUT_S,
                             close_timeout=CLOSE_TIMEOUT_S)
        self._thread = threading.Thread(target=self._server.serve_forever, daemon=True,
                                        name="live-server")
        self._thread.start()

    @property
    def port(self) -> int:
        return self._server.socket.getsockname()[1]

    # -- the run's side --------------------------------------------------------------------

    def write(self, topic: str, cdr: bytes, t_ns: int) -> None:
        """Send one message of ``topic`` (CDR) at simulation time ``t_ns`` [ns] to every
        client subscribed to it (and keep it for later subscribers if the topic is latched);
        a message of /joint_states also sets the clients' time."""
        cid = self._channels.get(topic)
        if cid is None:
            return
        with self._lock:
            clients = list(self._clients)
            if cid in self._latched_ids:        # kept and sent under the lock: once each
                self._latched[cid] = (cdr, int(t_ns))
                self._send(clients, cid, cdr, t_ns)
        if cid not in self._latched_ids:
            self._send(clients, cid, cdr, t_ns)
        if topic == rc.TOPIC_JOINT_STATES:
            frame = _TIME_FRAME.pack(_TIME, int(t_ns))
            for client in clients:
                self._offer(client, frame)

    def _send(self, clients: list[_Client], cid: int, cdr: bytes, t_ns: int) -> None:
        for client in clients:
            sub = client.subscriptions.get(cid)
            if sub is not None:
                self._offer(client, _HEADER.pack(_MESSAGE_DATA, sub, int(t_ns)) + cdr)

    def _offer(self, client: _Client, frame: bytes | str) -> None:
        if not client.offer(frame) and client.dropped == 1:
            print(f"live: {client.name} reads slower than the run: dropping what does not fit "
                  f"its {SEND_BUFFER_BYTES >> 20} MiB send buffer", file=sys.stderr, flush=True)
            client.offer(json.dumps({"op": "status", "level": 1, "message": (
                "this client reads slower than the run: messages are being dropped")}))

    def close(self) -> None:
        """Stop the server; connected clients are disconnected, none is waited for: one that
        is behind (frames unsent or dropped) has its connection cut, since it may never read
        the closing handshake; the others are closed with code 1001 (going away), within
        :data:`CLOSE_TIMEOUT_S`."""
        with self._lock:
            clients, self._clients = list(self._clients), []
        for client in clients:
            behind = client.behind()
            client.close()
            if behind:
                try:
                    client.conn.socket.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
        self._server.shutdown()
        self._thread.join(timeout=5)

    # -- a client's side -------------------------------------------------------------------

    def _serve(self, conn: ServerConnection) -> None:
        client = _Client(conn, f"client {conn.remote_address[0]}:{conn.remote_address[1]}")
        client.offer(self._info)
        client.offer(self._advertise)
        with self._lock:
            self._clients.append(client)
        sender = threading.Thread(target=client.send_loop, daemon=True, name="live-send")
        sender.start()
        try:
            for text in conn:
                if isinstance(text, str):       # a binary frame (a client's publish): ignored
                    self._on_request(client, text)
        except ConnectionClosed:
            pass
        finally:
            with self._lock:
                if client in self._clients:
                    self._clients.remove(client)
            client.close()
            sender.join(timeout=5)

    @staticmethod
    def _status(client: _Client, level: int, message: str) -> None:
        client.offer(json.dumps({"op": "status", "level": level, "message": message}))

    def _on_request(self, client: _Client, text: str) -> None:
        """One text frame of ``client``: checked (:func:`parse_request`), then served, or
        answered with a status saying why not."""
        try:
            op, items = parse_request(text)
        except BadRequest as err:
            self._status(client, _ERROR, f"request refused: {err}")
            return
        if op == "subscribe":
            for sub, cid in items:
                self._subscribe(client, sub, cid)
        elif op == "unsubscribe":
            gone = set(items)
            with self._lock:
                client.subscriptions = {c: s for c, s in client.subscriptions.items()
                                        if s not in gone}
        else:
            self._status(client, _WARNING, f"{op}: not served here (the live view publishes "
                                           "the run and takes nothing from a client)")

    def _subscribe(self, client: _Client, sub: int, cid: int) -> None:
        """Subscribe; a latched channel's message is sent now, once, under the lock that
        :meth:`write` keeps it by, so the client gets it either here or from the write."""
        if cid not in self._channels.values():
            self._status(client, _WARNING, f"no channel {cid}")
            return
        held = {s: c for c, s in client.subscriptions.items()}
        if held.get(sub, cid) != cid:
            self._status(client, _ERROR, f"subscription id {sub} is already that of channel "
                                         f"{held[sub]}")
            return
        with self._lock:
            client.subscriptions = {**client.subscriptions, cid: sub}
            kept = self._latched.get(cid)
            if kept is not None:
                cdr, t_ns = kept
                client.offer(_HEADER.pack(_MESSAGE_DATA, sub, t_ns) + cdr)
