"""The walk of a chunk's records (acrobot_hil/recorder/mcaprecords.py): ``walk_chunk``, ``walk_messages``,
``walk_definitions`` and ``locate`` share one walker; each keeps its own contract on a good chunk and on a
damaged one. The chunks are built record by record in MCAP's framing (opcode, u64 length, body)."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from mcap.opcode import Opcode

from acrobot_hil.recorder.mcaprecords import (
    MSG_HEADER,
    ChunkBatch,
    Located,
    locate,
    locate_messages,
    walk_chunk,
    walk_definitions,
    walk_messages,
)


def record(op: int, body: bytes) -> bytes:
    return struct.pack("<BQ", op, len(body)) + body


def message(cid: int, log_time: int, data: bytes) -> bytes:
    return record(Opcode.MESSAGE, struct.pack("<HIQQ", cid, 0, log_time, log_time) + data)


SCHEMA = record(Opcode.SCHEMA, b"schema-body")
CHANNEL = record(Opcode.CHANNEL, b"channel-body")
RECORDS = [SCHEMA, CHANNEL, message(1, 10, b"{}"), message(2, 11, b'{"a":1}'), CHANNEL, message(1, 12, b"[]")]
CHUNK = b"".join(RECORDS)


def offset_of(k: int) -> int:
    return sum(len(r) for r in RECORDS[:k])


def expected() -> dict[int, list[tuple[int, int, int]]]:
    """Per channel (log_time, data_start, data_end), from the records as built."""
    out: dict[int, list[tuple[int, int, int]]] = {}
    for k, (cid, lt) in {2: (1, 10), 3: (2, 11), 5: (1, 12)}.items():
        start = offset_of(k) + 9 + MSG_HEADER
        out.setdefault(cid, []).append((lt, start, offset_of(k + 1)))
    return out


def as_rows(located: Located) -> dict[int, list[tuple[int, int, int]]]:
    return {cid: list(zip(lt.tolist(), s.tolist(), e.tolist(), strict=True)) for cid, (lt, s, e) in located.items()}


def test_a_good_chunk_walks_the_same_every_way() -> None:
    seen: list[tuple[int, bytes]] = []
    assert as_rows(walk_chunk(CHUNK, lambda op, body: seen.append((op, body)))) == expected()
    assert seen == [
        (Opcode.SCHEMA, b"schema-body"),
        (Opcode.CHANNEL, b"channel-body"),
        (Opcode.CHANNEL, b"channel-body"),
    ]
    assert as_rows(locate_messages(ChunkBatch(0, CHUNK, None))) == expected()
    walked = [(cid, lt, s, e) for cid, lt, s, e in walk_messages(CHUNK)]
    assert sorted(walked) == sorted((cid, lt, s, e) for cid, rows in expected().items() for lt, s, e in rows)
    assert CHUNK[walked[1][2] : walked[1][3]] == b'{"a":1}'


def true_index() -> dict[int, np.ndarray]:
    return {
        cid: np.array([[lt, s - 9 - MSG_HEADER] for lt, s, _e in rows], dtype=np.uint64)
        for cid, rows in expected().items()
    }


def test_locate_uses_a_true_index_and_walks_the_gaps_for_definitions() -> None:
    index = true_index()
    seen: list[int] = []
    assert as_rows(locate(ChunkBatch(0, CHUNK, index), lambda op, _b: seen.append(op))) == expected()
    assert seen == [Opcode.SCHEMA, Opcode.CHANNEL, Opcode.CHANNEL]
    # An index that leaves a message out: the gap holds a message, so the whole chunk is walked instead.
    short = {1: index[1]}
    assert as_rows(locate(ChunkBatch(0, CHUNK, short), lambda _op, _b: None)) == expected()


def test_walk_definitions_stops_at_a_message() -> None:
    seen: list[int] = []
    assert walk_definitions(CHUNK, 0, offset_of(2), lambda op, _b: seen.append(op)) is True
    assert seen == [Opcode.SCHEMA, Opcode.CHANNEL]
    seen.clear()
    assert walk_definitions(CHUNK, 0, len(CHUNK), lambda op, _b: seen.append(op)) is False
    assert seen == [Opcode.SCHEMA, Opcode.CHANNEL]  # nothing after the first message was handed on


@pytest.mark.parametrize("tail", [1, 8])
def test_a_tail_shorter_than_a_record_header(tail: int) -> None:
    buf = CHUNK + b"\x05" * tail
    with pytest.raises(ValueError, match="record header overruns its chunk"):
        walk_chunk(buf, lambda _op, _b: None)
    with pytest.raises(ValueError, match="record header overruns its chunk"):
        walk_definitions(buf, offset_of(len(RECORDS)), len(buf), lambda _op, _b: None)
    # walk_messages (and locate_messages through it) has always ended quietly there.
    assert len(list(walk_messages(buf))) == 3
    assert as_rows(locate_messages(ChunkBatch(0, buf, None))) == expected()


@pytest.mark.parametrize(
    ("damage", "reason"),
    [
        (b"\x00" * 32, "zero-filled data inside a chunk"),
        (struct.pack("<BQ", Opcode.CHANNEL, 1000) + b"x", "record overruns its chunk"),
        (record(Opcode.MESSAGE, b"\x01\x00" * 5), "message record too short"),
    ],
)
def test_damage_is_refused_by_every_walk(damage: bytes, reason: str) -> None:
    buf = CHUNK + damage
    with pytest.raises(ValueError, match=reason):
        walk_chunk(buf, lambda _op, _b: None)
    with pytest.raises(ValueError, match=reason):
        list(walk_messages(buf))
    with pytest.raises(ValueError, match=reason):
        walk_definitions(buf, offset_of(len(RECORDS)), len(buf), lambda _op, _b: None)


def test_locate_refuses_a_short_message_left_out_of_the_index() -> None:
    """The gap walk meets it first (and raises); before the one walker it sent locate to walk_chunk, which raised
    the same: the reader's outcome is one damaged-chunk reason either way."""
    buf = CHUNK + record(Opcode.MESSAGE, b"\x01\x00" * 5)
    with pytest.raises(ValueError, match="message record too short"):
        locate(ChunkBatch(0, buf, true_index()), lambda _op, _b: None)
