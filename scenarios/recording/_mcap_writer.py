"""A lean MCAP writer: chunked, zstd, indexed, with summary; messages one at a time or in blocks.

The mcap library's Writer builds a Python record object per message (about 3 us each, seven
messages per sample); here a message is one ``struct.pack`` appended to the open chunk, and a block
of samples of fixed-size messages (the in-process backend) is laid out with numpy in one go. The
file layout follows the MCAP specification (https://mcap.dev/spec): magic, Header, Schema and
Channel records, Chunk + MessageIndex records, Metadata, DataEnd, then the summary (Schema,
Channel, Statistics, MetadataIndex, ChunkIndex groups, each with a SummaryOffset) and the Footer
with the summary CRC. Chunks are written as they fill, so a file that is never closed still holds
every completed chunk, readable record by record (the stream is flushed after each chunk), and
:func:`scenarios.recording._mcap_recover.recover` turns such a file into a valid, indexed one.
"""
from __future__ import annotations

import struct
import zlib
from typing import IO, NamedTuple

import numpy as np
import zstandard

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL = 0x01, 0x02, 0x03, 0x04
OP_MESSAGE, OP_CHUNK = 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS, OP_METADATA = 0x07, 0x08, 0x0B, 0x0C
OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 0x0D, 0x0E, 0x0F

_MSG_HEAD = struct.Struct("<BQHIQQ")        # opcode, length, channel, sequence, log, publish
MESSAGE_HEADER_SIZE = _MSG_HEAD.size        # 31 bytes before the payload
_NO_TIME = 1 << 64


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
    data does not decompress."""
    try:
        if head.compression == "zstd":
            return zstandard.ZstdDecompressor().decompress(
                head.data, max_output_size=head.uncompressed_size)
        if head.compression == "lz4":
            import lz4.frame
            return lz4.frame.decompress(head.data)
    except Exception as err:
        raise ValueError(f"chunk data does not decompress ({head.compression}): {err}") from None
    if head.compression == "":
        return bytes(head.data)
    raise ValueError(f"unknown chunk compression {head.compression!r}")


class McapWriter:
    """Write an MCAP file to the binary stream ``out`` (see the module docstring)."""

    def __init__(self, out: IO[bytes], profile: str, library: str,
                 chunk_size: int = 1 << 20, level: int = 3) -> None:
        self._out = out
        self._pos = 0
        self._chunk_size = chunk_size
        self._zstd = zstandard.ZstdCompressor(level=level)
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
        self._emit(MAGIC + _record(OP_HEADER, _s(profile) + _s(library)))

    def _emit(self, data: bytes) -> int:
        start = self._pos
        self._out.write(data)
        self._pos += len(data)
        return start

    def register_schema(self, name: str, encoding: str, data: bytes, sid: int | None = None) -> int:
        """A new schema id (from 1, or ``sid``)."""
        sid = len(self._schemas) + 1 if sid is None else sid
        rec = _record(OP_SCHEMA, struct.pack("<H", sid) + _s(name) + _s(encoding)
                      + struct.pack("<I", len(data)) + data)
        self._schemas.append(rec)
        self._emit(rec)
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str], cid: int | None = None) -> int:
        """A new channel id (from 0, or ``cid``)."""
        cid = len(self._channels) if cid is None else cid
        rec = _record(OP_CHANNEL, struct.pack("<HH", cid, schema_id) + _s(topic)
                      + _s(message_encoding) + _map(metadata))
        self._channels.append(rec)
        self._counts[cid] = 0
        self._emit(rec)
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
            self.flush_chunk()

    def flush_chunk(self) -> None:
        """Write the open chunk (if any) with its message indexes."""
        if not self._open:
            return
        index = {c: np.array(v, dtype="<u8").reshape(-1, 2) for c, v in self._open_index.items()}
        self._times(*self._open_t)
        self._write_chunk(bytes(self._open), index, *self._open_t)
        self._open = bytearray()
        self._open_index = {}
        self._open_t = [_NO_TIME, -1]

    def add_chunk(self, body: bytes, index: dict[int, np.ndarray], t0: int, t1: int) -> None:
        """A whole chunk of message records ``body`` (uncompressed) with its per-channel
        (log time, offset) index rows and log-time range, e.g. one read back from another file."""
        self._write_chunk(body, index, t0, t1)
        for cid, rows in index.items():
            self._counts[cid] += len(rows)
        self._times(t0, t1)

    def _write_chunk(self, body: bytes, index: dict[int, np.ndarray], t0: int, t1: int) -> None:
        data = self._zstd.compress(body)
        chunk = _record(OP_CHUNK, struct.pack("<QQQI", t0, t1, len(body), zlib.crc32(body))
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
        for cid, n in self._emit_chunk(chunk, indexes).items():
            self._counts[cid] += n
        head = parse_chunk(memoryview(chunk)[9:])
        self._times(head.start_time, head.end_time)

    def add_block(self, channels: list[int], payloads: list[np.ndarray], t_ns: np.ndarray,
                  sequences: list[int]) -> None:
        """Messages of many samples at once: sample k carries, in ``channels`` order, the
        payload rows ``payloads[i][k]`` (uint8 (n, size_i)) stamped t_ns[k] (log = publish
        time); ``sequences[i]`` is the first sequence number of channel i."""
        n = len(t_ns)
        if n == 0:
            return
        self.flush_chunk()
        t_ns = np.asarray(t_ns, dtype=np.int64)
        fields, offsets, pos = [], [], 0
        for i, p in enumerate(payloads):
            fields += [(f"op{i}", "u1"), (f"len{i}", "<u8"), (f"ch{i}", "<u2"),
                       (f"seq{i}", "<u4"), (f"log{i}", "<u8"), (f"pub{i}", "<u8"),
                       (f"data{i}", "u1", (p.shape[1],))]
            offsets.append(pos)
            pos += MESSAGE_HEADER_SIZE + p.shape[1]
        rows = np.empty(n, dtype=np.dtype(fields))
        for i, (cid, p) in enumerate(zip(channels, payloads)):
            rows[f"op{i}"] = OP_MESSAGE
            rows[f"len{i}"] = 22 + p.shape[1]
            rows[f"ch{i}"] = cid
            rows[f"seq{i}"] = sequences[i] + np.arange(n)
            rows[f"log{i}"] = t_ns
            rows[f"pub{i}"] = t_ns
            rows[f"data{i}"] = p
        raw = rows.view(np.uint8).reshape(n, pos)
        per_chunk = max(1, self._chunk_size // pos)
        for a in range(0, n, per_chunk):
            b = min(n, a + per_chunk)
            local = (np.arange(b - a, dtype=np.uint64) * pos)
            index = {cid: np.stack([t_ns[a:b].astype("<u8"), local + off], axis=1)
                     for cid, off in zip(channels, offsets)}
            self.add_chunk(raw[a:b].tobytes(), index, int(t_ns[a:b].min()), int(t_ns[a:b].max()))

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A Metadata record (written at once, outside any chunk)."""
        rec = _record(OP_METADATA, _s(name) + _map(data))
        start = self._emit(rec)
        self._metadata_indexes.append(_record(
            OP_METADATA_INDEX, struct.pack("<QQ", start, len(rec)) + _s(name)))

    @property
    def counts(self) -> dict[int, int]:
        """Messages per channel id written so far (the open chunk included)."""
        return dict(self._counts)

    def finish(self) -> None:
        """Flush, then DataEnd, the summary with its offsets, the Footer and the closing magic."""
        self.flush_chunk()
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
