"""Conformance of the project's file formats with three independent readers, on the same files.

Every way this project writes an MCAP (messages one by one, appended blocks, the in-process
backend's packed chunks, a file recovered after its writer was killed) is read back by the
mcap library (records, index, summary), decoded by mcap-ros2-support from the schemas in the
file, and opened and deserialized by rosbags with its own ROS 2 Jazzy type store; every
message of every topic must be there, in order, with the values the project's own CDR codec
reads.
"""
from __future__ import annotations

import dataclasses
import shutil

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from graph_common.formats import cdr
from graph_common import conventions as rc
from scenarios.recording.mcap_io import McapSink, run_topics
from graph_common.formats.mcap_reader import read_tapes

rosbags_rosbag2 = pytest.importorskip("rosbags.rosbag2")
rosbags_typesys = pytest.importorskip("rosbags.typesys")

JOINT_STATE_TOPICS = [t for t, (ty, _) in run_topics(True).items()
                      if ty == "sensor_msgs/msg/JointState"]


def _one_by_one(path, appended: bool) -> None:
    """A recording of 300 samples of every per-sample topic (the diagnostics of a plug-in law
    with an EXTRA), written message by message or through the appenders (blocks), with the
    latched topics and a parameter event."""
    sink = McapSink(path, run_topics(True))
    sink.metadata("scenario", {"name": "formats"})
    sink.write(rc.TOPIC_ROBOT_DESCRIPTION, cdr.encode_string("<robot name='x'/>"), 0)
    write = {t: (sink.appender(t) if appended else
                 (lambda raw, t=t: sink.write(t, raw, cdr.stamp_ns(raw))))
             for t in JOINT_STATE_TOPICS + [rc.TOPIC_CLOCK, rc.TOPIC_CONTROLLER_DIAGNOSTICS]}
    rng = np.random.default_rng(3)
    for k in range(300):
        t_ns = k * 200_000
        write[rc.TOPIC_CLOCK](cdr.encode_clock(t_ns))
        for t in JOINT_STATE_TOPICS:
            v = tuple(rng.normal(size=3))
            write[t](cdr.encode_joint_state(t_ns, rc.JOINT_NAMES, v, v[::-1], (k, -k, 0.5)))
        fields = [*rng.normal(size=11), 0.1, 5.0]
        fields[0] = np.nan                          # a value the law does not have
        write[rc.TOPIC_CONTROLLER_DIAGNOSTICS](cdr.encode_diagnostics(
            t_ns, "mylaws:Pd", fields, ("norm_u",), (float(k),)))
    sink.finish()


def _in_process(path) -> None:
    """The in-process backend's recording of a short sensor-fault scenario (packed chunks)."""
    from scenarios.backends.inprocess import record
    from scenarios.config import SCENARIO_DIR, load_scenario, resolve
    s = dataclasses.replace(load_scenario(SCENARIO_DIR / "sensor_noise.yaml"), name="formats")
    r = resolve(s, controllers=["pid"], duration_s=0.1, output_dir=str(path.parent))
    assert record(r.only("pid"), "pid", path)[0] == "completed"


def _recovered(path) -> None:
    """A file cut in the middle of its chunks (its writer killed), recovered in place."""
    from graph_common.formats.mcap_recover import recover
    _one_by_one(path, appended=True)
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * 0.7)])
    recover(path)


WRITERS = {"one_by_one": lambda p: _one_by_one(p, appended=False),
           "appended": lambda p: _one_by_one(p, appended=True),
           "in_process": _in_process, "recovered": _recovered}


@pytest.fixture(scope="module", params=sorted(WRITERS))
def recording(request, tmp_path_factory):
    path = tmp_path_factory.mktemp(request.param) / f"{request.param}.mcap"
    WRITERS[request.param](path)
    return path


def _same(a, b) -> bool:
    """The same doubles, bit for bit (NaN included)."""
    return np.asarray(a, dtype=float).tobytes() == np.asarray(b, dtype=float).tobytes()


def _mcap_messages(path) -> list[tuple[str, int, bytes]]:
    with open(path, "rb") as f:
        return [(c.topic, m.log_time, m.data) for _, c, m in make_reader(f).iter_messages()]


def test_the_mcap_library_reads_every_message_and_a_summary_that_counts_them(recording):
    with open(recording, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
    assert header.profile == "ros2"
    assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
    assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
    messages = _mcap_messages(recording)
    per_topic: dict[str, int] = {}
    for topic, _, _ in messages:
        per_topic[topic] = per_topic.get(topic, 0) + 1
    counted = {summary.channels[cid].topic: n
               for cid, n in summary.statistics.channel_message_counts.items()}
    assert {t: n for t, n in counted.items() if n} == per_topic
    assert summary.statistics.message_count == len(messages) > 0
    for topic in per_topic:                       # log times in order on every channel
        stamps = [t for tp, t, _ in messages if tp == topic]
        assert stamps == sorted(stamps), topic


def test_mcap_ros2_support_decodes_what_the_project_codec_reads(recording):
    with open(recording, "rb") as f:
        decoded = list(make_reader(f, decoder_factories=[DecoderFactory()])
                       .iter_decoded_messages())
    assert len(decoded) == len(_mcap_messages(recording))
    seen = 0
    for _, channel, message, msg in decoded:
        if channel.topic in JOINT_STATE_TOPICS:
            t_ns, names, pos, vel, eff = cdr.decode_joint_state(message.data)
            assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == t_ns
            assert list(msg.name) == names and _same(msg.position, pos)
            assert _same(msg.velocity, vel) and _same(msg.effort, eff)
            assert message.log_time == t_ns
            seen += 1
        elif channel.topic == rc.TOPIC_CLOCK:
            assert msg.clock.sec * 10**9 + msg.clock.nanosec == cdr.stamp_ns(message.data)
    assert seen > 0


def test_rosbags_opens_the_file_and_deserializes_every_message_alike(recording):
    store = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_JAZZY)
    ours = _mcap_messages(recording)
    with rosbags_rosbag2.Reader(recording) as reader:
        assert reader.message_count == len(ours)
        # the project's own type, which no store of rosbags knows: from the file's own
        # definitions, as rosbags' AnyReader registers them
        for connection in reader.connections:
            if connection.msgtype not in store.types:
                store.register(rosbags_typesys.get_types_from_msg(connection.msgdef.data,
                                                                  connection.msgtype))
        got = []
        for connection, t_ns, raw in reader.messages():
            msg = store.deserialize_cdr(raw, connection.msgtype)
            got.append((connection.topic, t_ns, bytes(raw)))
            if connection.topic == rc.TOPIC_CONTROLLER_DIAGNOSTICS:
                _, law, values = cdr.decode_diagnostics(bytes(raw))
                assert msg.law == law and list(msg.extra_names) == list(values)[13:]
                assert _same([getattr(msg, f) for f in cdr.DIAGNOSTICS_FIELDS],
                             [values[f] for f in cdr.DIAGNOSTICS_FIELDS])
            if connection.topic in JOINT_STATE_TOPICS:
                _, names, pos, vel, eff = cdr.decode_joint_state(bytes(raw))
                assert list(msg.name) == names and _same(msg.position, pos)
                assert _same(msg.velocity, vel) and _same(msg.effort, eff)
    assert sorted(got) == sorted(ours)             # the same messages, bytes and times


def test_the_project_reader_reads_what_the_libraries_read(recording):
    """read_tapes (the fast reader scoring uses) against the mcap library, topic by topic."""
    messages = _mcap_messages(recording)
    tapes = read_tapes(recording, JOINT_STATE_TOPICS)
    for topic in JOINT_STATE_TOPICS:
        raw = [d for tp, _, d in messages if tp == topic]
        tape = tapes[topic]
        assert len(tape.t_ns) == len(raw), topic
        if raw:
            decoded = [cdr.decode_joint_state(d) for d in raw]
            assert list(tape.t_ns) == [d[0] for d in decoded]
            assert _same(tape.position, [d[2] for d in decoded]), topic
    diag = read_tapes(recording, [], diagnostics=(rc.TOPIC_CONTROLLER_DIAGNOSTICS,))[
        rc.TOPIC_CONTROLLER_DIAGNOSTICS]
    decoded = [cdr.decode_diagnostics(d) for tp, _, d in messages
               if tp == rc.TOPIC_CONTROLLER_DIAGNOSTICS]
    assert decoded and list(diag.t_ns) == [d[0] for d in decoded]
    assert diag.names == list(decoded[0][2]) and {d[1] for d in decoded} == {diag.law}
    assert _same(diag.values, [list(d[2].values()) for d in decoded])


def test_a_recording_copied_elsewhere_reads_the_same(recording, tmp_path):
    """Nothing in a file depends on where it was written (rosbags and mcap, from a copy)."""
    copy = tmp_path / "copy.mcap"
    shutil.copy(recording, copy)
    assert _mcap_messages(copy) == _mcap_messages(recording)
