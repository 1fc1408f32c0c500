"""CiA 301 emergency (EMCY) frames and the error codes this project uses."""

from __future__ import annotations

import struct
from enum import IntEnum
from typing import NamedTuple

import can

from acrobot_hil.cia.cob import Function, cob_id


class EmcyCode(IntEnum):
    """Emergency error codes (CiA 301 table 21, CiA 402 annex)."""

    NO_ERROR = 0x0000  # error reset
    GENERIC = 0x1000
    CONTINUOUS_OVERCURRENT = 0x2310  # CiA 402
    SHORT_CIRCUIT = 0x2320
    DC_LINK_OVERVOLTAGE = 0x3210
    SOFTWARE = 0x6100  # internal software error
    POSITION_SENSOR = 0x7305  # CiA 402 incremental sensor 1 fault
    COMMUNICATION = 0x8100
    CAN_OVERRUN = 0x8110
    CAN_ERROR_PASSIVE = 0x8120
    HEARTBEAT = 0x8130  # life guard / heartbeat consumer error
    RECOVERED_BUS_OFF = 0x8140
    PROTOCOL = 0x8200
    PDO_LENGTH = 0x8210  # PDO not processed: too short
    PDO_LENGTH_EXCEEDED = 0x8220
    SYNC_LENGTH = 0x8240  # unexpected SYNC data length
    RPDO_TIMEOUT = 0x8250
    SYNC_CONTROLLER = 0x8700  # CiA 402: sync controller (used for SYNC loss)
    DEVICE_SPECIFIC = 0xFF00


class ErrorRegister:
    """Bits of 0x1001 error register."""

    GENERIC = 0x01
    CURRENT = 0x02
    VOLTAGE = 0x04
    TEMPERATURE = 0x08
    COMMUNICATION = 0x10
    DEVICE_PROFILE = 0x20
    MANUFACTURER = 0x80


class Emcy(NamedTuple):
    code: int
    error_register: int
    data: bytes  # 5 manufacturer-specific bytes


def emcy_message(node_id: int, code: int, error_register: int, data: bytes = b"") -> can.Message:
    """An EMCY frame: u16 code, u8 error register, 5 manufacturer bytes (zero padded)."""
    payload = struct.pack("<HB", code & 0xFFFF, error_register & 0xFF) + bytes(data[:5]).ljust(5, b"\x00")
    return can.Message(arbitration_id=cob_id(Function.EMCY, node_id), is_extended_id=False, data=payload)


def decode_emcy(data: bytes | bytearray) -> Emcy | None:
    """Parse an EMCY payload; ``None`` unless the DLC is 8."""
    if len(data) != 8:
        return None
    code, reg = struct.unpack_from("<HB", data)
    return Emcy(code, reg, bytes(data[3:8]))


def emcy_name(code: int) -> str:
    try:
        return EmcyCode(code).name.lower()
    except ValueError:
        return f"0x{code:04X}"
