"""Rewrite a truncated or damaged log into a valid, indexed MCAP file (`acrobot-hil log recover`)."""

from __future__ import annotations

import os
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from mcap.opcode import Opcode
from mcap.writer import CompressionType, Writer

from acrobot_hil.recorder.reader import LogError, LogReader

RECOVERED_METADATA_NAME = "recovered"


@dataclass
class RecoverResult:
    messages: int
    truncated_at: int | None
    problem: str | None
    complete: bool


def _messages(buf: bytes) -> Iterator[tuple[int, int, int, int, bytes]]:
    """(channel_id, sequence, log_time, publish_time, data) of each message record in a chunk."""
    pos, end = 0, len(buf)
    while pos + 9 <= end:
        op, ln = struct.unpack_from("<BQ", buf, pos)
        body = pos + 9
        nxt = body + ln
        if nxt > end:
            raise ValueError("record overruns its chunk")
        if op == Opcode.MESSAGE and ln >= 22:
            cid, seq, log_time, pub = struct.unpack_from("<HIQQ", buf, body)
            yield cid, seq, log_time, pub, buf[body + 22 : nxt]
        pos = nxt


def recover(src: Path, dst: Path) -> RecoverResult:
    """Copy every readable record of ``src`` into a new, finished MCAP file ``dst``."""
    if Path(src).resolve() == Path(dst).resolve():
        raise LogError(f"{dst}: refusing to overwrite the input file")
    reader = LogReader(src)
    tmp = dst.with_name(dst.name + ".partial")
    n = 0
    try:
        with open(tmp, "wb") as f:
            w = Writer(f, compression=CompressionType.ZSTD)
            w.start(profile="", library="acrobot-hil log recover")
            schema_ids: dict[int, int] = {}
            channel_ids: dict[int, int] = {}
            n_meta = n_att = 0
            for batch in reader.batches():
                for rec in reader.metadata_records[n_meta:]:
                    w.add_metadata(rec.name, dict(rec.metadata))
                n_meta = len(reader.metadata_records)
                for att in reader.attachment_records[n_att:]:
                    w.add_attachment(att.create_time, att.log_time, att.name, att.media_type, att.data)
                n_att = len(reader.attachment_records)
                for sid, schema in reader.schemas.items():
                    if sid not in schema_ids:
                        schema_ids[sid] = w.register_schema(schema.name, schema.encoding, schema.data)
                for cid, ch in reader.channel_records.items():
                    if cid not in channel_ids:
                        channel_ids[cid] = w.register_channel(
                            ch.topic, ch.message_encoding, schema_ids.get(ch.schema_id, 0), dict(ch.metadata)
                        )
                try:
                    for cid, seq, log_time, pub, data in _messages(batch.buf):
                        if cid in channel_ids:
                            w.add_message(channel_ids[cid], log_time, data, pub, seq)
                            n += 1
                except ValueError as err:
                    reader.info.truncated_at = batch.offset
                    reader.info.problem = f"damaged chunk at byte {batch.offset}: {err}"
                    break
            for rec in reader.metadata_records[n_meta:]:
                w.add_metadata(rec.name, dict(rec.metadata))
            info = reader.info
            w.add_metadata(
                RECOVERED_METADATA_NAME,
                {
                    "source": str(src),
                    "truncated_at": "" if info.truncated_at is None else str(info.truncated_at),
                    "problem": info.problem or "",
                    "messages": str(n),
                },
            )
            w.finish()  # type: ignore[no-untyped-call]
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, dst)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise LogError(f"{dst}: cannot write: {err.strerror or err}") from None
    finally:
        if tmp.exists():
            tmp.unlink()
    return RecoverResult(n, reader.info.truncated_at, reader.info.problem, reader.info.complete)
