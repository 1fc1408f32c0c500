"""CAN's CRC-15 (ISO 11898-1 §10.4.2.6): polynomial 0x4599, initial value 0, MSB first.

Bit-serial for any bit string, and a byte-at-a-time table for the data field (the same register update,
eight steps folded into one look-up); ``bus.wire`` needs the CRC's bits to count the stuff bits in it.
"""

from __future__ import annotations

__all__ = ["CRC15_POLY", "CRC15_TABLE", "crc15", "crc15_bits", "crc15_bytes"]

CRC15_POLY = 0x4599  # x^15 + x^14 + x^10 + x^8 + x^7 + x^4 + x^3 + 1


def _crc_table() -> tuple[int, ...]:
    # CRC-15 one byte (eight bits, MSB first) at a time: the same register update as the
    # bit-serial definition, eight steps folded into one table look-up.
    table = []
    for byte in range(256):
        crc = byte << 7
        for _ in range(8):
            crc = ((crc << 1) ^ CRC15_POLY) if crc & 0x4000 else (crc << 1)
        table.append(crc & 0x7FFF)
    return tuple(table)


CRC15_TABLE = _crc_table()


def crc15_bits(crc: int, value: int, nbits: int) -> int:
    """Advance the CRC-15 register over the ``nbits`` low bits of ``value``, MSB first (ISO 11898-1 §10.4.2.6)."""
    for i in range(nbits - 1, -1, -1):
        nxt = ((value >> i) & 1) ^ ((crc >> 14) & 1)
        crc = (crc << 1) & 0x7FFF
        if nxt:
            crc ^= CRC15_POLY
    return crc


def crc15_bytes(crc: int, data: bytes | bytearray) -> int:
    for byte in data:
        crc = ((crc << 8) & 0x7FFF) ^ CRC15_TABLE[((crc >> 7) ^ byte) & 0xFF]
    return crc


def crc15(value: int, nbits: int) -> int:
    """CAN CRC-15 of a bit string given as an integer of ``nbits`` bits (MSB first)."""
    if nbits < 0 or value < 0 or value >> nbits:
        raise ValueError(f"value does not fit in {nbits} bits")
    return crc15_bits(0, value, nbits)
