"""MCAP writing/reading and scoring on synthetic recordings with known answers."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from ppc_controller_node.base import Diagnostics
from ppc_controller_node.node import ControllerMessages
from ppc_controller_node.trajectory import SLOW
from graph_common import ros_common as rc
from puma_sim_node.messages import sample_messages
from puma_sim_node.plant import PlantState
from scenarios.recording.mcap_io import PROJECT_TOPICS, McapSink
from graph_common.formats.mcap_reader import read_metadata, topic_counts
from scenarios.analysis.scoring import score_file


def _record(controller: str = "pid", **bound: float) -> dict:
    """The recorded scenario of a run of ``controller`` (scenario 1, with ``bound``)."""
    import dataclasses

    from scenarios.config import SCENARIO_DIR, Bound, load_scenario, resolve
    s = dataclasses.replace(load_scenario(SCENARIO_DIR / "normal.yaml"), name="synthetic",
                            bound=Bound(**bound))
    return resolve(s, controllers=[controller], output_dir="/tmp").only(controller).record()


def _synthetic(path, offset: np.ndarray, n: int = 2000, h_ns: int = 5_000_000,
               diverge_at: int | None = None, scenario: dict | None = None) -> None:
    """A tape where q = x_d + offset(t) and u ramps, written as the recorder would."""
    sink = McapSink(path)
    sink.metadata("scenario", scenario or _record())
    for k in range(n):
        t_ns = k * h_ns
        x_d, xd_d, _ = SLOW(t_ns * 1e-9)
        q = tuple(np.add(x_d, offset[k]))
        qd = (math.nan, 0.0, 0.0) if diverge_at is not None and k >= diverge_at else xd_d
        clock, state = sample_messages(t_ns, PlantState(t_ns * 1e-9, q, qd), (0.0, 0.0, 0.0))
        u = (float(k), -2.0 * k, 0.5)
        cmd, ref, diag = ControllerMessages("ppc", (), 0.1, 5.0)(t_ns, u, Diagnostics(),
                                                                 SLOW(t_ns * 1e-9))
        for topic, msg in ((rc.TOPIC_CLOCK, clock), (rc.TOPIC_JOINT_STATES, state),
                           (rc.TOPIC_EFFORT_COMMAND, cmd), (rc.TOPIC_REFERENCE, ref),
                           (rc.TOPIC_CONTROLLER_DIAGNOSTICS, diag)):
            sink.write(topic, msg, t_ns)
    sink.finish()


def test_scores_of_a_tape_on_target_but_for_a_constant_offset(tmp_path):
    off = np.tile([0.03, -0.04, 0.0], (2000, 1))           # |e1| = 0.05 < gamma1 = 0.1
    _synthetic(tmp_path / "a.mcap", off)
    s = score_file(tmp_path / "a.mcap")
    np.testing.assert_allclose(s["rms_rad"], [0.03, 0.04, 0.0], atol=1e-12)
    np.testing.assert_allclose(s["rms_after_settling_rad"], [0.03, 0.04, 0.0], atol=1e-12)
    assert s["max_error_norm_after_settling_rad"] == pytest.approx(0.05, abs=1e-12)
    assert s["ppb_satisfied"] is True and s["first_entry_s"] == 0.0
    assert s["max_abs_effort_Nm"] == [1999.0, 3998.0, 0.5]
    assert s["total_variation_Nm"] == [1999.0, 3998.0, 0.0]   # monotone ramps: |u_end - u_0|
    assert s["diverged_at_s"] is None and s["samples"] == 2000


def test_scores_of_a_tape_that_leaves_the_bound_after_settling(tmp_path):
    t = np.arange(2000) * 0.005
    off = np.zeros((2000, 3))
    off[:, 1] = np.where(t < 2.0, 0.5, 0.01)                 # outside first, enters at t = 2 s
    off[t >= 8.0, 1] = 0.2                                   # ... and leaves at t = 8 s
    _synthetic(tmp_path / "b.mcap", off)
    s = score_file(tmp_path / "b.mcap")
    assert s["first_entry_s"] == pytest.approx(2.0)
    assert s["max_error_norm_after_settling_rad"] == pytest.approx(0.2, abs=1e-12)
    assert s["ppb_satisfied"] is False
    # RMS over every sample: sqrt((400*0.25 + 1200*1e-4 + 400*0.04) / 2000)
    assert s["rms_rad"][1] == pytest.approx(math.sqrt((400 * 0.25 + 1200e-4 + 400 * 0.04) / 2000))


def test_the_bound_of_the_scenario_is_the_yardstick_whatever_the_law(tmp_path):
    """A PID run is judged against its scenario's bound, not against the PC's default gains:
    with Ts = 2 s and gamma1 = 0.05 rad an offset of 0.06 rad from t = 3 s breaks it, while
    the paper's bound (5 s, 0.1 rad) is kept by the same tape; each summary row names it."""
    t = np.arange(2000) * 0.005
    off = np.zeros((2000, 3))
    off[:, 0] = np.where(t < 3.0, 0.0, 0.06)
    for bound, kept, first_after in (({}, True, 0.06),
                                     ({"settling_time_s": 2.0, "gamma1": 0.05}, False, 0.06)):
        f = tmp_path / f"pid{len(bound)}.mcap"
        _synthetic(f, off, scenario=_record("pid", **bound))
        s = score_file(f)
        assert s["controller"] == "pid"
        assert s["bound"] == {"settling_time_s": bound.get("settling_time_s", 5.0),
                              "gamma1": bound.get("gamma1", 0.1)}
        assert s["ppb_satisfied"] is kept
        assert s["max_error_norm_after_settling_rad"] == pytest.approx(first_after)
    # rms after Ts starts at Ts: from 2 s it includes 200 samples on target, from 5 s none
    e_2 = score_file(tmp_path / "pid2.mcap")["rms_after_settling_rad"][0]
    e_5 = score_file(tmp_path / "pid0.mcap")["rms_after_settling_rad"][0]
    assert e_5 == pytest.approx(0.06) and e_2 == pytest.approx(0.06 * math.sqrt(1400 / 1600))


def test_a_recording_without_a_bound_is_not_scored_against_a_default(tmp_path):
    from scenarios.analysis.scoring import load_run
    doc = _record()
    del doc["bound"]
    _synthetic(tmp_path / "x.mcap", np.zeros((100, 3)), n=100, scenario=doc)
    with pytest.raises(ValueError, match="bound: required key is missing"):
        load_run(tmp_path / "x.mcap")


def test_divergence_time_is_the_first_non_finite_sample(tmp_path):
    _synthetic(tmp_path / "c.mcap", np.zeros((2000, 3)), diverge_at=1500)
    s = score_file(tmp_path / "c.mcap")
    assert s["diverged_at_s"] == pytest.approx(7.5) and s["ppb_satisfied"] is False


def test_mcap_follows_the_ros2_profile_and_reads_back_with_mcap_ros2(tmp_path):
    path = tmp_path / "x.mcap"
    sink = McapSink(path)
    sink.metadata("scenario", {"name": "x"})
    clock, state = sample_messages(7_000_000, PlantState(0.007, (0.1, 0.2, 0.3),
                                                         (1.0, 2.0, 3.0)), (4.0, 5.0, 6.0))
    sink.write(rc.TOPIC_CLOCK, clock, 7_000_000)
    sink.write(rc.TOPIC_JOINT_STATES, state, 7_000_000)
    sink.finish()
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert all(s.encoding == "ros2msg" for s in summary.schemas.values())
        assert all(c.message_encoding == "cdr" and "offered_qos_profiles" in c.metadata
                   for c in summary.channels.values())
        jsch = next(s for s in summary.schemas.values() if s.name == "sensor_msgs/msg/JointState")
        assert b"MSG: std_msgs/Header" in jsch.data and b"MSG: builtin_interfaces/Time" in jsch.data
        assert summary.chunk_indexes and summary.chunk_indexes[0].compression == "zstd"
        (_, _, message, decoded), = list(reader.iter_decoded_messages(
            topics=[rc.TOPIC_JOINT_STATES]))
    assert message.log_time == message.publish_time == 7_000_000
    assert list(decoded.position) == [0.1, 0.2, 0.3] and list(decoded.effort) == [4.0, 5.0, 6.0]
    assert read_metadata(path) == {"scenario": {"name": "x"}}
    assert topic_counts(path)[rc.TOPIC_JOINT_STATES] == 1


def test_topic_counts_refuse_a_file_that_was_not_closed(tmp_path):
    p = tmp_path / "open.mcap"
    p.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 64)      # a header and nothing else
    with pytest.raises(ValueError, match="not closed"):
        topic_counts(p)


def _mixed_file(path, chunk_size: int = 4096, close: bool = True):
    """Messages one by one, then blocks, then one by one again, in small chunks; returns what
    was written as (topic, sequence, log_time, data) in write order."""
    from graph_common.formats import cdr
    sink = McapSink(path)
    sink._writer._chunk_size = chunk_size                    # many chunks from few messages
    written = []
    rng = np.random.default_rng(5)
    topics = [rc.TOPIC_CLOCK, rc.TOPIC_JOINT_STATES]

    def one(t_ns):
        for topic, data in ((rc.TOPIC_CLOCK, cdr.encode_clock(t_ns)),
                            (rc.TOPIC_JOINT_STATES, cdr.encode_joint_state(
                                t_ns, rc.JOINT_NAMES, *rng.normal(size=(3, 3))))):
            written.append((topic, sink.counts[topic], t_ns, bytes(data)))
            sink.write(topic, data, t_ns)

    for k in range(50):
        one(k * 1000)
    t_ns = np.arange(50, 450, dtype=np.int64) * 1000
    pos = rng.normal(size=(400, 3))
    rows = [cdr.encode_clocks(t_ns), cdr.encode_joint_states(t_ns, rc.JOINT_NAMES, pos, pos, pos)]
    for i, t in enumerate(t_ns):
        for topic, r in zip(topics, rows):
            written.append((topic, sink.counts[topic] + i, int(t), r[i].tobytes()))
    sink.write_block(topics, rows, t_ns)
    for k in range(450, 470):
        one(k * 1000)
    sink.metadata("end", {"ok": True})
    if close:
        sink.finish()
    else:
        sink._writer.flush_chunk()
        sink._file.flush()
    return written


def test_lean_writer_reads_back_with_the_mcap_library_message_for_message(tmp_path):
    path = tmp_path / "mixed.mcap"
    written = _mixed_file(path)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        got = [(c.topic, m.sequence, m.log_time, m.data)
               for _, c, m in reader.iter_messages(log_time_order=False)]
        f.seek(0)
        indexed = [(c.topic, m.log_time) for _, c, m in make_reader(f).iter_messages(
            topics=[rc.TOPIC_JOINT_STATES], starting_at=100_000, ending_before=200_000)]
    assert got == written                                   # order, sequence, stamps, bytes
    assert indexed == [(rc.TOPIC_JOINT_STATES, t) for t in range(100_000, 200_000, 1000)]
    st = summary.statistics
    assert st.message_count == len(written) == 940
    assert (st.message_start_time, st.message_end_time) == (0, 469_000)
    assert len(summary.chunk_indexes) == st.chunk_count > 10
    assert {summary.channels[c].topic: n for c, n in st.channel_message_counts.items()
            if n} == {rc.TOPIC_CLOCK: 470, rc.TOPIC_JOINT_STATES: 470}
    assert read_metadata(path) == {"end": {"ok": True}}


def test_a_file_left_open_keeps_every_flushed_chunk_readable(tmp_path):
    from graph_common.formats.mcap_reader import _message_payloads
    path = tmp_path / "open.mcap"
    written = _mixed_file(path, close=False)
    got = _message_payloads(path, [rc.TOPIC_JOINT_STATES])[rc.TOPIC_JOINT_STATES]
    assert got == [d for t, _, _, d in written if t == rc.TOPIC_JOINT_STATES]
    with pytest.raises(ValueError, match="not closed"):
        topic_counts(path)


class _FillsAfter:
    """A slow file that takes ``room`` bytes and then fails every write as a full disk does."""

    def __init__(self, room: int) -> None:
        self.room, self.got = room, bytearray()

    def write(self, data: bytes) -> int:
        time.sleep(0.005)                       # the writer thread lags behind its caller
        if len(self.got) + len(data) > self.room:
            raise OSError(28, "No space left on device")
        self.got += data
        return len(data)

    def flush(self) -> None:
        pass


@pytest.mark.parametrize("room", [0, 8, 200, 2_000, 6_000])
def test_a_file_that_cannot_take_its_header_schemas_and_channels_fails_the_sink_at_once(
        tmp_path, room):
    """Whatever the writer thread's timing: the constructor raises the write's error (a recorder
    waiting for messages would otherwise never hear of it), and a file with room for all of
    it gives a sink that works."""
    with pytest.raises(OSError) as err:
        McapSink(_FillsAfter(room))
    assert err.value.errno == 28
    with pytest.raises(OSError) as err:
        McapSink("/dev/full")                   # buffered: the error comes at the flush
    assert err.value.errno == 28
    roomy = _FillsAfter(1 << 20)
    sink = McapSink(roomy)
    assert bytes(roomy.got[:8]) == b"\x89MCAP0\r\n" and len(roomy.got) > 6_000
    sink.finish()

def test_bulk_encoders_give_the_bytes_of_the_one_message_encoders():
    from graph_common.formats import cdr
    rng = np.random.default_rng(2)
    t_ns = np.array([0, 1, 999_999_999, 1_000_000_000, 12_345_678_901_234], dtype=np.int64)
    vals = rng.normal(size=(5, 6))
    vals[0, :3] = (-0.0, math.inf, math.nan)
    rows = cdr.encode_joint_states(t_ns, ("a", "bb", "ccc", "d", "e", "f"), vals)
    for k, t in enumerate(t_ns):
        assert rows[k].tobytes() == cdr.encode_joint_state(int(t), ("a", "bb", "ccc", "d", "e",
                                                                    "f"), vals[k])
        assert cdr.encode_clocks(t_ns)[k].tobytes() == cdr.encode_clock(int(t))
    three = cdr.encode_joint_states(t_ns, rc.JOINT_NAMES, vals[:, :3], None, vals[:, 3:])
    assert three[4].tobytes() == cdr.encode_joint_state(int(t_ns[4]), rc.JOINT_NAMES,
                                                        vals[4, :3], (), vals[4, 3:])


@pytest.mark.parametrize("writer", ["ours", "mcap_indexed", "mcap_unindexed"])
def test_tapes_read_back_every_message_whatever_wrote_the_file(tmp_path, writer):
    """read_tapes against a per-message decode: messages of changing size (names of changing
    length, arrays of changing width) among fixed-size ones, stamps out of order, files from
    this project's writer and from the mcap library with and without message indexes."""
    from mcap.writer import IndexType, Writer

    from graph_common.formats import cdr
    from graph_common.formats.mcap_reader import read_tapes
    rng = np.random.default_rng(11)
    messages = []
    for k in range(3000):
        t = int(k * 1000 + (500_000 if k % 997 == 5 else 0))          # a few out of order
        names = rc.JOINT_NAMES if k % 700 != 3 else ("a", "much_longer_name", "c")
        width = 3 if k % 1100 != 7 else 2
        v = rng.normal(size=(3, width))
        messages.append((t, cdr.encode_joint_state(t, names[:width], *v), names[:width], v))
    path = tmp_path / "tape.mcap"
    if writer == "ours":
        sink = McapSink(path, topics={rc.TOPIC_JOINT_STATES: PROJECT_TOPICS[rc.TOPIC_JOINT_STATES]})
        sink._writer._chunk_size = 8192
        for t, data, _, _ in messages:
            sink.write(rc.TOPIC_JOINT_STATES, data, t)
        sink.finish()
    else:
        with open(path, "wb") as f:
            w = Writer(f, chunk_size=8192, index_types=IndexType.ALL if writer == "mcap_indexed"
                       else IndexType.CHUNK)      # chunk indexes, no message indexes
            w.start("ros2", "test")
            sid = w.register_schema("sensor_msgs/msg/JointState", "ros2msg", b"")
            cid = w.register_channel(rc.TOPIC_JOINT_STATES, "cdr", sid)
            for t, data, _, _ in messages:
                w.add_message(cid, t, bytes(data), t)
            w.finish()
    tape = read_tapes(path, [rc.TOPIC_JOINT_STATES])[rc.TOPIC_JOINT_STATES]
    order = sorted(range(len(messages)), key=lambda k: messages[k][0])
    assert tape.t_ns.tolist() == [messages[k][0] for k in order]
    for row, k in enumerate(order):
        v = messages[k][3]
        for col, arr in enumerate((tape.position, tape.velocity, tape.effort)):
            got = arr[row]
            if v.shape[1] == 3:
                assert got.tolist() == v[col].tolist()
            else:                                   # narrower rows are padded as missing
                assert np.isnan(got).all()


def test_a_run_shorter_than_ts_has_no_bound_to_keep_and_a_diverged_one_did_not_keep_it():
    from scenarios.analysis.scoring import score_arrays
    t = np.arange(0, 2.0, 0.01)
    q = np.zeros((len(t), 3))
    short = score_arrays(t, q, q, q, q, settling_time_s=5.0, gamma1=0.1)
    assert short["ppb_satisfied"] is None and short["max_error_norm_after_settling_rad"] is None
    q_bad = q.copy()
    q_bad[150:] = np.nan
    diverged = score_arrays(t, q_bad, q_bad, q, q, settling_time_s=5.0, gamma1=0.1)
    assert diverged["ppb_satisfied"] is False and diverged["diverged_at_s"] == pytest.approx(1.5)


def test_the_score_table_fits_80_columns_and_keeps_every_digit():
    import io

    from rich.console import Console

    from scenarios.analysis.summary import print_table
    row = {"controller": "logblf", "rms_rad": [1.23e-05, 0.000456, 7.89e-07],
           "max_error_norm_after_settling_rad": 0.000891, "ppb_satisfied": True,
           "first_entry_s": 0.0176, "max_abs_effort_Nm": [39_800.0, 1.5, None],
           "diverged_at_s": None, "samples": 300000, "wall_s": 46.7, "status": "completed"}
    failed = {"controller": "ppc", "status": "failed", "samples": 0}
    for width, tables in ((80, 2), (160, 1)):
        buf = io.StringIO()
        print_table(Console(file=buf, width=width), "fault", [row, failed])
        text = buf.getvalue()
        assert max(len(line) for line in text.splitlines()) <= width
        assert "…" not in text and text.count("LogBLF") == tables
        for cell in ("1.23e-05", "0.000456", "7.89e-07", "0.000891", "yes", "0.0176",
                     "3.98e+04", "300000", "46.7", "completed", "failed"):
            assert cell in text, (width, cell)
        # every column says its unit ("[s]" would be swallowed as rich markup unescaped;
        # at 80 columns a long header may wrap onto two lines)
        for header in ("E1 [rad]", "E3 [rad]", "max‖e1‖ t≥Ts [rad]", "entry [s]",
                       "diverged [s]", "wall [s]", "max|u| [N m]"):
            assert header in text or (width < 100 and header.split()[-1] in text), (width, header)
        assert text.count("[s]") >= 3, width


def test_score_py_writes_beside_a_run_and_replaces_nothing_unless_asked(tmp_path):
    import subprocess
    import sys as _sys
    from pathlib import Path as _P
    f = tmp_path / "pid.mcap"
    _synthetic(f, np.full((200, 3), 1e-3), n=200)
    own = tmp_path / "summary.json"
    own.write_text("the run's own summary")
    score = [_sys.executable, str(_P(__file__).resolve().parents[1] / "scenarios/score.py"),
             str(f), "--no-plots"]
    first = subprocess.run(score, capture_output=True, text=True, timeout=120)
    assert first.returncode == 0, first.stderr
    assert (tmp_path / "rescored" / "summary.json").is_file()
    again = subprocess.run(score, capture_output=True, text=True, timeout=120)
    assert again.returncode == 2 and "--overwrite" in again.stderr
    assert len(again.stderr.strip().splitlines()) == 1 and "Traceback" not in again.stderr
    forced = subprocess.run(score + ["--overwrite"], capture_output=True, text=True, timeout=120)
    assert forced.returncode == 0, forced.stderr
    assert own.read_text() == "the run's own summary"


@pytest.mark.parametrize("damage", ["footer", "middle", "truncated"])
def test_a_damaged_recording_is_listed_unscored_not_a_traceback(tmp_path, damage):
    """Whatever is wrong inside a file (a scribbled footer or chunk, a cut), scoring names it
    and goes on with the other runs."""
    from scenarios.analysis.summary import score_recordings
    good, bad = tmp_path / "pid.mcap", tmp_path / "ppc.mcap"
    _synthetic(good, np.zeros((200, 3)), n=200)
    _synthetic(bad, np.zeros((200, 3)), n=200, scenario=_record("ppc"))
    data = bytearray(bad.read_bytes())
    if damage == "footer":
        data[-40:-8] = b"\xff" * 32
    elif damage == "middle":
        data[len(data) // 2:len(data) // 2 + 64] = b"\x00" * 64
    else:
        data = data[: len(data) // 3]
    bad.write_bytes(bytes(data))
    summary = score_recordings([good, bad], tmp_path / "out", plots=False)
    rows = {r["controller"]: r for r in summary["runs"]}
    assert rows["pid"]["samples"] == 200 and "rms_rad" in rows["pid"]
    if "rms_rad" not in rows["ppc"]:
        assert "no scores" in rows["ppc"]["message"] and rows["ppc"]["status"] == "failed"


@pytest.mark.parametrize("background", [True, False])
def test_blocks_packed_into_the_chunks_are_the_messages_of_the_one_message_encoders(
        tmp_path, background):
    """add_fields_block (templates + columns packed row by row, buffers reused from block to
    block, on the writer thread or not) stores, message for message, the bytes of
    encode_joint_state / encode_clock with their stamps and sequence numbers, in order."""
    from mcap.reader import make_reader

    from graph_common.formats import cdr
    from graph_common.formats.mcap_writer import McapWriter
    rng = np.random.default_rng(5)
    path = tmp_path / f"blocks_{background}.mcap"
    with open(path, "wb") as f:
        w = McapWriter(f, profile="ros2", library="test", chunk_size=4096, background=background)
        sid = w.register_schema("sensor_msgs/msg/JointState", "ros2msg", b"")
        chans = [w.register_channel(t, "cdr", sid, {}) for t in ("/c", "/a", "/b")]
        expected = {c: [] for c in chans}
        seq = [0, 0, 0]
        for block in range(4):                       # same layout each time: buffers reused
            n = 300 if block < 3 else 57
            t_ns = (block * 1000 + np.arange(n, dtype=np.int64)) * 1_234_567_891
            a, b = rng.normal(size=(n, 3)), rng.normal(size=(n, 11))
            a[0] = (-0.0, math.inf, math.nan)
            names = tuple(f"n{i}" for i in range(11))
            w.add_fields_block(chans, [(cdr.encode_clock(0), []),
                                       cdr.joint_state_fields(rc.JOINT_NAMES, a, a[:, ::-1], a),
                                       cdr.joint_state_fields(names, b)], t_ns, list(seq))
            for k, t in enumerate(t_ns):
                expected[chans[0]].append((seq[0] + k, int(t), cdr.encode_clock(int(t))))
                expected[chans[1]].append((seq[1] + k, int(t), cdr.encode_joint_state(
                    int(t), rc.JOINT_NAMES, a[k], a[k, ::-1], a[k])))
                expected[chans[2]].append((seq[2] + k, int(t),
                                           cdr.encode_joint_state(int(t), names, b[k])))
            seq = [s + n for s in seq]
        w.finish()
    got = {c: [] for c in chans}
    with open(path, "rb") as f:
        for _, ch, m in make_reader(f).iter_messages(log_time_order=False):
            assert m.log_time == m.publish_time
            got[ch.id].append((m.sequence, m.log_time, m.data))
    assert got == expected


def test_appended_messages_are_stored_as_if_written_one_by_one(tmp_path, monkeypatch):
    """McapSink.appender keeps a host's per-sample messages and writes them by blocks: every
    topic reads back with the messages, stamps and sequence numbers of one-by-one writes,
    whether a block is whole, has a message of another size, or a topic is a sample ahead;
    counts include what waits, which stays within a block on every topic (the first topic's
    appender paces the group), and closing writes it."""
    from graph_common.formats import cdr
    from scenarios.recording import mcap_io
    monkeypatch.setattr(mcap_io, "APPEND_BLOCK", 50)
    topics = {t: PROJECT_TOPICS[t] for t in (rc.TOPIC_CLOCK, rc.TOPIC_JOINT_STATES,
                                             rc.TOPIC_EFFORT_COMMAND, rc.TOPIC_ARM_MARKERS)}
    rng = np.random.default_rng(5)
    samples = []
    for k in range(433):
        t = k * 200_000
        names = rc.JOINT_NAMES if k != 171 else ("a", "longer_name", "c")   # one of another size
        samples.append([(rc.TOPIC_CLOCK, cdr.encode_clock(t)),
                        (rc.TOPIC_JOINT_STATES, cdr.encode_joint_state(t, rc.JOINT_NAMES,
                                                                       *rng.normal(size=(3, 3)))),
                        (rc.TOPIC_EFFORT_COMMAND, cdr.encode_joint_state(t, names,
                                                                         effort=rng.normal(size=3)))]
                       + ([(rc.TOPIC_ARM_MARKERS, cdr.encode_clock(t))] if k % 40 == 0 else []))
    ref, got = McapSink(tmp_path / "ref.mcap", topics), McapSink(tmp_path / "got.mcap", topics)
    append = {t: got.appender(t) for t in topics if t != rc.TOPIC_ARM_MARKERS}
    for k, sample in enumerate(samples):
        for topic, data in sample:
            ref.write(topic, data, cdr.stamp_ns(data))
            if topic in append:
                append[topic](data)
            else:
                got.write(topic, data, cdr.stamp_ns(data))
        assert got.counts == ref.counts
        handed = got.recorded_counts()          # what waits stays within a block, every topic
        assert all(got.counts[t] - handed[t] <= 50 for t in append), (k, got.counts, handed)
    assert got.recorded_counts()[rc.TOPIC_JOINT_STATES] < len(samples)   # some still wait
    ref.finish()
    got.finish()

    def messages(path):
        with open(path, "rb") as f:
            return sorted((c.topic, m.sequence, m.log_time, m.publish_time, bytes(m.data))
                          for _, c, m in make_reader(f).iter_messages(log_time_order=False))
    assert messages(tmp_path / "got.mcap") == messages(tmp_path / "ref.mcap")
    assert topic_counts(tmp_path / "got.mcap") == topic_counts(tmp_path / "ref.mcap")
