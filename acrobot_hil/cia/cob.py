"""CiA 301 predefined connection set: COB-IDs by function code and node id."""

from __future__ import annotations

from enum import IntEnum
from typing import NamedTuple

NMT_COB_ID = 0x000
SYNC_COB_ID = 0x080
LSS_MASTER_COB_ID = 0x7E5
LSS_SLAVE_COB_ID = 0x7E4

#: Ground-truth frames of the emulator (not CANopen; outside the predefined set).
#: 0x7A0: θ_p, θ_a as float32 LE (rad); 0x7A1: ω_p, ω_a float32 (rad/s);
#: 0x7A2: τ applied float32 (N·m) + SYNC count uint32.
TRUTH_COB_ID_BASE = 0x7A0


class Function(IntEnum):
    """Function code base of each node-addressed COB-ID (COB-ID = base + node id)."""

    EMCY = 0x080
    TPDO1 = 0x180
    RPDO1 = 0x200
    TPDO2 = 0x280
    RPDO2 = 0x300
    TPDO3 = 0x380
    RPDO3 = 0x400
    TPDO4 = 0x480
    RPDO4 = 0x500
    SDO_TX = 0x580  # server -> client (response)
    SDO_RX = 0x600  # client -> server (request)
    HEARTBEAT = 0x700


def cob_id(function: Function, node_id: int) -> int:
    """COB-ID of ``function`` for ``node_id`` (1..127)."""
    if not 1 <= node_id <= 127:
        raise ValueError(f"node id {node_id} out of range 1..127")
    return int(function) + node_id


def tpdo_cob_id(n: int, node_id: int) -> int:
    """Default COB-ID of TPDO ``n`` (1..4) of ``node_id``."""
    return 0x180 + 0x100 * (n - 1) + node_id


def rpdo_cob_id(n: int, node_id: int) -> int:
    """Default COB-ID of RPDO ``n`` (1..4) of ``node_id``."""
    return 0x200 + 0x100 * (n - 1) + node_id


class Decoded(NamedTuple):
    function: str  # "NMT", "SYNC", "EMCY", "TPDO1".."RPDO4", "SDO_TX", "SDO_RX", "HEARTBEAT", "LSS", "OTHER"
    node_id: int | None


def classify(can_id: int) -> Decoded:
    """Which predefined-set function an 11-bit COB-ID belongs to (for logs and dispatch)."""
    if can_id == NMT_COB_ID:
        return Decoded("NMT", None)
    if can_id == SYNC_COB_ID:
        return Decoded("SYNC", None)
    if can_id in (LSS_MASTER_COB_ID, LSS_SLAVE_COB_ID):
        return Decoded("LSS", None)
    base, node = can_id & 0x780, can_id & 0x7F
    if node == 0:
        return Decoded("OTHER", None)
    for f in Function:
        if f.value == base:
            return Decoded(f.name, node)
    return Decoded("OTHER", None)
