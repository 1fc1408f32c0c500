"""The CiA 402 power state machine of the emulated drive, over the bus: every state × every command."""

from __future__ import annotations

import pytest
from fwsim_rig import Rig, make_config, tpdo1

from acrobot_hil.cia import CONTROLWORD, Command, EmcyCode, NmtCommand, State, decode_statusword
from acrobot_hil.cia.cia402 import SW

S, C = State, Command

# Expected results, from CiA 402 (0x605A = 6 "quick-stop ramp, stay", so transition 16 exists).
LEGAL: dict[tuple[State, Command], State] = {
    (S.SWITCH_ON_DISABLED, C.SHUTDOWN): S.READY_TO_SWITCH_ON,
    (S.READY_TO_SWITCH_ON, C.SWITCH_ON): S.SWITCHED_ON,
    (S.READY_TO_SWITCH_ON, C.ENABLE_OPERATION): S.OPERATION_ENABLED,
    (S.READY_TO_SWITCH_ON, C.DISABLE_VOLTAGE): S.SWITCH_ON_DISABLED,
    (S.READY_TO_SWITCH_ON, C.QUICK_STOP): S.SWITCH_ON_DISABLED,
    (S.SWITCHED_ON, C.ENABLE_OPERATION): S.OPERATION_ENABLED,
    (S.SWITCHED_ON, C.SHUTDOWN): S.READY_TO_SWITCH_ON,
    (S.SWITCHED_ON, C.DISABLE_VOLTAGE): S.SWITCH_ON_DISABLED,
    (S.SWITCHED_ON, C.QUICK_STOP): S.SWITCH_ON_DISABLED,
    (S.OPERATION_ENABLED, C.SWITCH_ON): S.SWITCHED_ON,
    (S.OPERATION_ENABLED, C.SHUTDOWN): S.READY_TO_SWITCH_ON,
    (S.OPERATION_ENABLED, C.DISABLE_VOLTAGE): S.SWITCH_ON_DISABLED,
    (S.OPERATION_ENABLED, C.QUICK_STOP): S.QUICK_STOP_ACTIVE,
    (S.QUICK_STOP_ACTIVE, C.DISABLE_VOLTAGE): S.SWITCH_ON_DISABLED,
    (S.QUICK_STOP_ACTIVE, C.ENABLE_OPERATION): S.OPERATION_ENABLED,
    (S.FAULT, C.FAULT_RESET): S.SWITCH_ON_DISABLED,
}
REACHABLE = [s for s in State if s is not S.NOT_READY_TO_SWITCH_ON]  # left automatically at boot


def _statusword(rig: Rig) -> int:
    return rig.sdo().read_int(0x6041, 0, "u16")


def _reach(rig: Rig, target: State) -> None:
    c = rig.sdo()
    path = {
        S.SWITCH_ON_DISABLED: [],
        S.READY_TO_SWITCH_ON: [C.SHUTDOWN],
        S.SWITCHED_ON: [C.SHUTDOWN, C.SWITCH_ON],
        S.OPERATION_ENABLED: [C.SHUTDOWN, C.SWITCH_ON, C.ENABLE_OPERATION],
        S.QUICK_STOP_ACTIVE: [C.SHUTDOWN, C.SWITCH_ON, C.ENABLE_OPERATION, C.QUICK_STOP],
        S.FAULT_REACTION_ACTIVE: [C.SHUTDOWN, C.SWITCH_ON, C.ENABLE_OPERATION],
        S.FAULT: [C.SHUTDOWN, C.SWITCH_ON, C.ENABLE_OPERATION],
    }[target]
    for cmd in path:
        c.write_int(0x6040, 0, "u16", CONTROLWORD[cmd])
    if target in (S.FAULT_REACTION_ACTIVE, S.FAULT):
        # A device fault (the drive's own API, as its firmware would raise it); the ramp is long
        # enough that the fault reaction is still active when no SYNC comes.
        rig.emu.drive.fault(EmcyCode.GENERIC, 0, immediate=target is S.FAULT)
    assert decode_statusword(_statusword(rig)) is target


@pytest.mark.parametrize("state", REACHABLE)
@pytest.mark.parametrize("command", list(Command))
def test_every_transition_legal_and_illegal(state: State, command: Command) -> None:
    rig = Rig(make_config(emulator={"quick_stop_option": 6, "stop_ramp_cycles": 50}))
    try:
        rig.sdo().write_int(0x6060, 0, "i8", 10)
        _reach(rig, state)
        rig.sdo().write_int(0x6040, 0, "u16", CONTROLWORD[command])
        assert decode_statusword(_statusword(rig)) is LEGAL.get((state, command), state)
    finally:
        rig.close()


def test_boot_goes_through_transitions_0_and_1(rig: Rig) -> None:
    assert [t[2] for t in rig.emu.drive.transitions[:2]] == [(0,), (1,)]
    assert rig.emu.drive.state is S.SWITCH_ON_DISABLED


def test_fault_reset_acts_on_rising_edge_only(rig: Rig) -> None:
    c = rig.sdo()
    rig.emu.drive.fault(EmcyCode.GENERIC, 0, immediate=True)
    c.write_int(0x6040, 0, "u16", 0x0080)
    assert decode_statusword(_statusword(rig)) is S.SWITCH_ON_DISABLED
    rig.emu.drive.fault(EmcyCode.GENERIC, 0, immediate=True)
    c.write_int(0x6040, 0, "u16", 0x0080)  # bit 7 still high: no edge
    assert decode_statusword(_statusword(rig)) is S.FAULT
    c.write_int(0x6040, 0, "u16", 0x0000)
    c.write_int(0x6040, 0, "u16", 0x0080)
    assert decode_statusword(_statusword(rig)) is S.SWITCH_ON_DISABLED
    assert c.read_int(0x603F, 0, "u16") == 0 and c.read_int(0x1001, 0, "u8") == 0


def test_statusword_bits_in_operation_enabled(rig: Rig) -> None:
    sw, _, _ = tpdo1(rig.enable()) or (0, 0, 0)
    assert sw & 0x6F == 0x27
    assert sw & SW.VOLTAGE_ENABLED and sw & SW.REMOTE and sw & SW.FOLLOWS_COMMAND


def test_torque_only_in_operation_enabled_and_cst() -> None:
    rig = Rig(make_config(emulator={"twin": {"kind": "perfect"}, "hold_until_enabled": False}))
    try:
        rig.nmt(NmtCommand.START)
        rig.rpdo(0x06, 500)
        rig.sync()
        rig.rpdo(0x07, 500)
        rig.sync()
        assert rig.emu.drive.demand == 0.0  # switched on: no torque
        rig.rpdo(0x0F, 500)
        rig.sync()
        assert rig.emu.drive.demand == 0.0  # no mode selected yet: CST not active
        rig.sdo().write_int(0x6060, 0, "i8", 10)
        rig.rpdo(0x0F, 500)
        rig.sync()
        assert rig.emu.drive.demand == pytest.approx(50.0)
        rig.rpdo(0x0F, 9000)  # beyond 0x6072 = 5000 per-mille: clamped, internal-limit bit set
        frames = rig.sync()
        assert rig.emu.drive.demand == pytest.approx(500.0)
        rig.rpdo(0x0F, 9000)
        sw, _, torque = tpdo1(rig.sync()) or (0, 0, 0)
        assert sw & SW.INTERNAL_LIMIT and torque == 5000 and frames
    finally:
        rig.close()


def test_unsupported_mode_in_rpdo_is_refused_visibly() -> None:
    rig = Rig()
    try:
        c = rig.sdo()
        c.write_int(0x1400, 1, "u32", 0x202 | (1 << 31))
        c.write_int(0x1600, 0, "u8", 0)
        c.write_int(0x1600, 3, "u32", 0x60600008)
        c.write_int(0x1600, 0, "u8", 3)
        c.write_int(0x1400, 1, "u32", 0x202)
        rig.nmt(NmtCommand.START)
        rig.raw(0x202, bytes([0x06, 0, 0, 0, 8]))  # mode 8 (CSP) via PDO
        rig.sync()
        assert c.read_int(0x6061, 0, "i8") == 0
        assert rig.emu.drive.counters.malformed == 1
        rig.raw(0x202, bytes([0x06, 0, 0, 0, 10]))
        rig.sync()
        assert c.read_int(0x6061, 0, "i8") == 10
    finally:
        rig.close()


@pytest.mark.parametrize(
    ("option", "final"), [(0, S.SWITCH_ON_DISABLED), (2, S.SWITCH_ON_DISABLED), (6, S.QUICK_STOP_ACTIVE)]
)
def test_quick_stop_ramps_torque_per_605a(option: int, final: State) -> None:
    rig = Rig(make_config(emulator={"quick_stop_option": option, "stop_ramp_cycles": 4}))
    try:
        rig.enable()
        rig.rpdo(0x0F, 400)
        rig.sync()
        demands = []
        for _ in range(6):
            rig.rpdo(0x02, 400)
            rig.sync()
            demands.append(rig.emu.drive.demand)
        if option == 0:
            assert demands == [0.0] * 6  # disable drive function: off at once
        else:
            assert demands[:4] == pytest.approx([30.0, 20.0, 10.0, 0.0]) and demands[4:] == [0.0, 0.0]
        assert rig.emu.drive.state is final
    finally:
        rig.close()
