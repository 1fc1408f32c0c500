"""The wire-timed virtual bus on a manual clock: delivery times, arbitration, queues, closing."""

from __future__ import annotations

import itertools
import threading

import can
import pytest

from acrobot_hil.bus import TransportError, open_transport
from acrobot_hil.bus.wire import frame_bits
from acrobot_hil.bus.wirebus import ManualWireClock, WireBus

_names = itertools.count()


def channel() -> str:
    return f"test-wire-{next(_names)}"


def msg(ident: int, data: bytes = b"", extended: bool = False) -> can.Message:
    return can.Message(arbitration_id=ident, data=data, is_extended_id=extended)


@pytest.fixture
def nodes() -> object:
    made: list[WireBus] = []

    def make(n: int, bitrate: float = 1e6, **kw: object) -> tuple[ManualWireClock, list[WireBus]]:
        clock = ManualWireClock(10.0)
        ch = channel()
        buses = [WireBus(ch, bitrate, clock=clock, **kw) for _ in range(n)]  # type: ignore[arg-type]
        made.extend(buses)
        return clock, buses

    yield make
    for b in made:
        b.shutdown()


def test_delivery_time_is_frame_bits_over_bitrate(nodes) -> None:  # type: ignore[no-untyped-def]
    clock, (a, b) = nodes(2, bitrate=500_000)
    data = bytes([0x37, 0x02, 0x10, 0x00, 0x00, 0x00, 0xE8, 0x03])
    a.send(msg(0x182, data))
    a.send(msg(0x080))
    got = b.recv(1.0)
    assert got is not None and got.arbitration_id == 0x182 and bytes(got.data) == data
    # Delivered at the end of its EOF: the frame's bits without the interframe space.
    first = 10.0 + frame_bits(0x182, data, ifs=False) / 500_000
    assert clock.now() == pytest.approx(first, abs=1e-12)
    assert got.timestamp == pytest.approx(first, abs=1e-12)
    # The next frame starts after the interframe space, back to back.
    got = b.recv(1.0)
    assert got is not None and got.arbitration_id == 0x080
    second = 10.0 + (frame_bits(0x182, data) + frame_bits(0x080, ifs=False)) / 500_000
    assert got.timestamp == pytest.approx(second, abs=1e-12)
    assert b.recv(0.0) is None and a.recv(0.0) is None  # the sender does not hear itself
    assert a.sent_bits == frame_bits(0x182, data) + frame_bits(0x080)


def test_nothing_before_its_time(nodes) -> None:  # type: ignore[no-untyped-def]
    clock, (a, b) = nodes(2)
    a.send(msg(0x100, b"\x01\x02"))
    clock.advance(frame_bits(0x100, b"\x01\x02", ifs=False) * 1e-6 - 1e-7)
    assert b.recv(0.0) is None
    clock.advance(2e-7)
    assert b.recv(0.0) is not None


def test_lowest_id_wins_when_the_bus_frees(nodes) -> None:  # type: ignore[no-untyped-def]
    clock, (a, b, c, rx) = nodes(4)
    a.send(msg(0x300, b"\x01"))  # alone on an idle bus: it starts at once
    clock.advance(5e-6)  # it is on the wire now; these arrive during it
    b.send(msg(0x200, b"\x02"))
    c.send(msg(0x100, b"\x03"))
    a.send(msg(0x050))  # behind 0x300 in a's FIFO
    order = []
    while (m := rx.recv(1.0)) is not None:
        order.append((m.arbitration_id, m.timestamp))
        if len(order) == 4:
            break
    assert [i for i, _ in order] == [0x300, 0x050, 0x100, 0x200]
    t = 10.0
    expected = []
    for ident, data in ((0x300, b"\x01"), (0x050, b""), (0x100, b"\x03"), (0x200, b"\x02")):
        expected.append(t + frame_bits(ident, data, ifs=False) * 1e-6)
        t += frame_bits(ident, data) * 1e-6
    assert [ts for _, ts in order] == pytest.approx(expected, abs=1e-12)


def test_fifo_node_keeps_its_order_priority_node_does_not(nodes) -> None:  # type: ignore[no-untyped-def]
    _, (fifo, rx) = nodes(2)
    for ident in (0x300, 0x200, 0x100):
        fifo.send(msg(ident))
    assert [rx.recv(1.0).arbitration_id for _ in range(3)] == [0x300, 0x200, 0x100]  # type: ignore[union-attr]
    clock = ManualWireClock()
    ch = channel()
    prio, rx2 = WireBus(ch, 1e6, clock=clock, tx_queue="priority"), WireBus(ch, 1e6, clock=clock)
    try:
        for ident in (0x300, 0x200, 0x100):  # queued at one instant: lowest id first
            prio.send(msg(ident))
        assert [rx2.recv(1.0).arbitration_id for _ in range(3)] == [0x100, 0x200, 0x300]  # type: ignore[union-attr]
        prio.send(msg(0x300))
        clock.advance(10e-6)  # past the last interframe space: 0x300 was alone on the idle bus and has started
        prio.send(msg(0x200))
        prio.send(msg(0x100))
        assert [rx2.recv(1.0).arbitration_id for _ in range(3)] == [0x300, 0x100, 0x200]  # type: ignore[union-attr]
    finally:
        prio.shutdown()
        rx2.shutdown()


def test_standard_beats_extended_with_the_same_base_id(nodes) -> None:  # type: ignore[no-untyped-def]
    clock, (a, b, c, rx) = nodes(4)
    a.send(msg(0x7FF))
    clock.advance(5e-6)  # 0x7FF has the bus while the contenders queue
    b.send(msg(0x123 << 18, b"\x01", extended=True))
    a.send(msg(0x123, b"\x01"))
    c.send(msg((0x122 << 18) | 0x3FFFF, extended=True))  # a lower base id wins whatever follows it
    ids = [rx.recv(1.0).arbitration_id for _ in range(4)]  # type: ignore[union-attr]
    assert ids == [0x7FF, (0x122 << 18) | 0x3FFFF, 0x123, 0x123 << 18]


def test_queues_are_bounded(nodes) -> None:  # type: ignore[no-untyped-def]
    _, (a, slow, reader) = nodes(3, tx_queue_size=4, rx_queue_size=3)
    for i in range(4):
        a.send(msg(0x100 + i))
    with pytest.raises(can.CanOperationError, match="transmit queue full"):
        a.send(msg(0x200))
    got = [reader.recv(1.0) for _ in range(4)]
    assert [m.arbitration_id for m in got] == [0x100, 0x101, 0x102, 0x103]  # type: ignore[union-attr]
    # The node that never read lost its oldest frame and nobody waited for it.
    assert slow.rx_overruns == 1
    assert [slow.recv(0.0).arbitration_id for _ in range(3)] == [0x101, 0x102, 0x103]  # type: ignore[union-attr]


def test_receivers_get_their_own_copies(nodes) -> None:  # type: ignore[no-untyped-def]
    _, (a, b, c) = nodes(3)
    sent = msg(0x181, b"\x01\x02")
    a.send(sent)
    sent.data[0] = 0xFF  # a sender that reuses its message object must not change a queued frame
    mb, mc = b.recv(1.0), c.recv(1.0)
    assert mb is not None and mc is not None and mb is not mc
    assert bytes(mb.data) == bytes(mc.data) == b"\x01\x02"


def test_shutdown_wakes_a_blocked_receiver() -> None:
    ch = channel()
    a, b = WireBus(ch, 1e6), WireBus(ch, 1e6)
    result: list[object] = []

    def wait() -> None:
        try:
            result.append(b.recv(30.0))
        except can.CanOperationError as err:
            result.append(err)

    t = threading.Thread(target=wait)
    t.start()
    try:
        b.shutdown()
        t.join(10.0)  # far below the 30 s receive timeout
        assert not t.is_alive()
        assert isinstance(result[0], can.CanOperationError)
        a.send(msg(0x100))  # the remaining node still works
    finally:
        a.shutdown()
        b.shutdown()


def test_wall_clock_delivery_in_order() -> None:
    # The monotonic clock: order and content only (no timing assertion on a shared machine).
    ch = channel()
    a, b = WireBus(ch, 1e6), WireBus(ch, 1e6)
    try:
        for i in range(5):
            a.send(msg(0x180 + i, bytes([i])))
        got = [b.recv(5.0) for _ in range(5)]
        assert [m.arbitration_id for m in got] == [0x180 + i for i in range(5)]  # type: ignore[union-attr]
        stamps = [m.timestamp for m in got]  # type: ignore[union-attr]
        assert all(t2 - t1 >= frame_bits(0x180, b"\x00") * 1e-6 * 0.5 for t1, t2 in itertools.pairwise(stamps))
    finally:
        a.shutdown()
        b.shutdown()


def test_bad_use_is_refused(nodes) -> None:  # type: ignore[no-untyped-def]
    clock, (a,) = nodes(1)
    with pytest.raises(ValueError, match="runs at"):
        WireBus(a.medium.channel, 500_000, clock=clock)
    with pytest.raises(can.CanOperationError):
        a.send(can.Message(arbitration_id=1, data=bytes(12), is_fd=True))
    for bad in (0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError):
            WireBus(channel(), bad)
    with pytest.raises(ValueError):
        WireBus(channel(), 1e6, tx_queue="lifo")
    a.shutdown()
    with pytest.raises(can.CanOperationError):
        a.send(msg(0x100))
    with pytest.raises(RuntimeError, match="forever"):
        b = WireBus(channel(), 1e6, clock=ManualWireClock())
        try:
            b.recv(None)
        finally:
            b.shutdown()


def test_open_transport_and_python_can_interface() -> None:
    ch = channel()
    t1 = open_transport("acrobot-wire", ch, 250_000)
    # Through python-can's own lookup (the package's can.interface entry point).
    bus = can.Bus(interface="acrobot-wire", channel=ch, bitrate=250_000)
    try:
        t1.send(msg(0x080))
        got = bus.recv(5.0)
        assert got is not None and got.arbitration_id == 0x080
        with pytest.raises(TransportError, match=r"acrobot-wire.*runs at"):
            open_transport("acrobot-wire", ch, 125_000)
    finally:
        t1.close()
        bus.shutdown()


def test_spinning_clock_delivers_in_order() -> None:
    ch = channel()
    a, b = WireBus(ch, 1e6, spin=0.001), WireBus(ch, 1e6)
    try:
        assert a.medium.clock.spin == 0.001  # type: ignore[attr-defined]
        for i in range(3):
            a.send(msg(0x300 - i, bytes([i])))
        assert [b.recv(5.0).arbitration_id for _ in range(3)] == [0x300, 0x2FF, 0x2FE]  # type: ignore[union-attr]
    finally:
        a.shutdown()
        b.shutdown()
    with pytest.raises(TransportError, match="spin"):
        open_transport("acrobot-wire", channel(), 1_000_000, spin=1.0)


def test_frames_queued_before_shutdown_still_go_out(nodes) -> None:  # type: ignore[no-untyped-def]
    _, (a, b) = nodes(2)
    a.send(msg(0x602, b"\x2b\x72\x60\x00\x10\x27\x00\x00"))
    a.send(msg(0x603))
    a.shutdown()  # a client that writes once and leaves
    assert [b.recv(1.0).arbitration_id for _ in range(2)] == [0x602, 0x603]  # type: ignore[union-attr]
    assert b.recv(0.0) is None
    assert b.medium.ports == [b._port]  # the closed node left with its last frame
