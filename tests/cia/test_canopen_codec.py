"""CiA 301 codec: COB-IDs, NMT, heartbeat, SYNC, EMCY, SDO payloads, PDO mapping, scaling."""

from __future__ import annotations

import math
import struct

import pytest

from acrobot_hil.cia import (
    DataType,
    DeviceUnits,
    EmcyCode,
    Function,
    NmtCommand,
    NmtState,
    PdoEntry,
    PdoMap,
    SyncCounter,
    classify,
    cob_id,
    decode_emcy,
    decode_heartbeat,
    decode_heartbeat_consumer_entry,
    decode_mapping_value,
    decode_nmt,
    decode_sync,
    emcy_message,
    heartbeat_consumer_entry,
    heartbeat_message,
    mapping_value,
    nmt_message,
    parse_entry_spec,
    sdo,
    sync_message,
    tpdo_cob_id,
)


def test_cob_ids_of_predefined_connection_set() -> None:
    assert cob_id(Function.SDO_RX, 2) == 0x602
    assert cob_id(Function.SDO_TX, 2) == 0x582
    assert cob_id(Function.HEARTBEAT, 127) == 0x77F
    assert tpdo_cob_id(2, 3) == 0x283
    assert classify(0x183) == ("TPDO1", 3)
    assert classify(0x080) == ("SYNC", None)
    assert classify(0x081) == ("EMCY", 1)
    assert classify(0x7A0).function == "OTHER"
    with pytest.raises(ValueError):
        cob_id(Function.EMCY, 0)


def test_nmt_round_trip_and_bad_frames() -> None:
    msg = nmt_message(NmtCommand.RESET_COMMUNICATION, 3)
    assert (msg.arbitration_id, bytes(msg.data)) == (0, b"\x82\x03")
    assert decode_nmt(msg.data) == (NmtCommand.RESET_COMMUNICATION, 3)
    assert decode_nmt(b"\x01") is None
    assert decode_nmt(b"\x55\x00") is None


def test_heartbeat_and_consumer_entry() -> None:
    msg = heartbeat_message(2, NmtState.OPERATIONAL)
    assert (msg.arbitration_id, bytes(msg.data)) == (0x702, b"\x05")
    assert decode_heartbeat(b"\x85") is NmtState.OPERATIONAL  # toggle bit masked
    assert decode_heartbeat(b"\x05\x00") is None
    assert heartbeat_consumer_entry(1, 300) == 0x0001012C
    assert decode_heartbeat_consumer_entry(0x0001012C) == (1, 300)


def test_sync_counter_wraps_at_overflow() -> None:
    c = SyncCounter(3)
    assert [c.next() for _ in range(7)] == [1, 2, 3, 1, 2, 3, 1]
    assert SyncCounter(0).next() is None
    assert bytes(sync_message(5).data) == b"\x05"
    assert decode_sync(b"") == (True, None)
    assert decode_sync(b"\x07") == (True, 7)
    assert decode_sync(b"\x01\x02") == (False, None)
    with pytest.raises(ValueError):
        SyncCounter(1)


def test_emcy_round_trip() -> None:
    msg = emcy_message(2, EmcyCode.RPDO_TIMEOUT, 0x11, b"\x01\x02")
    assert msg.arbitration_id == 0x82
    assert bytes(msg.data) == b"\x50\x82\x11\x01\x02\x00\x00\x00"
    e = decode_emcy(msg.data)
    assert e is not None and (e.code, e.error_register) == (0x8250, 0x11)
    assert decode_emcy(b"\x00") is None


@pytest.mark.parametrize("payload", [b"\x01", b"\x01\x02", b"\x01\x02\x03", b"\x01\x02\x03\x04"])
def test_sdo_expedited_round_trip(payload: bytes) -> None:
    req = sdo.parse_request(sdo.download_expedited(0x6071, 0, payload))
    assert req is not None and req.expedited and req.data == payload and (req.index, req.subindex) == (0x6071, 0)
    resp = sdo.parse_response(sdo.upload_expedited_response(0x1018, 2, payload))
    assert resp is not None and resp.cs == sdo.SCS_INITIATE_UPLOAD and resp.data == payload


def test_sdo_known_byte_layouts() -> None:
    # CiA 301 examples: read 0x1000:00 and write u16 0x03E8 to 0x1017:00.
    assert sdo.upload_request(0x1000, 0) == bytes.fromhex("4000100000000000")
    assert sdo.download_expedited(0x1017, 0, b"\xe8\x03") == bytes.fromhex("2B171000E8030000")
    assert sdo.abort_message(0x6041, 0, 0x06010002) == bytes.fromhex("8041600002000106")
    assert sdo.upload_segment_request(1) == bytes.fromhex("7000000000000000")


def test_sdo_segments_round_trip() -> None:
    seg = sdo.parse_response(sdo.upload_segment_response(1, b"abc", True))
    assert seg is not None and (seg.toggle, seg.data, seg.last) == (1, b"abc", True)
    seg = sdo.parse_request(sdo.download_segment(0, b"1234567", False))
    assert seg is not None and (seg.toggle, seg.data, seg.last) == (0, b"1234567", False)
    init = sdo.parse_response(sdo.upload_segmented_response(0x1008, 0, 45))
    assert init is not None and not init.expedited and init.size == 45
    ab = sdo.parse_response(sdo.abort_message(0x1234, 5, sdo.SdoAbortCode.TIMEOUT))
    assert ab is not None and ab.cs == sdo.CS_ABORT and ab.abort_code == 0x05040000
    assert sdo.parse_request(b"\x40\x00") is None  # SDO frames are 8 bytes


def test_pdo_map_default_layouts_fit_and_round_trip() -> None:
    tpdo1 = PdoMap(
        [PdoEntry(0x6041, 0, DataType.UNSIGNED16), PdoEntry(0x6064, 0, DataType.INTEGER32),
         PdoEntry(0x6077, 0, DataType.INTEGER16)]
    )  # fmt: skip
    assert tpdo1.size == 8
    data = tpdo1.pack([0x1637, -123456, -250])
    assert data == struct.pack("<Hlh", 0x1637, -123456, -250)
    assert tpdo1.unpack(data) == (0x1637, -123456, -250)
    with pytest.raises(ValueError):
        tpdo1.unpack(data[:7])
    with pytest.raises(ValueError, match="exceeds 8"):
        PdoMap([PdoEntry(0x6064, 0, DataType.INTEGER32)] * 3)


def test_mapping_value_and_entry_spec() -> None:
    e = PdoEntry(0x6030, 1, DataType.INTEGER32)
    assert mapping_value(e) == 0x60300120
    assert decode_mapping_value(0x60300120) == (0x6030, 1, 32)
    assert parse_entry_spec("0x6030:01") == (0x6030, 1)
    assert parse_entry_spec("6041") == (0x6041, 0)
    with pytest.raises(ValueError, match="INDEX"):
        parse_entry_spec("status")


def test_scaling_units_and_range() -> None:
    sc = DeviceUnits(drive_counts_per_rev=131072, encoder_counts_per_rev=65536, rated_torque=100.0)
    assert sc.torque_to_permille(12.34) == 123
    assert sc.permille_to_torque(-5000) == -500.0
    assert sc.torque_to_permille(1e9) == 32767
    assert sc.torque_to_permille(math.nan) == 0
    assert sc.rad_to_drive_counts(math.pi) == 65536
    assert sc.rad_s_to_drive_velocity(30.0) == round(30.0 * 131072 / (2 * math.pi))
    assert abs(sc.drive_velocity_to_rad_s(sc.rad_s_to_drive_velocity(30.0)) - 30.0) < 1e-4
    raw = sc.rad_to_encoder_counts(-0.5)
    assert raw > 0x80000000  # negative angles wrap into UNSIGNED32
    assert abs(sc.encoder_counts_to_rad(raw) + 0.5) < 2 * math.pi / 65536
    assert abs(sc.encoder_speed_to_rad_s(sc.rad_s_to_encoder_speed(-30.0)) + 30.0) < 1e-4
