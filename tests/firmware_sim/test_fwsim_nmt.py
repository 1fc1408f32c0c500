"""NMT commands, boot-up, heartbeat producer, and which services each NMT state allows."""

from __future__ import annotations

from fwsim_rig import DRIVE, ENCODER, Rig, by_id, make_config

from acrobot_hil.cia import NmtCommand, SdoError, State


def test_heartbeat_producer_period_and_state(rig: Rig) -> None:
    period = rig.cfg.bus.heartbeat_producer_ms / 1000.0
    rig.advance(period * 0.95)
    assert by_id(rig.take(), 0x700 + DRIVE) == []
    rig.advance(period * 0.1)
    hb = by_id(rig.take(), 0x700 + DRIVE)
    assert [bytes(f.data) for f in hb] == [b"\x7f"]  # pre-operational
    rig.nmt(NmtCommand.START)
    rig.advance(period)
    assert [bytes(f.data) for f in by_id(rig.take(), 0x700 + ENCODER)] == [b"\x05"]
    rig.nmt(NmtCommand.STOP, DRIVE)
    rig.advance(period)
    frames = rig.take()
    assert [bytes(f.data) for f in by_id(frames, 0x700 + DRIVE)] == [b"\x04"]
    assert [bytes(f.data) for f in by_id(frames, 0x700 + ENCODER)] == [b"\x05"]  # addressed to the drive only


def test_pdos_only_in_operational_and_sdo_not_in_stopped(rig: Rig) -> None:
    assert by_id(rig.sync(), 0x180 + DRIVE) == []  # pre-operational: no PDOs
    rig.nmt(NmtCommand.START)
    frames = rig.sync()
    assert by_id(frames, 0x180 + DRIVE) and by_id(frames, 0x280 + DRIVE) and by_id(frames, 0x180 + ENCODER)
    rig.nmt(NmtCommand.ENTER_PRE_OPERATIONAL)
    assert by_id(rig.sync(), 0x180 + DRIVE) == []
    assert rig.sdo().read_int(0x1000, 0, "u32") == 0x00020192  # SDO works in pre-operational
    rig.nmt(NmtCommand.STOP)
    try:
        rig.sdo().upload(0x1000, 0)
        raise AssertionError("a stopped node answered an SDO")
    except SdoError as err:
        assert "no answer" in str(err)
    assert rig.emu.drive.counters.ignored_nmt_state >= 1


def test_reset_node_and_reset_communication(rig: Rig) -> None:
    client = rig.sdo()
    client.write_int(0x1017, 0, "u16", 777)  # communication object
    client.write_int(0x6072, 0, "u16", 321)  # application object
    frames = rig.nmt(NmtCommand.RESET_COMMUNICATION, DRIVE)
    assert [(f.arbitration_id, bytes(f.data)) for f in frames] == [(0x702, b"\x00")]
    assert client.read_int(0x1017, 0, "u16") == rig.cfg.bus.heartbeat_producer_ms
    assert client.read_int(0x6072, 0, "u16") == 321  # reset communication keeps application values
    frames = rig.nmt(NmtCommand.RESET_NODE)
    assert [(f.arbitration_id, bytes(f.data)) for f in frames] == [(0x702, b"\x00"), (0x703, b"\x00")]
    assert client.read_int(0x6072, 0, "u16") == rig.cfg.bus.max_torque_permille


def test_reset_node_turns_torque_off() -> None:
    rig = Rig(make_config())
    try:
        rig.enable()
        rig.rpdo(0x0F, 300)
        rig.sync()
        assert rig.emu.drive.demand != 0.0
        rig.nmt(NmtCommand.RESET_NODE, DRIVE)
        assert rig.emu.drive.demand == 0.0 and rig.emu.motor.torque == 0.0
        assert rig.emu.drive.state is State.SWITCH_ON_DISABLED
    finally:
        rig.close()


def test_leaving_operational_while_enabled_triggers_abort_connection() -> None:
    rig = Rig(make_config(emulator={"abort_connection_option": 1}))
    try:
        rig.enable()
        rig.rpdo(0x0F, 300)
        rig.sync()
        rig.nmt(NmtCommand.ENTER_PRE_OPERATIONAL, DRIVE)
        assert rig.emu.drive.state in (State.FAULT, State.FAULT_REACTION_ACTIVE)
    finally:
        rig.close()
