"""CiA 301 PDO codec: mapping entries, pack/unpack, communication parameters.

A PDO's layout is a list of ``PdoEntry`` (object index, sub-index, data type),
packed little-endian in order, at most 64 bits. ``mapping_value`` /
``decode_mapping_value`` convert an entry to and from the UNSIGNED32 written
to 0x1600+n / 0x1A00+n (index << 16 | sub << 8 | bit length).

Communication parameter objects (0x1400+n RPDO, 0x1800+n TPDO):
  sub 1 COB-ID (bit 31 set = PDO disabled), sub 2 transmission type
  (0 acyclic-synchronous, 1..240 every n-th SYNC, 254/255 event driven),
  sub 3 inhibit time (100 µs), sub 5 event timer (ms; for RPDOs the
  deadline-monitoring timeout), sub 6 SYNC start value.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum

__all__ = [
    "COB_ID_INVALID",
    "COB_ID_NO_RTR",
    "DataType",
    "PdoEntry",
    "PdoMap",
    "decode_mapping_value",
    "mapping_value",
    "parse_entry_spec",
]


def parse_entry_spec(spec: str) -> tuple[int, int]:
    """``"0x6041"`` or ``"0x6041:00"`` (hex) → (index, subindex)."""
    text = spec.strip()
    idx_text, _, sub_text = text.partition(":")
    try:
        index = int(idx_text, 16)
        sub = int(sub_text, 16) if sub_text else 0
    except ValueError:
        raise ValueError(f"PDO entry {spec!r} is not INDEX[:SUB] in hex, e.g. 0x6041 or 0x6030:01") from None
    if not (0 <= index <= 0xFFFF and 0 <= sub <= 0xFF):
        raise ValueError(f"PDO entry {spec!r} out of range")
    return index, sub


COB_ID_INVALID = 1 << 31
COB_ID_NO_RTR = 1 << 30


class DataType(IntEnum):
    """CiA 301 static data types that may appear in a PDO."""

    BOOLEAN = 0x01
    INTEGER8 = 0x02
    INTEGER16 = 0x03
    INTEGER32 = 0x04
    UNSIGNED8 = 0x05
    UNSIGNED16 = 0x06
    UNSIGNED32 = 0x07
    REAL32 = 0x08
    INTEGER64 = 0x15
    UNSIGNED64 = 0x1B


_FORMATS: dict[DataType, str] = {
    DataType.BOOLEAN: "?",
    DataType.INTEGER8: "b",
    DataType.INTEGER16: "h",
    DataType.INTEGER32: "l",
    DataType.UNSIGNED8: "B",
    DataType.UNSIGNED16: "H",
    DataType.UNSIGNED32: "L",
    DataType.REAL32: "f",
    DataType.INTEGER64: "q",
    DataType.UNSIGNED64: "Q",
}


def bit_length(data_type: DataType) -> int:
    return 8 * struct.calcsize("<" + _FORMATS[data_type])


@dataclass(frozen=True, slots=True)
class PdoEntry:
    index: int
    subindex: int
    data_type: DataType

    @property
    def bits(self) -> int:
        return bit_length(self.data_type)


def mapping_value(entry: PdoEntry) -> int:
    """The UNSIGNED32 for a mapping-parameter sub-entry."""
    return (entry.index & 0xFFFF) << 16 | (entry.subindex & 0xFF) << 8 | entry.bits


def decode_mapping_value(value: int) -> tuple[int, int, int]:
    """(index, subindex, bit length) of a mapping-parameter sub-entry."""
    return (value >> 16) & 0xFFFF, (value >> 8) & 0xFF, value & 0xFF


class PdoMap:
    """A fixed PDO layout; ``pack``/``unpack`` are the hot path (one precompiled struct)."""

    def __init__(self, entries: Sequence[PdoEntry]) -> None:
        self.entries = tuple(entries)
        self._struct = struct.Struct("<" + "".join(_FORMATS[e.data_type] for e in self.entries))
        if self._struct.size > 8:
            raise ValueError(f"PDO mapping of {self._struct.size} bytes exceeds 8")

    @property
    def size(self) -> int:
        """Payload length in bytes (the DLC of the PDO)."""
        return self._struct.size

    def pack(self, values: Sequence[int | float | bool]) -> bytes:
        """Payload for ``values`` in mapping order (integers must fit their type)."""
        return self._struct.pack(*values)

    def pack_into(self, buffer: bytearray, values: Sequence[int | float | bool]) -> None:
        """``pack`` written into ``buffer`` (at least ``size`` bytes) in place: no new bytes object per frame."""
        self._struct.pack_into(buffer, 0, *values)

    def unpack(self, data: bytes | bytearray) -> tuple[int | float | bool, ...]:
        """Values in mapping order; raises ``ValueError`` unless ``len(data) == size``."""
        if len(data) != self._struct.size:
            raise ValueError(f"PDO payload of {len(data)} bytes, mapping needs {self._struct.size}")
        return tuple(self._struct.unpack(data))

    def __repr__(self) -> str:
        inner = ", ".join(f"0x{e.index:04X}:{e.subindex:02X}/{e.bits}" for e in self.entries)
        return f"PdoMap({inner})"
