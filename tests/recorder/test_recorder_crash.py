"""Crash safety and reader tolerance: SIGKILL, truncation, damaged and non-MCAP files."""

from __future__ import annotations

import os
import select
import signal
import struct
import sys
import time
from pathlib import Path

import pytest
from conftest import child, wait_exited

from acrobot_hil.recorder import Recorder, RunMetadata, topics
from acrobot_hil.recorder.reader import RECORD_SIZE_LIMIT, LogError, LogReader, read_log, scan

_CHILD = r"""
import mmap, struct, sys, time
from pathlib import Path
from acrobot_hil.recorder import Recorder, RunMetadata, topics
meta = RunMetadata.collect(command="crash-test")
rec = Recorder.open(Path(sys.argv[1]), meta, None, backend=sys.argv[2])
with open(sys.argv[3], "r+b") as f:
    progress = mmap.mmap(f.fileno(), 16)  # the last cycle logged and its t, for the test to read after the kill
print(meta.start_ns, getattr(rec, "writer_pid", 0), flush=True)
t0 = time.monotonic()
i = 0
while i < 60000:
    i += 1
    deadline = t0 + i * 1e-3
    delay = deadline - time.monotonic()
    if delay > 0:
        time.sleep(delay)
    t = time.monotonic() - t0
    rec.log(topics.STATE, t, {"theta_p": t, "theta_a": 0.0, "omega_p": float(i), "omega_a": 0.0})
    rec.log(topics.COMMAND, t, {"tau_a": 1.0, "tau_raw": 1.0})
    rec.log(topics.LOOP_TIMING, t, {"cycle": i, "wakeup_jitter": 0.0, "sync_to_rpdo": 0.0, "deadline_miss": False})
    struct.pack_into("<qd", progress, 0, i, t)
"""


def test_sigkill_loses_at_most_about_a_second(tmp_path: Path, recorder_backend: str) -> None:
    # Loss is counted against what the child had logged when it died (its own progress word), not against
    # the wall clock: a loaded host may stall the child, which loses nothing. The writer process saves
    # every record in the ring; the writer thread dies with the child and loses what it had not flushed
    # (flush_interval 0.5 s of log time; 2 s allowed).
    path = tmp_path / "killed.mcap"
    progress = tmp_path / "progress"
    progress.write_bytes(bytes(16))
    cmd = [sys.executable, "-c", _CHILD, str(path), recorder_backend, str(progress)]
    with child(cmd) as proc:
        ready, _, _ = select.select([proc.stdout], [], [], 60.0)
        assert ready, "child did not start within 60 s"
        assert proc.stdout is not None
        start_ns, writer_pid = (int(x) for x in proc.stdout.readline().split())
        deadline = time.monotonic() + 120.0
        while struct.unpack("<qd", progress.read_bytes())[1] < 2.5 and time.monotonic() < deadline:
            time.sleep(0.1)  # 2.5 s of the child's own log time, however long that takes here
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    logged, t_logged = struct.unpack("<qd", progress.read_bytes())
    assert t_logged >= 2.5
    if writer_pid:  # the writer process outlives the child for a moment: let it finish the file
        assert wait_exited(writer_pid, 60.0), "writer process outlived its parent by a minute"
    info_out: list = []
    states = [(lt, m) for tp, lt, m in read_log(path, topics=[topics.STATE], info_out=info_out)]
    info = info_out[0]
    assert info.truncated and not info.complete
    assert info.truncated_at is not None and 0 < info.truncated_at <= path.stat().st_size
    assert "truncated" in info.describe_truncation()
    # What survived is intact and in order.
    cycles = [m["omega_p"] for _, m in states]
    assert cycles == [float(i) for i in range(1, len(cycles) + 1)]
    if recorder_backend == "process":
        # The progress word is written after the cycle's records, so the file may hold one cycle more.
        assert logged <= len(cycles) <= logged + 1, f"logged {logged} cycles, {len(cycles)} in the file"
    else:
        lost = t_logged - states[-1][1]["theta_p"]
        assert lost < 2.0, f"lost {lost:.2f} s of log time"
        assert (states[-1][0] - start_ns) / 1e9 > 0.5


def _good_log(path: Path, n: int = 3000) -> None:
    # Small chunks: several of them whatever the machine's load does to the flush timing.
    with Recorder.open(path, RunMetadata.collect(command="test"), None, chunk_size=16 << 10) as rec:
        for i in range(n):
            rec.log(topics.STATE, i * 1e-3, {"theta_p": float(i), "theta_a": 0.0, "omega_p": 0.0, "omega_a": 0.0})


def test_every_truncation_reads_a_clean_prefix(tmp_path: Path) -> None:
    src = tmp_path / "good.mcap"
    _good_log(src)
    data = src.read_bytes()
    full = [m["theta_p"] for _, _, m in read_log(src, topics=[topics.STATE])]
    assert len(full) == 3000
    cut = tmp_path / "cut.mcap"
    seen_partial = False
    for size in range(9, len(data), max(1, len(data) // 41)):
        cut.write_bytes(data[:size])
        info_out: list = []
        try:
            got = [m["theta_p"] for _, _, m in read_log(cut, topics=[topics.STATE], info_out=info_out)]
        except LogError as err:
            assert "\n" not in str(err)
            continue
        assert info_out[0].truncated
        assert got == full[: len(got)]
        seen_partial = seen_partial or 0 < len(got) < len(full)
    assert seen_partial


@pytest.mark.parametrize(
    ("content", "expect"),
    [
        (b"", "empty file"),
        (b"hello, this is not a log\n" * 10, "not an MCAP file"),
        (b"\x89MCAP0", "truncated within the MCAP magic"),
        (b"\x89MCAP0\r\n", "not a valid MCAP file"),
        (b"\x89MCAP0\r\n" + struct.pack("<BQ", 2, 0), "not a valid MCAP file"),
    ],
)
def test_unreadable_files_raise_one_line(tmp_path: Path, content: bytes, expect: str) -> None:
    path = tmp_path / "bad.mcap"
    path.write_bytes(content)
    with pytest.raises(LogError) as err:
        scan(path)
    assert expect in str(err.value)
    assert "\n" not in str(err.value)


def _first_chunk(data: bytes | bytearray) -> int:
    offset = 8
    while data[offset] != 0x06:
        offset += 9 + struct.unpack_from("<Q", data, offset + 1)[0]
    return offset


def test_record_size_limit_stops_before_allocating(tmp_path: Path) -> None:
    src = tmp_path / "good.mcap"
    _good_log(src, n=100)
    data = bytearray(src.read_bytes())
    offset = _first_chunk(data)
    length = struct.unpack_from("<Q", data, offset + 1)[0]
    # A record inside the file but longer than the limit: the size-limit branch itself, not the end-of-file one.
    limit = length - 1
    info = scan(src, record_size_limit=limit)
    assert info.truncated_at == offset
    assert info.problem == f"record at byte {offset} is {length} bytes, over the {limit} limit"
    assert LogReader(src).record_size_limit == RECORD_SIZE_LIMIT and length <= RECORD_SIZE_LIMIT
    assert scan(src).complete  # the same file reads in full under the default limit
    # A claimed length beyond the end of the file (1 TiB) is refused with its own reason, before any read.
    struct.pack_into("<Q", data, offset + 1, 1 << 40)
    bad = tmp_path / "huge.mcap"
    bad.write_bytes(bytes(data))
    info = scan(bad)
    assert info.truncated_at == offset
    assert info.problem == f"record at byte {offset} claims {1 << 40} bytes, beyond the end of the file"


def test_flipped_chunk_byte_is_detected_not_decoded(tmp_path: Path) -> None:
    src = tmp_path / "good.mcap"
    _good_log(src, n=200)
    data = bytearray(src.read_bytes())
    offset = _first_chunk(data)
    length = struct.unpack_from("<Q", data, offset + 1)[0]
    data[offset + 9 + length - 10] ^= 0x40  # inside the compressed payload
    bad = tmp_path / "flipped.mcap"
    bad.write_bytes(bytes(data))
    info = scan(bad)
    assert info.truncated_at == offset
    assert "damaged chunk record" in (info.problem or "")
