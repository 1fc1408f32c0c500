"""The multi-process column reader returns exactly what the single-process one does, damage included."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from acrobot_hil.recorder import Recorder, RunMetadata, topics
from acrobot_hil.recorder.columns import read_columns

WANT = {topics.STATE: ["theta_p", "omega_a"], topics.COMMAND: ["tau_a"]}


def _log(path: Path) -> Path:
    # Small chunks: several of them whatever the machine's load does to the flush timing.
    with Recorder.open(path, RunMetadata.collect(command="test"), None, chunk_size=32 << 10) as rec:
        for i in range(4000):
            rec.log(topics.STATE, i * 1e-3, {"theta_p": float(i), "theta_a": 0.0, "omega_p": 0.0, "omega_a": -float(i)})
            rec.log(topics.COMMAND, i * 1e-3, {"tau_a": 0.5 * i, "tau_raw": 0.0})
    return path


def _chunk_offsets(data: bytes) -> list[int]:
    out, offset = [], 8
    while offset + 9 <= len(data):
        op, ln = struct.unpack_from("<BQ", data, offset)
        if op == 0x06:
            out.append(offset)
        if op == 0x02:
            break
        offset += 9 + ln
    return out


def test_two_workers_equal_one(tmp_path: Path) -> None:
    path = _log(tmp_path / "a.mcap")
    one, info1 = read_columns(path, WANT, workers=1)
    two, info2 = read_columns(path, WANT, workers=2)
    assert len(_chunk_offsets(path.read_bytes())) >= 4
    for topic in WANT:
        assert np.array_equal(one[topic].log_time, two[topic].log_time)
        for name in WANT[topic]:
            assert np.array_equal(one[topic][name], two[topic][name])
    assert one[topics.STATE]["theta_p"].tolist() == [float(i) for i in range(4000)]
    assert info1.complete and info2.complete and not info2.truncated


def test_damage_found_by_either_worker_cuts_the_result_there(tmp_path: Path) -> None:
    path = _log(tmp_path / "a.mcap")
    data = bytearray(path.read_bytes())
    chunks = _chunk_offsets(bytes(data))
    victim = chunks[2]
    ln = struct.unpack_from("<Q", data, victim + 1)[0]
    data[victim + 9 + ln - 5] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    for workers in (1, 2, 3):
        cols, info = read_columns(bad, WANT, workers=workers)
        assert info.truncated_at == victim, workers
        theta = cols[topics.STATE]["theta_p"]
        assert theta.tolist() == [float(i) for i in range(len(theta))]
        assert 0 < len(theta) < 4000
