"""Tolerant, streaming MCAP reader for acrobot-hil logs.

The file is read record by record with bounded memory: one top-level record
(at most ``record_size_limit`` bytes) and one decompressed chunk (at most
``chunk_size_limit`` bytes) at a time. Framing is done here so that the byte
offset of every record is known; the record bodies are parsed with
``mcap.records``. Chunk CRCs are checked, so a flipped byte inside a chunk is
detected rather than decoded into wrong numbers.

A file that ends early (a crashed or SIGKILLed run) or holds a damaged record
is read up to the last complete, valid record; ``LogInfo.truncated_at`` is the
byte offset where reading stopped and ``LogInfo.problem`` says why. A file that
cannot be read at all (empty, not MCAP, no header) raises ``LogError``, whose
``str()`` is one line. No input makes this module loop without consuming
bytes, so work is bounded by the file size.
"""

from __future__ import annotations

import io
import json
import os
import struct
import zlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import yaml
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, Footer, Header, Message, Metadata, Schema

from acrobot_hil.config.loader import ConfigError, parse_config
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.recorder.metadata import (
    CONFIG_METADATA_NAME,
    RECORDER_METADATA_NAME,
    RUN_METADATA_NAME,
    RunMetadata,
)

MAGIC = b"\x89MCAP0\r\n"
RECORD_SIZE_LIMIT = 64 << 20  # bytes; our writer's records are ~1 MiB
CHUNK_SIZE_LIMIT = 256 << 20  # bytes, decompressed
_MSG_HEADER = 2 + 4 + 8 + 8  # channel id, sequence, log_time, publish_time


class LogError(Exception):
    """The log cannot be read; ``str()`` is one line naming the file and the problem."""


@dataclass
class TopicInfo:
    count: int = 0
    first_ns: int | None = None
    last_ns: int | None = None


@dataclass
class LogInfo:
    """What a read found out about the file; filled in while reading."""

    path: Path
    size: int
    complete: bool = False  # footer and closing magic seen
    truncated_at: int | None = None  # byte offset where reading stopped early
    problem: str | None = None  # why reading stopped early
    run: RunMetadata | None = None
    run_raw: dict[str, str] = field(default_factory=dict)
    config_yaml: str | None = None
    config_problem: str | None = None
    recorder: dict[str, str] | None = None
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: list[str] = field(default_factory=list)
    channels: dict[int, str] = field(default_factory=dict)
    topics: dict[str, TopicInfo] = field(default_factory=dict)
    skipped_encodings: set[str] = field(default_factory=set)

    @property
    def truncated(self) -> bool:
        return self.truncated_at is not None

    @property
    def start_ns(self) -> int:
        return self.run.start_ns if self.run is not None else 0

    def config(self) -> AcrobotConfig:
        """The resolved config recorded in the log; LogError (one line) if absent or invalid."""
        if self.config_problem is not None:
            raise LogError(f"{self.path}: recorded config: {self.config_problem}")
        if self.config_yaml is None:
            raise LogError(f"{self.path}: the log holds no recorded config (metadata 'config')")
        try:
            return parse_config(yaml.safe_load(self.config_yaml), f"{self.path}:config")
        except (ConfigError, yaml.YAMLError) as err:
            first = str(err).splitlines()[0] if str(err) else type(err).__name__
            raise LogError(f"{self.path}: recorded config is invalid: {first}") from None

    def describe_truncation(self) -> str:
        return f"truncated at byte {self.truncated_at} of {self.size}: {self.problem}"


@dataclass
class _ChunkBatch:
    """Decompressed chunk bytes plus its message index (channel id → (n, 2) [log_time, offset])."""

    offset: int  # file offset of the chunk record
    buf: bytes
    index: dict[int, np.ndarray] | None
    first_message: int = 0  # byte offset in ``buf`` of the first message record


class _StopReadingError(Exception):
    def __init__(self, offset: int, reason: str) -> None:
        super().__init__(reason)
        self.offset = offset
        self.reason = reason


def _stream(body: bytes) -> ReadDataStream:
    return ReadDataStream(io.BytesIO(body))


def _decompress(chunk: Chunk, limit: int) -> bytes:
    size = chunk.uncompressed_size
    if size > limit:
        raise ValueError(f"chunk claims {size} bytes uncompressed, over the {limit}-byte limit")
    if chunk.compression == "":
        data = chunk.data
    elif chunk.compression == "zstd":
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


class LogReader:
    """One pass over a log. Iterate ``batches()`` once; ``info`` fills in as it goes."""

    def __init__(
        self,
        path: str | Path,
        record_size_limit: int = RECORD_SIZE_LIMIT,
        chunk_size_limit: int = CHUNK_SIZE_LIMIT,
    ) -> None:
        self.path = Path(path)
        self.record_size_limit = record_size_limit
        self.chunk_size_limit = chunk_size_limit
        try:
            size = os.stat(self.path).st_size
        except OSError as err:
            raise LogError(f"{self.path}: cannot read: {err.strerror or err}") from None
        if not self.path.is_file():
            raise LogError(f"{self.path}: not a regular file")
        self.info = LogInfo(path=self.path, size=size)
        self.schemas: dict[int, Schema] = {}
        self.channel_encoding: dict[int, str] = {}
        self.channel_records: dict[int, Channel] = {}
        self.attachment_records: list[Attachment] = []
        self.metadata_records: list[Metadata] = []

    # -- framing ----------------------------------------------------------------------

    def _records(self, f: BinaryIO) -> Iterator[tuple[int, int, bytes]]:
        """Top-level (offset, opcode, body); raises _StopReadingError where the file ends early or is damaged."""
        size = self.info.size
        offset = len(MAGIC)
        while True:
            head = f.read(9)
            if len(head) < 9:
                raise _StopReadingError(
                    offset, "file ends inside a record header" if head else "file ends without a footer"
                )
            opcode, length = struct.unpack("<BQ", head)
            if length > self.record_size_limit:
                if offset + 9 + length > size:
                    raise _StopReadingError(
                        offset, f"record at byte {offset} claims {length} bytes, beyond the end of the file"
                    )
                raise _StopReadingError(
                    offset, f"record at byte {offset} is {length} bytes, over the {self.record_size_limit} limit"
                )
            body = f.read(length)
            if len(body) < length:
                raise _StopReadingError(offset, f"file ends inside a record ({len(body)} of {length} bytes)")
            yield offset, opcode, body
            offset += 9 + length
            if opcode == Opcode.FOOTER:
                if f.read(8) != MAGIC:
                    raise _StopReadingError(offset, "closing magic missing after the footer")
                return

    def _open(self) -> BinaryIO:
        if self.info.size == 0:
            raise LogError(f"{self.path}: empty file (0 bytes), not an MCAP log")
        try:
            f = open(self.path, "rb")  # noqa: SIM115 - closed by batches()
        except OSError as err:
            raise LogError(f"{self.path}: cannot read: {err.strerror or err}") from None
        magic = f.read(8)
        if magic != MAGIC:
            f.close()
            if len(magic) < 8 and MAGIC.startswith(magic):
                raise LogError(f"{self.path}: truncated within the MCAP magic ({self.info.size} bytes)")
            raise LogError(f"{self.path}: not an MCAP file (bad magic bytes)")
        return f

    # -- record handling ----------------------------------------------------------------

    def _on_metadata(self, body: bytes) -> None:
        rec = Metadata.read(_stream(body))
        self.metadata_records.append(rec)
        info = self.info
        info.metadata[rec.name] = dict(rec.metadata)
        if rec.name == RUN_METADATA_NAME:
            info.run_raw = dict(rec.metadata)
            try:
                info.run = RunMetadata.from_mcap(rec.metadata)
            except ValueError:
                info.run = None
        elif rec.name == CONFIG_METADATA_NAME:
            text = rec.metadata.get("yaml")
            crc = rec.metadata.get("crc32")
            if text is None:
                info.config_problem = "metadata 'config' has no 'yaml' entry"
            elif crc is not None and f"{zlib.crc32(text.encode()):08x}" != crc:
                info.config_problem = "CRC mismatch: the recorded config text is corrupted"
            else:
                info.config_yaml = text
        elif rec.name == RECORDER_METADATA_NAME:
            info.recorder = dict(rec.metadata)

    def _on_channel(self, ch: Channel) -> None:
        self.channel_records[ch.id] = ch
        self.info.channels[ch.id] = ch.topic
        self.channel_encoding[ch.id] = ch.message_encoding

    def _walk_chunk_definitions(self, buf: bytes) -> int:
        """Register schemas/channels that precede the first message of a chunk; return its offset."""
        pos, end = 0, len(buf)
        unpack = struct.unpack_from
        while pos + 9 <= end:
            op, ln = unpack("<BQ", buf, pos)
            body_end = pos + 9 + ln
            if body_end > end:
                raise ValueError("record overruns its chunk")
            if op == Opcode.CHANNEL:
                self._on_channel(Channel.read(_stream(buf[pos + 9 : body_end])))
            elif op == Opcode.SCHEMA:
                schema = Schema.read(_stream(buf[pos + 9 : body_end]))
                self.schemas[schema.id] = schema
            elif op == Opcode.MESSAGE:
                return pos
            pos = body_end
        return pos

    def batches(self, part: int = 0, nparts: int = 1) -> Iterator[_ChunkBatch]:
        """Yield every readable chunk (and unchunked message) in file order.

        With ``nparts > 1`` only every ``nparts``-th chunk (from ``part``) is
        decompressed and yielded, so that several processes can share one file;
        the others are framed and skipped.
        """
        f = self._open()
        pending: _ChunkBatch | None = None
        pending_index: dict[int, np.ndarray] = {}
        ordinal = -1
        try:
            first = True
            for offset, opcode, body in self._records(f):
                try:
                    if first:
                        if opcode != Opcode.HEADER:
                            raise LogError(f"{self.path}: not a valid MCAP file (first record is not a header)")
                        Header.read(_stream(body))
                        first = False
                        continue
                    if pending is not None and opcode != Opcode.MESSAGE_INDEX:
                        pending.index = pending_index or None
                        yield pending
                        pending, pending_index = None, {}
                    if opcode == Opcode.CHUNK:
                        ordinal += 1
                        mine = ordinal % nparts == part
                        if mine or not self.info.channels:
                            chunk = Chunk.read(_stream(body))
                            buf = _decompress(chunk, self.chunk_size_limit)
                            first_msg = self._walk_chunk_definitions(buf)
                            if mine:
                                pending = _ChunkBatch(offset, buf, None, first_msg)
                    elif opcode == Opcode.MESSAGE_INDEX:
                        if pending is not None and len(body) >= 6:
                            cid, nbytes = struct.unpack_from("<HI", body, 0)
                            if nbytes % 16 == 0 and 6 + nbytes <= len(body):
                                arr = np.frombuffer(body, dtype="<u8", count=nbytes // 8, offset=6).reshape(-1, 2)
                                pending_index[cid] = arr
                    elif opcode == Opcode.MESSAGE and part == 0:
                        msg = Message.read(_stream(body), len(body))
                        raw = struct.pack("<BQ", Opcode.MESSAGE, len(body)) + body
                        idx = np.array([[msg.log_time, 0]], dtype=np.uint64)
                        yield _ChunkBatch(offset, raw, {msg.channel_id: idx})
                    elif opcode == Opcode.CHANNEL:
                        self._on_channel(Channel.read(_stream(body)))
                    elif opcode == Opcode.SCHEMA:
                        schema = Schema.read(_stream(body))
                        self.schemas[schema.id] = schema
                    elif opcode == Opcode.METADATA:
                        self._on_metadata(body)
                    elif opcode == Opcode.ATTACHMENT:
                        att = Attachment.read(_stream(body))
                        self.attachment_records.append(att)
                        self.info.attachments.append(att.name)
                    elif opcode == Opcode.FOOTER:
                        Footer.read(_stream(body))
                        self.info.complete = True
                    # Summary-section records repeat what the data section said; they are not needed.
                except LogError:
                    raise
                except Exception as err:  # any parse failure of one record = damaged file from here on
                    raise _StopReadingError(
                        offset, f"damaged {_opname(opcode)} record at byte {offset}: {err}"
                    ) from None
            if pending is not None:
                pending.index = pending_index or None
                yield pending
                pending = None
        except _StopReadingError as stop:
            if pending is not None:
                pending.index = None  # its index may be cut short: walk the chunk instead
                yield pending
            self.info.truncated_at = stop.offset
            self.info.problem = stop.reason
        finally:
            f.close()
        if first and self.info.truncated:
            raise LogError(f"{self.path}: not a valid MCAP file: {self.info.problem}")


def _opname(opcode: int) -> str:
    try:
        return Opcode(opcode).name.lower()
    except ValueError:
        return f"unknown (opcode {opcode:#x})"


def walk_messages(buf: bytes) -> Iterator[tuple[int, int, int, int]]:
    """(channel_id, log_time, data_start, data_end) of each message record in a chunk's bytes."""
    pos, end = 0, len(buf)
    unpack = struct.unpack_from
    while pos + 9 <= end:
        op, ln = unpack("<BQ", buf, pos)
        body = pos + 9
        nxt = body + ln
        if nxt > end:
            raise ValueError("record overruns its chunk")
        if op == Opcode.MESSAGE:
            if ln < _MSG_HEADER:
                raise ValueError("message record too short")
            cid, _seq, log_time = unpack("<HIQ", buf, body)
            yield cid, log_time, body + _MSG_HEADER, nxt
        pos = nxt


def _le_u64(b: np.ndarray, at: np.ndarray) -> np.ndarray:
    out = np.zeros(len(at), np.uint64)
    for i in range(8):
        out |= b[at + i].astype(np.uint64) << np.uint64(8 * i)
    return out


Located = dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]


def _from_index(batch: _ChunkBatch) -> Located | None:
    """(log_time, data_start, data_end) per channel from the message index, checked against the bytes.

    The index has no CRC of its own, so it is trusted only if every entry points
    at a message record of its channel with the same log_time, and the entries
    together cover every byte after the definitions (so none is missing).
    """
    if batch.index is None:
        return None
    buf = batch.buf
    n = len(buf)
    b = np.frombuffer(buf, dtype=np.uint8)
    covered = batch.first_message
    out: Located = {}
    for cid, idx in batch.index.items():
        if idx.size == 0:
            continue
        log_time = idx[:, 0].astype(np.int64)
        off = idx[:, 1].astype(np.int64)
        if off.min() < batch.first_message or off.max() + 9 + _MSG_HEADER > n or np.any(np.diff(off) <= 0):
            return None
        if np.any(b[off] != Opcode.MESSAGE):
            return None
        length = _le_u64(b, off + 1)
        ch = b[off + 9].astype(np.int64) | (b[off + 10].astype(np.int64) << 8)
        lt = _le_u64(b, off + 15).astype(np.int64)
        if np.any(ch != cid) or np.any(lt != log_time) or np.any(length < _MSG_HEADER) or np.any(length > n):
            return None
        end = off + 9 + length.astype(np.int64)
        if end.max() > n:
            return None
        covered += int((end - off).sum())
        out[cid] = (log_time, off + 9 + _MSG_HEADER, end)
    return out if covered == n else None


def _by_walking(buf: bytes) -> Located:
    rows: dict[int, list[tuple[int, int, int]]] = {}
    for cid, lt, s, e in walk_messages(buf):
        rows.setdefault(cid, []).append((lt, s, e))
    out: Located = {}
    for cid, r in rows.items():
        a = np.array(r, dtype=np.int64).reshape(-1, 3)
        out[cid] = (a[:, 0], a[:, 1], a[:, 2])
    return out


def locate_messages(batch: _ChunkBatch) -> Located:
    """Where each channel's messages lie in a chunk: fast path through the index, else a walk."""
    located = _from_index(batch)
    return located if located is not None else _by_walking(batch.buf)


def _decode_one(data: bytes) -> dict[str, Any]:
    obj = json.loads(data)
    if not isinstance(obj, dict):
        raise ValueError("message is not a JSON object")
    return obj


def read_log(
    path: str | Path,
    topics: Sequence[str] | None = None,
    info_out: list[LogInfo] | None = None,
    record_size_limit: int = RECORD_SIZE_LIMIT,
) -> Iterator[tuple[str, int, dict[str, Any]]]:
    """Yield (topic, log_time ns, message dict) in file order, streaming chunk by chunk.

    Stops quietly at the first truncated or damaged record; pass ``info_out=[]``
    to receive the ``LogInfo`` (appended before the first message) whose
    ``truncated_at``/``problem`` say whether and where that happened.
    Raises ``LogError`` if the file is not readable MCAP at all.
    """
    reader = LogReader(path, record_size_limit)
    if info_out is not None:
        info_out.append(reader.info)
    wanted = None if topics is None else set(topics)
    info = reader.info
    for batch in reader.batches():
        try:
            decoded = []
            for cid, lt, s, e in walk_messages(batch.buf):
                topic = info.channels.get(cid)
                if topic is None or (wanted is not None and topic not in wanted):
                    continue
                if reader.channel_encoding.get(cid) != "json":
                    info.skipped_encodings.add(reader.channel_encoding.get(cid, "?"))
                    continue
                decoded.append((topic, lt, _decode_one(batch.buf[s:e])))
        except ValueError as err:
            info.truncated_at, info.problem = (
                batch.offset,
                f"undecodable message in chunk at byte {batch.offset}: {err}",
            )
            return
        for topic, lt, msg in decoded:
            ti = info.topics.setdefault(topic, TopicInfo())
            ti.count += 1
            ti.first_ns = lt if ti.first_ns is None else min(ti.first_ns, lt)
            ti.last_ns = lt if ti.last_ns is None else max(ti.last_ns, lt)
            yield topic, lt, msg


def scan(path: str | Path, record_size_limit: int = RECORD_SIZE_LIMIT) -> LogInfo:
    """Read the whole file once for its metadata, per-topic counts and time span (no JSON decoding)."""
    reader = LogReader(path, record_size_limit)
    info = reader.info
    for batch in reader.batches():
        try:
            located = locate_messages(batch)
        except ValueError as err:
            info.truncated_at, info.problem = batch.offset, f"damaged chunk at byte {batch.offset}: {err}"
            break
        for cid, (lts, _s, _e) in located.items():
            if len(lts) == 0:
                continue
            ti = info.topics.setdefault(info.channels.get(cid, f"<channel {cid}>"), TopicInfo())
            ti.count += len(lts)
            lo, hi = int(lts.min()), int(lts.max())
            ti.first_ns = lo if ti.first_ns is None else min(ti.first_ns, lo)
            ti.last_ns = hi if ti.last_ns is None else max(ti.last_ns, hi)
    return info
