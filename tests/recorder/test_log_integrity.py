"""Integrity: a zeroed chunk, counts against the summary and the recorder, CRCs, undefined channels.

Every damaged file must make `log info` stop saying "complete" and `audit` exit 2 with one line.
"""

from __future__ import annotations

import json
import struct
import zlib
from pathlib import Path

from mcap.writer import Writer
from typer.testing import CliRunner

from acrobot_hil.cli.app import app
from acrobot_hil.config import AcrobotConfig, dump_config
from acrobot_hil.recorder import Recorder, RunMetadata, topics
from acrobot_hil.recorder.reader import MAGIC, read_log, scan

CFG = AcrobotConfig()
STATE = {"theta_p": 0.0, "theta_a": 0.0, "omega_p": 0.0, "omega_a": 0.0}


def _records(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, opcode, length) of every top-level record, by framing."""
    out, pos = [], len(MAGIC)
    while pos + 9 <= len(data) - len(MAGIC):
        op, ln = struct.unpack_from("<BQ", data, pos)
        out.append((pos, op, ln))
        pos += 9 + ln
    return out


def _recorder_log(path: Path, cycles: int = 1009) -> Path:
    """A run log in many small chunks (the recorder's own file format)."""
    with Recorder.open(path, RunMetadata.collect(command="run"), CFG, chunk_size=4096) as rec:
        for i in range(cycles):
            rec.log(topics.STATE, i * 1e-3, dict(STATE, theta_p=i * 1e-4))
            rec.log(topics.COMMAND, i * 1e-3, {"tau_a": 0.0, "tau_raw": 0.0})
    return path


def _writer_log(path: Path, n: int = 200, recorder_written: int | None = None, enable_data_crcs: bool = False) -> None:
    """A small log from mcap.Writer (summary with CRC and statistics)."""
    meta = RunMetadata.collect(command="sim")
    with open(path, "wb") as f:
        w = Writer(f, enable_data_crcs=enable_data_crcs)
        w.start()
        w.add_metadata("run", meta.to_mcap())
        w.add_metadata("config", {"format": "yaml", "yaml": dump_config(CFG)})
        ids = {}
        for topic in (topics.STATE, topics.COMMAND):
            ids[topic] = w.register_channel(topic, "json", w.register_schema(topic, "jsonschema", b"{}"))
        for i in range(n):
            t = meta.start_ns + i * 1_000_000
            w.add_message(ids[topics.STATE], t, json.dumps(STATE).encode(), t)
            w.add_message(ids[topics.COMMAND], t, b'{"tau_a":0.0,"tau_raw":0.0}', t)
        if recorder_written is not None:
            w.add_metadata("recorder", {"written": str(recorder_written), "dropped": "0"})
        w.finish()


def _info_line(path: Path) -> str:
    res = CliRunner().invoke(app, ["log", "info", str(path)])
    assert res.exit_code == 0, res.output
    return res.stdout.splitlines()[0]


def _audit_fails_in_one_line(path: Path, needle: str) -> None:
    res = CliRunner().invoke(app, ["audit", str(path)])
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert res.exit_code == 2 and len(lines) == 1 and lines[0].startswith("error: "), res.output
    assert needle in lines[0], lines[0]


def test_clean_files_are_complete(tmp_path: Path) -> None:
    src = _recorder_log(tmp_path / "run.mcap")
    info = scan(src)
    assert info.verified, info.problems
    assert {"summary CRC", "summary statistics", "recorder written count", "attachment CRC"} <= set(info.checked)
    assert _info_line(src).endswith(", complete")
    other = tmp_path / "writer.mcap"
    _writer_log(other, recorder_written=400)
    assert scan(other).verified


def test_zeroed_chunk_is_not_read_as_an_empty_chunk(tmp_path: Path) -> None:
    src = _recorder_log(tmp_path / "run.mcap")
    data = bytearray(src.read_bytes())
    chunks = [(pos, ln) for pos, op, ln in _records(bytes(data)) if op == 0x06]
    assert len(chunks) >= 4
    pos, ln = chunks[len(chunks) // 2]
    data[pos + 9 : pos + 9 + ln] = bytes(ln)  # the body zeroed, framing intact
    bad = tmp_path / "zeroed.mcap"
    bad.write_bytes(bytes(data))
    info = scan(bad)
    assert info.truncated_at == pos and "zero-filled" in (info.problem or "")
    assert not info.verified
    assert "complete" not in _info_line(bad)
    _audit_fails_in_one_line(bad, "truncated at byte")


def test_counts_are_checked_against_the_summary_statistics(tmp_path: Path) -> None:
    src = tmp_path / "w.mcap"
    _writer_log(src)
    data = bytearray(src.read_bytes())
    stats = next(pos for pos, op, _ln in _records(bytes(data)) if op == 0x0B)
    body = stats + 9
    (count,) = struct.unpack_from("<Q", data, body)
    struct.pack_into("<Q", data, body, count + 556)  # the summary claims more than the data holds
    struct.pack_into("<I", data, len(data) - len(MAGIC) - 4, 0)  # summary CRC unset: the counts alone must catch it
    bad = tmp_path / "more.mcap"
    bad.write_bytes(bytes(data))
    info = scan(bad)
    assert not info.truncated and info.complete and not info.verified
    assert any(f"read {count} of the {count + 556} messages the summary statistics count" in p for p in info.problems)
    assert "NOT intact" in _info_line(bad)
    _audit_fails_in_one_line(bad, "summary statistics")


def test_summary_crc_mismatch(tmp_path: Path) -> None:
    src = tmp_path / "w.mcap"
    _writer_log(src)
    data = bytearray(src.read_bytes())
    stats = next(pos for pos, op, _ln in _records(bytes(data)) if op == 0x0B)
    data[stats + 9] ^= 0x01
    bad = tmp_path / "crc.mcap"
    bad.write_bytes(bytes(data))
    info = scan(bad)
    assert "summary section CRC mismatch (summary corrupted)" in info.problems
    _audit_fails_in_one_line(bad, "summary section CRC mismatch")


def test_recorder_written_count_must_match(tmp_path: Path) -> None:
    src = tmp_path / "w.mcap"
    _writer_log(src, n=200, recorder_written=407)
    info = scan(src)
    assert "read 400 of the 407 messages the recorder wrote (a chunk is zeroed or missing)" in info.problems
    _audit_fails_in_one_line(src, "of the 407 messages the recorder wrote")


def test_attachment_crc_is_checked(tmp_path: Path) -> None:
    src = _recorder_log(tmp_path / "run.mcap", cycles=50)
    data = bytearray(src.read_bytes())
    att = next(pos for pos, op, _ln in _records(bytes(data)) if op == 0x09)
    where = data.index(b"plant:", att)  # inside the attachment's YAML text
    data[where] ^= 0x20
    bad = tmp_path / "att.mcap"
    bad.write_bytes(bytes(data))
    info = scan(bad)
    assert "attachment 'config.yaml': CRC mismatch (corrupted)" in info.problems
    _audit_fails_in_one_line(bad, "CRC mismatch")


def test_config_attachment_must_equal_the_config_metadata(tmp_path: Path) -> None:
    path = tmp_path / "att.mcap"
    meta = RunMetadata.collect(command="sim")
    text = dump_config(CFG)
    other = dump_config(AcrobotConfig.model_validate({"limits": {"torque": 1.0}}))
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        w.add_metadata("run", meta.to_mcap())
        w.add_metadata("config", {"format": "yaml", "yaml": text, "crc32": f"{zlib.crc32(text.encode()):08x}"})
        w.add_attachment(meta.start_ns, meta.start_ns, "config.yaml", "application/yaml", other.encode())
        cid = w.register_channel(topics.STATE, "json", w.register_schema("s", "jsonschema", b"{}"))
        w.add_message(cid, meta.start_ns, json.dumps(STATE).encode(), meta.start_ns)
        w.finish()
    assert "config attachment and config metadata differ" in scan(path).problems


def test_data_section_crc_is_checked_where_set(tmp_path: Path) -> None:
    src = tmp_path / "w.mcap"
    _writer_log(src, enable_data_crcs=True)
    assert "data section CRC" in scan(src).checked and scan(src).verified
    data = bytearray(src.read_bytes())
    meta = next(pos for pos, op, _ln in _records(bytes(data)) if op == 0x0C)
    where = data.index(b"git_commit", meta)  # metadata has no CRC of its own
    data[where] ^= 0x20
    bad = tmp_path / "data.mcap"
    bad.write_bytes(bytes(data))
    assert "data section CRC mismatch (data corrupted)" in scan(bad).problems
    _audit_fails_in_one_line(bad, "data section CRC mismatch")


def test_message_on_an_undefined_channel_is_counted_not_skipped(tmp_path: Path) -> None:
    path = tmp_path / "unknown.mcap"
    meta = RunMetadata.collect(command="sim")
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        w.add_metadata("run", meta.to_mcap())
        w.add_metadata("config", {"format": "yaml", "yaml": dump_config(CFG)})
        cid = w.register_channel(topics.STATE, "json", w.register_schema("s", "jsonschema", b"{}"))
        cmd = w.register_channel(topics.COMMAND, "json", w.register_schema("c", "jsonschema", b"{}"))
        for i in range(100):
            t = meta.start_ns + i * 1_000_000
            w.add_message(cid, t, json.dumps(STATE).encode(), t)
            w.add_message(cmd, t, b'{"tau_a":0.0}', t)
            w.add_message(99, t, b"{}", t)  # no Channel record defines id 99
        w.finish()
    info_out: list = []
    got = list(read_log(path, info_out=info_out))
    assert len(got) == 200
    assert "100 messages on channel id 99, which no Channel record defines" in info_out[0].problems
    _audit_fails_in_one_line(path, "channel id 99")


def test_parallel_column_reads_cross_check_every_chunk(tmp_path: Path) -> None:
    """Workers decode every n-th chunk but count the others from their index: the cross-checks still see all."""
    from acrobot_hil.recorder.columns import read_columns

    src = _recorder_log(tmp_path / "run.mcap")
    cols, info = read_columns(src, {topics.STATE: ["theta_p"]}, workers=2)
    assert info.verified, info.problems
    assert len(cols[topics.STATE]) == 1009
    data = bytearray(src.read_bytes())
    stats = next(pos for pos, op, _ln in _records(bytes(data)) if op == 0x0B)
    (count,) = struct.unpack_from("<Q", data, stats + 9)
    struct.pack_into("<Q", data, stats + 9, count + 1)
    struct.pack_into("<I", data, len(data) - len(MAGIC) - 4, 0)
    bad = tmp_path / "more.mcap"
    bad.write_bytes(bytes(data))
    _, info = read_columns(bad, {topics.STATE: ["theta_p"]}, workers=2)
    assert any("summary statistics" in p for p in info.problems)
