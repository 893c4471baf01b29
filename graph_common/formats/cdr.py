"""Fast CDR (XCDR1, little endian) encoding and decoding of the project's messages.

The graph's hot path publishes and receives serialized bytes (rclpy ``publish(bytes)`` and raw
subscriptions) instead of Python message objects: building a ``sensor_msgs/JointState`` and
letting rclpy serialize it costs several times more than packing the bytes here. The layout is
the standard one rmw_fastrtps produces, alignment padding zeroed; tests check both directions
against ``rclpy.serialization``. Pure Python (numpy for the bulk encoders), no rclpy.

Layout of sensor_msgs/JointState after the 4-byte encapsulation header (offsets relative to
the end of that header): int32 sec, uint32 nanosec, string frame_id (uint32 length incl. NUL,
bytes, NUL), sequence<string> name, then position, velocity, effort as sequence<float64>
(uint32 count aligned to 4, doubles aligned to 8).
"""
from __future__ import annotations

import struct
from collections.abc import Sequence
from functools import lru_cache

import numpy as np

from graph_common.compiling import jit_nogil
from graph_common.conventions import read_vec3

ENCAPSULATION = b"\x00\x01\x00\x00"          # CDR_LE, no options
_SEC_NSEC = struct.Struct("<iI")


def _pad(off: int, align: int) -> int:
    return (-off) % align


#: A Header's body after its stamp, with frame_id "": the sec and nanosec (8 bytes), then
#: this string (length 1, NUL); what follows it starts at body offset :data:`_HEAD`.
_EMPTY_FRAME_ID = b"\x01\x00\x00\x00\x00"
_HEAD = 8 + len(_EMPTY_FRAME_ID)


def _string_at(text: str, start: int) -> bytes:
    """A CDR string (aligned to 4 first) starting at body offset ``start``."""
    raw = text.encode() + b"\x00"
    return b"\x00" * _pad(start, 4) + struct.pack("<I", len(raw)) + raw


@lru_cache(maxsize=64)
def _names_block(names: tuple[str, ...], start: int) -> bytes:
    """The serialized name sequence starting at offset ``start`` (aligned to 4 first)."""
    out = bytearray(b"\x00" * _pad(start, 4))
    out += struct.pack("<I", len(names))
    for n in names:
        out += _string_at(n, start + len(out))
    return bytes(out)


def _split_ns(t_ns: int) -> tuple[int, int]:
    return t_ns // 1_000_000_000, t_ns % 1_000_000_000


@lru_cache(maxsize=256)
def _layout(names: tuple[str, ...], kp: int, kv: int, ke: int) -> tuple[struct.Struct, bytes]:
    """A precompiled Struct for one message shape, and the constant bytes it embeds.

    The format is: encapsulation + frame_id + names as one constant ``s`` field, then the three
    float64 sequences with their counts and zero padding as ``x``.
    """
    block = _names_block(names, _HEAD)
    fmt = [f"<4s{8}x{5 + len(block)}s"]            # placeholder for sec/nsec, patched below
    off = _HEAD + len(block)
    for n in (kp, kv, ke):
        p = _pad(off, 4)
        off += p + 4
        p8 = _pad(off, 8) if n else 0
        fmt.append(f"{p}xI{p8}x{n}d")
        off += p8 + 8 * n
    # sec/nsec as real fields: replace the 8 pad bytes with iI
    f = "".join(fmt).replace("<4s8x", "<4siI", 1)
    return struct.Struct(f), _EMPTY_FRAME_ID + block


def encode_joint_state(t_ns: int, names: tuple[str, ...], position: Sequence[float] = (),
                       velocity: Sequence[float] = (), effort: Sequence[float] = ()) -> bytes:
    """CDR bytes of a JointState stamped t_ns [ns] with an empty frame_id, the joint names
    and the position, velocity and effort arrays (each empty or one value per name)."""
    kp, kv, ke = len(position), len(velocity), len(effort)
    st, const = _layout(tuple(names), kp, kv, ke)
    return st.pack(ENCAPSULATION, t_ns // 1_000_000_000, t_ns % 1_000_000_000, const,
                   kp, *position, kv, *velocity, ke, *effort)


def encode_string(text: str) -> bytes:
    """CDR bytes of a std_msgs/String holding ``text`` (UTF-8, its terminating NUL counted)."""
    data = text.encode() + b"\x00"
    return ENCAPSULATION + struct.pack("<I", len(data)) + data


def encode_clock(t_ns: int) -> bytes:
    """CDR bytes of a rosgraph_msgs/Clock at t_ns [ns]."""
    return ENCAPSULATION + _SEC_NSEC.pack(*_split_ns(t_ns))


def stamp_ns(cdr: bytes) -> int:
    """Stamp [ns] of the message in ``cdr`` whose first field is a Header or a Time."""
    sec, nsec = _SEC_NSEC.unpack_from(cdr, 4)
    return sec * 1_000_000_000 + nsec


def _header_and_names(cdr: bytes) -> tuple[memoryview, list[str], int]:
    """(body after the encapsulation header, names, offset just after the name sequence)."""
    if len(cdr) < 4 or cdr[1] != 1:
        raise ValueError("not little-endian CDR")
    buf = memoryview(cdr)[4:]
    (flen,) = struct.unpack_from("<I", buf, 8)
    names, off = _strings(buf, 12 + flen)
    return buf, names, off


def _string(buf, off: int) -> tuple[str, int]:
    """The string at body offset ``off`` (aligned to 4 first), and the offset after it."""
    off += _pad(off, 4)
    (slen,) = struct.unpack_from("<I", buf, off)
    return bytes(buf[off + 4:off + 3 + slen]).decode(), off + 4 + slen


def _strings(buf, off: int) -> tuple[list[str], int]:
    """The sequence<string> at body offset ``off`` (aligned to 4 first), and the offset after it."""
    off += _pad(off, 4)
    (count,) = struct.unpack_from("<I", buf, off)
    off += 4
    names = []
    for _ in range(count):
        name, off = _string(buf, off)
        names.append(name)
    return names, off


def _doubles(buf, off: int) -> tuple[tuple[float, ...], int]:
    off += _pad(off, 4)
    (n,) = struct.unpack_from("<I", buf, off)
    off += 4
    if n:
        off += _pad(off, 8)
    return struct.unpack_from(f"<{n}d", buf, off), off + 8 * n


_JS333, _JS333_CONST = _layout(("joint_1", "joint_2", "joint_3"), 3, 3, 3)
_JS333_NAMES = ["joint_1", "joint_2", "joint_3"]
#: the other shape of the lock-step loop: effort only (/effort_command, /applied_effort)
_JS003, _JS003_CONST = _layout(("joint_1", "joint_2", "joint_3"), 0, 0, 3)


def decode_joint_state(cdr: bytes) -> tuple[int, list[str], tuple, tuple, tuple]:
    """(stamp_ns, names, position, velocity, effort) of sensor_msgs/JointState bytes ``cdr``."""
    if len(cdr) == _JS333.size and cdr[1] == 1 and cdr[12:12 + len(_JS333_CONST)] == _JS333_CONST:
        v = _JS333.unpack(cdr)          # fast path: joint_1..3 with 3 + 3 + 3 values
        if v[4] == 3 and v[8] == 3 and v[12] == 3:
            return v[1] * 1_000_000_000 + v[2], list(_JS333_NAMES), v[5:8], v[9:12], v[13:16]
    if len(cdr) == _JS003.size and cdr[1] == 1 and cdr[12:12 + len(_JS003_CONST)] == _JS003_CONST:
        v = _JS003.unpack(cdr)          # fast path: joint_1..3, effort only
        if v[4] == 0 and v[5] == 0 and v[6] == 3:
            return v[1] * 1_000_000_000 + v[2], list(_JS333_NAMES), (), (), v[7:10]
    buf, names, off = _header_and_names(cdr)
    sec, nsec = _SEC_NSEC.unpack_from(buf, 0)
    pos, off = _doubles(buf, off)
    vel, off = _doubles(buf, off)
    eff, off = _doubles(buf, off)
    return sec * 1_000_000_000 + nsec, names, pos, vel, eff


def _finite3(v: tuple) -> bool:
    return (v[0] - v[0]) + (v[1] - v[1]) + (v[2] - v[2]) == 0.0   # x - x: NaN unless finite


def decode_state(cdr: bytes, topic: str) -> tuple[int, tuple, tuple]:
    """(stamp_ns, q, q̇) of the JointState bytes ``cdr``, whose position and velocity must be
    finite 3-vectors (as ``conventions.read_vec3`` checks them: ValueError naming ``topic``)."""
    if len(cdr) == _JS333.size and cdr[1] == 1 and cdr[12:12 + len(_JS333_CONST)] == _JS333_CONST:
        v = _JS333.unpack(cdr)
        if v[4] == 3 and v[8] == 3 and _finite3(v[5:8]) and _finite3(v[9:12]):
            return v[1] * 1_000_000_000 + v[2], v[5:8], v[9:12]
    t_ns, _, position, velocity, _ = decode_joint_state(cdr)
    return (t_ns, read_vec3(position, f"{topic}.position"),
            read_vec3(velocity, f"{topic}.velocity"))


def decode_effort(cdr: bytes, topic: str) -> tuple[int, tuple]:
    """(stamp_ns, effort) of the JointState bytes ``cdr``, whose effort must be a finite
    3-vector (ValueError naming ``topic``, as ``conventions.read_vec3``)."""
    if len(cdr) == _JS003.size and cdr[1] == 1 and cdr[12:12 + len(_JS003_CONST)] == _JS003_CONST:
        v = _JS003.unpack(cdr)
        if v[4] == 0 and v[5] == 0 and v[6] == 3 and _finite3(v[7:10]):
            return v[1] * 1_000_000_000 + v[2], v[7:10]
    t_ns, _, _, _, effort = decode_joint_state(cdr)
    return t_ns, read_vec3(effort, f"{topic}.effort")


def joint_state_encoder(names: tuple[str, ...], kp: int, kv: int, ke: int):
    """:func:`encode_joint_state` for one message shape (joint ``names``; kp, kv, ke values
    of position, velocity, effort), its layout looked up once:
    ``encode(t_ns, position, velocity, effort)`` with exactly kp, kv, ke values (struct.error
    otherwise); for a hot path whose shapes are fixed."""
    st, const = _layout(tuple(names), kp, kv, ke)
    pack = st.pack

    def encode(t_ns: int, position=(), velocity=(), effort=()) -> bytes:
        return pack(ENCAPSULATION, t_ns // 1_000_000_000, t_ns % 1_000_000_000, const,
                    kp, *position, kv, *velocity, ke, *effort)
    return encode


def joint_state_layout(cdr: bytes) -> tuple[list[str], tuple[tuple[int, int], ...]]:
    """Names and the (byte offset, count) of position, velocity and effort in ``cdr``.

    Offsets count from the start of ``cdr`` (encapsulation header included), so that many
    messages of one layout can be read at once as a numpy array.
    """
    buf, names, off = _header_and_names(cdr)
    arrays = []
    for _ in range(3):
        off += _pad(off, 4)
        (n,) = struct.unpack_from("<I", buf, off)
        off += 4
        if n:
            off += _pad(off, 8)
        arrays.append((off + 4, n))
        off += 8 * n
    return names, tuple(arrays)


def joint_state_fields(names: tuple[str, ...], position=None, velocity=None,
                       effort=None) -> tuple[bytes, list[tuple[int, np.ndarray]]]:
    """Many JointState messages of one layout, described rather than encoded: the message of
    stamp 0 with ``names`` and zeros (:func:`encode_joint_state`) and, per non-empty array of
    ``position``, ``velocity``, ``effort``, its byte offset and the (N, k) float64 values. Row k is that template with bytes 4..12 the stamp of sample
    k and each array's values of row k at its offset (:func:`fill_rows`); arrays are (N, k)
    or None (empty sequence)."""
    cols = [None if a is None else np.asarray(a, dtype=np.float64)
            for a in (position, velocity, effort)]
    template = encode_joint_state(0, names, *[[] if c is None else [0.0] * c.shape[1]
                                              for c in cols])
    _, arrays = joint_state_layout(template)
    return template, [(off, c) for (off, k), c in zip(arrays, cols) if k]


def stamp_fields(t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The bytes of the stamps t_ns [ns] as CDR writes them: (N, 4) sec (int32) and (N, 4)
    nanosec (uint32), for :func:`fill_rows`."""
    t_ns = np.asarray(t_ns, dtype=np.int64)
    return ((t_ns // 1_000_000_000).astype("<i4").view(np.uint8).reshape(-1, 4),
            (t_ns % 1_000_000_000).astype("<u4").view(np.uint8).reshape(-1, 4))


def stamped_rows(template: bytes, stamp_offsets: tuple[int, ...], t_ns) -> np.ndarray:
    """``template`` once per stamp of ``t_ns`` [ns] (uint8 (N, size)), every stamp field of
    it (at the byte offsets ``stamp_offsets``) set to its row's stamp."""
    sec, nsec = stamp_fields(t_ns)
    rows = np.tile(np.frombuffer(template, dtype=np.uint8), (len(sec), 1))
    for at in stamp_offsets:
        rows[:, at:at + 4], rows[:, at + 4:at + 8] = sec, nsec
    return rows


def marker_array_stamp_ns(cdr: bytes) -> int:
    """The stamp [ns] of ``cdr``, a visualization_msgs/MarkerArray (its first marker's: after
    the encapsulation header and the markers' count)."""
    sec, nsec = struct.unpack_from("<iI", cdr, 8)
    return sec * 1_000_000_000 + nsec


def row_field(rows: np.ndarray | list[np.ndarray], lo: int, hi: int, dtype: str) -> np.ndarray:
    """Bytes lo..hi of every row of ``rows`` (uint8 (N, size), or a list of such blocks,
    their rows one after the other) as (N, (hi - lo) / size of ``dtype``) values: one copy of
    those bytes alone, from the rows where they are."""
    parts = [b[:, lo:hi] for b in (rows if isinstance(rows, list) else [rows])]
    return (parts[0].copy() if len(parts) == 1 else np.concatenate(parts)).view(dtype)


def row_stamps(rows: np.ndarray | list[np.ndarray]) -> np.ndarray:
    """The stamps [ns] (int64) of message rows ``rows`` (as :func:`row_field` takes them; each
    row a message whose stamp is its first field, bytes 4..12): the inverse of
    :func:`stamp_fields`."""
    stamp = row_field(rows, 4, 12, "<u4")                 # sec (int32), nanosec
    sec = stamp[:, 0].view("<i4").astype(np.int64)
    return sec * 1_000_000_000 + stamp[:, 1].astype(np.int64)


def fill_rows(rows: np.ndarray, at: int, stamp: tuple[np.ndarray, np.ndarray], fields) -> None:
    """Set, in the message bytes at column ``at`` of each row of ``rows`` (uint8, one row per
    sample, the template already there), the stamp (:func:`stamp_fields` of the samples'
    stamps) and the ``fields`` of :func:`joint_state_fields`."""
    rows[:, at + 4:at + 8], rows[:, at + 8:at + 12] = stamp
    for off, c in fields:
        rows[:, at + off:at + off + 8 * c.shape[1]] = np.ascontiguousarray(
            c, dtype="<f8").view(np.uint8)


def template_rows(template: bytes, t_ns, fields=()) -> np.ndarray:
    """``template`` once per stamp of t_ns [ns] (uint8 (N, size)), with its stamp (bytes
    4..12) and its ``fields`` (:func:`joint_state_fields`) set in each row."""
    t_ns = np.asarray(t_ns, dtype=np.int64)
    rows = np.tile(np.frombuffer(template, dtype=np.uint8), (len(t_ns), 1))
    fill_rows(rows, 0, stamp_fields(t_ns), fields)
    return rows


def encode_joint_states(t_ns, names: tuple[str, ...], position=None, velocity=None,
                        effort=None):
    """Many JointState messages of one layout at once: (N, size) uint8, row k the bytes of
    :func:`encode_joint_state` (t_ns[k], names, position[k], velocity[k], effort[k]).

    The row layout is taken from one message encoded by :func:`encode_joint_state`, so both are
    byte-identical by construction; arrays are (N, k) float64 or None (empty sequence).
    """
    template, fields = joint_state_fields(names, position, velocity, effort)
    return template_rows(template, t_ns, fields)


def encode_clocks(t_ns):
    """Many rosgraph_msgs/Clock messages at once, one per stamp of t_ns [ns]: (N, 12) uint8 rows
    of :func:`encode_clock`."""
    return template_rows(encode_clock(0), t_ns)


@jit_nogil
def pack_rows(raw: np.ndarray, floats: np.ndarray, f_at: np.ndarray, ints: np.ndarray,
              i8_at: np.ndarray, i4_at: np.ndarray) -> None:
    """Copy little-endian values into the rows of ``raw`` (uint8 (n, row)), row by row: for
    each (byte offset, column) of ``f_at`` the 8 bytes of that column of ``floats`` (uint8
    (n, 8 F), the bytes of an (n, F) float64 array), of ``i8_at`` the 8 bytes of that column of
    ``ints`` (uint8 (n, 8 I), an (n, I) int64 array), of ``i4_at`` its low 4 bytes (a uint32 or
    non-negative int32). Row-major, so each row is written in one pass (a numpy column
    assignment touches every row once per column)."""
    for i in range(raw.shape[0]):
        for k in range(f_at.shape[0]):
            o, c = f_at[k, 0], 8 * f_at[k, 1]
            for b in range(8):
                raw[i, o + b] = floats[i, c + b]
        for k in range(i8_at.shape[0]):
            o, c = i8_at[k, 0], 8 * i8_at[k, 1]
            for b in range(8):
                raw[i, o + b] = ints[i, c + b]
        for k in range(i4_at.shape[0]):
            o, c = i4_at[k, 0], 8 * i4_at[k, 1]
            for b in range(4):
                raw[i, o + b] = ints[i, c + b]


# ----------------------------------------------------------------------------- diagnostics
#: The float64 fields of ``puma_ppc_msgs/msg/ControllerDiagnostics`` after ``header`` and
#: ``law``, in their order (``graph_common/interfaces/puma_ppc_msgs``).
DIAGNOSTICS_FIELDS = ("kappa_hat", "xi", "n_xi", "phi", "norm_z1", "norm_e1", "gamma1",
                      "barrier_violation", "barrier_violations", "nussbaum_sign_changes",
                      "saturated", "bound_gamma1", "bound_settling_time_s")


@lru_cache(maxsize=64)
def _diagnostics_layout(law: str, extra_names: tuple[str, ...]):
    """(Struct, law block, names block) of a ControllerDiagnostics of ``law`` with
    ``extra_names``; the Struct packs encapsulation, sec, nanosec, the law block, the
    :data:`DIAGNOSTICS_FIELDS`, the names block and the extra values."""
    law_block = _string_at(law, _HEAD)
    off = _HEAD + len(law_block)
    p8 = _pad(off, 8)
    off += p8 + 8 * len(DIAGNOSTICS_FIELDS)
    names_block = _names_block(extra_names, off)
    off += len(names_block)
    p4 = _pad(off, 4)
    off += p4 + 4
    p8e = _pad(off, 8) if extra_names else 0
    fmt = (f"<4siI{5 + len(law_block)}s{p8}x{len(DIAGNOSTICS_FIELDS)}d{len(names_block)}s"
           f"{p4}xI{p8e}x{len(extra_names)}d")
    return struct.Struct(fmt), _EMPTY_FRAME_ID + law_block, names_block


def diagnostics_encoder(law: str, extra_names: Sequence[str] = ()):
    """The encoder of ControllerDiagnostics messages of ``law`` with ``extra_names`` (a hot
    path: the layout is looked up once): ``encode(t_ns, fields, extras)`` with the 13 values of
    :data:`DIAGNOSTICS_FIELDS` and one extra value per name (struct.error otherwise)."""
    names = tuple(extra_names)
    st, law_block, names_block = _diagnostics_layout(law, names)
    pack, k = st.pack, len(names)

    def encode(t_ns: int, fields: Sequence[float], extras: Sequence[float] = ()) -> bytes:
        return pack(ENCAPSULATION, t_ns // 1_000_000_000, t_ns % 1_000_000_000, law_block,
                    *fields, names_block, k, *extras)
    return encode


def encode_diagnostics(t_ns: int, law: str, fields: Sequence[float],
                       extra_names: Sequence[str] = (), extras: Sequence[float] = ()) -> bytes:
    """CDR bytes of one ``puma_ppc_msgs/msg/ControllerDiagnostics`` stamped ``t_ns`` [ns], of
    ``law``, with the 13 ``fields`` (:data:`DIAGNOSTICS_FIELDS`) and one of ``extras`` per name
    of ``extra_names`` (:func:`diagnostics_encoder`)."""
    return diagnostics_encoder(law, extra_names)(t_ns, fields, extras)


def diagnostics_layout(cdr: bytes) -> tuple[str, list[str], int, int]:
    """(law, extra names, byte offset of the :data:`DIAGNOSTICS_FIELDS`, byte offset of the
    extra values) of ControllerDiagnostics bytes ``cdr``; offsets count from the start of
    ``cdr`` (encapsulation included), so that many messages of one layout read at once."""
    if len(cdr) < 4 or cdr[1] != 1:
        raise ValueError("not little-endian CDR")
    buf = memoryview(cdr)[4:]
    (flen,) = struct.unpack_from("<I", buf, 8)
    law, off = _string(buf, 12 + flen)
    off += _pad(off, 8)
    fields_at = off
    names, off = _strings(buf, off + 8 * len(DIAGNOSTICS_FIELDS))
    count = len(names)
    off += _pad(off, 4)
    (k,) = struct.unpack_from("<I", buf, off)
    off += 4
    if k:
        off += _pad(off, 8)
    if k != count:
        raise ValueError(f"{count} extra names but {k} extra values")
    return law, names, 4 + fields_at, 4 + off


def decode_diagnostics(cdr: bytes) -> tuple[int, str, dict[str, float]]:
    """(stamp_ns, law, {field or extra name: value}) of ControllerDiagnostics bytes ``cdr``."""
    law, names, fields_at, extras_at = diagnostics_layout(cdr)
    values = struct.unpack_from(f"<{len(DIAGNOSTICS_FIELDS)}d", cdr, fields_at)
    extras = struct.unpack_from(f"<{len(names)}d", cdr, extras_at)
    return stamp_ns(cdr), law, {**dict(zip(DIAGNOSTICS_FIELDS, values)), **dict(zip(names, extras))}


def diagnostics_fields(law: str, extra_names: Sequence[str], fields, extras=None
                       ) -> tuple[bytes, list[tuple[int, np.ndarray]]]:
    """Many ControllerDiagnostics messages of ``law`` with ``extra_names``, described as
    :func:`joint_state_fields` describes JointStates: the message of stamp 0 with zeros, and
    the byte offsets of ``fields`` ((N, 13) float64, :data:`DIAGNOSTICS_FIELDS`) and of
    ``extras`` ((N, len(extra_names)) or None)."""
    names = tuple(extra_names)
    template = encode_diagnostics(0, law, [0.0] * len(DIAGNOSTICS_FIELDS), names,
                                  [0.0] * len(names))
    _, _, fields_at, extras_at = diagnostics_layout(template)
    out = [(fields_at, np.asarray(fields, dtype=np.float64))]
    if names:
        out.append((extras_at, np.asarray(extras, dtype=np.float64)))
    return template, out


class CdrWriter:
    """A message built field by field (the templates of the markers and of /tf): little-endian
    CDR (XCDR1, as rclpy writes it), alignment counted after the 4-byte encapsulation header;
    the bytes are :attr:`buf`."""

    def __init__(self) -> None:
        self.buf = bytearray(ENCAPSULATION)

    def _align(self, n: int) -> None:
        self.buf += b"\x00" * (-(len(self.buf) - 4) % n)

    def put(self, fmt: str, *values) -> int:
        """Append ``values`` packed by ``fmt`` after aligning; returns their offset."""
        self._align(struct.calcsize(fmt[0]))
        at = len(self.buf)
        self.buf += struct.pack("<" + fmt, *values)
        return at

    def string(self, s: str) -> None:
        """Append the string ``s`` (length with its NUL, bytes, NUL)."""
        data = s.encode() + b"\x00"
        self.put("I", len(data))
        self.buf += data

    def seq_header(self, n: int) -> None:
        """Append the count ``n`` of a sequence that follows."""
        self.put("I", n)
