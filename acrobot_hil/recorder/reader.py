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

import json
import os
import struct
import zlib
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import zstandard
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, DataEnd, Footer, Header, Message, Metadata, Schema

from acrobot_hil.recorder.loginfo import LogError, LogInfo, TopicInfo, cross_check, record_metadata
from acrobot_hil.recorder.mcaprecords import (
    CHUNK_SIZE_LIMIT,
    MAGIC,
    MAX_COMPRESSION_RATIO,
    MSG_HEADER,
    RECORD_SIZE_LIMIT,
    ChunkBatch,
    StopReadingError,
    decompress,
    in_file_order,
    locate,
    locate_messages,
    message_index,
    opname,
    parse_chunk,
    record_stream,
    walk_chunk,
    walk_messages,
    zero_filled,
)
from acrobot_hil.recorder.metadata import (
    CONFIG_ATTACHMENT_NAME,
)
from acrobot_hil.recorder.summary import read_summary

# Re-exported: callers read logs through this module.
__all__ = [
    "CHUNK_SIZE_LIMIT",
    "MAGIC",
    "MAX_COMPRESSION_RATIO",
    "RECORD_SIZE_LIMIT",
    "LogError",
    "LogInfo",
    "LogReader",
    "TopicInfo",
    "decode_one",
    "locate_messages",
    "read_log",
    "scan",
    "walk_messages",
]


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
        """Top-level (offset, opcode, body); raises StopReadingError where the file ends early or is damaged."""
        size = self.info.size
        offset = len(MAGIC)
        crc = zlib.crc32(MAGIC)
        while True:
            head = f.read(9)
            if len(head) < 9:
                raise StopReadingError(
                    offset, "file ends inside a record header" if head else "file ends without a footer"
                )
            opcode, length = struct.unpack("<BQ", head)
            if opcode == 0:
                raise StopReadingError(offset, str(zero_filled(f"at byte {offset}")))
            if offset + 9 + length > size:
                raise StopReadingError(
                    offset, f"record at byte {offset} claims {length} bytes, beyond the end of the file"
                )
            if length > self.record_size_limit:
                raise StopReadingError(
                    offset, f"record at byte {offset} is {length} bytes, over the {self.record_size_limit} limit"
                )
            body = f.read(length)
            if len(body) < length:
                raise StopReadingError(offset, f"file ends inside a record ({len(body)} of {length} bytes)")
            # DataEnd's CRC covers the magic and every record before it.
            self._data_crc = crc
            crc = zlib.crc32(body, zlib.crc32(head, crc))
            yield offset, opcode, body
            offset += 9 + length
            if opcode == Opcode.FOOTER:
                if f.read(8) != MAGIC:
                    raise StopReadingError(offset, "closing magic missing after the footer")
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
        found = read_summary(f, self.info)
        if found is None:
            return
        info = self.info
        try:
            for op, body in found.definitions:
                self._on_definition(op, body)
        except (ValueError, struct.error, UnicodeDecodeError) as err:
            info.problems.append(f"summary section at byte {found.start} is damaged: {err}")
            return
        info.statistics = found.statistics
        # Only a summary that repeats the channels lets a worker skip other workers' chunks unopened.
        self._summary_read = any(op == Opcode.CHANNEL for op, _body in found.definitions)

    # -- record handling ----------------------------------------------------------------

    def _on_metadata(self, body: bytes) -> None:
        rec = Metadata.read(record_stream(body))
        self.metadata_records.append(rec)
        record_metadata(self.info, rec)

    def _on_attachment(self, body: bytes) -> None:
        stream = record_stream(body)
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
            self._on_channel(Channel.read(record_stream(body)))
        else:
            schema = Schema.read(record_stream(body))
            self.schemas[schema.id] = schema

    def _count(self, counts: dict[int, int]) -> None:
        info = self.info
        for cid, n in counts.items():
            if n == 0:
                continue
            info.channel_counts[cid] = info.channel_counts.get(cid, 0) + n
            if cid not in info.channels:
                info.unknown_channels[cid] = info.unknown_channels.get(cid, 0) + n

    def _finish_batch(self, batch: ChunkBatch) -> ChunkBatch:
        try:
            batch.located = locate(batch, self._on_definition)
        except (ValueError, struct.error, UnicodeDecodeError) as err:
            raise StopReadingError(batch.offset, f"damaged chunk record at byte {batch.offset}: {err}") from None
        self._count({cid: len(lt) for cid, (lt, _s, _e) in batch.located.items()})
        return batch

    def batches(self, part: int = 0, nparts: int = 1) -> Iterator[ChunkBatch]:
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
        pending: ChunkBatch | None = None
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
                        Header.read(record_stream(body))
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
                            chunk = parse_chunk(body)
                            buf = decompress(chunk, self.chunk_size_limit)
                            pending = ChunkBatch(offset, buf, None)
                        else:
                            skipped = (offset, body)
                    elif opcode == Opcode.MESSAGE_INDEX:
                        arr = message_index(body)
                        if arr is not None:
                            cid = struct.unpack_from("<H", body, 0)[0]
                            if pending is not None:
                                pending_index[cid] = arr
                            elif skipped is not None:
                                skipped_counts[cid] = skipped_counts.get(cid, 0) + len(arr)
                    elif opcode == Opcode.MESSAGE:
                        if len(body) < MSG_HEADER:
                            raise ValueError("message record too short")
                        msg = Message.read(record_stream(body), len(body))
                        self._count({msg.channel_id: 1})
                        if part == 0:
                            raw = struct.pack("<BQ", Opcode.MESSAGE, len(body)) + body
                            idx = np.array([[msg.log_time, 0]], dtype=np.uint64)
                            batch = ChunkBatch(offset, raw, {msg.channel_id: idx})
                            batch.located = {
                                msg.channel_id: (
                                    np.array([msg.log_time], dtype=np.int64),
                                    np.array([9 + MSG_HEADER], dtype=np.int64),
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
                        end = DataEnd.read(record_stream(body))
                        if end.data_section_crc != 0:
                            info.checked.append("data section CRC")
                            if end.data_section_crc != self._data_crc:
                                info.problems.append("data section CRC mismatch (data corrupted)")
                    elif opcode == Opcode.FOOTER:
                        Footer.read(record_stream(body))
                        info.complete = True
                    # Other summary-section records were read up front by _read_summary.
                except (LogError, StopReadingError):
                    raise
                except Exception as err:  # any parse failure of one record = damaged file from here on
                    raise StopReadingError(offset, f"damaged {opname(opcode)} record at byte {offset}: {err}") from None
            if pending is not None:
                pending.index = pending_index or None
                done = self._finish_batch(pending)
                pending = None
                yield done
        except StopReadingError as stop:
            info.truncated_at, info.problem = stop.offset, stop.reason
            if pending is not None:
                pending.index = None  # its index may be cut short: walk the chunk instead
                try:
                    done = self._finish_batch(pending)
                except StopReadingError as damaged:
                    info.truncated_at, info.problem = damaged.offset, damaged.reason
                else:
                    yield done
        finally:
            f.close()
        if first and info.truncated:
            raise LogError(f"{self.path}: not a valid MCAP file: {info.problem}")
        if not info.truncated:
            cross_check(self.info, self._attachment_text)

    def _finish_skipped(self, skipped: tuple[int, bytes], counts: dict[int, int]) -> None:
        """A chunk another worker decodes: count its messages from its index, or walk it when that is not enough."""
        offset, body = skipped
        if counts and self._summary_read:
            self._count(counts)
            return
        try:
            buf = decompress(parse_chunk(body), self.chunk_size_limit)
            located = walk_chunk(buf, self._on_definition)
        except (ValueError, struct.error, UnicodeDecodeError, zstandard.ZstdError) as err:
            raise StopReadingError(offset, f"damaged chunk record at byte {offset}: {err}") from None
        self._count({cid: len(lt) for cid, (lt, _s, _e) in located.items()})


def decode_one(data: bytes) -> dict[str, Any]:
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
            for cid, lt, s, e in in_file_order(locate_messages(batch)):
                topic = info.channels.get(cid)
                if topic is None or (wanted is not None and topic not in wanted):
                    continue
                if reader.channel_encoding.get(cid) != "json":
                    info.skipped_encodings.add(reader.channel_encoding.get(cid, "?"))
                    continue
                decoded.append((topic, lt, decode_one(batch.buf[s:e])))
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
        for cid, (lts, _s, _e) in locate_messages(batch).items():
            if len(lts) == 0:
                continue
            ti = info.topics.setdefault(info.channels.get(cid, f"<channel {cid}>"), TopicInfo())
            ti.count += len(lts)
            lo, hi = int(lts.min()), int(lts.max())
            ti.first_ns = lo if ti.first_ns is None else min(ti.first_ns, lo)
            ti.last_ns = hi if ti.last_ns is None else max(ti.last_ns, hi)
    return info
