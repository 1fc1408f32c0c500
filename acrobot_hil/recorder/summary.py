"""The summary section of an MCAP file, read first (from the footer) so that every channel is known before
any chunk: its Schema and Channel records and its Statistics record, CRC-checked where the CRC is set.

A file without a footer (truncated) or with a summary over ``SUMMARY_SIZE_LIMIT`` has none here: it is
read from the front only. Damage is a line in ``LogInfo.problems``, never an exception.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from typing import BinaryIO

from mcap.opcode import Opcode
from mcap.records import Statistics

from acrobot_hil.recorder.loginfo import LogInfo
from acrobot_hil.recorder.mcaprecords import FOOTER_RECORD, MAGIC, SUMMARY_SIZE_LIMIT, record_stream, zero_filled

__all__ = ["Summary", "read_summary"]


@dataclass(frozen=True)
class Summary:
    start: int  # byte offset of the summary section
    definitions: list[tuple[int, bytes]]  # (opcode, body) of its Schema and Channel records, in order
    statistics: Statistics | None


def read_summary(f: BinaryIO, info: LogInfo) -> Summary | None:
    """The summary section of the open file ``f`` (left at the first record after the magic), or None."""
    size = info.size
    if size < len(MAGIC) * 2 + FOOTER_RECORD:
        return None
    f.seek(size - len(MAGIC) - FOOTER_RECORD)
    tail = f.read(FOOTER_RECORD + len(MAGIC))
    f.seek(len(MAGIC))
    if tail[-8:] != MAGIC or tail[0] != Opcode.FOOTER or struct.unpack_from("<Q", tail, 1)[0] != 20:
        return None  # no footer at the end: a truncated file, read from the front only
    summary_start, _summary_offset_start, summary_crc = struct.unpack_from("<QQI", tail, 9)
    footer_at = size - len(MAGIC) - FOOTER_RECORD
    if summary_start == 0:
        return None
    if not len(MAGIC) < summary_start <= footer_at:
        info.problems.append(f"footer's summary_start {summary_start} lies outside the file")
        return None
    if footer_at - summary_start > SUMMARY_SIZE_LIMIT:
        return None
    f.seek(summary_start)
    summary = f.read(footer_at - summary_start)
    f.seek(len(MAGIC))
    if summary_crc != 0:
        info.checked.append("summary CRC")
        if zlib.crc32(tail[: 1 + 8 + 8 + 8], zlib.crc32(summary)) != summary_crc:
            info.problems.append("summary section CRC mismatch (summary corrupted)")
            return None
    pos = 0
    defs: list[tuple[int, bytes]] = []
    stats: Statistics | None = None
    try:
        while pos < len(summary):
            if pos + 9 > len(summary):
                raise ValueError("record header runs past the summary")
            op, ln = struct.unpack_from("<BQ", summary, pos)
            if op == 0:
                raise zero_filled("in the summary")
            if pos + 9 + ln > len(summary):
                raise ValueError("record runs past the summary")
            body = summary[pos + 9 : pos + 9 + ln]
            if op in (Opcode.SCHEMA, Opcode.CHANNEL):
                defs.append((op, body))
            elif op == Opcode.STATISTICS:
                stats = Statistics.read(record_stream(body))
            pos += 9 + ln
    except (ValueError, struct.error, UnicodeDecodeError) as err:
        info.problems.append(f"summary section at byte {summary_start} is damaged: {err}")
        return None
    return Summary(summary_start, defs, stats)
