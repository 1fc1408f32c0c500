"""``Recorder.open``: its file keywords (``writer.FileOptions``: flush_interval, fsync, chunk_size, compression)
reach the file whichever backend writes it (conftest runs this against both), and a bad request is refused
before any file is made. The chunks are read with the reference mcap reader's record stream, not ours."""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.records import Chunk
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType

from acrobot_hil.recorder import Recorder, RunMetadata, topics, writer
from acrobot_hil.recorder.reader import read_log


def _log(path: Path, **file: object) -> list[Chunk]:
    with Recorder.open(path, RunMetadata.collect(command="test"), None, **file) as rec:  # type: ignore[arg-type]
        for i in range(400):
            rec.log(topics.COMMAND, i * 1e-3, {"tau_a": 0.25 * i, "tau_raw": 0.0})
    assert [m["tau_a"] for _t, _lt, m in read_log(path, [topics.COMMAND])] == [0.25 * i for i in range(400)]
    with path.open("rb") as f:
        return [r for r in StreamReader(f, emit_chunks=True, validate_crcs=True).records if isinstance(r, Chunk)]


@pytest.mark.parametrize(("compression", "name"), [(CompressionType.NONE, ""), (CompressionType.LZ4, "lz4")])
def test_the_compression_asked_for_is_the_chunks(tmp_path: Path, compression: CompressionType, name: str) -> None:
    chunks = _log(tmp_path / "c.mcap", compression=compression, flush_interval=3600.0)
    assert chunks and {c.compression for c in chunks} == {name}


def test_the_default_is_zstd_and_one_chunk_for_a_short_log(tmp_path: Path) -> None:
    chunks = _log(tmp_path / "d.mcap", flush_interval=3600.0)  # no flush before close: chunk_size decides
    assert writer.FileOptions().chunk_size == 1 << 20
    assert [c.compression for c in chunks] == ["zstd"]


def test_a_small_chunk_size_cuts_the_log_into_chunks(tmp_path: Path) -> None:
    # ~40 B per record: 400 records are ~16 KiB, so 2 KiB chunks make several of them, whatever the flushes do.
    chunks = _log(tmp_path / "s.mcap", chunk_size=2048, flush_interval=3600.0)
    assert len(chunks) >= 4


@pytest.mark.parametrize(
    ("bad", "reason"),
    [({"queue_size": 0}, "queue_size must be at least 1"), ({"backend": "disk"}, "unknown recorder backend 'disk'")],
)
def test_open_refuses_before_any_file_is_made(tmp_path: Path, bad: dict[str, object], reason: str) -> None:
    path = tmp_path / "never.mcap"
    with pytest.raises(ValueError, match=reason):
        Recorder.open(path, RunMetadata.collect(command="test"), None, **bad)  # type: ignore[arg-type]
    assert not path.exists()
