"""Crash safety and reader tolerance: SIGKILL, truncation, damaged and non-MCAP files."""

from __future__ import annotations

import os
import select
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

from acrobot_hil.recorder import Recorder, RunMetadata, topics
from acrobot_hil.recorder.reader import LogError, LogReader, read_log, scan

_CHILD = r"""
import sys, time
from pathlib import Path
from acrobot_hil.recorder import Recorder, RunMetadata, topics
meta = RunMetadata.collect(command="crash-test")
rec = Recorder.open(Path(sys.argv[1]), meta, None, backend=sys.argv[2])
print(meta.start_ns, flush=True)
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
"""


def test_sigkill_loses_at_most_about_a_second(tmp_path: Path, recorder_backend: str) -> None:
    path = tmp_path / "killed.mcap"
    cmd = [sys.executable, "-c", _CHILD, str(path), recorder_backend]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 20.0)
        assert ready, "child did not start within 20 s"
        assert proc.stdout is not None
        start_ns = int(proc.stdout.readline())
        time.sleep(2.5)
        kill_ns = time.time_ns()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    assert proc.returncode == -signal.SIGKILL
    info_out: list = []
    states = [(lt, m) for tp, lt, m in read_log(path, topics=[topics.STATE], info_out=info_out)]
    info = info_out[0]
    assert info.truncated and not info.complete
    assert info.truncated_at is not None and 0 < info.truncated_at <= path.stat().st_size
    assert "truncated" in info.describe_truncation()
    last_ns = states[-1][0]
    assert kill_ns - last_ns < 1.2e9, f"lost {(kill_ns - last_ns) / 1e9:.2f} s of data"
    assert last_ns - start_ns > 1.0e9
    # What survived is intact and in order.
    cycles = [m["omega_p"] for _, m in states]
    assert cycles == [float(i) for i in range(1, len(cycles) + 1)]


def _good_log(path: Path, n: int = 3000) -> None:
    with Recorder.open(path, RunMetadata.collect(command="test"), None, flush_interval=0.05) as rec:
        for i in range(n):
            rec.log(topics.STATE, i * 1e-3, {"theta_p": float(i), "theta_a": 0.0, "omega_p": 0.0, "omega_a": 0.0})
            if i % 500 == 0:
                time.sleep(0.06)  # several chunks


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


def test_record_size_limit_stops_before_allocating(tmp_path: Path) -> None:
    src = tmp_path / "good.mcap"
    _good_log(src, n=100)
    data = bytearray(src.read_bytes())
    reader = LogReader(src)
    # Find the first chunk record by framing, then claim it is 1 TiB long.
    offset = 8
    while data[offset] != 0x06:
        offset += 9 + struct.unpack_from("<Q", data, offset + 1)[0]
    struct.pack_into("<Q", data, offset + 1, 1 << 40)
    bad = tmp_path / "huge.mcap"
    bad.write_bytes(bytes(data))
    info = scan(bad)
    assert info.truncated_at == offset
    assert "beyond the end of the file" in (info.problem or "")
    assert reader.record_size_limit < 1 << 40


def test_flipped_chunk_byte_is_detected_not_decoded(tmp_path: Path) -> None:
    src = tmp_path / "good.mcap"
    _good_log(src, n=200)
    data = bytearray(src.read_bytes())
    offset = 8
    while data[offset] != 0x06:
        offset += 9 + struct.unpack_from("<Q", data, offset + 1)[0]
    length = struct.unpack_from("<Q", data, offset + 1)[0]
    data[offset + 9 + length - 10] ^= 0x40  # inside the compressed payload
    bad = tmp_path / "flipped.mcap"
    bad.write_bytes(bytes(data))
    info = scan(bad)
    assert info.truncated_at == offset
    assert "damaged chunk record" in (info.problem or "")
