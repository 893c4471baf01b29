"""A lean MCAP writer: chunked, zstd, indexed, with summary; messages one at a time or in blocks.

The mcap library's Writer builds a Python record object per message (about 3 us each, seven
messages per sample); here a message is one ``struct.pack`` appended to the open chunk, and a block
of samples of fixed-size messages (the in-process backend) is laid out with numpy in one go. The
file layout follows the MCAP specification (https://mcap.dev/spec): magic, Header, Schema and
Channel records, Chunk + MessageIndex records, Metadata, DataEnd, then the summary (Schema,
Channel, Statistics, MetadataIndex, ChunkIndex groups, each with a SummaryOffset) and the Footer
with the summary CRC. Chunks are written as they fill, so a file that is never closed still holds
every completed chunk, readable record by record (the stream is flushed after each chunk), and
:func:`graph_common.formats.mcap_recover.recover` turns such a file into a valid, indexed one.

Compression and file writes run on one background thread (``background=True``, the default),
in the order they were asked for, so the file is the same byte for byte as without it. A block
of samples (:meth:`McapWriter.add_fields_block`, the in-process backend) is described on the
caller's thread (templates, columns, offsets) and packed and written on the writer thread, its
chunks compressed side by side by :data:`COMPRESSORS` threads: the packing kernel, zstd and
the file writes release the GIL, and the closed loop releases it too (``jit_nogil``), so the
simulation of the next block runs meanwhile. At most
:data:`PENDING_CHUNKS` tasks wait (what a killed process loses beyond what is on disk: up to
that many chunks, or blocks); an error of the thread (a full disk) is raised by the next call.
zstd level -1 (a fast level: the lower, the faster and the larger the file) with the zstd
frame's own content checksum, and the chunks' ``uncompressed_crc`` 0 ("not computed", as the
MCAP specification allows): every zstd decoder checks the frame checksum instead (figures of
the choice: ``docs/benchmarks.md``).
"""
from __future__ import annotations

import struct
import threading
import zlib
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from typing import IO, NamedTuple

import numpy as np
import zstandard

from graph_common.formats.cdr import pack_rows

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL = 0x01, 0x02, 0x03, 0x04
OP_MESSAGE, OP_CHUNK = 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS, OP_METADATA = 0x07, 0x08, 0x0B, 0x0C
OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 0x0D, 0x0E, 0x0F

_MSG_HEAD = struct.Struct("<BQHIQQ")        # opcode, length, channel, sequence, log, publish
MESSAGE_HEADER_SIZE = _MSG_HEAD.size        # 31 bytes before the payload
_NO_TIME = 1 << 64
#: tasks (a chunk, or a block of chunks) handed to the background thread and not yet on
#: disk, at most: enough to keep it busy, few enough that a stop waits for little
PENDING_CHUNKS = 4
#: threads that compress the chunks of one block side by side (the writer thread writes them
#: in order): 1 compresses on the writer thread itself
COMPRESSORS = 2


def _s(text: str) -> bytes:
    raw = text.encode()
    return struct.pack("<I", len(raw)) + raw


def _map(pairs: dict[str, str]) -> bytes:
    body = b"".join(_s(k) + _s(v) for k, v in pairs.items())
    return struct.pack("<I", len(body)) + body


def _record(op: int, content: bytes) -> bytes:
    return struct.pack("<BQ", op, len(content)) + content


class ChunkHead(NamedTuple):
    """The fields of a Chunk record's content, its compressed data last."""

    start_time: int
    end_time: int
    uncompressed_size: int
    uncompressed_crc: int
    compression: str
    data: bytes


def parse_chunk(content: bytes) -> ChunkHead:
    """The fields of a Chunk record's ``content`` (after its opcode and length)."""
    t0, t1, size, crc = struct.unpack_from("<QQQI", content, 0)
    (n,) = struct.unpack_from("<I", content, 28)
    compression = bytes(content[32:32 + n]).decode()
    (length,) = struct.unpack_from("<Q", content, 32 + n)
    start = 40 + n
    return ChunkHead(t0, t1, size, crc, compression, content[start:start + length])


def chunk_body(head: ChunkHead) -> bytes:
    """The records of a chunk, decompressed; ValueError if its compression is unknown or its
    data does not decompress (MemoryError, when there is no memory for it, as itself)."""
    try:
        if head.compression == "zstd":
            return zstandard.ZstdDecompressor().decompress(
                head.data, max_output_size=head.uncompressed_size)
        if head.compression == "lz4":
            # lz4 only for a chunk another writer compressed so (the project writes zstd)
            import lz4.frame
            return lz4.frame.decompress(head.data)
    except MemoryError:             # not the chunk's fault: said as what it is
        raise
    except Exception as err:
        raise ValueError(f"chunk data does not decompress ({head.compression}): {err}") from None
    if head.compression == "":
        return bytes(head.data)
    raise ValueError(f"unknown chunk compression {head.compression!r}")


class _Slots:
    """The values of a block to pack into its rows: float and int64 source columns, and where
    each goes (byte offset in the row; 8 bytes, or the low 4 of an int)."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.floats: list[np.ndarray] = []
        self.ints: list[np.ndarray] = []
        self.widths = [0, 0]
        self.at = ([], [], [])          # float 8, int 8, int 4: (offset, column)

    def _add(self, kind: int, values: np.ndarray) -> int:
        values = values.reshape(self.n, -1)
        (self.floats, self.ints)[kind].append(values)
        self.widths[kind] += values.shape[1]
        return self.widths[kind] - values.shape[1]

    def floats_at(self, offset: int, values: np.ndarray) -> None:
        """(n, k) floats: column j goes to byte offset + 8 j."""
        first = self._add(0, values)
        self.at[0].extend((offset + 8 * j, first + j) for j in range(values.shape[1]))

    def int_column(self, values: np.ndarray) -> int:
        """(n,) int64 values as a source column; its index, for :meth:`put8` / :meth:`put4`."""
        return self._add(1, values)

    def put8(self, offset: int, column: int) -> None:
        self.at[1].append((offset, column))

    def put4(self, offset: int, column: int) -> None:
        self.at[2].append((offset, column))

    def pack(self, raw: np.ndarray) -> None:
        def src(cols: list, dtype: str) -> np.ndarray:
            if not cols:
                return np.zeros((self.n, 8), dtype=np.uint8)
            return np.concatenate(cols, axis=1).astype(dtype, copy=False).view(np.uint8)

        def at(rows: list) -> np.ndarray:
            return np.array(rows, dtype=np.int64).reshape(-1, 2)
        pack_rows(raw, src(self.floats, "<f8"), at(self.at[0]), src(self.ints, "<i8"),
                  at(self.at[1]), at(self.at[2]))


class McapWriter:
    """Write an MCAP file to the binary stream ``out`` (see the module docstring)."""

    def __init__(self, out: IO[bytes], profile: str, library: str,
                 chunk_size: int = 1 << 20, level: int = -1, background: bool = True) -> None:
        self._out = out
        self._pos = 0
        self._thread = ThreadPoolExecutor(1, "mcap-writer") if background else None
        self._pending: deque = deque()
        self._in_use: list = []       # block buffers: (row, array, future of their writing)
        self._chunk_size = chunk_size
        self._zstd = zstandard.ZstdCompressor(level=level, write_checksum=True)
        self._level = level
        # a block's chunks compressed side by side (zstd releases the GIL), written in order
        self._compressors = (ThreadPoolExecutor(COMPRESSORS, "mcap-zstd")
                             if background and COMPRESSORS > 1 else None)
        self._local = threading.local()
        self._schemas: list[bytes] = []
        self._channels: list[bytes] = []
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._counts: dict[int, int] = {}
        self._t_min: int | None = None
        self._t_max = 0
        self._open = bytearray()
        self._open_index: dict[int, list[int]] = {}     # channel -> [log, offset, log, ...]
        self._open_t = [_NO_TIME, -1]          # min, max log time of the open chunk
        self._do(self._emit, MAGIC + _record(OP_HEADER, _s(profile) + _s(library)))

    def _emit(self, data: bytes) -> int:
        start = self._pos
        self._out.write(data)
        self._pos += len(data)
        return start

    def _do(self, fn, *args):
        """Run ``fn(*args)`` (file work) on the writer thread, after everything asked before;
        at once without one. Returns its future (None without a thread)."""
        if self._thread is None:
            fn(*args)
            return None
        while self._pending and (self._pending[0].done() or len(self._pending) >= PENDING_CHUNKS):
            self._pending.popleft().result()          # re-raises an error of the thread
        future = self._thread.submit(fn, *args)
        self._pending.append(future)
        return future

    def sync(self) -> None:
        """Hand everything asked for so far to the operating system and wait until it is there
        (raising an error of the writer thread: a full disk)."""
        self._do(self._out.flush)
        self._drain()

    def _drain(self) -> None:
        """Wait until every write asked for is done (raising an error of the thread)."""
        while self._pending:
            self._pending.popleft().result()

    def register_schema(self, name: str, encoding: str, data: bytes, sid: int | None = None) -> int:
        """A new schema id (from 1, or ``sid``)."""
        sid = len(self._schemas) + 1 if sid is None else sid
        rec = _record(OP_SCHEMA, struct.pack("<H", sid) + _s(name) + _s(encoding)
                      + struct.pack("<I", len(data)) + data)
        self._schemas.append(rec)
        self._do(self._emit, rec)
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str], cid: int | None = None) -> int:
        """A new channel id (from 0, or ``cid``)."""
        cid = len(self._channels) if cid is None else cid
        rec = _record(OP_CHANNEL, struct.pack("<HH", cid, schema_id) + _s(topic)
                      + _s(message_encoding) + _map(metadata))
        self._channels.append(rec)
        self._counts[cid] = 0
        self._do(self._emit, rec)
        return cid

    def _times(self, t_first: int, t_last: int) -> None:
        self._t_min = t_first if self._t_min is None else min(self._t_min, t_first)
        self._t_max = max(self._t_max, t_last)

    def add_message(self, channel: int, log_time: int, publish_time: int, sequence: int,
                    data: bytes) -> None:
        """Append one message to the open chunk (flushed once it exceeds the chunk size)."""
        buf = self._open
        index = self._open_index.get(channel)
        if index is None:
            index = self._open_index[channel] = []
        offset = len(buf)
        # one in-place append: an interrupt between two would leave half a message in the chunk
        buf += _MSG_HEAD.pack(OP_MESSAGE, 22 + len(data), channel, sequence, log_time,
                              publish_time) + data
        index.append(log_time)
        index.append(offset)
        self._counts[channel] += 1
        if log_time < self._open_t[0]:
            self._open_t[0] = log_time
        if log_time > self._open_t[1]:
            self._open_t[1] = log_time
        if len(buf) >= self._chunk_size:
            self._close_chunk()

    def flush_chunk(self) -> None:
        """Write the open chunk (if any) with its message indexes, and wait until every chunk
        is on disk."""
        self._close_chunk()
        self._drain()

    def _close_chunk(self) -> None:
        """Hand the open chunk (if any) to the writer, with its message indexes."""
        if not self._open:
            return
        index = {c: np.array(v, dtype="<u8").reshape(-1, 2) for c, v in self._open_index.items()}
        self._times(*self._open_t)
        self._do(self._compress_and_emit, bytes(self._open), index, *self._open_t)
        self._open = bytearray()
        self._open_index = {}
        self._open_t = [_NO_TIME, -1]

    def add_chunk(self, body: bytes, index: dict[int, np.ndarray], t0: int, t1: int) -> None:
        """A whole chunk of message records ``body`` (uncompressed) with its per-channel
        (log time, offset) index rows and log-time range, e.g. one read back from another file."""
        self._do(self._compress_and_emit, body, index, t0, t1)
        for cid, rows in index.items():
            self._counts[cid] += len(rows)
        self._times(t0, t1)

    def _compress_and_emit(self, body: bytes, index: dict[int, np.ndarray], t0: int,
                           t1: int) -> None:
        self._emit_compressed(self._zstd.compress(body), len(body), index, t0, t1)

    def _compress(self, body) -> bytes:
        """``body`` compressed on a compressor thread (a ZstdCompressor of its own: one is not
        to be shared between threads)."""
        zstd = getattr(self._local, "zstd", None)
        if zstd is None:
            zstd = self._local.zstd = zstandard.ZstdCompressor(level=self._level,
                                                               write_checksum=True)
        return zstd.compress(body)

    def _emit_compressed(self, data: bytes, size: int, index: dict[int, np.ndarray], t0: int,
                         t1: int) -> None:
        """A Chunk record of the compressed ``data`` (``size`` bytes of records) and its
        MessageIndex records, written."""
        # uncompressed_crc 0 ("not computed", as the MCAP spec allows): the zstd frame carries
        # its own checksum of the content (XXH64, checked by every zstd decoder) at a tenth of
        # crc32's cost
        chunk = _record(OP_CHUNK, struct.pack("<QQQI", t0, t1, size, 0)
                        + _s("zstd") + struct.pack("<Q", len(data)) + data)
        indexes = []
        for cid in sorted(index):
            pairs = index[cid].tobytes()
            indexes.append(_record(OP_MESSAGE_INDEX, struct.pack("<HI", cid, len(pairs)) + pairs))
        self._emit_chunk(chunk, indexes)

    def _emit_chunk(self, chunk: bytes, indexes: list[bytes]) -> dict[int, int]:
        """Write a whole Chunk record and its MessageIndex records, index them in the summary;
        returns the messages per channel (from the index records)."""
        head = parse_chunk(memoryview(chunk)[9:])
        start = self._emit(chunk)
        offsets, counts = {}, {}
        for rec in indexes:
            cid, nbytes = struct.unpack_from("<HI", rec, 9)
            offsets[cid] = self._pos
            counts[cid] = nbytes // 16
            self._emit(rec)
        omap = b"".join(struct.pack("<HQ", c, o) for c, o in offsets.items())
        self._chunk_indexes.append(_record(
            OP_CHUNK_INDEX,
            struct.pack("<QQQQ", head.start_time, head.end_time, start, len(chunk))
            + struct.pack("<I", len(omap)) + omap
            + struct.pack("<Q", sum(len(r) for r in indexes)) + _s(head.compression)
            + struct.pack("<QQ", len(head.data), head.uncompressed_size)))
        self._out.flush()        # a process killed later still leaves this chunk on disk
        return counts

    def add_chunk_record(self, chunk: bytes, indexes: list[bytes]) -> None:
        """A Chunk record exactly as it is in another file (opcode and length included), with
        the MessageIndex records that followed it there: copied without recompression."""
        self._drain()
        for cid, n in self._emit_chunk(chunk, indexes).items():
            self._counts[cid] += n
        head = parse_chunk(memoryview(chunk)[9:])
        self._times(head.start_time, head.end_time)

    def add_block(self, channels: list[int], payloads: list[np.ndarray], t_ns: np.ndarray,
                  sequences: list[int]) -> None:
        """Messages of many samples at once: sample k carries, in ``channels`` order, the
        payload rows ``payloads[i][k]`` (uint8 (n, size_i)) stamped t_ns[k] (log = publish
        time); ``sequences[i]`` is the first sequence number of channel i."""
        def fill(raw: np.ndarray, at: list[int], slots: _Slots) -> None:
            for o, p in zip(at, payloads):
                raw[:, o:o + p.shape[1]] = p
        self._records_block(channels, [p.shape[1] for p in payloads], [b""] * len(payloads),
                            fill, t_ns, sequences)

    def add_fields_block(self, channels: list[int], messages: list[tuple[bytes, list]],
                         t_ns: np.ndarray, sequences: list[int]) -> None:
        """As :meth:`add_block`, with each channel's messages described as
        :func:`graph_common.formats.cdr.joint_state_fields` does (a template and its fields; the
        stamp, bytes 4..12 of each message, is t_ns[k]): encoded straight into the chunk."""
        def fill(raw: np.ndarray, at: list[int], slots: _Slots) -> None:
            sec = slots.int_column(t_ns // 1_000_000_000)
            nsec = slots.int_column(t_ns % 1_000_000_000)
            for o, (_, fields) in zip(at, messages):
                slots.put4(o + 4, sec)
                slots.put4(o + 8, nsec)
                for off, c in fields:
                    slots.floats_at(o + off, c)
        self._records_block(channels, [len(m[0]) for m in messages], [m[0] for m in messages],
                            fill, t_ns, sequences)

    def _records_block(self, channels: list[int], sizes: list[int], templates: list[bytes],
                       fill, t_ns, sequences) -> None:
        """The Message records of many samples laid out in one (n, row) array, whole chunks of
        rows handed to the writer. Every row starts as the same bytes (the records' constant
        header fields and the payload ``templates``; a reused buffer of the same layout has
        them already); the sequence numbers and times, and what ``fill(raw, payload_columns,
        slots)`` adds to ``slots``, are packed into the rows by one compiled pass
        (:func:`graph_common.formats.cdr.pack_rows`)."""
        n = len(t_ns)
        if n == 0:
            return
        self._close_chunk()
        t_ns = np.asarray(t_ns, dtype=np.int64)
        offsets, pos = [], 0
        for size in sizes:
            offsets.append(pos)
            pos += MESSAGE_HEADER_SIZE + size
        row = b"".join(_MSG_HEAD.pack(OP_MESSAGE, 22 + size, cid, 0, 0, 0) + t
                       + bytes(size - len(t)) for cid, size, t in zip(channels, sizes, templates))
        raw = self._buffer(row, n)
        slots = _Slots(n)
        stamp = slots.int_column(t_ns)
        for o, seq in zip(offsets, sequences):
            slots.put4(o + 11, slots.int_column(seq + np.arange(n, dtype=np.int64)))
            slots.put8(o + 15, stamp)
            slots.put8(o + 23, stamp)
        fill(raw, [o + MESSAGE_HEADER_SIZE for o in offsets], slots)
        per_chunk = max(1, self._chunk_size // pos)
        spans = []
        for a in range(0, n, per_chunk):
            b = min(n, a + per_chunk)
            for cid in channels:
                self._counts[cid] += b - a
            spans.append((a, b, int(t_ns[a:b].min()), int(t_ns[a:b].max())))
            self._times(spans[-1][2], spans[-1][3])
        # packing, compressing and writing the block: one task of the writer thread (packing
        # and zstd release the GIL; one hand-over of it per block, not one per chunk)
        self._in_use.append((row, raw, self._do(self._pack_and_emit, raw, slots, t_ns,
                                                list(zip(channels, offsets)), pos, spans)))

    def _pack_and_emit(self, raw: np.ndarray, slots: _Slots, t_ns: np.ndarray, where: list,
                       pos: int, spans: list) -> None:
        """Pack ``slots`` into the rows of ``raw``, then write its rows as the chunks
        ``spans`` ((first row, end row, t0, t1) each) with their message indexes."""
        slots.pack(raw)
        jobs = []
        for a, b, t0, t1 in spans:
            local = np.arange(b - a, dtype=np.uint64) * np.uint64(pos)
            index = {}
            for cid, off in where:
                rows = index[cid] = np.empty((b - a, 2), dtype="<u8")
                rows[:, 0] = t_ns[a:b]
                rows[:, 1] = local + np.uint64(off)
            # a view, not a copy: the buffer is reused only once its chunks are written
            body = memoryview(raw[a:b].reshape(-1))
            data = (self._compressors.submit(self._compress, body)
                    if self._compressors is not None else self._zstd.compress(body))
            jobs.append((data, len(body), index, t0, t1))
        for data, size, index, t0, t1 in jobs:          # in order, as they were asked for
            self._emit_compressed(data if isinstance(data, bytes) else data.result(), size,
                                  index, t0, t1)

    def _buffer(self, row: bytes, n: int) -> np.ndarray:
        """An (n, len(row)) uint8 array whose rows are ``row``: a buffer of an earlier block
        of the same layout whose chunks are all written (no page faults, the template already
        in place), or a new one."""
        done = [i for i, (_, _, future) in enumerate(self._in_use)
                if future is None or future.done()]
        for i in done:
            r, raw, _ = self._in_use[i]
            if r == row and len(raw) == n:
                del self._in_use[i]
                return raw
        for i in reversed(done[:max(0, len(self._in_use) - 3)]):   # keep at most four
            del self._in_use[i]
        raw = np.empty((n, len(row)), dtype=np.uint8)
        raw[:] = np.frombuffer(row, dtype=np.uint8)
        return raw

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A Metadata record (written at once, outside any chunk, and handed to the operating
        system with everything before it, as each chunk is: a process killed later keeps it)."""
        rec = _record(OP_METADATA, _s(name) + _map(data))

        def emit() -> None:
            start = self._emit(rec)
            self._metadata_indexes.append(_record(
                OP_METADATA_INDEX, struct.pack("<QQ", start, len(rec)) + _s(name)))
            self._out.flush()
        self._do(emit)

    @property
    def counts(self) -> dict[int, int]:
        """Messages per channel id written so far (the open chunk included)."""
        return dict(self._counts)

    def finish(self) -> None:
        """Flush, then DataEnd, the summary with its offsets, the Footer and the closing magic;
        the writer thread is done and gone after it."""
        self.flush_chunk()
        self._drain()
        if self._thread is not None:
            self._thread.shutdown()
            self._thread = None
        if self._compressors is not None:
            self._compressors.shutdown()
            self._compressors = None
        self._emit(_record(OP_DATA_END, struct.pack("<I", 0)))
        summary_start = self._pos
        counts = b"".join(struct.pack("<HQ", c, n) for c, n in self._counts.items())
        stats = _record(OP_STATISTICS, struct.pack(
            "<QHIIIIQQ", sum(self._counts.values()), len(self._schemas), len(self._channels), 0,
            len(self._metadata_indexes), len(self._chunk_indexes), self._t_min or 0, self._t_max)
            + struct.pack("<I", len(counts)) + counts)
        groups = [(OP_SCHEMA, self._schemas), (OP_CHANNEL, self._channels),
                  (OP_STATISTICS, [stats]), (OP_METADATA_INDEX, self._metadata_indexes),
                  (OP_CHUNK_INDEX, self._chunk_indexes)]
        summary, offsets = bytearray(), bytearray()
        for op, recs in groups:
            if recs:
                body = b"".join(recs)
                offsets += _record(OP_SUMMARY_OFFSET,
                                   struct.pack("<BQQ", op, summary_start + len(summary), len(body)))
                summary += body
        offset_start = summary_start + len(summary)
        footer_head = struct.pack("<BQQQ", OP_FOOTER, 20, summary_start, offset_start)
        crc = zlib.crc32(bytes(summary) + bytes(offsets) + footer_head)
        self._emit(bytes(summary) + bytes(offsets) + footer_head + struct.pack("<I", crc) + MAGIC)
