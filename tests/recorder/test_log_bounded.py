"""Bounded work on crafted ~8 KB files: every log command finishes at once, with a one-line error or a truncation note.

The limits are pytest-timeout's (a hang fails the test), never wall-clock asserts.
"""

from __future__ import annotations

import struct
from pathlib import Path

import pytest
import zstandard
from typer.testing import CliRunner

from acrobot_hil.cli.app import app
from acrobot_hil.config import AcrobotConfig
from acrobot_hil.recorder import Recorder, RunMetadata, topics
from acrobot_hil.recorder.reader import MAGIC, scan

KIB = 1024


def _record(op: int, body: bytes) -> bytes:
    return struct.pack("<BQ", op, len(body)) + body


def _header() -> bytes:
    body = struct.pack("<I", 0) + struct.pack("<I", 5) + b"craft"  # profile "", library "craft"
    return _record(0x01, body)


def _chunk(data: bytes, uncompressed_size: int, compression: str) -> bytes:
    body = struct.pack("<QQQI", 0, 0, uncompressed_size, 0)  # no CRC: nothing else catches the zeros
    body += struct.pack("<I", len(compression)) + compression.encode()
    body += struct.pack("<Q", len(data)) + data
    return _record(0x06, body)


@pytest.fixture(scope="module")
def zeros_256mib() -> bytes:
    # 256 MiB of zeros compresses to ~8 KB with zstd: the whole file stays that small.
    return zstandard.ZstdCompressor(level=19).compress(bytes(256 << 20))


def _zero_bomb(tmp_path: Path, compressed: bytes) -> Path:
    path = tmp_path / "bomb.mcap"
    path.write_bytes(MAGIC + _header() + _chunk(compressed, 256 << 20, "zstd"))
    assert path.stat().st_size < 9 * KIB
    return path


def _zeros_in_a_chunk(tmp_path: Path) -> Path:
    """1 MiB of zeros, decompressed within every limit: the walk inside the chunk must end at once."""
    path = tmp_path / "zchunk.mcap"
    data = zstandard.ZstdCompressor().compress(bytes(1 << 20))
    path.write_bytes(MAGIC + _header() + _chunk(data, 1 << 20, "zstd"))
    return path


def _zero_tail(tmp_path: Path) -> Path:
    """The first records of a real log (header, definitions, metadata), then zeros up to 8 KB."""
    good = tmp_path / "good.mcap"
    with Recorder.open(good, RunMetadata.collect(command="run"), AcrobotConfig()) as rec:
        rec.log(topics.STATE, 0.0, {"theta_p": 0.0, "theta_a": 0.0, "omega_p": 0.0, "omega_a": 0.0})
    data = good.read_bytes()
    pos = len(MAGIC)  # keep whole records only, up to 4 KB: what a preallocated file holds after a crash
    while pos + 9 <= len(data):
        nxt = pos + 9 + struct.unpack_from("<Q", data, pos + 1)[0]
        if nxt > 4 * KIB:
            break
        pos = nxt
    head = data[:pos]
    path = tmp_path / "tail.mcap"
    path.write_bytes(head + bytes(8 * KIB - len(head)))
    return path


def _invoke(*args: str) -> tuple[int, str]:
    res = CliRunner().invoke(app, list(args))
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
    assert "Traceback" not in res.output
    return res.exit_code, res.output


def _commands(path: Path, tmp_path: Path) -> None:
    for command in (["audit"], ["analyze", "--no-plots", "--out", str(tmp_path / "an")]):
        code, out = _invoke(*command, str(path))
        lines = [line for line in out.splitlines() if line.strip()]
        assert code == 2 and len(lines) == 1 and lines[0].startswith("error: "), out
    code, out = _invoke("log", "info", str(path))
    assert code in (0, 2), out
    assert ", complete" not in out
    if code == 0:
        assert "truncated at byte" in out.splitlines()[0]
    code, out = _invoke("log", "recover", str(path), str(tmp_path / "fixed.mcap"))
    assert code in (0, 2), out
    if code == 0:
        assert "input stopped at byte" in out


@pytest.mark.timeout(30)
def test_chunk_declaring_256_mib_of_zeros(tmp_path: Path, zeros_256mib: bytes) -> None:
    path = _zero_bomb(tmp_path, zeros_256mib)
    info = scan(path)
    assert info.truncated_at == len(MAGIC) + len(_header())
    assert "more than 1000x" in (info.problem or "")
    _commands(path, tmp_path)


@pytest.mark.timeout(30)
def test_zeros_inside_a_chunk(tmp_path: Path) -> None:
    path = _zeros_in_a_chunk(tmp_path)
    info = scan(path)
    assert info.truncated and "zero-filled" in (info.problem or "")
    _commands(path, tmp_path)


@pytest.mark.timeout(30)
def test_zero_filled_tail_after_a_real_header(tmp_path: Path) -> None:
    path = _zero_tail(tmp_path)
    info = scan(path)
    assert info.truncated and "zero-filled" in (info.problem or "")
    _commands(path, tmp_path)
