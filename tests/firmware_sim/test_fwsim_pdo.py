"""PDO contents, units, transmission types, and remapping over SDO with the CiA 301 rules."""

from __future__ import annotations

import math
import struct

import pytest
from fwsim_rig import DRIVE, ENC_FMT, ENCODER, TPDO2_FMT, Rig, by_id, make_config, tpdo1

from acrobot_hil.cia import (
    COB_ID_INVALID,
    DataType,
    NmtCommand,
    PdoEntry,
    SdoAbortCode,
    SdoError,
    decode_statusword,
    mapping_value,
)


def test_default_tpdos_carry_the_sampled_state_in_documented_units() -> None:
    cfg = make_config(
        emulator={
            "twin": {"kind": "perfect"},
            "initial": {"theta_p": 0.3, "theta_a": -0.4, "omega_p": 1.5, "omega_a": -2.0},
        },
    )
    rig = Rig(cfg)
    try:
        rig.nmt(NmtCommand.START)
        frames = rig.sync()
        sw, pos, torque = tpdo1(frames) or (0, 0, 0)
        vel, mode = TPDO2_FMT.unpack(bytes(by_id(frames, 0x280 + DRIVE)[0].data))
        enc_pos, enc_speed = ENC_FMT.unpack(bytes(by_id(frames, 0x180 + ENCODER)[0].data))
        cpr, ecpr = cfg.bus.drive_counts_per_rev, cfg.bus.encoder_counts_per_rev
        assert decode_statusword(sw).name == "SWITCH_ON_DISABLED"
        assert pos == round(-0.4 * cpr / (2 * math.pi))
        assert vel == round(-2.0 * cpr / (2 * math.pi))
        assert torque == 0 and mode == 0
        assert enc_pos == round(0.3 * ecpr / (2 * math.pi))
        assert enc_speed == round(1.5 * ecpr / (2 * math.pi))
        assert [len(f.data) for f in frames if f.arbitration_id in (0x182, 0x282, 0x183)] == [8, 5, 8]
    finally:
        rig.close()


def _remap(rig: Rig, comm: int, mapi: int, entries: list[PdoEntry], trans: int = 1) -> None:
    c = rig.sdo()
    cob = c.read_int(comm, 1, "u32")
    c.write_int(comm, 1, "u32", cob | COB_ID_INVALID)
    c.write_int(mapi, 0, "u8", 0)
    for i, e in enumerate(entries, 1):
        c.write_int(mapi, i, "u32", mapping_value(e))
    c.write_int(mapi, 0, "u8", len(entries))
    c.write_int(comm, 2, "u8", trans)
    c.write_int(comm, 1, "u32", cob & 0x7FF)


def test_tpdo_remap_over_sdo(rig: Rig) -> None:
    _remap(
        rig,
        0x1801,
        0x1A01,
        [PdoEntry(0x6078, 0, DataType.INTEGER16), PdoEntry(0x6041, 0, DataType.UNSIGNED16)],
    )
    rig.nmt(NmtCommand.START)
    frames = by_id(rig.sync(), 0x280 + DRIVE)
    current, sw = struct.unpack("<hH", bytes(frames[0].data))
    assert current == 0 and decode_statusword(sw).name == "SWITCH_ON_DISABLED"


def test_rpdo_remap_over_sdo_moves_target_torque_to_rpdo2(rig: Rig) -> None:
    c = rig.sdo()
    c.write_int(0x1401, 1, "u32", 0x302 | COB_ID_INVALID)
    c.write_int(0x1601, 0, "u8", 0)
    c.write_int(0x1601, 1, "u32", mapping_value(PdoEntry(0x6071, 0, DataType.INTEGER16)))
    c.write_int(0x1601, 0, "u8", 1)
    c.write_int(0x1401, 2, "u8", 1)
    c.write_int(0x1401, 1, "u32", 0x302)
    rig.enable()
    rig.raw(0x302, struct.pack("<h", 250))
    rig.rpdo(0x0F, 100)  # RPDO1 still maps the torque too; RPDO2 is applied after it (higher number)
    rig.sync()
    assert rig.emu.drive.demand == pytest.approx(250 * rig.cfg.bus.rated_torque / 1000)


def test_transmission_type_every_third_sync(rig: Rig) -> None:
    c = rig.sdo()
    c.write_int(0x1800, 1, "u32", 0x182 | COB_ID_INVALID)
    c.write_int(0x1800, 2, "u8", 3)
    c.write_int(0x1800, 1, "u32", 0x182)
    rig.nmt(NmtCommand.START)
    sent = [bool(by_id(rig.sync(), 0x182)) for _ in range(9)]
    assert sent == [True, False, False] * 3


def test_sync_counter_and_start_value(rig: Rig) -> None:
    for node in (DRIVE, ENCODER):
        rig.sdo(node).write_int(0x1019, 0, "u8", 4)
    c = rig.sdo()
    c.write_int(0x1800, 1, "u32", 0x182 | COB_ID_INVALID)
    c.write_int(0x1800, 2, "u8", 2)
    c.write_int(0x1800, 6, "u8", 3)
    c.write_int(0x1800, 1, "u32", 0x182)
    rig.nmt(NmtCommand.START)
    sent = [bool(by_id(rig.sync(counter), 0x182)) for counter in (1, 2, 3, 4, 1, 2, 3)]
    assert sent == [False, False, True, False, True, False, True]


@pytest.mark.parametrize(
    ("writes", "code"),
    [
        # mapping while the PDO is valid
        ([(0x1A00, 0, "u8", 0)], SdoAbortCode.UNSUPPORTED_ACCESS),
        # entry while sub 0 != 0
        ([(0x1800, 1, "u32", 0x182 | COB_ID_INVALID), (0x1A00, 1, "u32", 0x60410010)], SdoAbortCode.UNSUPPORTED_ACCESS),
        # object that does not exist
        (
            [(0x1800, 1, "u32", 0x182 | COB_ID_INVALID), (0x1A00, 0, "u8", 0), (0x1A00, 1, "u32", 0x50000010)],
            SdoAbortCode.OBJECT_DOES_NOT_EXIST,
        ),
        # not mappable (0x6076 rated torque)
        (
            [(0x1800, 1, "u32", 0x182 | COB_ID_INVALID), (0x1A00, 0, "u8", 0), (0x1A00, 1, "u32", 0x60760020)],
            SdoAbortCode.NOT_MAPPABLE,
        ),
        # wrong bit length
        (
            [(0x1800, 1, "u32", 0x182 | COB_ID_INVALID), (0x1A00, 0, "u8", 0), (0x1A00, 1, "u32", 0x60410020)],
            SdoAbortCode.NOT_MAPPABLE,
        ),
        # read-only object in an RPDO
        (
            [(0x1400, 1, "u32", 0x202 | COB_ID_INVALID), (0x1600, 0, "u8", 0), (0x1600, 1, "u32", 0x60410010)],
            SdoAbortCode.NOT_MAPPABLE,
        ),
        # more than 64 bits
        (
            [
                (0x1800, 1, "u32", 0x182 | COB_ID_INVALID),
                (0x1A00, 0, "u8", 0),
                (0x1A00, 1, "u32", 0x60640020),
                (0x1A00, 2, "u32", 0x606C0020),
                (0x1A00, 3, "u32", 0x60410010),
                (0x1A00, 0, "u8", 3),
            ],
            SdoAbortCode.PDO_LENGTH_EXCEEDED,
        ),
        # COB-ID change while valid
        ([(0x1800, 1, "u32", 0x190)], SdoAbortCode.INVALID_VALUE),
        # RTR-only transmission type
        ([(0x1800, 2, "u8", 253)], SdoAbortCode.INVALID_VALUE),
    ],
)
def test_pdo_configuration_rules(rig: Rig, writes: list[tuple[int, int, str, int]], code: int) -> None:
    c = rig.sdo()
    *ok, last = writes
    for index, sub, kind, value in ok:
        c.write_int(index, sub, kind, value)
    before = c.read_int(last[0], last[1], last[2])
    with pytest.raises(SdoError) as err:
        c.write_int(*last)
    assert err.value.code == code
    assert c.read_int(last[0], last[1], last[2]) == before  # a refused write changes nothing


def test_event_driven_tpdo_sends_on_change_and_event_timer(rig: Rig) -> None:
    c = rig.sdo()
    c.write_int(0x1801, 1, "u32", 0x282 | COB_ID_INVALID)
    c.write_int(0x1801, 2, "u8", 255)
    c.write_int(0x1801, 5, "u16", 50)
    c.write_int(0x1801, 1, "u32", 0x282)
    assert len(by_id(rig.nmt(NmtCommand.START), 0x282)) == 1  # event timer starts with OPERATIONAL
    assert not by_id(rig.sync(), 0x282)  # unchanged (plant held, nothing moves)
    rig.advance(0.049)
    assert not by_id(rig.take(), 0x282)
    rig.advance(0.002)
    assert len(by_id(rig.take(), 0x282)) == 1  # event timer
    c.write_int(0x6060, 0, "i8", 10)
    assert len(by_id(rig.sync(), 0x282)) == 1  # mode display (mapped in TPDO2) changed
