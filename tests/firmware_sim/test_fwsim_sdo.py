"""SDO server: interoperability with the canopen library's client, every abort code, segmented transfers."""

from __future__ import annotations

import itertools
import struct

import can
import canopen
import pytest
from fwsim_rig import DRIVE, ENCODER, Rig, by_id

from acrobot_hil.bus import CanTransport
from acrobot_hil.cia import SdoAbortCode, SdoError, sdo
from acrobot_hil.config.models import AcrobotConfig
from firmware_sim import Emulator

_ids = itertools.count()


def test_canopen_library_client_against_emulator_server() -> None:
    """canopen.Network + RemoteNode (the library's SDO client) talking to the emulator thread."""
    cfg = AcrobotConfig()
    ch = f"fwsim-interop-{next(_ids)}"
    transport = CanTransport(can.Bus(interface="virtual", channel=ch))
    emu = Emulator(cfg, transport)
    net = canopen.Network()
    net.connect(interface="virtual", channel=ch)
    try:
        drive = net.add_node(DRIVE, str(cfg.bus.eds_path("drive")))
        enc = net.add_node(ENCODER, str(cfg.bus.eds_path("encoder")))
        for node in (drive, enc):
            node.sdo.RESPONSE_TIMEOUT = 2.0
        emu.start()
        # Segmented upload of a string.
        assert drive.sdo[0x1008].raw == "acrobot-hil emulated CiA-402 servo drive (CST)"
        assert enc.sdo[0x1008].raw == "acrobot-hil emulated CiA-406 multi-turn encoder"
        assert drive.sdo[0x1000].raw == 0x00020192
        assert enc.sdo[0x1000].raw == 0x00020196
        assert drive.sdo[0x6076].raw == round(cfg.bus.rated_torque * 1000)
        assert drive.sdo[0x1006].raw == 1000
        assert drive.sdo[0x6502].raw == 1 << 9  # CST only
        assert enc.sdo[0x6001].raw == cfg.bus.encoder_counts_per_rev
        drive.sdo[0x6072].raw = 1234
        assert drive.sdo[0x6072].raw == 1234
        # Segmented download (forced) of a 4-byte value.
        drive.sdo.download(0x6076, 0, struct.pack("<L", 50000), force_segment=True)
        assert drive.sdo[0x6076].raw == 50000
        with pytest.raises(canopen.SdoAbortedError) as err:
            drive.sdo[0x6041].raw = 0
        assert err.value.code == SdoAbortCode.READ_ONLY
        with pytest.raises(canopen.SdoAbortedError) as err:
            drive.sdo.upload(0x5555, 0)
        assert err.value.code == SdoAbortCode.OBJECT_DOES_NOT_EXIST
        with pytest.raises(canopen.SdoAbortedError) as err:
            drive.sdo[0x6060].raw = 8  # CSP is not supported
        assert err.value.code == SdoAbortCode.INVALID_VALUE
        assert drive.sdo[0x6061].raw == 0
    finally:
        emu.stop()
        net.disconnect()
        transport.close()


@pytest.mark.parametrize(
    ("index", "sub", "data", "code"),
    [
        (0x5000, 0, b"\x01", SdoAbortCode.OBJECT_DOES_NOT_EXIST),
        (0x1018, 9, b"\x01", SdoAbortCode.SUBINDEX_DOES_NOT_EXIST),
        (0x6041, 0, b"\x00\x00", SdoAbortCode.READ_ONLY),
        (0x1008, 0, b"abc", SdoAbortCode.READ_ONLY),  # const string
        (0x6060, 0, b"\x08", SdoAbortCode.INVALID_VALUE),  # unsupported mode refused visibly
        (0x1019, 0, b"\xf1", SdoAbortCode.VALUE_TOO_HIGH),  # EDS HighLimit 240
        (0x6007, 0, struct.pack("<h", 7), SdoAbortCode.VALUE_TOO_HIGH),
        (0x6071, 0, b"\x01\x02\x03\x04", SdoAbortCode.LENGTH_TOO_HIGH),
        (0x6076, 0, b"\x01", SdoAbortCode.LENGTH_TOO_LOW),
    ],
)
def test_download_abort_codes(rig: Rig, index: int, sub: int, data: bytes, code: int) -> None:
    with pytest.raises(SdoError) as err:
        rig.sdo().download(index, sub, data)
    assert err.value.code == code
    assert rig.emu.drive.sdo.aborts_sent == 1


def test_upload_abort_and_counter_object(rig: Rig) -> None:
    with pytest.raises(SdoError) as err:
        rig.sdo(ENCODER).upload(0x6040, 0)  # the encoder has no controlword
    assert err.value.code == SdoAbortCode.OBJECT_DOES_NOT_EXIST
    assert rig.sdo(ENCODER).read_int(0x2000, 3, "u32") == 1  # 0x2000:03 counts SDO aborts sent


def test_sdo_server_timeout_aborts_a_stalled_segmented_upload(rig: Rig) -> None:
    rig.raw(0x600 + DRIVE, sdo.upload_request(0x1008, 0))
    first = sdo.parse_response(by_id(rig.take(), 0x580 + DRIVE)[0].data)
    assert first is not None and not first.expedited and first.size
    rig.advance(0.9)  # the client goes quiet; still inside the 1 s server timeout
    assert by_id(rig.take(), 0x580 + DRIVE) == []
    rig.advance(0.2)
    resp = by_id(rig.take(), 0x580 + DRIVE)
    assert len(resp) == 1
    abort = sdo.parse_response(resp[0].data)
    assert abort is not None and abort.cs == sdo.CS_ABORT and abort.abort_code == SdoAbortCode.TIMEOUT


def test_toggle_error_and_segment_without_transfer(rig: Rig) -> None:
    rig.raw(0x600 + DRIVE, sdo.upload_request(0x1008, 0))
    rig.take()
    rig.raw(0x600 + DRIVE, sdo.upload_segment_request(1))  # first segment must carry toggle 0
    abort = sdo.parse_response(by_id(rig.take(), 0x580 + DRIVE)[0].data)
    assert abort is not None and abort.abort_code == SdoAbortCode.TOGGLE_NOT_ALTERNATED
    rig.raw(0x600 + DRIVE, sdo.upload_segment_request(0))  # no transfer in progress any more
    abort = sdo.parse_response(by_id(rig.take(), 0x580 + DRIVE)[0].data)
    assert abort is not None and abort.abort_code == SdoAbortCode.INVALID_COMMAND


def test_own_client_segmented_round_trip_and_block_transfer_refused(rig: Rig) -> None:
    client = rig.sdo()
    assert client.read_str(0x100A) == "acrobot-hil firmware_sim 0.1.0"
    client.download(0x1017, 0, struct.pack("<H", 250))
    assert client.read_int(0x1017, 0, "u16") == 250
    rig.raw(0x600 + DRIVE, bytes([0xA4, 0x08, 0x10, 0x00, 0x7F, 0, 0, 0]))  # block upload initiate
    abort = sdo.parse_response(by_id(rig.take(), 0x580 + DRIVE)[0].data)
    assert abort is not None and abort.abort_code == SdoAbortCode.INVALID_COMMAND


def test_client_timeout_when_node_is_silent(rig: Rig) -> None:
    client = rig.sdo(node=9)  # nobody is node 9
    with pytest.raises(SdoError) as err:
        client.upload(0x1000, 0)
    assert err.value.code == SdoAbortCode.TIMEOUT and "no answer" in str(err.value)
