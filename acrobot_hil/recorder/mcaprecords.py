"""MCAP framing below the log reader: record and chunk parsing, bounded decompression, and where each
message lies in a chunk's bytes (from its message index, checked against the bytes, or by a walk).

Pure functions over bytes, no file and no state (definitions found in a chunk go to the caller's
callback): ``reader.LogReader`` drives them record by record.
Every function consumes bytes on each step or raises ``ValueError``, so no input makes them loop.
"""

from __future__ import annotations

import io
import struct
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode

MAGIC = b"\x89MCAP0\r\n"
RECORD_SIZE_LIMIT = 64 << 20  # bytes; our writer's records are ~1 MiB
CHUNK_SIZE_LIMIT = 256 << 20  # bytes, decompressed
# zstd/lz4 on our JSON reach ~6x; 1000x is far beyond any real chunk but stops a few KiB of
# compressed zeros from making us inflate (and then walk) hundreds of MiB.
MAX_COMPRESSION_RATIO = 1000
_RATIO_FLOOR = 1 << 20  # small chunks may compress better than the ratio; 1 MiB is always cheap
SUMMARY_SIZE_LIMIT = 64 << 20  # bytes; a larger summary is not read up front (the data section still is)
MSG_HEADER = 2 + 4 + 8 + 8  # channel id, sequence, log_time, publish_time
FOOTER_RECORD = 1 + 8 + 8 + 8 + 4
_CHUNK_FIXED = 8 + 8 + 8 + 4 + 4  # start, end, uncompressed size, crc, compression length
_MAX_TRAILING = 64  # bytes after a record's known fields that may be fields of a later spec version


Located = dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]
OnDefinition = Callable[[int, bytes], None]  # (opcode, body) of a Schema or Channel record


@dataclass
class ChunkBatch:
    """Decompressed chunk bytes plus its message index (channel id → (n, 2) [log_time, offset])."""

    offset: int  # file offset of the chunk record
    buf: bytes
    index: dict[int, np.ndarray] | None
    located: Located | None = None  # filled by LogReader.batches(): where each channel's messages are


class StopReadingError(Exception):
    def __init__(self, offset: int, reason: str) -> None:
        super().__init__(reason)
        self.offset = offset
        self.reason = reason


class StrictStream(ReadDataStream):
    """A ReadDataStream over one record body whose fields may not run past its end."""

    def __init__(self, body: bytes) -> None:
        super().__init__(io.BytesIO(body))

    def read(self, length: int) -> bytes:
        data = super().read(length)
        if len(data) != length:
            raise ValueError(f"a field of {length} bytes runs past the end of the record")
        return data


def record_stream(body: bytes) -> StrictStream:
    return StrictStream(body)


@dataclass
class Chunk:
    message_start_time: int
    message_end_time: int
    uncompressed_size: int
    uncompressed_crc: int
    compression: str
    data: bytes


def parse_chunk(body: bytes) -> Chunk:
    """A Chunk record, checked against its length (a zeroed body would otherwise parse as an empty chunk)."""
    if len(body) < _CHUNK_FIXED + 8:
        raise ValueError("record too short for a chunk")
    start, end, usize, crc, clen = struct.unpack_from("<QQQII", body, 0)
    pos = _CHUNK_FIXED
    if pos + clen + 8 > len(body):
        raise ValueError("compression name runs past the record")
    compression = body[pos : pos + clen].decode("utf-8")
    pos += clen
    (dlen,) = struct.unpack_from("<Q", body, pos)
    pos += 8
    if pos + dlen > len(body):
        raise ValueError(f"its records field ({dlen} bytes) runs past the record")
    rest = body[pos + dlen :]
    # The spec lets later versions append fields, so a few trailing bytes are tolerated; a zeroed chunk
    # body parses as an empty chunk followed by nearly the whole record of zeros, which is not a field.
    if len(rest) > _MAX_TRAILING and not any(rest):
        raise ValueError(f"its fields hold {pos + dlen} of the record's {len(body)} bytes, the rest zero-filled")
    return Chunk(start, end, usize, crc, compression, body[pos : pos + dlen])


def decompress(chunk: Chunk, limit: int) -> bytes:
    size = chunk.uncompressed_size
    if size > limit:
        raise ValueError(f"chunk claims {size} bytes uncompressed, over the {limit}-byte limit")
    if chunk.compression == "":
        data = chunk.data
    else:
        ratio_cap = max(_RATIO_FLOOR, MAX_COMPRESSION_RATIO * len(chunk.data))
        if size > ratio_cap:
            raise ValueError(
                f"chunk claims {size} bytes uncompressed from {len(chunk.data)} compressed"
                f" (more than {MAX_COMPRESSION_RATIO}x)"
            )
        if chunk.compression == "zstd":
            # A bounded streaming read: a damaged frame header cannot make us allocate more than `size`.
            with zstandard.ZstdDecompressor().stream_reader(io.BytesIO(chunk.data)) as reader:
                data = reader.read(size + 1)
        elif chunk.compression == "lz4":
            import lz4.frame  # type: ignore[import-untyped]

            data = lz4.frame.LZ4FrameDecompressor().decompress(chunk.data, max_length=size + 1)
        else:
            raise ValueError(f"unsupported chunk compression {chunk.compression!r}")
    if len(data) != size:
        raise ValueError(f"chunk decompressed to {len(data)} bytes, header says {size}")
    if chunk.uncompressed_crc != 0 and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError("chunk CRC mismatch (corrupted data)")
    return data


def zero_filled(where: str) -> ValueError:
    return ValueError(f"zero-filled data {where} (opcode 0x00 is reserved, not a record)")


def message_index(body: bytes) -> np.ndarray | None:
    """A MessageIndex record's (n, 2) [log_time, offset] entries, or None if it is malformed."""
    if len(body) < 6:
        return None
    _cid, nbytes = struct.unpack_from("<HI", body, 0)
    if nbytes % 16 != 0 or 6 + nbytes > len(body):
        return None
    return np.frombuffer(body, dtype="<u8", count=nbytes // 8, offset=6).reshape(-1, 2)


def opname(opcode: int) -> str:
    try:
        return Opcode(opcode).name.lower()
    except ValueError:
        return f"unknown (opcode {opcode:#x})"


def walk_records(
    buf: bytes, start: int, end: int, on_definition: OnDefinition | None, short_tail_ok: bool = False
) -> Iterator[tuple[int, int, int, int]]:
    """The one walk of a chunk's records in ``buf[start:end]``: (channel_id, log_time, data_start, data_end)
    of each message, the schemas and channels handed to ``on_definition`` on the way.

    Raises ``ValueError`` for zero-filled bytes, a record running past ``end``, a message too short for
    its header and, unless ``short_tail_ok``, a tail too short for a record header."""
    pos = start
    unpack = struct.unpack_from
    while pos < end:
        if pos + 9 > end:
            if short_tail_ok:
                return
            raise ValueError("record header overruns its chunk")
        op, ln = unpack("<BQ", buf, pos)
        if op == 0:
            raise zero_filled("inside a chunk")
        body = pos + 9
        nxt = body + ln
        if nxt > end:
            raise ValueError("record overruns its chunk")
        if op == Opcode.MESSAGE:
            if ln < MSG_HEADER:
                raise ValueError("message record too short")
            cid, _seq, log_time = unpack("<HIQ", buf, body)
            yield cid, log_time, body + MSG_HEADER, nxt
        elif on_definition is not None and op in (Opcode.CHANNEL, Opcode.SCHEMA):
            on_definition(op, buf[body:nxt])
        pos = nxt


def walk_messages(buf: bytes) -> Iterator[tuple[int, int, int, int]]:
    """(channel_id, log_time, data_start, data_end) of each message record in a chunk's bytes.

    A tail too short for a record header ends the walk quietly, as it always has here (``walk_chunk``
    refuses it)."""
    return walk_records(buf, 0, len(buf), None, short_tail_ok=True)


def _located(buf: bytes, on_definition: OnDefinition | None, short_tail_ok: bool) -> Located:
    """Every message of a chunk, per channel as three int64 arrays (log_time, data_start, data_end)."""
    rows: dict[int, list[tuple[int, int, int]]] = {}
    for cid, lt, s, e in walk_records(buf, 0, len(buf), on_definition, short_tail_ok):
        rows.setdefault(cid, []).append((lt, s, e))
    out: Located = {}
    for cid, r in rows.items():
        a = np.array(r, dtype=np.int64).reshape(-1, 3)
        out[cid] = (a[:, 0], a[:, 1], a[:, 2])
    return out


def _le_u64(b: np.ndarray, at: np.ndarray) -> np.ndarray:
    out = np.zeros(len(at), np.uint64)
    for i in range(8):
        out |= b[at + i].astype(np.uint64) << np.uint64(8 * i)
    return out


def from_index(batch: ChunkBatch) -> Located | None:
    """(log_time, data_start, data_end) per channel from the message index, checked against the bytes.

    The index has no CRC of its own, so it is trusted only if every entry points
    at a message record of its channel with the same log_time; the caller walks
    the bytes between the indexed messages and falls back to a full walk if a
    message lies there (an incomplete index).
    """
    if batch.index is None:
        return None
    buf = batch.buf
    n = len(buf)
    b = np.frombuffer(buf, dtype=np.uint8)
    out: Located = {}
    for cid, idx in batch.index.items():
        if idx.size == 0:
            continue
        log_time = idx[:, 0].astype(np.int64)
        off = idx[:, 1].astype(np.int64)
        if off.min() < 0 or off.max() + 9 + MSG_HEADER > n or np.any(np.diff(off) <= 0):
            return None
        if np.any(b[off] != Opcode.MESSAGE):
            return None
        length = _le_u64(b, off + 1)
        ch = b[off + 9].astype(np.int64) | (b[off + 10].astype(np.int64) << 8)
        lt = _le_u64(b, off + 15).astype(np.int64)
        if np.any(ch != cid) or np.any(lt != log_time) or np.any(length < MSG_HEADER) or np.any(length > n):
            return None
        end = off + 9 + length.astype(np.int64)
        if end.max() > n:
            return None
        out[cid] = (log_time, off + 9 + MSG_HEADER, end)
    return out


def walk_definitions(buf: bytes, start: int, end: int, on_definition: OnDefinition) -> bool:
    """Hand the schemas/channels in ``buf[start:end]`` to ``on_definition``; False if a message lies there too.

    The walk stops at that message (a message too short for its header raises, as ``walk_chunk`` would)."""
    return next(walk_records(buf, start, end, on_definition), None) is None


def walk_chunk(buf: bytes, on_definition: OnDefinition) -> Located:
    """Every record of a chunk: definitions handed to ``on_definition``, messages located."""
    return _located(buf, on_definition, short_tail_ok=False)


def locate(batch: ChunkBatch, on_definition: OnDefinition) -> Located:
    """Fast path through the message index, the gaps between messages walked for definitions; else a walk."""
    located = from_index(batch)
    if located is not None:
        starts = [s - 9 - MSG_HEADER for _, s, _ in located.values()]
        ends = [e for _, _, e in located.values()]
        if starts:
            s_all = np.concatenate(starts)
            order = np.argsort(s_all, kind="stable")
            s_all, e_all = s_all[order], np.concatenate(ends)[order]
            if np.all(s_all[1:] >= e_all[:-1]):
                gap_from = np.concatenate(([0], e_all))
                gap_to = np.concatenate((s_all, [len(batch.buf)]))
                gaps = np.nonzero(gap_to > gap_from)[0]
                # Only the few gaps (definitions) are walked in Python, never the messages.
                if all(
                    walk_definitions(batch.buf, int(gap_from[g]), int(gap_to[g]), on_definition) for g in gaps.tolist()
                ):
                    return located
        elif walk_definitions(batch.buf, 0, len(batch.buf), on_definition):
            return located
    return walk_chunk(batch.buf, on_definition)


def locate_messages(batch: ChunkBatch) -> Located:
    """Where each channel's messages lie in a chunk (found by ``LogReader.batches()`` as it registered them)."""
    if batch.located is not None:
        return batch.located
    return _located(batch.buf, None, short_tail_ok=True)  # walk_messages' walk


def in_file_order(located: Located) -> list[tuple[int, int, int, int]]:
    rows = [
        (int(s), cid, int(lt), int(e))
        for cid, (lts, ss, es) in located.items()
        for lt, s, e in zip(lts.tolist(), ss.tolist(), es.tolist(), strict=True)
    ]
    rows.sort()
    return [(cid, lt, s, e) for s, cid, lt, e in rows]
