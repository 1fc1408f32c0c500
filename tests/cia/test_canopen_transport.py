"""Transport over real python-can virtual buses, taps, and one-line open errors."""

from __future__ import annotations

import itertools

import can
import pytest

from acrobot_hil.bus import CanTransport, TransportError, open_transport

_ids = itertools.count()


def test_send_recv_and_taps_see_both_directions() -> None:
    ch = f"tp-test-{next(_ids)}"
    a = open_transport("virtual", ch)
    b = open_transport("virtual", ch, bitrate=500_000)
    seen: list[tuple[int, str]] = []

    def bad_tap(msg: can.Message, direction: str) -> None:
        raise RuntimeError("tap bug")

    a.add_tap(lambda m, d: seen.append((m.arbitration_id, d)))
    a.add_tap(bad_tap)
    try:
        a.send(can.Message(arbitration_id=0x123, data=b"\x01", is_extended_id=False))
        got = b.recv(1.0)
        assert got is not None and got.arbitration_id == 0x123
        b.send(can.Message(arbitration_id=0x456, data=b"", is_extended_id=False))
        assert a.recv(1.0) is not None
        assert a.recv(0.0) is None
        assert seen == [(0x123, "tx"), (0x456, "rx")]
        assert a.tap_errors == 2
    finally:
        a.close()
        b.close()
    assert a.closed


def test_open_errors_are_one_line() -> None:
    with pytest.raises(TransportError, match="udp_multicast is not allowed"):
        open_transport("udp_multicast", "x")
    with pytest.raises(TransportError) as err:
        open_transport("no_such_interface", "x")
    assert "\n" not in str(err.value) and "no_such_interface" in str(err.value)


def test_wraps_an_existing_bus_without_owning_it() -> None:
    bus = can.Bus(interface="virtual", channel=f"tp-test-{next(_ids)}")
    t = CanTransport(bus, owns_bus=False)
    t.close()
    bus.send(can.Message(arbitration_id=1, data=b"", is_extended_id=False))  # still open
    bus.shutdown()
