"""CiA 406 encoder node objects and the drive's communication cycle period in lockstep."""

from __future__ import annotations

import math

import pytest
from fwsim_rig import ENC_FMT, ENCODER, Rig, by_id, make_config

from acrobot_hil.cia import NmtCommand, SdoAbortCode, SdoError


def _enc(rig: Rig) -> tuple[int, int]:
    frames = by_id(rig.sync(), 0x180 + ENCODER)
    pos, speed = ENC_FMT.unpack(bytes(frames[0].data))
    return pos, speed


def test_resolution_and_preset() -> None:
    rig = Rig(make_config(emulator={"initial": {"theta_p": 0.25}}))
    try:
        rig.nmt(NmtCommand.START)
        c = rig.sdo(ENCODER)
        assert _enc(rig)[0] == round(0.25 * 65536 / (2 * math.pi))
        c.write_int(0x6001, 0, "u32", 4096)
        assert _enc(rig)[0] == round(0.25 * 4096 / (2 * math.pi))
        assert c.read_int(0x6501, 0, "u32") == 4096
        c.write_int(0x6003, 0, "u32", 1_000_000)  # preset: the current position now reads 1e6
        assert _enc(rig)[0] == 1_000_000
        assert c.read_int(0x6004, 0, "u32") == 1_000_000
        with pytest.raises(SdoError) as err:
            c.write_int(0x6004, 0, "u32", 5)
        assert err.value.code == SdoAbortCode.READ_ONLY
        with pytest.raises(SdoError) as err:
            c.write_int(0x6001, 0, "u32", 0)
        assert err.value.code == SdoAbortCode.INVALID_VALUE
    finally:
        rig.close()


def test_lockstep_advances_by_0x1006() -> None:
    rig = Rig(make_config(emulator={"hold_until_enabled": False}))
    try:
        rig.sync()
        assert rig.emu.plant.t == pytest.approx(0.001)
        rig.sdo().write_int(0x1006, 0, "u32", 2500)
        rig.sync()
        assert rig.emu.plant.t == pytest.approx(0.0035)
    finally:
        rig.close()
