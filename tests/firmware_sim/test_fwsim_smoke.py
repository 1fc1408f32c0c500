from __future__ import annotations

from fwsim_rig import DRIVE, Rig, by_id, tpdo1

from acrobot_hil.cia import State, decode_statusword


def test_boot_up_and_enable(rig: Rig) -> None:
    assert [(f.arbitration_id, bytes(f.data)) for f in rig.boot_frames] == [(0x702, b"\x00"), (0x703, b"\x00")]
    frames = rig.enable()
    sw, _, _ = tpdo1(frames) or (0, 0, 0)
    assert decode_statusword(sw) is State.OPERATION_ENABLED
    assert by_id(frames, 0x180 + DRIVE)
