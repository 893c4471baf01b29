"""Watching a run: ``--rtf`` paces it without changing a sample, ``--live`` serves it to a
Foxglove WebSocket client (a real client of the protocol, over a real socket)."""
from __future__ import annotations

import json
import math
import shutil
import socket
import struct
import time
from pathlib import Path

import numpy as np
import pytest
from websockets.sync.client import connect

from graph_common import conventions as rc
from graph_common.formats.cdr import decode_joint_state
from graph_common.formats.mcap_reader import read_metadata
from test_e2e import RUN, joint_state_payloads

SCENARIO = "name: watch\nduration_s: {duration}\ncontrol_rate_hz: {rate}\ncontrollers: [ppc]\n"


def _scenario(tmp_path, duration: float, rate: float = 5000.0):
    f = tmp_path / "watch.yaml"
    f.write_text(SCENARIO.format(duration=duration, rate=rate))
    return f


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _run(procs, args: list[str]):
    p = procs.start(RUN + args)
    out, err = p.communicate(timeout=300)
    assert p.returncode == 0, out + err
    return out


@pytest.mark.parametrize("backend, duration, rate, rtf", [("inprocess", 1.5, 5000.0, 1.0),
                                                          ("processes", 0.5, 1000.0, 0.5)])
def test_a_paced_run_takes_its_real_time_and_gives_the_samples_of_an_unpaced_one(
        procs, tmp_path, backend, duration, rate, rtf):
    f = _scenario(tmp_path, duration, rate)
    t0 = time.monotonic()
    _run(procs, [str(f), "--backend", backend, "--out", str(tmp_path / "paced"), "--no-plots",
                 "--rtf", str(rtf)])
    wall = time.monotonic() - t0
    _run(procs, [str(f), "--backend", backend, "--out", str(tmp_path / "free"), "--no-plots"])
    assert wall >= duration / rtf                      # never faster than asked
    if backend == "inprocess":                         # the loop alone is paced too
        loop = read_metadata(tmp_path / "paced" / "ppc.mcap")["recording"]["wall_s"]
        assert loop >= duration / rtf                  # (no upper bound: a loaded machine)
    paced = joint_state_payloads(tmp_path / "paced" / "ppc.mcap")
    assert len(paced) == round(duration * rate)
    assert paced == joint_state_payloads(tmp_path / "free" / "ppc.mcap")


@pytest.mark.parametrize("backend", ["inprocess", "composed"])
def test_a_live_run_serves_joint_states_to_a_foxglove_websocket_client(procs, tmp_path,
                                                                       backend):
    port = _free_port()
    f = _scenario(tmp_path, 3.0)
    run = procs.start(RUN + [str(f), "--backend", backend, "--out", str(tmp_path / "out"),
                             "--no-plots", "--rtf", "1", "--live", str(port)])
    deadline = time.monotonic() + 120
    while True:
        try:
            ws = connect(f"ws://127.0.0.1:{port}", open_timeout=2,
                         subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"])
            break
        except OSError:
            assert run.poll() is None and time.monotonic() < deadline, "no live server"
            time.sleep(0.1)
    with ws:
        channels, stamps, description = {}, [], None
        while len(stamps) < 20 or description is None:
            frame = ws.recv(timeout=30)
            if isinstance(frame, str):
                doc = json.loads(frame)
                if doc["op"] == "advertise":
                    channels.update({c["topic"]: c for c in doc["channels"]})
                    wanted = [rc.TOPIC_JOINT_STATES, rc.TOPIC_ROBOT_DESCRIPTION]
                    assert all(channels[t]["encoding"] == "cdr"
                               and channels[t]["schemaEncoding"] == "ros2msg" for t in wanted)
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": i, "channelId": channels[t]["id"]} for i, t in enumerate(wanted)]}))
            elif frame[0] == 1:                          # MessageData
                sub, t_log = struct.unpack_from("<IQ", frame, 1)
                if sub == 0:
                    t_ns, names, q, qd, _ = decode_joint_state(frame[13:])
                    assert t_ns == t_log and tuple(names) == rc.JOINT_NAMES and len(q) == 3
                    stamps.append(t_ns)
                else:                                    # the latched URDF, sent on subscribe
                    description = frame[13:]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    assert b"puma560_3dof" in description
    out, err = run.communicate(timeout=120)
    assert run.returncode == 0, out + err
    assert f"ws://127.0.0.1:{port}" in out


def test_a_live_port_in_use_is_refused_in_one_line_before_anything_starts(procs, tmp_path):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        p = procs.start(RUN + [str(_scenario(tmp_path, 0.5)), "--backend", "inprocess",
                               "--out", str(tmp_path / "out"), "--live", str(port)])
        out, err = p.communicate(timeout=120)
    assert p.returncode == 2 and f"--live {port}: cannot serve" in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "out").exists()


def _closed_by_the_listener() -> int:
    """A port of 127.0.0.1 whose listener is gone and whose last connection the listening side
    closed first (as a live run's server does at its end): that side waits in TIME_WAIT."""
    import errno
    listener = socket.create_server(("127.0.0.1", 0))          # SO_REUSEADDR, as a server
    port = listener.getsockname()[1]
    client = socket.create_connection(("127.0.0.1", port))
    conn, _ = listener.accept()
    conn.close()                    # the server's side first
    assert client.recv(1) == b""
    client.close()
    listener.close()
    with socket.socket() as plain:  # the TIME_WAIT is real: a bind without SO_REUSEADDR fails
        with pytest.raises(OSError) as err:
            plain.bind(("127.0.0.1", port))
    assert err.value.errno == errno.EADDRINUSE
    return port


def test_a_port_a_live_run_just_served_on_is_free_for_the_next_live_run():
    """Right after a live run (its connections closing, TIME_WAIT on the server's side), the
    check before a run finds the port free and the live server listens on it again."""
    from scenarios.recording.live import LiveServer
    from scenarios.preflight import port_free as _port_free
    port = _closed_by_the_listener()
    _port_free(port)
    server = LiveServer(port, {rc.TOPIC_JOINT_STATES: ("sensor_msgs/msg/JointState",
                                                        "lockstep")})
    try:
        with connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.websocket.v1"]) as ws:
            assert json.loads(ws.recv(timeout=10))["op"] == "serverInfo"
    finally:
        server.close()


JS = Path(__file__).resolve().parent / "js"


@pytest.mark.parametrize("backend", ["inprocess", "processes"])
def test_foxgloves_own_protocol_client_decodes_joint_states_and_tf_from_a_live_run(
        procs, tmp_path, backend):
    """@foxglove/ws-protocol (Lichtblick's and the open-source Studio's client) with its own
    subprotocol: server info with ROS_DISTRO, every channel of the run advertised (/rosout and
    /parameter_events included), /joint_states and /tf decoded by Foxglove's ros2msg reader
    from the advertised schemas, equal to the recording, each latched message exactly once."""
    if shutil.which("node") is None:
        pytest.skip("no node on PATH (CI installs Node.js and runs npm ci in tests/js)")
    assert (JS / "node_modules" / "@foxglove" / "ws-protocol").is_dir(), \
        "run: npm ci --prefix tests/js (bash .ci/run does)"
    port = _free_port()
    f = _scenario(tmp_path, 3.0)
    run = procs.start(RUN + [str(f), "--backend", backend, "--out", str(tmp_path / "out"),
                             "--no-plots", "--rtf", "1", "--live", str(port)])
    deadline = time.monotonic() + 120
    while True:                                        # the server is up once it accepts
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            break
        except OSError:
            assert run.poll() is None and time.monotonic() < deadline, "no live server"
            time.sleep(0.1)
    client = procs.start(["node", str(JS / "live_client.mjs"), f"ws://127.0.0.1:{port}", "200"])
    out, err = client.communicate(timeout=180)
    assert client.returncode == 0, out + err
    got = json.loads(out)
    assert got["protocol"] == "foxglove.websocket.v1"
    assert got["serverInfo"]["metadata"]["ROS_DISTRO"] == "jazzy"
    assert {rc.TOPIC_ROSOUT, rc.TOPIC_PARAMETER_EVENTS, rc.TOPIC_TF, rc.TOPIC_TF_STATIC,
            rc.TOPIC_JOINT_STATES, rc.TOPIC_ARM_MARKERS} <= set(got["channels"])
    assert got["latched"] == {rc.TOPIC_TF_STATIC: 1, rc.TOPIC_ROBOT_DESCRIPTION: 1,
                              rc.TOPIC_INERTIAL_PARAMETERS: 1}
    run_out, run_err = run.communicate(timeout=120)
    assert run.returncode == 0, run_out + run_err
    recorded = {t: struct.unpack_from("<3d", bits) for t, _, bits in
                joint_state_payloads(tmp_path / "out" / "ppc.mcap")}     # t -> q
    assert len(got["jointStates"]) >= 200
    for t_log, t_stamp, q in got["jointStates"]:
        assert t_log == t_stamp and tuple(q) == recorded[t_stamp]
    moving = [(t, tfs) for topic, t, tfs in got["tf"] if topic == rc.TOPIC_TF]
    assert len(moving) >= 3
    for t, tfs in moving:
        assert [(p, c) for _, p, c, _, _ in tfs] == [("base_link", "link1"), ("link1", "link2"),
                                                    ("link2", "link3")]
        assert all(stamp == t for stamp, *_ in tfs)
        q1 = recorded[t][0]                      # joint 1 turns about the vertical
        np.testing.assert_allclose(tfs[0][4], [0.0, 0.0, math.sin(q1 / 2), math.cos(q1 / 2)],
                                   atol=1e-15)


@pytest.mark.parametrize("backend", ["inprocess", "composed"])
def test_a_viewer_that_stops_reading_never_holds_the_run_back(procs, tmp_path, backend):
    """A client subscribed to every channel that then reads nothing: the run ends as it
    would without it and says in its log that it dropped that viewer's messages."""
    port = _free_port()
    f = _scenario(tmp_path, 10.0)         # about 50 MB of messages: three times what fits
    run = procs.start(RUN + [str(f), "--backend", backend, "--out", str(tmp_path / "out"),
                             "--no-plots", "--live", str(port)])
    deadline = time.monotonic() + 120
    while True:
        try:
            ws = connect(f"ws://127.0.0.1:{port}", open_timeout=2, max_queue=1,
                         subprotocols=["foxglove.websocket.v1"])
            break
        except OSError:
            assert run.poll() is None and time.monotonic() < deadline, "no live server"
            time.sleep(0.05)
    with ws:
        ws.recv(timeout=30)                                           # serverInfo
        channels = json.loads(ws.recv(timeout=30))["channels"]        # advertise
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": c["id"], "channelId": c["id"]} for c in channels]}))
        out, err = run.communicate(timeout=150)       # and never read again: a hang fails here
    assert run.returncode == 0, out + err
    logs = "".join(p.read_text() for p in (tmp_path / "out" / "logs" / "ppc").glob("*.log"))
    assert "reads slower than the run: dropping" in logs          # the recording process's


def test_closing_the_server_cuts_a_viewer_that_stopped_reading_and_closes_the_others_cleanly(
        monkeypatch):
    """At the end of a run: a client that reads closes with 1001 (going away) after every
    message; one that stopped reading, with its send buffer full, is cut, never waited for
    through a closing handshake it would not read (that held the run's end 10 s a client).
    The handshake's timeout is made 60 s here: a close that waited for it is told from one
    that did not by a minute, whatever the machine's load."""
    import contextlib
    import threading
    from websockets.exceptions import ConnectionClosed, ConnectionClosedOK
    from scenarios.recording import live
    from scenarios.recording.live import SEND_BUFFER_BYTES, LiveServer
    monkeypatch.setattr(live, "CLOSE_TIMEOUT_S", 60.0)
    server = LiveServer(0)
    port = server.port
    stack = contextlib.ExitStack()

    def subscribed(**kw):
        ws = stack.enter_context(connect(f"ws://127.0.0.1:{port}",
                                         subprotocols=["foxglove.websocket.v1"], **kw))
        ws.recv(timeout=30)
        channels = json.loads(ws.recv(timeout=30))["channels"]
        (js,) = [c for c in channels if c["topic"] == rc.TOPIC_JOINT_STATES]
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": js["id"]}]}))
        return ws
    stalled, reader = subscribed(max_queue=1), subscribed()
    got, ended = [], []

    def read() -> None:
        try:
            while True:
                frame = reader.recv(timeout=60)
                if isinstance(frame, bytes) and frame[0] == 0x01:
                    got.append(struct.unpack_from("<Q", frame, 5)[0])
        except ConnectionClosed as err:
            ended.append(err)
    thread = threading.Thread(target=read)
    thread.start()
    time.sleep(0.5)                                  # both subscriptions are in
    payload = b"\x00\x01\x00\x00" + bytes(1 << 16)
    n = 3 * SEND_BUFFER_BYTES // len(payload)
    for k in range(n):
        server.write(rc.TOPIC_JOINT_STATES, payload, k)
        while len(got) < k - 50:                      # the reader keeps up; the other does not
            time.sleep(0.001)
    while len(got) < n:
        time.sleep(0.01)
    t0 = time.monotonic()
    server.close()
    assert time.monotonic() - t0 < 30.0, "close waited for a closing handshake"
    thread.join(timeout=60)
    assert isinstance(ended[0], ConnectionClosedOK) and ended[0].rcvd.code == 1001
    assert got == list(range(n))
    with pytest.raises(ConnectionClosed) as cut:
        while True:
            stalled.recv(timeout=60)
    assert cut.value.rcvd is None                     # no closing handshake: cut
    stack.close()
