"""Rewrite a truncated or damaged log into a valid, indexed MCAP file (`acrobot-hil log recover`).

The output is written to a new temporary file in the destination's folder, created with
O_CREAT|O_EXCL|O_NOFOLLOW (``tempfile.mkstemp``), and renamed over the destination with
``os.replace``: a planted symlink (``DST.partial`` or ``DST`` itself) is never followed, its target
never written; a symlink at ``DST`` is replaced by the file, not written through.
"""

from __future__ import annotations

import os
import struct
import tempfile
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
    problems: list[str]
    unknown_channel_messages: int = 0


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
    src, dst = Path(src), Path(dst)
    if dst.exists() and src.resolve() == dst.resolve():
        raise LogError(f"{dst}: refusing to overwrite the input file")
    reader = LogReader(src)
    folder = dst.parent if str(dst.parent) else Path(".")
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{dst.name}.", suffix=".partial", dir=folder)
    except OSError as err:
        raise LogError(f"{dst}: cannot write: {err.strerror or err}") from None
    tmp = Path(tmp_name)
    n = unknown = 0
    try:
        with os.fdopen(fd, "wb") as f:
            mask = os.umask(0)  # mkstemp creates 0600; the log gets the mode a plain create would give it
            os.umask(mask)
            os.fchmod(f.fileno(), 0o666 & ~mask)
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
                        else:
                            unknown += 1  # also in reader.info.problems: no Channel record defines it
                except ValueError as err:
                    reader.info.truncated_at = batch.offset
                    reader.info.problem = f"damaged chunk at byte {batch.offset}: {err}"
                    break
            for rec in reader.metadata_records[n_meta:]:
                w.add_metadata(rec.name, dict(rec.metadata))
            for att in reader.attachment_records[n_att:]:
                w.add_attachment(att.create_time, att.log_time, att.name, att.media_type, att.data)
            info = reader.info
            w.add_metadata(
                RECOVERED_METADATA_NAME,
                {
                    "source": str(src),
                    "truncated_at": "" if info.truncated_at is None else str(info.truncated_at),
                    "problem": info.problem or "",
                    "problems": "; ".join(info.problems),
                    "messages": str(n),
                },
            )
            w.finish()  # type: ignore[no-untyped-call]
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, dst)  # renames over a symlink at dst; never writes through one
    except OSError as err:
        raise LogError(f"{dst}: cannot write: {err.strerror or err}") from None
    finally:
        tmp.unlink(missing_ok=True)
    info = reader.info
    return RecoverResult(n, info.truncated_at, info.problem, info.complete, list(info.problems), unknown)
