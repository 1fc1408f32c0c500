"""python-can's socketcan interface against a real kernel vcan: the transport every vcan test relies on."""

from __future__ import annotations

import subprocess
from typing import Any

import can
import pytest

pytestmark = pytest.mark.vcan

RECV_TIMEOUT = 5.0


def _bus(channel: str, **kwargs: Any) -> can.BusABC:
    return can.Bus(interface="socketcan", channel=channel, **kwargs)


def test_frames_round_trip_between_two_sockets(vcan_channel: str) -> None:
    sent = [
        can.Message(arbitration_id=0x080, is_extended_id=False, data=b""),  # SYNC without counter
        can.Message(arbitration_id=0x202, is_extended_id=False, data=bytes([0x0F, 0x00, 0xE8, 0x03])),
        can.Message(arbitration_id=0x1ABCDE01, is_extended_id=True, data=bytes(range(8))),
        can.Message(arbitration_id=0x702, is_extended_id=False, is_remote_frame=True, dlc=1),
        can.Message(arbitration_id=0x123, is_extended_id=False, is_fd=True, data=bytes(range(48))),
    ]
    with _bus(vcan_channel, fd=True) as tx, _bus(vcan_channel, fd=True) as rx:
        for msg in sent:
            tx.send(msg)
        got = [rx.recv(timeout=RECV_TIMEOUT) for _ in sent]
        # A socket does not hear its own frames unless asked to.
        assert tx.recv(timeout=0.2) is None
    assert all(m is not None for m in got)
    for want, have in zip(sent, got, strict=True):
        assert have is not None
        assert (have.arbitration_id, have.is_extended_id, have.is_remote_frame, have.is_fd) == (
            want.arbitration_id,
            want.is_extended_id,
            want.is_remote_frame,
            want.is_fd,
        )
        assert have.dlc == want.dlc
        if not want.is_remote_frame:
            assert bytes(have.data) == bytes(want.data)
        assert have.channel == vcan_channel
    stamps = [m.timestamp for m in got if m is not None]
    assert stamps == sorted(stamps)


def test_kernel_filters_drop_unmatched_ids(vcan_channel: str) -> None:
    # Only the drive's TPDO1 (0x180 + node 2) passes the kernel filter.
    with (
        _bus(vcan_channel) as tx,
        _bus(vcan_channel, can_filters=[{"can_id": 0x182, "can_mask": 0x7FF, "extended": False}]) as rx,
    ):
        for cob in (0x181, 0x183, 0x282, 0x182):
            tx.send(can.Message(arbitration_id=cob, is_extended_id=False, data=bytes([cob & 0xFF])))
        first = rx.recv(timeout=RECV_TIMEOUT)
        assert first is not None
        assert first.arbitration_id == 0x182
        assert bytes(first.data) == b"\x82"
        assert rx.recv(timeout=0.3) is None


def test_receive_own_messages_echoes_on_the_sender(vcan_channel: str) -> None:
    with _bus(vcan_channel, receive_own_messages=True) as bus:
        bus.send(can.Message(arbitration_id=0x77F, is_extended_id=False, data=b"\x05"))
        echo = bus.recv(timeout=RECV_TIMEOUT)
    assert echo is not None
    assert echo.arbitration_id == 0x77F
    assert bytes(echo.data) == b"\x05"


def test_send_on_a_downed_interface_raises(vcan_channel: str) -> None:
    with _bus(vcan_channel) as bus:
        down = subprocess.run(["ip", "link", "set", "down", "dev", vcan_channel], capture_output=True, timeout=10)
        if down.returncode != 0:
            pytest.skip(f"cannot set {vcan_channel} down (needs root): {down.stderr.decode().strip()}")
        try:
            with pytest.raises(can.CanOperationError):
                bus.send(can.Message(arbitration_id=0x100, is_extended_id=False, data=b"\x00"), timeout=1.0)
        finally:
            subprocess.run(["ip", "link", "set", "up", "dev", vcan_channel], check=True, timeout=10)


def test_opening_a_missing_interface_fails_cleanly(vcan_channel: str) -> None:
    # The fixture proves the kernel has SocketCAN, so the failure is about the name alone.
    missing = vcan_channel[:-1] + "q"
    # python-can 4.6 lets the bind()'s OSError through; other versions wrap it.
    with pytest.raises((can.CanInitializationError, OSError), match="No such device"):
        _bus(missing).shutdown()
