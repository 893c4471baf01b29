"""The fast CDR codec against rclpy's own serialization, both directions."""
from __future__ import annotations

import struct

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from graph_common.formats import cdr
from graph_common import ros_common as rc

CASES = [(rc.JOINT_NAMES, 3, 3, 3), (rc.JOINT_NAMES, 0, 0, 3), (("kappa_hat", "xi"), 2, 0, 0),
         ((), 0, 0, 0), (("a",) * 11, 11, 0, 0), (("joint_with_a_longer_name", "x"), 1, 2, 1)]


@pytest.mark.parametrize("names, kp, kv, ke", CASES)
def test_encoding_deserializes_with_rclpy_to_the_same_message(names, kp, kv, ke):
    rng = np.random.default_rng(len(names) + kp)
    p, v, e = rng.normal(size=kp), rng.normal(size=kv), rng.normal(size=ke)
    t = 1_733_000_123_456_789
    msg = deserialize_message(cdr.encode_joint_state(t, names, p, v, e), JointState)
    assert rc.stamp_to_ns(msg.header.stamp) == t and msg.header.frame_id == ""
    assert list(msg.name) == list(names)
    assert list(msg.position) == list(p) and list(msg.velocity) == list(v)
    assert list(msg.effort) == list(e)


@pytest.mark.parametrize("names, kp, kv, ke", CASES)
def test_decoding_of_rclpy_bytes_gives_the_same_values(names, kp, kv, ke):
    rng = np.random.default_rng(7 + kp)
    p, v, e = rng.normal(size=kp), rng.normal(size=kv), rng.normal(size=ke)
    raw = serialize_message(rc.joint_state(42_000_000_007, p, v, e, names=names))
    t, n, pp, vv, ee = cdr.decode_joint_state(raw)
    assert t == 42_000_000_007 and n == list(names)
    assert list(pp) == list(p) and list(vv) == list(v) and list(ee) == list(e)


def test_clock_is_byte_identical_to_rclpy():
    for t in (0, 1, 999_999_999, 5_000_123_456):
        assert cdr.encode_clock(t) == serialize_message(Clock(clock=rc.ns_to_stamp(t)))
        assert cdr.stamp_ns(cdr.encode_clock(t)) == t


@pytest.mark.parametrize("text", ["", "{}", '{"nominal": {"I1": 1.43}}', "κ̂ ξ Φ", "x" * 1001])
def test_string_is_byte_identical_to_rclpy(text):
    from std_msgs.msg import String
    assert cdr.encode_string(text) == serialize_message(String(data=text))


def test_big_endian_or_garbage_is_refused():
    with pytest.raises(ValueError):
        cdr.decode_joint_state(b"\x00\x00\x00\x00" + b"\x00" * 40)


def _checked(cdr_bytes, fields):
    """What the slow path gives: decode_joint_state, then read_vec3 of ``fields``."""
    t, _, *arrays = cdr.decode_joint_state(cdr_bytes)
    by = dict(zip(("position", "velocity", "effort"), arrays))
    return (t, *(rc.read_vec3(by[f], f"topic.{f}") for f in fields))


@pytest.mark.parametrize("names, p, v, e", [
    (rc.JOINT_NAMES, (0.1, -2.0, 3e8), (0.0, -0.0, 1e-300), (1.0, 2.0, 3.0)),
    (rc.JOINT_NAMES, (0.1, float("nan"), 3.0), (0.0, 0.0, 0.0), ()),
    (rc.JOINT_NAMES, (0.1, 2.0, 3.0), (float("inf"), 0.0, 0.0), (1.0, 2.0, 3.0)),
    (rc.JOINT_NAMES, (0.1, 2.0), (0.0, 0.0, 0.0), ()),
    (("a", "b", "c"), (0.1, 2.0, 3.0), (0.0, 0.0, 0.0), ()),
    (rc.JOINT_NAMES, (), (), (1.0, -float("inf"), 3.0)),
    (rc.JOINT_NAMES, (), (), (1.0, 2.0, 3.0)),
    (rc.JOINT_NAMES, (), (), (1.0, 2.0)),
    (rc.JOINT_NAMES, (1.0, 2.0, 3.0), (), (1.0, 2.0, 3.0)),
])
def test_the_fast_state_and_effort_decoders_agree_with_the_checked_slow_path(names, p, v, e):
    """cdr.decode_state / decode_effort (the nodes' hot path) return what decode_joint_state
    and read_vec3 return, and refuse what they refuse with the same message."""
    raw = cdr.encode_joint_state(123_456_789_012, names, p, v, e)
    for fast, fields in ((cdr.decode_state, ("position", "velocity")),
                         (cdr.decode_effort, ("effort",))):
        try:
            want = _checked(raw, fields)
        except ValueError as err:
            with pytest.raises(ValueError) as got:
                fast(raw, "topic")
            assert str(got.value) == str(err)
        else:
            assert fast(raw, "topic") == want


def test_a_shape_encoder_gives_the_bytes_of_encode_joint_state():
    enc = cdr.joint_state_encoder(rc.JOINT_NAMES, 3, 3, 3)
    vals = ((0.1, -0.0, float("nan")), (1e300, 2.0, 3.0), (4.0, 5.0, float("inf")))
    assert enc(5_000_000_001, *vals) == cdr.encode_joint_state(5_000_000_001, rc.JOINT_NAMES, *vals)
    six = cdr.joint_state_encoder(tuple("abcdef"), 6, 0, 0)
    assert six(7, tuple(range(6))) == cdr.encode_joint_state(7, tuple("abcdef"), tuple(range(6)))
    with pytest.raises(struct.error):
        enc(0, (1.0, 2.0), (1.0, 2.0, 3.0), (1.0, 2.0, 3.0))


def test_row_stamps_read_back_the_stamps_written_into_rows():
    t = np.array([0, 1, 999_999_999, 1_000_000_000, 5_123_456_789, 2**31 * 1_000_000_000 - 1])
    rows = cdr.template_rows(cdr.encode_joint_state(0, rc.JOINT_NAMES, (1.0, 2.0, 3.0)), t)
    assert np.array_equal(cdr.row_stamps(rows), t)
    assert np.array_equal(cdr.row_stamps(cdr.encode_clocks(t)), t)
    # blocks of rows one after the other, and rows that are views inside wider records
    assert np.array_equal(cdr.row_stamps([rows[:2], rows[2:3], rows[3:]]), t)
    wide = np.zeros((len(t), rows.shape[1] + 31), dtype=np.uint8)
    wide[:, 31:] = rows
    assert np.array_equal(cdr.row_stamps([wide[:4, 31:], wide[4:, 31:]]), t)
    assert [cdr.stamp_ns(bytes(r)) for r in rows] == list(t)


DIAG_CASES = [("ppc", ()), ("mylaws:Pd", ("norm_u",)), ("ab", ("x", "yy", "zzz", "wwww")),
              ("a_law_with_a_longer_name", ("q",))]


@pytest.mark.parametrize("law, extra", DIAG_CASES)
def test_diagnostics_go_both_ways_with_rclpy_and_in_bulk(law, extra):
    """ControllerDiagnostics: our bytes deserialize with rclpy to the same fields, rclpy's bytes
    decode to the same values, and the bulk rows of the in-process backend are the single
    messages, byte for byte."""
    from puma_ppc_msgs.msg import ControllerDiagnostics
    rng = np.random.default_rng(len(law) + len(extra))
    fields, extras = rng.normal(size=(3, 13)), rng.normal(size=(3, len(extra)))
    fields[0, 0] = np.nan
    t = np.array([0, 1_733_000_123_456_789, 5 * 10**9 + 200_000])
    singles = [cdr.encode_diagnostics(int(ti), law, f, extra, x)
               for ti, f, x in zip(t, fields, extras)]
    msg = deserialize_message(singles[1], ControllerDiagnostics)
    assert rc.stamp_to_ns(msg.header.stamp) == t[1] and msg.law == law
    assert [getattr(msg, f) for f in cdr.DIAGNOSTICS_FIELDS] == list(fields[1])
    assert list(msg.extra_names) == list(extra) and list(msg.extra_values) == list(extras[1])
    t_ns, got_law, values = cdr.decode_diagnostics(serialize_message(msg))
    assert (t_ns, got_law) == (t[1], law)
    assert list(values) == [*cdr.DIAGNOSTICS_FIELDS, *extra]
    assert list(values.values()) == [*fields[1], *extras[1]]
    template, described = cdr.diagnostics_fields(law, extra, fields, extras if extra else None)
    rows = cdr.template_rows(template, t, described)
    assert [bytes(r) for r in rows] == singles
