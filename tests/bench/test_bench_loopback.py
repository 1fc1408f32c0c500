"""The benchmark's plain socket-backed bus (bench/loopback_bus.py's ``LoopbackBus``): frames cross intact, a
frame that arrives in pieces is kept until it is whole, a timeout returns nothing, and a closed peer is an
error rather than an endless wait. The wired variant's timing is tested in test_bench_wire_link.py.

No assertion depends on timing: a receive is either of bytes already written or of nothing at all."""

from __future__ import annotations

import socket
from collections.abc import Iterator

import can
import pytest
from bench_support import load

loopback_bus = load("loopback_bus")


@pytest.fixture
def pair() -> Iterator[tuple[can.BusABC, can.BusABC]]:
    sa, sb = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
    a = loopback_bus.LoopbackBus("a", sa)
    b = loopback_bus.LoopbackBus("b", sb)
    try:
        yield a, b
    finally:
        a.shutdown()
        b.shutdown()


def key(msg: can.Message | None) -> tuple[int, bool, int, bytes]:
    assert msg is not None
    return msg.arbitration_id, msg.is_extended_id, msg.dlc, bytes(msg.data)


def test_frames_cross_intact_both_ways(pair: tuple[can.BusABC, can.BusABC]) -> None:
    a, b = pair
    std = can.Message(arbitration_id=0x181, data=b"\x01\x02\x03", is_extended_id=False)
    ext = can.Message(arbitration_id=0x1ABCDEF0, data=bytes(range(8)), is_extended_id=True)
    empty = can.Message(arbitration_id=0x80, data=b"", is_extended_id=False)
    a.send(std)
    a.send_many([ext, empty])  # type: ignore[attr-defined]
    assert [key(b.recv(timeout=5.0)) for _ in range(3)] == [key(std), key(ext), key(empty)]
    b.send(std)
    assert key(a.recv(timeout=5.0)) == key(std)


def test_nothing_sent_times_out_with_nothing(pair: tuple[can.BusABC, can.BusABC]) -> None:
    _, b = pair
    assert b.recv(timeout=0.0) is None
    assert b.recv(timeout=0.01) is None


def test_a_frame_in_pieces_is_kept_until_whole(pair: tuple[can.BusABC, can.BusABC]) -> None:
    a, b = pair
    msg = can.Message(arbitration_id=0x201, data=b"\xaa\xbb\xcc\xdd", is_extended_id=False)
    raw = loopback_bus.LoopbackBus._pack(msg)
    a._sock.sendall(raw[:5])  # type: ignore[attr-defined]
    assert b.recv(timeout=0.0) is None  # 5 of 13 bytes: no frame yet
    a._sock.sendall(raw[5:] + raw[:2])  # type: ignore[attr-defined]  # the rest, and the start of a second
    assert key(b.recv(timeout=5.0)) == key(msg)
    assert b.recv(timeout=0.0) is None  # 2 bytes of the second frame: still nothing
    a._sock.sendall(raw[2:])  # type: ignore[attr-defined]
    assert key(b.recv(timeout=5.0)) == key(msg)


def test_a_buffered_frame_is_handed_out_even_with_no_time_left(pair: tuple[can.BusABC, can.BusABC]) -> None:
    a, b = pair
    first = can.Message(arbitration_id=0x181, data=b"\x01", is_extended_id=False)
    second = can.Message(arbitration_id=0x182, data=b"\x02", is_extended_id=False)
    a.send_many([first, second])  # type: ignore[attr-defined]  # one sendall: both frames in one recv
    assert key(b.recv(timeout=5.0)) == key(first)
    assert key(b.recv(timeout=0.0)) == key(second)


@pytest.mark.parametrize("wired", [False, True])
def test_a_closed_peer_is_an_error_not_a_wait(wired: bool) -> None:
    sa, sb = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
    bus = loopback_bus.WiredLoopbackBus("b", sb) if wired else loopback_bus.LoopbackBus("b", sb)
    try:
        sa.sendall(b"\x00" * 3)  # a frame cut short, then the peer goes
        sa.close()
        with pytest.raises(can.CanOperationError, match="peer closed"):
            bus.recv(timeout=None)
    finally:
        bus.shutdown()
