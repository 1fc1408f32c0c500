"""CiA 301 network management: NMT commands, NMT states, heartbeat and boot-up frames."""

from __future__ import annotations

from enum import IntEnum
from typing import NamedTuple

import can

from acrobot_hil.cia.cob import NMT_COB_ID, Function, cob_id


class NmtCommand(IntEnum):
    """Command specifier, byte 0 of an NMT frame."""

    START = 0x01
    STOP = 0x02
    ENTER_PRE_OPERATIONAL = 0x80
    RESET_NODE = 0x81
    RESET_COMMUNICATION = 0x82


class NmtState(IntEnum):
    """Node state as carried in heartbeat byte 0 (bit 7, the toggle bit, is masked off)."""

    BOOTUP = 0x00
    STOPPED = 0x04
    OPERATIONAL = 0x05
    PRE_OPERATIONAL = 0x7F


def nmt_message(command: NmtCommand, node_id: int = 0) -> can.Message:
    """An NMT command frame; ``node_id`` 0 addresses every node."""
    if not 0 <= node_id <= 127:
        raise ValueError(f"node id {node_id} out of range 0..127")
    return can.Message(arbitration_id=NMT_COB_ID, is_extended_id=False, data=bytes([int(command), node_id]))


class NmtRequest(NamedTuple):
    command: NmtCommand
    node_id: int  # 0 = all nodes


def decode_nmt(data: bytes | bytearray) -> NmtRequest | None:
    """Parse an NMT frame; ``None`` if the DLC is not 2 or the command is unknown."""
    if len(data) != 2:
        return None
    try:
        command = NmtCommand(data[0])
    except ValueError:
        return None
    return NmtRequest(command, data[1])


def heartbeat_message(node_id: int, state: NmtState) -> can.Message:
    """Heartbeat (or, with ``NmtState.BOOTUP``, the boot-up message) of ``node_id``."""
    return can.Message(
        arbitration_id=cob_id(Function.HEARTBEAT, node_id), is_extended_id=False, data=bytes([int(state)])
    )


def bootup_message(node_id: int) -> can.Message:
    return heartbeat_message(node_id, NmtState.BOOTUP)


def decode_heartbeat(data: bytes | bytearray) -> NmtState | None:
    """NMT state from a heartbeat payload; ``None`` when the DLC is not 1 or the state is unknown."""
    if len(data) != 1:
        return None
    try:
        return NmtState(data[0] & 0x7F)
    except ValueError:
        return None


def heartbeat_consumer_entry(node_id: int, time_ms: int) -> int:
    """Value of a 0x1016 sub-entry: monitor ``node_id`` with ``time_ms`` heartbeat timeout."""
    if not 0 <= time_ms <= 0xFFFF:
        raise ValueError(f"heartbeat consumer time {time_ms} ms out of range 0..65535")
    return (node_id & 0xFF) << 16 | time_ms


def decode_heartbeat_consumer_entry(value: int) -> tuple[int, int]:
    """(node id, timeout ms) of a 0x1016 sub-entry."""
    return (value >> 16) & 0xFF, value & 0xFFFF
