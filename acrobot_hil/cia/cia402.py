"""CiA 402 drive profile definitions: power state machine, controlword, statusword, modes, options.

Statusword decoding masks (x = don't care), CiA 402 table 30:

  Not ready to switch on   xxxx xxxx x0xx 0000   mask 0x4F == 0x00
  Switch on disabled       xxxx xxxx x1xx 0000   mask 0x4F == 0x40
  Ready to switch on       xxxx xxxx x01x 0001   mask 0x6F == 0x21
  Switched on              xxxx xxxx x01x 0011   mask 0x6F == 0x23
  Operation enabled        xxxx xxxx x01x 0111   mask 0x6F == 0x27
  Quick stop active        xxxx xxxx x00x 0111   mask 0x6F == 0x07
  Fault reaction active    xxxx xxxx x0xx 1111   mask 0x4F == 0x0F
  Fault                    xxxx xxxx x0xx 1000   mask 0x4F == 0x08

Controlword commands (bits 7, 3, 2, 1, 0), table 28:

  Shutdown           0 x 1 1 0   transitions 2, 6, 8
  Switch on          0 0 1 1 1   transition 3
  Switch on + enable 0 1 1 1 1   transitions 3 + 4
  Disable voltage    0 x x 0 x   transitions 7, 9, 10, 12
  Quick stop         0 x 0 1 x   transitions 7, 10, 11
  Disable operation  0 0 1 1 1   transition 5
  Enable operation   0 1 1 1 1   transitions 4, 16
  Fault reset        rising edge of bit 7: transition 15
"""

from __future__ import annotations

from enum import Enum, IntEnum
from typing import NamedTuple


class State(Enum):
    NOT_READY_TO_SWITCH_ON = "not_ready_to_switch_on"
    SWITCH_ON_DISABLED = "switch_on_disabled"
    READY_TO_SWITCH_ON = "ready_to_switch_on"
    SWITCHED_ON = "switched_on"
    OPERATION_ENABLED = "operation_enabled"
    QUICK_STOP_ACTIVE = "quick_stop_active"
    FAULT_REACTION_ACTIVE = "fault_reaction_active"
    FAULT = "fault"


class SW:
    """Statusword bits."""

    READY_TO_SWITCH_ON = 1 << 0
    SWITCHED_ON = 1 << 1
    OPERATION_ENABLED = 1 << 2
    FAULT = 1 << 3
    VOLTAGE_ENABLED = 1 << 4
    QUICK_STOP = 1 << 5  # 0 = quick stop active (low-active)
    SWITCH_ON_DISABLED = 1 << 6
    WARNING = 1 << 7
    REMOTE = 1 << 9
    TARGET_REACHED = 1 << 10
    INTERNAL_LIMIT = 1 << 11
    # CST: bit 12 = 1 "drive follows the command value" (target torque is used).
    FOLLOWS_COMMAND = 1 << 12


class CW:
    """Controlword bits."""

    SWITCH_ON = 1 << 0
    ENABLE_VOLTAGE = 1 << 1
    QUICK_STOP = 1 << 2  # low-active
    ENABLE_OPERATION = 1 << 3
    FAULT_RESET = 1 << 7
    HALT = 1 << 8


class Command(Enum):
    SHUTDOWN = "shutdown"
    SWITCH_ON = "switch_on"  # also "disable operation" (same bits)
    ENABLE_OPERATION = "enable_operation"  # in READY_TO_SWITCH_ON: switch on + enable operation
    DISABLE_VOLTAGE = "disable_voltage"
    QUICK_STOP = "quick_stop"
    FAULT_RESET = "fault_reset"  # bit 7 set (acts on its rising edge)


#: Canonical controlword values for each command (what a master sends).
CONTROLWORD: dict[Command, int] = {
    Command.SHUTDOWN: 0x0006,
    Command.SWITCH_ON: 0x0007,
    Command.ENABLE_OPERATION: 0x000F,
    Command.DISABLE_VOLTAGE: 0x0000,
    Command.QUICK_STOP: 0x0002,
    Command.FAULT_RESET: 0x0080,
}
CW_DISABLE_OPERATION = 0x0007


def decode_controlword(cw: int) -> Command:
    """Which command a controlword carries (bit 7 wins; then disable voltage, quick stop, ...)."""
    if cw & CW.FAULT_RESET:
        return Command.FAULT_RESET
    if not cw & CW.ENABLE_VOLTAGE:
        return Command.DISABLE_VOLTAGE
    if not cw & CW.QUICK_STOP:
        return Command.QUICK_STOP
    if not cw & CW.SWITCH_ON:
        return Command.SHUTDOWN
    if not cw & CW.ENABLE_OPERATION:
        return Command.SWITCH_ON
    return Command.ENABLE_OPERATION


_STATE_BITS: dict[State, int] = {
    State.NOT_READY_TO_SWITCH_ON: 0x0000,
    State.SWITCH_ON_DISABLED: 0x0040,
    State.READY_TO_SWITCH_ON: 0x0021,
    State.SWITCHED_ON: 0x0023,
    State.OPERATION_ENABLED: 0x0027,
    State.QUICK_STOP_ACTIVE: 0x0007,
    State.FAULT_REACTION_ACTIVE: 0x000F,
    State.FAULT: 0x0008,
}


def state_bits(state: State) -> int:
    """Statusword bits 0..6 (without voltage-enabled bit 4) for ``state``."""
    return _STATE_BITS[state]


def decode_statusword(sw: int) -> State:
    """The power state a statusword reports (CiA 402 table 30)."""
    if sw & 0x4F == 0x00:
        return State.NOT_READY_TO_SWITCH_ON
    if sw & 0x4F == 0x40:
        return State.SWITCH_ON_DISABLED
    if sw & 0x4F == 0x0F:
        return State.FAULT_REACTION_ACTIVE
    if sw & 0x4F == 0x08:
        return State.FAULT
    masked = sw & 0x6F
    for state in (State.READY_TO_SWITCH_ON, State.SWITCHED_ON, State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE):
        if masked == _STATE_BITS[state]:
            return state
    # Bit patterns outside the table (e.g. 0x0001 without quick-stop bit) do not name a state.
    raise ValueError(f"statusword 0x{sw:04X} does not encode a CiA 402 state")


class Transition(NamedTuple):
    """Result of applying a command: the new state and the CiA 402 transition number(s) taken."""

    state: State
    numbers: tuple[int, ...]


def apply_command(state: State, command: Command, fault_reset_edge: bool, quick_stop_stays: bool) -> Transition:
    """Power state machine transitions caused by a controlword command.

    ``fault_reset_edge`` is True when bit 7 rose in this controlword.
    ``quick_stop_stays`` is True when 0x605A selects "stay in quick stop"
    (options 5..8), which is the only case where transition 16 exists.
    Transitions 0, 1, 12-automatic, 13 and 14 are internal (not commands)
    and are made by the drive itself. An illegal command leaves the state
    unchanged with ``numbers == ()``.
    """
    S, C = State, Command
    if state is S.FAULT:
        if command is C.FAULT_RESET and fault_reset_edge:
            return Transition(S.SWITCH_ON_DISABLED, (15,))
        return Transition(state, ())
    if state in (S.NOT_READY_TO_SWITCH_ON, S.FAULT_REACTION_ACTIVE) or command is C.FAULT_RESET:
        return Transition(state, ())
    if state is S.SWITCH_ON_DISABLED:
        if command is C.SHUTDOWN:
            return Transition(S.READY_TO_SWITCH_ON, (2,))
        return Transition(state, ())
    if state is S.READY_TO_SWITCH_ON:
        if command is C.SWITCH_ON:
            return Transition(S.SWITCHED_ON, (3,))
        if command is C.ENABLE_OPERATION:
            return Transition(S.OPERATION_ENABLED, (3, 4))
        if command in (C.DISABLE_VOLTAGE, C.QUICK_STOP):
            return Transition(S.SWITCH_ON_DISABLED, (7,))
        return Transition(state, ())
    if state is S.SWITCHED_ON:
        if command is C.ENABLE_OPERATION:
            return Transition(S.OPERATION_ENABLED, (4,))
        if command is C.SHUTDOWN:
            return Transition(S.READY_TO_SWITCH_ON, (6,))
        if command in (C.DISABLE_VOLTAGE, C.QUICK_STOP):
            return Transition(S.SWITCH_ON_DISABLED, (10,))
        return Transition(state, ())
    if state is S.OPERATION_ENABLED:
        if command is C.SWITCH_ON:
            return Transition(S.SWITCHED_ON, (5,))
        if command is C.SHUTDOWN:
            return Transition(S.READY_TO_SWITCH_ON, (8,))
        if command is C.DISABLE_VOLTAGE:
            return Transition(S.SWITCH_ON_DISABLED, (9,))
        if command is C.QUICK_STOP:
            return Transition(S.QUICK_STOP_ACTIVE, (11,))
        return Transition(state, ())
    # QUICK_STOP_ACTIVE
    if command is C.DISABLE_VOLTAGE:
        return Transition(S.SWITCH_ON_DISABLED, (12,))
    if command is C.ENABLE_OPERATION and quick_stop_stays:
        return Transition(S.OPERATION_ENABLED, (16,))
    return Transition(state, ())


class Mode(IntEnum):
    """Modes of operation (0x6060 / 0x6061)."""

    NO_MODE = 0
    PROFILE_POSITION = 1
    VELOCITY = 2
    PROFILE_VELOCITY = 3
    PROFILE_TORQUE = 4
    HOMING = 6
    INTERPOLATED_POSITION = 7
    CYCLIC_SYNC_POSITION = 8
    CYCLIC_SYNC_VELOCITY = 9
    CYCLIC_SYNC_TORQUE = 10


def supported_modes_bits(modes: list[Mode]) -> int:
    """0x6502 supported drive modes: bit (mode-1) for modes 1..10."""
    bits = 0
    for m in modes:
        if m >= 1:
            bits |= 1 << (int(m) - 1)
    return bits


class AbortConnectionOption(IntEnum):
    """0x6007: reaction when the connection (RPDO/SYNC/heartbeat) is lost."""

    NO_ACTION = 0
    FAULT = 1  # fault signal → fault reaction active → fault
    DISABLE_VOLTAGE = 2  # → switch on disabled, torque off at once
    QUICK_STOP = 3  # → quick stop active


class QuickStopOption(IntEnum):
    """0x605A: what quick stop does (in torque mode every ramp is a torque ramp to zero)."""

    DISABLE_DRIVE = 0  # torque off at once, → switch on disabled
    SLOW_DOWN_RAMP = 1  # ramp, then → switch on disabled
    QUICK_STOP_RAMP = 2
    CURRENT_LIMIT = 3
    VOLTAGE_LIMIT = 4
    SLOW_DOWN_RAMP_STAY = 5  # ramp, stay in quick stop active
    QUICK_STOP_RAMP_STAY = 6
    CURRENT_LIMIT_STAY = 7
    VOLTAGE_LIMIT_STAY = 8


def quick_stop_stays(option: int) -> bool:
    return 5 <= option <= 8


class Obj:
    """Object indices used by the drive and encoder (CiA 301 / 402 / 406)."""

    DEVICE_TYPE = 0x1000
    ERROR_REGISTER = 0x1001
    COMM_CYCLE_PERIOD = 0x1006  # µs
    DEVICE_NAME = 0x1008
    SW_VERSION = 0x100A
    EMCY_COB_ID = 0x1014
    EMCY_INHIBIT = 0x1015  # 100 µs
    HEARTBEAT_CONSUMER = 0x1016
    HEARTBEAT_PRODUCER = 0x1017  # ms
    IDENTITY = 0x1018
    SYNC_COUNTER_OVERFLOW = 0x1019
    RPDO_COMM = 0x1400
    RPDO_MAP = 0x1600
    TPDO_COMM = 0x1800
    TPDO_MAP = 0x1A00
    ERROR_CODE = 0x603F
    CONTROLWORD = 0x6040
    STATUSWORD = 0x6041
    QUICK_STOP_OPTION = 0x605A
    MODES_OF_OPERATION = 0x6060
    MODES_DISPLAY = 0x6061
    POSITION_ACTUAL = 0x6064
    VELOCITY_ACTUAL = 0x606C
    TARGET_TORQUE = 0x6071
    MAX_TORQUE = 0x6072
    RATED_CURRENT = 0x6075  # mA
    RATED_TORQUE = 0x6076  # mN·m
    TORQUE_ACTUAL = 0x6077
    CURRENT_ACTUAL = 0x6078  # per-mille of rated current
    ABORT_CONNECTION_OPTION = 0x6007
    SUPPORTED_MODES = 0x6502
    # CiA 406 encoder
    ENC_RESOLUTION = 0x6001  # measuring units per revolution
    ENC_TOTAL_RANGE = 0x6002
    ENC_PRESET = 0x6003
    ENC_POSITION = 0x6004
    ENC_SPEED = 0x6030  # sub 1: speed value channel 1
