"""Recover an MCAP file whose writer was killed: every complete chunk into a valid, indexed file.

A recording process that is killed (``kill -9``, out of memory, power) leaves a file without
summary and footer, usually ending inside a record; readers that need the index refuse it. The
job of ``mcap recover``: walk the records from the start, keep the header, schemas, channels,
metadata and every chunk that is whole (its length on disk and its CRC), stop at the first
record that is cut off, and write all of it again through :class:`McapWriter`, so the result
has chunk indexes, message indexes, statistics and a footer. Chunks are copied as they are
(not decompressed) when their message indexes follow them whole; only the chunk at the cut is
decompressed, checked and scanned, so recovery runs at disk speed. The file is marked incomplete in a
``recording`` metadata record (``complete: false, recovered: true`` and the counts).
"""
from __future__ import annotations

import json
import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from graph_common.formats.mcap_writer import (MAGIC, OP_CHANNEL, OP_CHUNK, OP_DATA_END,
                                              OP_FOOTER, OP_HEADER, OP_MESSAGE, OP_MESSAGE_INDEX,
                                              OP_METADATA, OP_SCHEMA, McapWriter, chunk_body,
                                              parse_chunk)

_RECORD = struct.Struct("<BQ")


@dataclass
class Recovered:
    """What :func:`recover` kept: chunks, messages per topic, and where the cut was."""

    chunks: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    bytes_kept: int = 0
    bytes_total: int = 0
    reason: str = ""


def _str(buf: bytes, off: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, off)
    return buf[off + 4:off + 4 + n].decode(), off + 4 + n


def _map(buf: bytes, off: int) -> tuple[dict[str, str], int]:
    (n,) = struct.unpack_from("<I", buf, off)
    end, out, off = off + 4 + n, {}, off + 4
    while off < end:
        k, off = _str(buf, off)
        v, off = _str(buf, off)
        out[k] = v
    return out, end


def is_closed(path: str | Path) -> bool:
    """Whether the file ends with a footer and the closing magic (it was closed properly)."""
    size = os.path.getsize(path)
    if size < 2 * len(MAGIC) + 29:
        return False
    with open(path, "rb") as f:
        f.seek(size - len(MAGIC) - 29)
        tail = f.read()
    return tail.endswith(MAGIC) and tail[0] == OP_FOOTER


class _Copy:
    """The records of the source as they are read, written again to the destination."""

    def __init__(self, out) -> None:
        self.out = out
        self.writer: McapWriter | None = None
        self.topics: dict[int, str] = {}
        self.metadata: list[tuple[str, dict[str, str]]] = []
        self.seen_schemas: set[int] = set()

    def header(self, content: bytes) -> None:
        profile, off = _str(content, 0)
        library, _ = _str(content, off)
        self.writer = McapWriter(self.out, profile=profile, library=library)

    def schema(self, content: bytes) -> None:
        (sid,) = struct.unpack_from("<H", content, 0)
        name, off = _str(content, 2)
        encoding, off = _str(content, off)
        (n,) = struct.unpack_from("<I", content, off)
        if sid not in self.seen_schemas:
            self.seen_schemas.add(sid)
            self.writer.register_schema(name, encoding, content[off + 4:off + 4 + n], sid=sid)

    def channel(self, content: bytes) -> None:
        cid, sid = struct.unpack_from("<HH", content, 0)
        topic, off = _str(content, 4)
        encoding, off = _str(content, off)
        meta, _ = _map(content, off)
        if cid not in self.topics:
            self.topics[cid] = topic
            self.writer.register_channel(topic, encoding, sid, meta, cid=cid)

    def chunk(self, record: bytes, indexes: list[bytes] | None, verify: bool) -> bool:
        """Copy one Chunk record (``record``: opcode, length and content) with the
        MessageIndex records that followed it (None if they are not all on disk); False if
        the chunk does not check out (then nothing of it is kept).

        A chunk whose indexes are whole and name only known channels is copied as it is, not
        decompressed (the common case: ``kill -9`` cuts a file only at its end); the others,
        or all with ``verify``, are decompressed (which checks the zstd frame's checksum) and
        their size and CRC (where one is given, not 0) checked, and a chunk without its indexes
        is scanned for them."""
        if indexes is not None and not verify and all(
                struct.unpack_from("<H", r, 9)[0] in self.topics for r in indexes):
            self.writer.add_chunk_record(record, indexes)
            return True
        head = parse_chunk(record[9:])
        try:
            body = chunk_body(head)
        except ValueError:
            return False
        crc = head.uncompressed_crc
        if len(body) != head.uncompressed_size or (crc and zlib.crc32(body) != crc):
            return False
        index: dict[int, list[int]] = {}
        pos = 0
        while pos + 9 <= len(body):
            op, length = _RECORD.unpack_from(body, pos)
            rec = body[pos + 9:pos + 9 + length]
            if op == OP_SCHEMA:
                self.schema(rec)
            elif op == OP_CHANNEL:
                self.channel(rec)
            elif op == OP_MESSAGE and indexes is None:
                (cid,) = struct.unpack_from("<H", rec, 0)
                (log_time,) = struct.unpack_from("<Q", rec, 6)
                index.setdefault(cid, []).extend((log_time, pos))
            pos += 9 + length
        if indexes is not None:                  # checked; its own indexes are right
            self.writer.add_chunk_record(record, indexes)
            return True
        if not index:
            return True
        rows = {c: np.array(v, dtype="<u8").reshape(-1, 2) for c, v in index.items()}
        self.writer.add_chunk(body, rows, head.start_time, head.end_time)
        return True


def recover(src: str | Path, dst: str | Path | None = None, verify: bool = False) -> Recovered:
    """Write the complete part of ``src`` as a valid MCAP to ``dst`` (default: replace ``src``
    atomically); returns what was kept. With ``verify``, every chunk is decompressed (its zstd
    checksum) and its CRC, where one is given, checked (otherwise only those whose message
    indexes are missing). Raises ValueError if
    ``src`` is not an MCAP file, and the OSError of a write that failed (a full disk), with
    ``src`` as it was and no partial file left."""
    src = Path(src)
    dst = src if dst is None else Path(dst)
    raw = src.read_bytes()
    if not raw.startswith(MAGIC):
        raise ValueError(f"{src}: not an MCAP file (no magic)")
    tmp = dst.with_name(dst.name + ".recovering")
    try:
        result = _recover_into(src, raw, tmp, verify)
    except BaseException:                    # a full disk, a signal: nothing half-made is left
        tmp.unlink(missing_ok=True)
        raise
    os.replace(tmp, dst)
    return result


def _recover_into(src: Path, raw: bytes, tmp: Path, verify: bool) -> Recovered:
    """The body of :func:`recover`: the complete part of ``raw`` (read from ``src``) into
    ``tmp``."""
    result = Recovered(bytes_total=len(raw))
    with open(tmp, "wb") as out:
        copy = _Copy(out)
        pos = len(MAGIC)
        chunk: tuple[int, bytes] | None = None       # a chunk waiting for its message indexes
        indexes: list[bytes] = []

        def settle(whole: bool) -> bool:
            """Copy the waiting chunk; its indexes count only if a whole record follows them."""
            nonlocal chunk
            if chunk is None:
                return True
            at, record = chunk
            chunk = None
            if not copy.chunk(record, list(indexes) if whole and indexes else None, verify):
                result.reason = f"chunk at byte {at} does not check out (checksum, CRC or size)"
                return False
            result.chunks += 1
            return True

        while True:
            if pos + 9 > len(raw):
                result.reason = f"cut inside a record header at byte {pos}"
                break
            op, length = _RECORD.unpack_from(raw, pos)
            end = pos + 9 + length
            if end > len(raw):
                result.reason = f"cut inside a record (opcode 0x{op:02x}) at byte {pos}"
                break
            if op == OP_MESSAGE_INDEX and chunk is not None:
                indexes.append(raw[pos:end])
                pos = end
                continue
            if not settle(True):
                break
            content = raw[pos + 9:end]
            if op == OP_HEADER:
                copy.header(content)
            elif copy.writer is None:
                raise ValueError(f"{src}: no Header record before opcode 0x{op:02x}")
            elif op == OP_SCHEMA:
                copy.schema(content)
            elif op == OP_CHANNEL:
                copy.channel(content)
            elif op == OP_CHUNK:
                chunk, indexes = (pos, raw[pos:end]), []
            elif op == OP_METADATA:
                name, off = _str(content, 0)
                meta, _ = _map(content, off)
                if name != "recording":
                    copy.metadata.append((name, meta))
            elif op in (OP_DATA_END, OP_FOOTER):
                result.reason = "the file was complete"
                pos = end
                break
            pos = end
        settle(False)                            # a chunk at the cut: its indexes may be partial
        result.bytes_kept = pos
        if copy.writer is None:
            raise ValueError(f"{src}: no Header record")
        counts = copy.writer.counts
        result.counts = {copy.topics[c]: n for c, n in counts.items()}
        for name, meta in copy.metadata:
            copy.writer.add_metadata(name, meta)
        copy.writer.add_metadata("recording", {"json": json.dumps({
            "complete": False, "recovered": True, "counts": result.counts,
            "recovered_chunks": result.chunks, "cut": result.reason}, sort_keys=True)})
        copy.writer.finish()
    return result
