"""CiA 402 definitions: statusword decoding and the full command × state transition table."""

from __future__ import annotations

import pytest

from acrobot_hil.cia import CONTROLWORD, Command, State, apply_command, decode_controlword, decode_statusword
from acrobot_hil.cia.cia402 import state_bits

S, C = State, Command

# (state, command) -> (new state, transition numbers); every pair not listed is illegal (no change).
# Written out from CiA 402 fig. 41 / table 28, not derived from the code under test.
LEGAL: dict[tuple[State, Command], tuple[State, tuple[int, ...]]] = {
    (S.SWITCH_ON_DISABLED, C.SHUTDOWN): (S.READY_TO_SWITCH_ON, (2,)),
    (S.READY_TO_SWITCH_ON, C.SWITCH_ON): (S.SWITCHED_ON, (3,)),
    (S.READY_TO_SWITCH_ON, C.ENABLE_OPERATION): (S.OPERATION_ENABLED, (3, 4)),
    (S.READY_TO_SWITCH_ON, C.DISABLE_VOLTAGE): (S.SWITCH_ON_DISABLED, (7,)),
    (S.READY_TO_SWITCH_ON, C.QUICK_STOP): (S.SWITCH_ON_DISABLED, (7,)),
    (S.SWITCHED_ON, C.ENABLE_OPERATION): (S.OPERATION_ENABLED, (4,)),
    (S.SWITCHED_ON, C.SHUTDOWN): (S.READY_TO_SWITCH_ON, (6,)),
    (S.SWITCHED_ON, C.DISABLE_VOLTAGE): (S.SWITCH_ON_DISABLED, (10,)),
    (S.SWITCHED_ON, C.QUICK_STOP): (S.SWITCH_ON_DISABLED, (10,)),
    (S.OPERATION_ENABLED, C.SWITCH_ON): (S.SWITCHED_ON, (5,)),  # "disable operation"
    (S.OPERATION_ENABLED, C.SHUTDOWN): (S.READY_TO_SWITCH_ON, (8,)),
    (S.OPERATION_ENABLED, C.DISABLE_VOLTAGE): (S.SWITCH_ON_DISABLED, (9,)),
    (S.OPERATION_ENABLED, C.QUICK_STOP): (S.QUICK_STOP_ACTIVE, (11,)),
    (S.QUICK_STOP_ACTIVE, C.DISABLE_VOLTAGE): (S.SWITCH_ON_DISABLED, (12,)),
    (S.FAULT, C.FAULT_RESET): (S.SWITCH_ON_DISABLED, (15,)),
}


@pytest.mark.parametrize("state", list(State))
@pytest.mark.parametrize("command", list(Command))
def test_transition_table(state: State, command: Command) -> None:
    expected = LEGAL.get((state, command), (state, ()))
    got = apply_command(state, command, fault_reset_edge=True, quick_stop_stays=False)
    assert (got.state, got.numbers) == expected


def test_transition_16_only_when_quick_stop_option_stays() -> None:
    assert apply_command(S.QUICK_STOP_ACTIVE, C.ENABLE_OPERATION, False, True).numbers == (16,)
    assert apply_command(S.QUICK_STOP_ACTIVE, C.ENABLE_OPERATION, False, False).numbers == ()


def test_fault_reset_needs_rising_edge() -> None:
    assert apply_command(S.FAULT, C.FAULT_RESET, fault_reset_edge=False, quick_stop_stays=False).numbers == ()


@pytest.mark.parametrize(
    ("cw", "command"),
    [
        (0x0006, C.SHUTDOWN),
        (0x000E, C.SHUTDOWN),  # bit 3 is don't-care for shutdown
        (0x0007, C.SWITCH_ON),
        (0x000F, C.ENABLE_OPERATION),
        (0x0000, C.DISABLE_VOLTAGE),
        (0x000D, C.DISABLE_VOLTAGE),  # bit 1 low wins over everything but bit 7
        (0x0002, C.QUICK_STOP),
        (0x000B, C.QUICK_STOP),
        (0x0080, C.FAULT_RESET),
        (0x008F, C.FAULT_RESET),
    ],
)
def test_decode_controlword(cw: int, command: Command) -> None:
    assert decode_controlword(cw) is command


def test_canonical_controlwords_decode_to_their_command() -> None:
    for cmd, cw in CONTROLWORD.items():
        assert decode_controlword(cw) is cmd


@pytest.mark.parametrize(
    ("sw", "state"),
    [
        (0x0000, S.NOT_READY_TO_SWITCH_ON),
        (0x0040, S.SWITCH_ON_DISABLED),
        (0x0250, S.SWITCH_ON_DISABLED),
        (0x0021, S.READY_TO_SWITCH_ON),
        (0x0231, S.READY_TO_SWITCH_ON),
        (0x0023, S.SWITCHED_ON),
        (0x0027, S.OPERATION_ENABLED),
        (0x1637, S.OPERATION_ENABLED),
        (0x0007, S.QUICK_STOP_ACTIVE),
        (0x000F, S.FAULT_REACTION_ACTIVE),
        (0x0008, S.FAULT),
        (0x0218, S.FAULT),
    ],
)
def test_decode_statusword(sw: int, state: State) -> None:
    assert decode_statusword(sw) is state


def test_state_bits_round_trip_and_undefined_pattern() -> None:
    for state in State:
        assert decode_statusword(state_bits(state)) is state
    with pytest.raises(ValueError, match="does not encode"):
        decode_statusword(0x0001)
