"""Malformed and unexpected frames: each gets the CANopen reaction (abort, EMCY, or ignored) and is counted."""

from __future__ import annotations

import random

import can
from fwsim_rig import DRIVE, ENCODER, Rig, by_id, emcy_codes, tpdo1

from acrobot_hil.cia import EmcyCode, NmtCommand, SdoAbortCode, State, sdo


def test_rpdo_with_wrong_dlc(rig: Rig) -> None:
    rig.enable()
    rig.rpdo(0x0F, 100)
    rig.sync()
    rig.raw(0x202, b"\x0f\x00\x10")  # 3 bytes, mapping needs 4
    frames = rig.take()
    assert emcy_codes(frames) == [EmcyCode.PDO_LENGTH]
    rig.advance(0.011)
    rig.raw(0x202, b"\x0f\x00\x10\x00\x00")  # 5 bytes
    assert emcy_codes(rig.take()) == [EmcyCode.PDO_LENGTH_EXCEEDED]
    assert rig.emu.drive.counters.malformed == 2
    rig.sync()
    assert rig.emu.drive.demand == 10.0  # neither frame was applied
    assert rig.emu.drive.state is State.OPERATION_ENABLED


def test_sync_with_wrong_length(rig: Rig) -> None:
    rig.nmt(NmtCommand.START)
    rig.raw(0x080, b"\x01\x02")
    frames = rig.take()
    assert EmcyCode.SYNC_LENGTH in emcy_codes(frames) and EmcyCode.SYNC_LENGTH in emcy_codes(frames, ENCODER)
    assert not by_id(frames, 0x182)  # not treated as a SYNC
    rig.advance(0.011)
    frames = rig.sync(counter=5)  # counter present although 0x1019 = 0: EMCY, still a SYNC
    assert EmcyCode.SYNC_LENGTH in emcy_codes(frames) and by_id(frames, 0x182)
    assert rig.emu.counters.malformed == 2


def test_nmt_unknown_ids_sdo_short_rtr_extended(rig: Rig) -> None:
    rig.raw(0x000, b"\x01")  # NMT with DLC 1
    assert rig.emu.drive.nmt_state.name == "PRE_OPERATIONAL"
    rig.raw(0x000, b"\x33\x00")  # unknown NMT command
    rig.raw(0x7A5, b"\x00")  # outside the predefined set
    rig.raw(0x302, b"\x00\x00")  # drive RPDO2: not configured
    rig.raw(0x123, b"", is_extended_id=True)
    rig.send(can.Message(arbitration_id=0x602, is_remote_frame=True, dlc=8, is_extended_id=False))
    rig.raw(0x705, b"\x05")  # heartbeat of some other node: normal traffic
    frames = rig.take()
    assert frames == []  # ignored silently
    c = rig.emu.counters
    assert (c.malformed, c.unknown_cob_id, c.foreign) == (3, 2, 1)
    assert rig.emu.drive.counters.unknown_cob_id == 1
    rig.raw(0x602, b"\x40\x00\x10\x00")  # SDO with DLC 4
    resp = by_id(rig.take(), 0x582)
    abort = sdo.parse_response(resp[0].data)
    assert abort is not None and abort.abort_code == SdoAbortCode.INVALID_COMMAND
    rig.raw(0x602, b"\x40")  # too short even for a header: ignored, counted
    assert by_id(rig.take(), 0x582) == []
    assert rig.emu.drive.counters.malformed == 2


def test_random_frames_never_break_the_emulator(perfect_rig: Rig) -> None:
    rig = perfect_rig  # its last check reads 0x6077 exactly: the ideal motor of the perfect twin
    rng = random.Random(1234)
    rig.enable()
    emu = rig.emu
    rx0 = emu.counters.frames_rx
    bad0 = emu.counters.malformed + emu.drive.counters.malformed + emu.encoder.counters.malformed
    for _ in range(3000):
        can_id = rng.choice([0x000, 0x080, 0x202, 0x302, 0x602, 0x603, 0x701, 0x7A0, rng.randrange(0x800)])
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(9)))
        rig.raw(can_id, data)
        rig.take()
    assert emu.counters.internal_errors == 0
    assert emu.counters.frames_rx - rx0 == 3000  # each frame handled exactly once, none lost or doubled
    bad = emu.counters.malformed + emu.drive.counters.malformed + emu.encoder.counters.malformed
    assert bad > bad0  # the storm did reach the rejection paths, and they counted instead of raising
    frames = rig.nmt(NmtCommand.RESET_NODE)
    # Both nodes rebooted: boot-up messages (0x700 + id, one 0x00 byte), defaults back.
    assert [bytes(f.data) for f in by_id(frames, 0x700 + DRIVE) + by_id(frames, 0x700 + ENCODER)] == [b"\x00"] * 2
    assert rig.sdo().read_int(0x1000, 0, "u32") == 0x00020192
    assert rig.sdo(ENCODER).read_int(0x1000, 0, "u32") == 0x00020196
    # ... and the drive works again: enabled, a torque command reaches the demand and 0x6077.
    rig.enable()
    rig.rpdo(0x0F, 100)
    rig.sync()
    rig.rpdo(0x0F, 100)
    got = tpdo1(rig.sync())
    assert emu.drive.state is State.OPERATION_ENABLED and emu.drive.demand == 10.0
    assert got is not None and got[2] == 100
