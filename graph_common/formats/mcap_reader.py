"""Reading the project's MCAP recordings back: JointState topics as arrays, the metadata, the
per-topic counts (the mcap library where speed does not matter; its chunks gathered with numpy
where it does). Conformance with the mcap library, mcap-ros2-support and rosbags on the same
files: ``tests/test_formats.py``.
"""
from __future__ import annotations

import json
import os
import struct
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mcap.reader import make_reader

from graph_common.formats.cdr import (DIAGNOSTICS_FIELDS, decode_diagnostics, decode_joint_state,
                                       diagnostics_layout, joint_state_layout, row_field,
                                       row_stamps)
from graph_common.formats.mcap_writer import MESSAGE_HEADER_SIZE, chunk_body, parse_chunk
from mcap.exceptions import EndOfFile
from mcap.records import Message
from mcap.stream_reader import StreamReader


@dataclass
class JointStateTape:
    """One JointState topic as arrays: t_ns (N,), names, position/velocity/effort (N, k)."""

    t_ns: np.ndarray
    names: list[str]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray

    def column(self, name: str, field: str = "position") -> np.ndarray:
        """The (N,) values of the joint (or diagnostics channel) ``name`` in ``field``."""
        return getattr(self, field)[:, self.names.index(name)]


@dataclass
class DiagnosticsTape:
    """One ``puma_ppc_msgs/msg/ControllerDiagnostics`` topic as arrays: t_ns (N,), the law,
    names (:data:`~graph_common.formats.cdr.DIAGNOSTICS_FIELDS`, then the law's extra names)
    and values (N, len(names))."""

    t_ns: np.ndarray
    law: str
    names: list[str]
    values: np.ndarray

    def column(self, name: str) -> np.ndarray:
        """The (N,) values of field or extra ``name``."""
        return self.values[:, self.names.index(name)]


def _rows(values: list[list[float]]) -> np.ndarray:
    width = max((len(v) for v in values), default=0)
    return np.array([v if len(v) == width else [np.nan] * width for v in values]).reshape(
        len(values), width)


#: Messages (of the topics read) decoded together by :func:`iter_tapes`.
GROUP = 1 << 15

#: Chunks read and decompressed ahead of the one in use (:func:`_chunk_blocks`).
READ_AHEAD = 4

#: Threads that read and decompress those chunks.
READERS = 2

#: Messages per block a recording without a summary (its writer was killed) is read in.
STREAM_BLOCK = 1 << 16


def _chunk_blocks(path: str | Path, topics: list[str]):
    """Payloads of ``topics`` in file order, one chunk at a time: for each chunk, topic ->
    blocks (a uint8 array (n, size) when its messages have one size, the usual case, else a
    list of bytes). Memory holds one chunk, whatever the length of the file.

    The mcap reader builds a Python object per message (~25 us each, about 35 s for one
    60 s recording at 5 kHz). Here each chunk is decompressed once and its messages are
    gathered with numpy at the offsets its MessageIndex records give; a chunk without message
    indexes is walked record by record. Files without a summary (not closed) are read with
    the mcap stream reader, :data:`STREAM_BLOCK` messages at a time.
    """
    with open(path, "rb") as f:
        try:
            summary = make_reader(f).get_summary()
        except MemoryError:
            raise
        except Exception:          # a file cut short: the mcap library's own errors
            summary = None
        if summary is None or not summary.chunk_indexes:
            f.seek(0)
            yield from _streamed_blocks(f, topics)
            return
        ids = {cid: ch.topic for cid, ch in summary.channels.items() if ch.topic in topics}
        fd = f.fileno()

        def read(ci) -> dict[str, list]:
            raw = os.pread(fd, ci.chunk_length + ci.message_index_length, ci.chunk_start_offset)
            body = chunk_body(parse_chunk(memoryview(raw)[9:ci.chunk_length]))
            blocks: dict[int, list] = {cid: [] for cid in ids}
            if ci.message_index_offsets:
                _gather(body, raw, ci, blocks)
            else:
                _walk(body, blocks)
            out: dict[str, list] = {t: [] for t in topics}
            for cid, items in blocks.items():
                out[ids[cid]].extend(items)
            return out
        # the next chunks read and decompressed while this one is used (zstd and numpy release
        # the GIL): at most READ_AHEAD chunks in memory beside it
        order = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
        with ThreadPoolExecutor(READERS) as pool:
            ahead: deque = deque()
            for ci in order:
                ahead.append(pool.submit(read, ci))
                if len(ahead) > READ_AHEAD:
                    yield ahead.popleft().result()
            while ahead:
                yield ahead.popleft().result()


def _streamed_blocks(f, topics: list[str]):
    """:func:`_chunk_blocks` of a file without a summary, by the stream reader: what is
    complete of it, :data:`STREAM_BLOCK` messages at a time."""
    want: dict[int, str] = {}
    out: dict[str, list] = {t: [] for t in topics}
    n = 0
    records = StreamReader(f).records
    while True:
        try:
            rec = next(records)
        except (StopIteration, EndOfFile):   # a file cut short: what is complete
            break
        if hasattr(rec, "topic") and rec.topic in out:
            want[rec.id] = rec.topic
        elif isinstance(rec, Message) and rec.channel_id in want:
            out[want[rec.channel_id]].append(rec.data)
            n += 1
            if n == STREAM_BLOCK:
                yield {t: [v] if v else [] for t, v in out.items()}
                out, n = {t: [] for t in topics}, 0
    yield {t: [v] if v else [] for t, v in out.items()}


def _payload_blocks(path: str | Path, topics: list[str]) -> dict[str, list]:
    """Payloads of ``topics`` in file order, as the blocks of :func:`_chunk_blocks`, all of
    the file."""
    out: dict[str, list] = {t: [] for t in topics}
    for chunk in _chunk_blocks(path, topics):
        for t, items in chunk.items():
            out[t].extend(items)
    return out


def _gather(body: bytes, raw: bytes, ci, blocks: dict[int, list]) -> None:
    """The messages of one chunk at the offsets its MessageIndex records give."""
    data = np.frombuffer(body, dtype=np.uint8)
    for cid, at in ci.message_index_offsets.items():
        if cid not in blocks:
            continue
        rel = at - ci.chunk_start_offset
        (nbytes,) = struct.unpack_from("<I", raw, rel + 9 + 2)
        if nbytes == 0:
            continue
        pairs = np.frombuffer(raw, dtype="<u8", count=nbytes // 8, offset=rel + 15)
        offs = np.sort(pairs[1::2]).astype(np.int64)
        stride = _stride(offs)
        if stride:                   # the records' lengths read in place
            lens = np.ndarray((len(offs),), "<u8", data, int(offs[0]) + 1, (stride,))
        else:
            lens = _rows_at(data, offs + 1, 8, 0).copy().view("<u8")[:, 0]
        if np.all(lens == lens[0]):   # copied here, while the chunk is in this core's cache
            blocks[cid].append(np.ascontiguousarray(
                _rows_at(data, offs + MESSAGE_HEADER_SIZE, int(lens[0]) - 22, stride)))
        else:
            blocks[cid].append([body[o + MESSAGE_HEADER_SIZE:o + 9 + int(n)]
                                for o, n in zip(offs, lens)])


def _stride(starts: np.ndarray) -> int:
    """The spacing of ``starts`` when they are evenly spaced (messages of fixed-size topics
    interleave at one stride; one start: 1), else 0."""
    if len(starts) < 2:
        return 1
    stride = int(starts[1] - starts[0])
    return stride if stride > 0 and np.all(np.diff(starts) == stride) else 0


def _rows_at(data: np.ndarray, starts: np.ndarray, size: int, stride: int) -> np.ndarray:
    """Rows ``data[s:s + size]`` for each start: a strided view when the starts are evenly
    spaced ``stride`` apart (:func:`_stride`) and their rows do not overlap, else gathered."""
    if stride and (stride >= size or len(starts) == 1):
        base = data[int(starts[0]):]
        return np.lib.stride_tricks.as_strided(base, (len(starts), size), (stride, 1),
                                               writeable=False)
    return data[starts[:, None] + np.arange(size)]


def _walk(body: bytes, blocks: dict[int, list]) -> None:
    """The messages of one chunk, record by record (a chunk written without indexes)."""
    unpack = struct.Struct("<BQ").unpack_from
    found: dict[int, list[bytes]] = {}
    pos, end = 0, len(body)
    while pos < end:
        op, n = unpack(body, pos)
        if op == 0x05:
            (cid,) = struct.unpack_from("<H", body, pos + 9)
            if cid in blocks:
                found.setdefault(cid, []).append(body[pos + MESSAGE_HEADER_SIZE:pos + 9 + n])
        pos += 9 + n
    for cid, items in found.items():
        blocks[cid].append(items)


def _message_payloads(path: str | Path, topics: list[str]) -> dict[str, list[bytes]]:
    """Payloads of ``topics`` in file order, one bytes object per message."""
    return {t: [bytes(row) if isinstance(block, np.ndarray) else row
                for block in blocks for row in block]
            for t, blocks in _payload_blocks(path, topics).items()}


def read_tapes(path: str | Path, topics: list[str],
               diagnostics: tuple[str, ...] = ()) -> dict[str, JointStateTape | DiagnosticsTape]:
    """Decode the JointState ``topics`` and the ControllerDiagnostics topics ``diagnostics``
    of an MCAP file into arrays, sorted by stamp, in one reading of the file (all of it in
    memory: :func:`iter_tapes` reads a file of any length).

    Messages that share one layout (the common case: fixed names and array sizes) are decoded
    at once with numpy; anything else message by message.
    """
    found = _payload_blocks(path, [*topics, *diagnostics])
    return {t: _tape(found[t], t in diagnostics) for t in (*topics, *diagnostics)}


def iter_tapes(path: str | Path, topics: list[str], diagnostics: tuple[str, ...] = ()):
    """:func:`read_tapes` a few chunks of the file at a time (about :data:`GROUP` messages):
    for each group, topic -> the tape of its messages in those chunks (sorted by stamp within
    them), in file order. Memory holds a group, whatever the length of the file."""
    every = (*topics, *diagnostics)
    group: dict[str, list] = {t: [] for t in every}
    n = 0
    for chunk in _chunk_blocks(path, list(every)):
        for t, items in chunk.items():
            group[t].extend(items)
            n += sum(len(b) for b in items)
        if n >= GROUP:
            yield {t: _tape(group[t], t in diagnostics) for t in every}
            group, n = {t: [] for t in every}, 0
    if n:
        yield {t: _tape(group[t], t in diagnostics) for t in every}


def _tape(blocks: list, diag: bool) -> JointStateTape | DiagnosticsTape:
    """The tape of one topic's blocks (:func:`_chunk_blocks`), sorted by stamp."""
    if not blocks:
        return (DiagnosticsTape(np.zeros(0, dtype=np.int64), "", list(DIAGNOSTICS_FIELDS),
                                np.zeros((0, len(DIAGNOSTICS_FIELDS)))) if diag else
                JointStateTape(np.zeros(0, dtype=np.int64), [], np.zeros((0, 0)),
                               np.zeros((0, 0)), np.zeros((0, 0))))
    layout = _diagnostics_arrays if diag else joint_state_layout
    first = blocks[0][0] if not isinstance(blocks[0], np.ndarray) else blocks[0][0].tobytes()
    size = len(first)
    names, arrays = layout(first)
    uniform = all(isinstance(b, np.ndarray) and b.shape[1] == size for b in blocks) and all(
        layout(b[-1].tobytes())[1] == arrays for b in (blocks[len(blocks) // 2], blocks[-1]))
    if uniform:
        stamps = row_stamps(blocks)
        n = len(stamps)
        cols = [row_field(blocks, o, o + 8 * k, "<f8") if k else np.zeros((n, 0))
                for o, k in arrays]
    else:
        items = [bytes(r) if isinstance(b, np.ndarray) else r for b in blocks for r in b]
        if diag:
            rows = [decode_diagnostics(x) for x in items]
            stamps = np.array([r[0] for r in rows], dtype=np.int64)
            cols = [_rows([[r[2].get(k, np.nan) for k in names] for r in rows])]
        else:
            rows = [decode_joint_state(x) for x in items]
            stamps = np.array([r[0] for r in rows], dtype=np.int64)
            cols = [_rows([list(r[i]) for r in rows]) for i in (2, 3, 4)]
    if len(stamps) > 1 and np.any(stamps[1:] < stamps[:-1]):
        order = np.argsort(stamps, kind="stable")
        stamps, cols = stamps[order], [c[order] for c in cols]
    if diag:
        return DiagnosticsTape(stamps, diagnostics_layout(first)[0], names, np.hstack(cols))
    return JointStateTape(stamps, names, *cols)


def _diagnostics_arrays(cdr: bytes) -> tuple[list[str], tuple[tuple[int, int], ...]]:
    """Names and the (byte offset, count) of the fields and the extras of ControllerDiagnostics
    bytes, as :func:`joint_state_layout` gives them of a JointState."""
    _, extra, fields_at, extras_at = diagnostics_layout(cdr)
    return [*DIAGNOSTICS_FIELDS, *extra], ((fields_at, len(DIAGNOSTICS_FIELDS)),
                                           (extras_at, len(extra)))


def read_metadata(path: str | Path) -> dict[str, object]:
    """Every metadata record of the file: name -> decoded JSON document."""
    with open(path, "rb") as f:
        return {m.name: json.loads(m.metadata["json"]) for m in make_reader(f).iter_metadata()}


def topic_counts(path: str | Path) -> dict[str, int]:
    """Messages per topic, from the summary (the file must have been closed properly)."""
    try:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
    except Exception as err:   # mcap raises its own EndOfFile / record errors on a cut file
        raise ValueError(f"{path}: no summary (the recording was not closed): {err}") from None
    if summary is None or summary.statistics is None:
        raise ValueError(f"{path}: no summary (the recording was not closed)")
    return {summary.channels[cid].topic: n
            for cid, n in summary.statistics.channel_message_counts.items()}
