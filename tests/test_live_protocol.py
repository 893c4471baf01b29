"""The live server against hostile clients: every request is checked field by field, a bad one
is answered with a status naming the field and changes nothing, and the run it serves goes on
unchanged, on every backend (generated requests, a seeded generator)."""
from __future__ import annotations

import json
import random
import socket
import struct
import threading
import time

import pytest
from websockets.exceptions import InvalidHandshake
from websockets.sync.client import connect

from graph_common import conventions as rc
from graph_common.formats import cdr
from scenarios.recording.live import UINT32_MAX, UNSERVED, BadRequest, LiveServer, parse_request
from scenarios.recording.mcap_io import PROJECT_TOPICS
from test_e2e import RUN, joint_state_payloads
from test_live import _free_port, _scenario

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
#: values of every JSON kind that are no uint32: out of range, of another type, huge, nested
NOT_IDS = [-1, UINT32_MAX + 1, 2 ** 64, 10 ** 30, 1.0, 0.5, 1e400, -0.0, "1", "one", None, True,
           False, [], [1], {}, {"id": 1}, float("nan")]


def _junk(rng: random.Random, depth: int = 0):
    """A JSON value of any kind (bounded depth)."""
    kinds = ["int", "big", "float", "str", "null", "bool"] + (["list", "dict"] if depth < 3 else [])
    kind = rng.choice(kinds)
    if kind == "int":
        return rng.randint(-10, UINT32_MAX + 10)
    if kind == "big":
        return rng.choice([-1, 1]) * 10 ** rng.randint(10, 40)
    if kind == "float":
        return rng.choice([0.5, -2.5, 1e308, 3.0])
    if kind == "str":
        return rng.choice(["", "subscribe", "x" * 300, "\u2603", "0"])
    if kind == "null":
        return None
    if kind == "bool":
        return rng.random() < 0.5
    if kind == "list":
        return [_junk(rng, depth + 1) for _ in range(rng.randint(0, 4))]
    return {rng.choice(["id", "channelId", "op", "x"]): _junk(rng, depth + 1)
            for _ in range(rng.randint(0, 3))}


def bad_requests(seed: int, n: int) -> list[tuple[str, str]]:
    """``n`` requests that are not the protocol's, each with the field at fault, built so
    (the oracle is the construction, not the parser)."""
    rng = random.Random(seed)
    out = []
    for _ in range(n):
        case = rng.randrange(8)
        if case == 0:
            out.append((json.dumps({"op": "subscribe", "subscriptions": [
                {"id": rng.choice(NOT_IDS), "channelId": 1}]}), "subscriptions[0].id"))
        elif case == 1:
            out.append((json.dumps({"op": "subscribe", "subscriptions": [
                {"id": 7, "channelId": rng.choice(NOT_IDS)}]}), "subscriptions[0].channelId"))
        elif case == 2:
            v = _junk(rng)
            if isinstance(v, list):
                v = {"not": v}
            out.append((json.dumps({"op": "subscribe", "subscriptions": v}), "subscriptions"))
        elif case == 3:
            out.append((json.dumps({"op": "unsubscribe",
                                    "subscriptionIds": [0, rng.choice(NOT_IDS)]}),
                        "subscriptionIds[1]"))
        elif case == 4:
            out.append((json.dumps({"op": rng.choice([5, None, [], {}, True])}), "op"))
        elif case == 5:
            out.append((json.dumps({"op": rng.choice(["sub", "SUBSCRIBE", "", "x" * 100])}),
                        "op"))
        elif case == 6:
            out.append((rng.choice(["{", "[1,", "not json", "\x00", "[" * 100_000]), "JSON"))
        else:
            v = _junk(rng)
            out.append((json.dumps([v] if isinstance(v, dict) else v), "object"))
    return out


@pytest.mark.parametrize("text, field", bad_requests(1, 200))
def test_a_request_that_is_not_one_is_refused_naming_its_field(text, field):
    with pytest.raises(BadRequest, match=field.replace("[", r"\[").replace("]", r"\]")):
        parse_request(text)


@pytest.mark.parametrize("sub, cid", [(0, 1), (UINT32_MAX, 3), (12345, UINT32_MAX)])
def test_the_requests_of_the_protocol_are_taken_at_every_uint32(sub, cid):
    assert parse_request(json.dumps({"op": "subscribe", "subscriptions": [
        {"id": sub, "channelId": cid}]})) == ("subscribe", [(sub, cid)])
    assert parse_request(json.dumps({"op": "unsubscribe", "subscriptionIds": [sub]})) == (
        "unsubscribe", [sub])
    for op in UNSERVED:
        assert parse_request(json.dumps({"op": op, "anything": [1]})) == (op, [])


def _frames_until(ws, want, timeout_s: float = 10.0):
    """Frames of ``ws`` until ``want(frame)`` is true; that frame."""
    deadline = time.monotonic() + timeout_s
    while True:
        frame = ws.recv(timeout=max(0.01, deadline - time.monotonic()))
        if want(frame):
            return frame


def _is_status(frame) -> bool:
    return isinstance(frame, str) and json.loads(frame)["op"] == "status"


def test_a_server_fuzzed_while_the_run_writes_answers_each_request_and_keeps_serving():
    """A writer thread (the run's side) writes /joint_states while a client sends 300
    generated hostile requests, each answered by an error status naming its field on the same
    connection; the writer never raises, and a valid subscription with the largest id then
    gets the samples under that id."""
    server = LiveServer(0, PROJECT_TOPICS)
    errors: list[BaseException] = []
    stop = threading.Event()
    encode = cdr.joint_state_encoder(rc.JOINT_NAMES, 3, 3, 3)

    def writer():
        k = 0
        try:
            while not stop.is_set():
                t = k * 200_000
                server.write(rc.TOPIC_JOINT_STATES, encode(t, (0.1,) * 3, (0.0,) * 3,
                                                           (0.0,) * 3), t)
                k += 1
                time.sleep(0.0005)
        except BaseException as err:            # the run's thread must never see one
            errors.append(err)
    thread = threading.Thread(target=writer, daemon=True)
    thread.start()
    try:
        with connect(f"ws://127.0.0.1:{server.port}", subprotocols=SUBPROTOCOLS) as ws:
            adv = json.loads(_frames_until(ws, lambda f: isinstance(f, str)
                                           and json.loads(f)["op"] == "advertise"))
            channel = next(c["id"] for c in adv["channels"]
                           if c["topic"] == rc.TOPIC_JOINT_STATES)
            for text, field in bad_requests(2, 300):
                ws.send(text)
                status = json.loads(_frames_until(ws, _is_status))
                assert status["level"] == 2 and "request refused" in status["message"], text
                assert field in status["message"], (text, status)
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": UINT32_MAX, "channelId": channel}]}))
            frame = _frames_until(ws, lambda f: isinstance(f, bytes) and f[0] == 1)
            assert struct.unpack_from("<I", frame, 1)[0] == UINT32_MAX
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": UINT32_MAX, "channelId": channel + 1}]}))      # an id already in use
            assert "already" in json.loads(_frames_until(ws, _is_status))["message"]
    finally:
        stop.set()
        thread.join(timeout=10)
        server.close()
    assert not errors, errors


@pytest.mark.parametrize("backend", ["inprocess", "composed", "processes"])
def test_a_fuzzing_viewer_on_a_live_run_changes_nothing_of_it(procs, tmp_path, backend):
    """A client sending generated hostile requests (and valid ones with extreme ids) for the
    whole of a live run: the run completes with the /joint_states of an unobserved run."""
    port = _free_port()
    f = _scenario(tmp_path, 1.5, 1000.0)
    run = procs.start(RUN + [str(f), "--backend", backend, "--out", str(tmp_path / "live"),
                             "--no-plots", "--rtf", "1", "--live", str(port)])
    deadline = time.monotonic() + 120
    sent = 0
    requests = bad_requests(3, 2000)
    while run.poll() is None and time.monotonic() < deadline:
        try:
            ws = connect(f"ws://127.0.0.1:{port}", open_timeout=2, subprotocols=SUBPROTOCOLS)
        except (OSError, EOFError, InvalidHandshake):    # between runs, or the run has ended
            time.sleep(0.1)
            continue
        try:
            with ws:
                while run.poll() is None and sent < len(requests):
                    text, _ = requests[sent]
                    ws.send(text)
                    sent += 1
                    if sent % 7 == 0:
                        ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                            {"id": UINT32_MAX - sent, "channelId": 1 + sent % 20}]}))
                    time.sleep(0.002)
        except Exception:                     # the run ended and its server with it
            pass
    out, err = run.communicate(timeout=120)
    assert run.returncode == 0, out + err
    assert sent > 50, sent
    assert "Traceback" not in err
    plain = procs.start(RUN + [str(f), "--backend", backend, "--out",
                                    str(tmp_path / "plain"), "--no-plots"])
    o2, e2 = plain.communicate(timeout=300)
    assert plain.returncode == 0, o2 + e2
    assert joint_state_payloads(tmp_path / "live" / "ppc.mcap") == joint_state_payloads(
        tmp_path / "plain" / "ppc.mcap")


def test_two_live_runs_on_one_port_one_runs_and_the_other_is_one_line(procs, tmp_path):
    """Started together for one port: the command that binds it first runs (its hosts serve
    on the socket it holds), the other is refused in one line naming the port and its
    holder, and nothing of it is left."""
    port = _free_port()
    f = _scenario(tmp_path, 1.0, 1000.0)
    runs = [procs.start(RUN + [str(f), "--backend", "inprocess", "--no-plots", "--rtf", "1",
                               "--out", str(tmp_path / f"run{i}"), "--live", str(port)])
            for i in range(2)]
    done = [p.communicate(timeout=300) + (p.returncode,) for p in runs]
    codes = sorted(c for _, _, c in done)
    assert codes == [0, 2], done
    out, err, _ = next(d for d in done if d[2] == 2)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and f"--live {port}: cannot serve" in lines[0], err
    assert "held by pid" in lines[0] and "Traceback" not in err, err
    loser = next(i for i, d in enumerate(done) if d[2] == 2)
    assert not (tmp_path / f"run{loser}").exists()


def test_a_half_open_handshake_never_holds_a_live_run(procs, tmp_path):
    """A client that connects and never completes its opening handshake: the run ends on
    time, as completed, without a host held at its end."""
    port = _free_port()
    f = _scenario(tmp_path, 0.5, 1000.0)
    run = procs.start(RUN + [str(f), "--backend", "composed", "--no-plots", "--rtf", "1",
                             "--out", str(tmp_path / "out"), "--live", str(port)])
    silent = []
    deadline = time.monotonic() + 120
    while run.poll() is None and time.monotonic() < deadline and len(silent) < 5:
        try:
            silent.append(socket.create_connection(("127.0.0.1", port), timeout=1))
        except OSError:
            time.sleep(0.05)
    try:
        out, err = run.communicate(timeout=120)
    finally:
        for s in silent:
            s.close()
    assert run.returncode == 0, out + err
    assert silent and "had not exited" not in out + err
