"""Tolerant, streaming MCAP reader for acrobot-hil logs, following the MCAP spec.

The file is read record by record with bounded memory: one top-level record
(at most ``record_size_limit`` bytes) and one decompressed chunk (at most
``chunk_size_limit`` bytes, and never more than ``MAX_COMPRESSION_RATIO``
times its compressed size) at a time. Framing is done here so that the byte
offset of every record is known; the record bodies are parsed with
``mcap.records`` through a strict stream (a field that runs past its record is
damage, not a short value).

Spec points this reader honours, because files from other writers (the ``mcap``
CLI's ``sort``/``compress``/``decompress``, the Foxglove SDK, writers that
register channels lazily) rely on them:

* Schema and Channel records may appear anywhere: in the summary section (read
  first, from the footer), between chunks, and anywhere inside a chunk, also
  after messages. A message is decoded with every definition seen up to the
  end of its chunk.
* A message whose channel id no Channel record defines is never skipped
  silently: it is counted (``LogInfo.unknown_channels``) and listed in
  ``LogInfo.problems``.
* CRCs are checked where they are set (non-zero): chunk ``uncompressed_crc``,
  attachment ``crc``, DataEnd ``data_section_crc``, footer ``summary_crc``.
  Metadata has no CRC: the config metadata carries our own ``crc32`` entry and
  the config attachment must hold the same text.

A file that ends early (a crashed or SIGKILLed run) or holds a damaged record
is read up to the last complete, valid record; ``LogInfo.truncated_at`` is the
byte offset where reading stopped and ``LogInfo.problem`` says why. Opcode 0x00
is reserved by the spec and is what zero-filled space reads as: it ends the read
there at once. After a complete read the per-channel message counts are
compared with the summary's Statistics record and the recorder's own
``written`` count; disagreements (a zeroed or dropped chunk that still frames
correctly) go to ``LogInfo.problems``, and ``LogInfo.verified`` is false. A
file that cannot be read at all (empty, not MCAP, no header) raises
``LogError``, whose ``str()`` is one line. No input makes this module loop
without consuming bytes, so work is bounded by the file size.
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
from mcap.records import Attachment, Channel, DataEnd, Footer, Header, Message, Metadata, Schema, Statistics

from acrobot_hil.config.loader import ConfigError, parse_config
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.recorder.metadata import (
    CONFIG_ATTACHMENT_NAME,
    CONFIG_METADATA_NAME,
    RECORDER_METADATA_NAME,
    RUN_METADATA_NAME,
    RunMetadata,
)
from acrobot_hil.recorder.topics import RECORDER_STATS

MAGIC = b"\x89MCAP0\r\n"
RECORD_SIZE_LIMIT = 64 << 20  # bytes; our writer's records are ~1 MiB
CHUNK_SIZE_LIMIT = 256 << 20  # bytes, decompressed
# zstd/lz4 on our JSON reach ~6x; 1000x is far beyond any real chunk but stops a few KiB of
# compressed zeros from making us inflate (and then walk) hundreds of MiB.
MAX_COMPRESSION_RATIO = 1000
_RATIO_FLOOR = 1 << 20  # small chunks may compress better than the ratio; 1 MiB is always cheap
SUMMARY_SIZE_LIMIT = 64 << 20  # bytes; a larger summary is not read up front (the data section still is)
_MSG_HEADER = 2 + 4 + 8 + 8  # channel id, sequence, log_time, publish_time
_FOOTER_RECORD = 1 + 8 + 8 + 8 + 4
_CHUNK_FIXED = 8 + 8 + 8 + 4 + 4  # start, end, uncompressed size, crc, compression length
_MAX_TRAILING = 64  # bytes after a record's known fields that may be fields of a later spec version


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
    # Integrity findings of a read that went on (CRC mismatches, counts that disagree with the
    # summary or the recorder, messages on undefined channels): each one line.
    problems: list[str] = field(default_factory=list)
    statistics: Statistics | None = None  # the summary's Statistics record, if the summary was readable
    channel_counts: dict[int, int] = field(default_factory=dict)  # messages seen per channel id, all chunks
    unknown_channels: dict[int, int] = field(default_factory=dict)  # messages per undefined channel id
    chunks: int = 0
    metadata_count: int = 0
    attachment_count: int = 0
    checked: list[str] = field(default_factory=list)  # which cross-checks and CRCs could be applied

    @property
    def truncated(self) -> bool:
        return self.truncated_at is not None

    @property
    def verified(self) -> bool:
        """Complete, read to the end, and every applicable cross-check and CRC agreed."""
        return self.complete and not self.truncated and not self.problems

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

    def describe_problems(self) -> str:
        """The integrity problems in one line (first three, then a count)."""
        shown = "; ".join(self.problems[:3])
        more = len(self.problems) - 3
        return shown + (f" (and {more} more)" if more > 0 else "")


@dataclass
class _ChunkBatch:
    """Decompressed chunk bytes plus its message index (channel id → (n, 2) [log_time, offset])."""

    offset: int  # file offset of the chunk record
    buf: bytes
    index: dict[int, np.ndarray] | None
    located: Located | None = None  # filled by LogReader.batches(): where each channel's messages are


class _StopReadingError(Exception):
    def __init__(self, offset: int, reason: str) -> None:
        super().__init__(reason)
        self.offset = offset
        self.reason = reason


class _StrictStream(ReadDataStream):
    """A ReadDataStream over one record body whose fields may not run past its end."""

    def __init__(self, body: bytes) -> None:
        super().__init__(io.BytesIO(body))

    def read(self, length: int) -> bytes:
        data = super().read(length)
        if len(data) != length:
            raise ValueError(f"a field of {length} bytes runs past the end of the record")
        return data


def _stream(body: bytes) -> _StrictStream:
    return _StrictStream(body)


@dataclass
class _Chunk:
    message_start_time: int
    message_end_time: int
    uncompressed_size: int
    uncompressed_crc: int
    compression: str
    data: bytes


def _parse_chunk(body: bytes) -> _Chunk:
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
    return _Chunk(start, end, usize, crc, compression, body[pos : pos + dlen])


def _decompress(chunk: _Chunk, limit: int) -> bytes:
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


def _zero_filled(where: str) -> ValueError:
    return ValueError(f"zero-filled data {where} (opcode 0x00 is reserved, not a record)")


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
        self._summary_read = False  # the summary was readable and defines the channels
        self._attachment_text: str | None = None
        self._data_crc = 0

    # -- framing ----------------------------------------------------------------------

    def _records(self, f: BinaryIO) -> Iterator[tuple[int, int, bytes]]:
        """Top-level (offset, opcode, body); raises _StopReadingError where the file ends early or is damaged."""
        size = self.info.size
        offset = len(MAGIC)
        crc = zlib.crc32(MAGIC)
        while True:
            head = f.read(9)
            if len(head) < 9:
                raise _StopReadingError(
                    offset, "file ends inside a record header" if head else "file ends without a footer"
                )
            opcode, length = struct.unpack("<BQ", head)
            if opcode == 0:
                raise _StopReadingError(offset, str(_zero_filled(f"at byte {offset}")))
            if offset + 9 + length > size:
                raise _StopReadingError(
                    offset, f"record at byte {offset} claims {length} bytes, beyond the end of the file"
                )
            if length > self.record_size_limit:
                raise _StopReadingError(
                    offset, f"record at byte {offset} is {length} bytes, over the {self.record_size_limit} limit"
                )
            body = f.read(length)
            if len(body) < length:
                raise _StopReadingError(offset, f"file ends inside a record ({len(body)} of {length} bytes)")
            # DataEnd's CRC covers the magic and every record before it.
            self._data_crc = crc
            crc = zlib.crc32(body, zlib.crc32(head, crc))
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

    # -- summary section (read first, so every channel is known before any chunk) ----------

    def _read_summary(self, f: BinaryIO) -> None:
        info = self.info
        size = info.size
        if size < len(MAGIC) * 2 + _FOOTER_RECORD:
            return
        f.seek(size - len(MAGIC) - _FOOTER_RECORD)
        tail = f.read(_FOOTER_RECORD + len(MAGIC))
        f.seek(len(MAGIC))
        if tail[-8:] != MAGIC or tail[0] != Opcode.FOOTER or struct.unpack_from("<Q", tail, 1)[0] != 20:
            return  # no footer at the end: a truncated file, read from the front only
        summary_start, _summary_offset_start, summary_crc = struct.unpack_from("<QQI", tail, 9)
        footer_at = size - len(MAGIC) - _FOOTER_RECORD
        if summary_start == 0:
            return
        if not len(MAGIC) < summary_start <= footer_at:
            info.problems.append(f"footer's summary_start {summary_start} lies outside the file")
            return
        if footer_at - summary_start > SUMMARY_SIZE_LIMIT:
            return
        f.seek(summary_start)
        summary = f.read(footer_at - summary_start)
        f.seek(len(MAGIC))
        if summary_crc != 0:
            info.checked.append("summary CRC")
            if zlib.crc32(tail[: 1 + 8 + 8 + 8], zlib.crc32(summary)) != summary_crc:
                info.problems.append("summary section CRC mismatch (summary corrupted)")
                return
        pos = 0
        defs: list[tuple[int, bytes]] = []
        stats: Statistics | None = None
        try:
            while pos < len(summary):
                if pos + 9 > len(summary):
                    raise ValueError("record header runs past the summary")
                op, ln = struct.unpack_from("<BQ", summary, pos)
                if op == 0:
                    raise _zero_filled("in the summary")
                if pos + 9 + ln > len(summary):
                    raise ValueError("record runs past the summary")
                body = summary[pos + 9 : pos + 9 + ln]
                if op in (Opcode.SCHEMA, Opcode.CHANNEL):
                    defs.append((op, body))
                elif op == Opcode.STATISTICS:
                    stats = Statistics.read(_stream(body))
                pos += 9 + ln
            for op, body in defs:
                self._on_definition(op, body)
        except (ValueError, struct.error, UnicodeDecodeError) as err:
            info.problems.append(f"summary section at byte {summary_start} is damaged: {err}")
            return
        info.statistics = stats
        # Only a summary that repeats the channels lets a worker skip other workers' chunks unopened.
        self._summary_read = any(op == Opcode.CHANNEL for op, _body in defs)

    # -- record handling ----------------------------------------------------------------

    def _on_metadata(self, body: bytes) -> None:
        rec = Metadata.read(_stream(body))
        self.metadata_records.append(rec)
        info = self.info
        info.metadata_count += 1
        info.metadata[rec.name] = dict(rec.metadata)
        if rec.name == RUN_METADATA_NAME:
            info.run_raw = dict(rec.metadata)
            try:
                info.run = RunMetadata.from_mcap(rec.metadata)
            except ValueError as err:
                info.run = None
                info.problems.append(f"run metadata: {err}")
        elif rec.name == CONFIG_METADATA_NAME:
            text = rec.metadata.get("yaml")
            crc = rec.metadata.get("crc32")
            if text is None:
                info.config_problem = "metadata 'config' has no 'yaml' entry"
            elif crc is not None and f"{zlib.crc32(text.encode()):08x}" != crc:
                info.config_problem = "CRC mismatch: the recorded config text is corrupted"
            else:
                if crc is not None:
                    info.checked.append("config metadata CRC")
                info.config_yaml = text
        elif rec.name == RECORDER_METADATA_NAME:
            info.recorder = dict(rec.metadata)

    def _on_attachment(self, body: bytes) -> None:
        stream = _stream(body)
        att = Attachment.read(stream)
        info = self.info
        # The CRC is the last field this version knows (later ones may follow): it covers what precedes it.
        crc_at = stream.count - 4
        (crc,) = struct.unpack_from("<I", body, crc_at)
        info.attachment_count += 1
        if crc != 0:
            info.checked.append("attachment CRC")
            if zlib.crc32(body[:crc_at]) != crc:
                info.problems.append(f"attachment {att.name!r}: CRC mismatch (corrupted)")
                return
        self.attachment_records.append(att)
        info.attachments.append(att.name)
        if att.name == CONFIG_ATTACHMENT_NAME:
            try:
                self._attachment_text = att.data.decode("utf-8")
            except UnicodeDecodeError:
                info.problems.append(f"attachment {att.name!r} is not UTF-8 text")

    def _on_channel(self, ch: Channel) -> None:
        self.channel_records[ch.id] = ch
        self.info.channels[ch.id] = ch.topic
        self.channel_encoding[ch.id] = ch.message_encoding

    def _on_definition(self, op: int, body: bytes) -> None:
        if op == Opcode.CHANNEL:
            self._on_channel(Channel.read(_stream(body)))
        else:
            schema = Schema.read(_stream(body))
            self.schemas[schema.id] = schema

    def _walk_definitions(self, buf: bytes, start: int, end: int) -> bool:
        """Register the schemas/channels in ``buf[start:end]``; False if a message lies there too."""
        pos = start
        unpack = struct.unpack_from
        while pos < end:
            if pos + 9 > end:
                raise ValueError("record header overruns its chunk")
            op, ln = unpack("<BQ", buf, pos)
            if op == 0:
                raise _zero_filled("inside a chunk")
            body_end = pos + 9 + ln
            if body_end > end:
                raise ValueError("record overruns its chunk")
            if op == Opcode.MESSAGE:
                return False
            if op in (Opcode.CHANNEL, Opcode.SCHEMA):
                self._on_definition(op, buf[pos + 9 : body_end])
            pos = body_end
        return True

    def _walk_chunk(self, buf: bytes) -> Located:
        """Every record of a chunk: definitions registered, messages located."""
        rows: dict[int, list[tuple[int, int, int]]] = {}
        pos, end = 0, len(buf)
        unpack = struct.unpack_from
        while pos < end:
            if pos + 9 > end:
                raise ValueError("record header overruns its chunk")
            op, ln = unpack("<BQ", buf, pos)
            if op == 0:
                raise _zero_filled("inside a chunk")
            body = pos + 9
            nxt = body + ln
            if nxt > end:
                raise ValueError("record overruns its chunk")
            if op == Opcode.MESSAGE:
                if ln < _MSG_HEADER:
                    raise ValueError("message record too short")
                cid, _seq, log_time = unpack("<HIQ", buf, body)
                rows.setdefault(cid, []).append((log_time, body + _MSG_HEADER, nxt))
            elif op in (Opcode.CHANNEL, Opcode.SCHEMA):
                self._on_definition(op, buf[body:nxt])
            pos = nxt
        out: Located = {}
        for cid, r in rows.items():
            a = np.array(r, dtype=np.int64).reshape(-1, 3)
            out[cid] = (a[:, 0], a[:, 1], a[:, 2])
        return out

    def _locate(self, batch: _ChunkBatch) -> Located:
        """Fast path through the message index, the gaps between messages walked for definitions; else a walk."""
        located = _from_index(batch)
        if located is not None:
            starts = [s - 9 - _MSG_HEADER for _, s, _ in located.values()]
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
                    if all(self._walk_definitions(batch.buf, int(gap_from[g]), int(gap_to[g])) for g in gaps.tolist()):
                        return located
            elif self._walk_definitions(batch.buf, 0, len(batch.buf)):
                return located
        return self._walk_chunk(batch.buf)

    def _count(self, counts: dict[int, int]) -> None:
        info = self.info
        for cid, n in counts.items():
            if n == 0:
                continue
            info.channel_counts[cid] = info.channel_counts.get(cid, 0) + n
            if cid not in info.channels:
                info.unknown_channels[cid] = info.unknown_channels.get(cid, 0) + n

    def _finish_batch(self, batch: _ChunkBatch) -> _ChunkBatch:
        try:
            batch.located = self._locate(batch)
        except (ValueError, struct.error, UnicodeDecodeError) as err:
            raise _StopReadingError(batch.offset, f"damaged chunk record at byte {batch.offset}: {err}") from None
        self._count({cid: len(lt) for cid, (lt, _s, _e) in batch.located.items()})
        return batch

    def batches(self, part: int = 0, nparts: int = 1) -> Iterator[_ChunkBatch]:
        """Yield every readable chunk (and unchunked message) in file order, definitions registered first.

        With ``nparts > 1`` only every ``nparts``-th chunk (from ``part``) is
        decompressed and yielded, so that several processes can share one file;
        the others are framed and their messages counted from their message
        index (decompressed only when that index is missing or the summary
        did not already define every channel).
        """
        f = self._open()
        try:
            self._read_summary(f)
        except OSError as err:
            f.close()
            raise LogError(f"{self.path}: cannot read: {err.strerror or err}") from None
        pending: _ChunkBatch | None = None
        pending_index: dict[int, np.ndarray] = {}
        skipped: tuple[int, bytes] | None = None  # a chunk not ours: (offset, body), until its index is seen
        skipped_counts: dict[int, int] = {}
        ordinal = -1
        info = self.info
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
                    if opcode != Opcode.MESSAGE_INDEX:
                        if pending is not None:
                            pending.index = pending_index or None
                            done = self._finish_batch(pending)
                            pending, pending_index = None, {}
                            yield done
                        if skipped is not None:
                            self._finish_skipped(skipped, skipped_counts)
                            skipped, skipped_counts = None, {}
                    if opcode == Opcode.CHUNK:
                        ordinal += 1
                        info.chunks += 1
                        if ordinal % nparts == part:
                            chunk = _parse_chunk(body)
                            buf = _decompress(chunk, self.chunk_size_limit)
                            pending = _ChunkBatch(offset, buf, None)
                        else:
                            skipped = (offset, body)
                    elif opcode == Opcode.MESSAGE_INDEX:
                        arr = _message_index(body)
                        if arr is not None:
                            cid = struct.unpack_from("<H", body, 0)[0]
                            if pending is not None:
                                pending_index[cid] = arr
                            elif skipped is not None:
                                skipped_counts[cid] = skipped_counts.get(cid, 0) + len(arr)
                    elif opcode == Opcode.MESSAGE:
                        if len(body) < _MSG_HEADER:
                            raise ValueError("message record too short")
                        msg = Message.read(_stream(body), len(body))
                        self._count({msg.channel_id: 1})
                        if part == 0:
                            raw = struct.pack("<BQ", Opcode.MESSAGE, len(body)) + body
                            idx = np.array([[msg.log_time, 0]], dtype=np.uint64)
                            batch = _ChunkBatch(offset, raw, {msg.channel_id: idx})
                            batch.located = {
                                msg.channel_id: (
                                    np.array([msg.log_time], dtype=np.int64),
                                    np.array([9 + _MSG_HEADER], dtype=np.int64),
                                    np.array([len(raw)], dtype=np.int64),
                                )
                            }
                            yield batch
                    elif opcode in (Opcode.CHANNEL, Opcode.SCHEMA):
                        self._on_definition(opcode, body)
                    elif opcode == Opcode.METADATA:
                        self._on_metadata(body)
                    elif opcode == Opcode.ATTACHMENT:
                        self._on_attachment(body)
                    elif opcode == Opcode.DATA_END:
                        end = DataEnd.read(_stream(body))
                        if end.data_section_crc != 0:
                            info.checked.append("data section CRC")
                            if end.data_section_crc != self._data_crc:
                                info.problems.append("data section CRC mismatch (data corrupted)")
                    elif opcode == Opcode.FOOTER:
                        Footer.read(_stream(body))
                        info.complete = True
                    # Other summary-section records were read up front by _read_summary.
                except (LogError, _StopReadingError):
                    raise
                except Exception as err:  # any parse failure of one record = damaged file from here on
                    raise _StopReadingError(
                        offset, f"damaged {_opname(opcode)} record at byte {offset}: {err}"
                    ) from None
            if pending is not None:
                pending.index = pending_index or None
                done = self._finish_batch(pending)
                pending = None
                yield done
        except _StopReadingError as stop:
            info.truncated_at, info.problem = stop.offset, stop.reason
            if pending is not None:
                pending.index = None  # its index may be cut short: walk the chunk instead
                try:
                    done = self._finish_batch(pending)
                except _StopReadingError as damaged:
                    info.truncated_at, info.problem = damaged.offset, damaged.reason
                else:
                    yield done
        finally:
            f.close()
        if first and info.truncated:
            raise LogError(f"{self.path}: not a valid MCAP file: {info.problem}")
        if not info.truncated:
            self._cross_check()

    def _finish_skipped(self, skipped: tuple[int, bytes], counts: dict[int, int]) -> None:
        """A chunk another worker decodes: count its messages from its index, or walk it when that is not enough."""
        offset, body = skipped
        if counts and self._summary_read:
            self._count(counts)
            return
        try:
            buf = _decompress(_parse_chunk(body), self.chunk_size_limit)
            located = self._walk_chunk(buf)
        except (ValueError, struct.error, UnicodeDecodeError, zstandard.ZstdError) as err:
            raise _StopReadingError(offset, f"damaged chunk record at byte {offset}: {err}") from None
        self._count({cid: len(lt) for cid, (lt, _s, _e) in located.items()})

    def _cross_check(self) -> None:
        """Compare what was read with what the file and the recorder say it holds."""
        info = self.info
        for cid, n in sorted(info.unknown_channels.items()):
            info.problems.append(f"{n} messages on channel id {cid}, which no Channel record defines")
        stats = info.statistics
        if stats is not None and info.complete:
            info.checked.append("summary statistics")
            read_total = sum(info.channel_counts.values())
            if stats.message_count != read_total:
                info.problems.append(
                    f"read {read_total} of the {stats.message_count} messages the summary statistics count"
                    " (a chunk is zeroed, damaged or missing)"
                )
            for cid in sorted(set(stats.channel_message_counts) | set(info.channel_counts)):
                want, got = stats.channel_message_counts.get(cid, 0), info.channel_counts.get(cid, 0)
                if want != got:
                    topic = info.channels.get(cid, f"channel {cid}")
                    info.problems.append(f"{topic}: read {got} of {want} messages (summary statistics)")
            for what, want, got in (
                ("chunks", stats.chunk_count, info.chunks),
                ("metadata records", stats.metadata_count, info.metadata_count),
                ("attachments", stats.attachment_count, info.attachment_count),
            ):
                if want != got:
                    info.problems.append(f"read {got} of the {want} {what} the summary statistics count")
        rec = info.recorder
        if rec is not None and "written" in rec:
            try:
                written = int(rec["written"])
            except ValueError:
                info.problems.append(f"recorder metadata: 'written' is not a count ({rec['written']!r})")
            else:
                info.checked.append("recorder written count")
                # The recorder's own /recorder/stats messages are not in its `written` count.
                stats_ids = {cid for cid, topic in info.channels.items() if topic == RECORDER_STATS}
                got = sum(n for cid, n in info.channel_counts.items() if cid not in stats_ids)
                if got != written:
                    info.problems.append(
                        f"read {got} of the {written} messages the recorder wrote (a chunk is zeroed or missing)"
                    )
        if self._attachment_text is not None and info.config_yaml is not None:
            info.checked.append("config attachment = config metadata")
            if self._attachment_text != info.config_yaml:
                info.problems.append("config attachment and config metadata differ")


def _message_index(body: bytes) -> np.ndarray | None:
    """A MessageIndex record's (n, 2) [log_time, offset] entries, or None if it is malformed."""
    if len(body) < 6:
        return None
    _cid, nbytes = struct.unpack_from("<HI", body, 0)
    if nbytes % 16 != 0 or 6 + nbytes > len(body):
        return None
    return np.frombuffer(body, dtype="<u8", count=nbytes // 8, offset=6).reshape(-1, 2)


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
        if op == 0:
            raise _zero_filled("inside a chunk")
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
        if off.min() < 0 or off.max() + 9 + _MSG_HEADER > n or np.any(np.diff(off) <= 0):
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
        out[cid] = (log_time, off + 9 + _MSG_HEADER, end)
    return out


def locate_messages(batch: _ChunkBatch) -> Located:
    """Where each channel's messages lie in a chunk (found by ``LogReader.batches()`` as it registered them)."""
    if batch.located is not None:
        return batch.located
    rows: dict[int, list[tuple[int, int, int]]] = {}
    for cid, lt, s, e in walk_messages(batch.buf):
        rows.setdefault(cid, []).append((lt, s, e))
    out: Located = {}
    for cid, r in rows.items():
        a = np.array(r, dtype=np.int64).reshape(-1, 3)
        out[cid] = (a[:, 0], a[:, 1], a[:, 2])
    return out


def _decode_one(data: bytes) -> dict[str, Any]:
    try:
        obj = json.loads(data)
    except RecursionError:  # nesting past the interpreter's limit: undecodable input, like any bad JSON
        raise ValueError("message nests deeper than the JSON decoder allows") from None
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
    ``truncated_at``/``problem`` say whether and where that happened, and whose
    ``problems`` list integrity findings (messages on undefined channels
    included: they are not yielded, but counted there).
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
            for cid, lt, s, e in _in_file_order(locate_messages(batch)):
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


def _in_file_order(located: Located) -> list[tuple[int, int, int, int]]:
    rows = [
        (int(s), cid, int(lt), int(e))
        for cid, (lts, ss, es) in located.items()
        for lt, s, e in zip(lts.tolist(), ss.tolist(), es.tolist(), strict=True)
    ]
    rows.sort()
    return [(cid, lt, s, e) for s, cid, lt, e in rows]


def scan(path: str | Path, record_size_limit: int = RECORD_SIZE_LIMIT) -> LogInfo:
    """Read the whole file once for its metadata, per-topic counts and time span (no JSON decoding)."""
    reader = LogReader(path, record_size_limit)
    info = reader.info
    for batch in reader.batches():
        for cid, (lts, _s, _e) in locate_messages(batch).items():
            if len(lts) == 0:
                continue
            ti = info.topics.setdefault(info.channels.get(cid, f"<channel {cid}>"), TopicInfo())
            ti.count += len(lts)
            lo, hi = int(lts.min()), int(lts.max())
            ti.first_ns = lo if ti.first_ns is None else min(ti.first_ns, lo)
            ti.last_ns = hi if ti.last_ns is None else max(ti.last_ns, hi)
    return info
