"""Length on the wire of a classic CAN data frame, bit for bit (ISO 11898-1, CAN 2.0A/B).

A frame is, in order (standard 11-bit identifier):

  SOF 1 · identifier 11 · RTR 1 · IDE 1 · r0 1 · DLC 4 · data 8·n · CRC 15
  · CRC delimiter 1 · ACK slot 1 · ACK delimiter 1 · EOF 7

and with a 29-bit identifier the arbitration field is base id 11 · SRR 1 · IDE 1 · id extension 18 ·
RTR 1, followed by r1 · r0 · DLC. Bit stuffing applies from SOF to the last CRC bit: after five equal
bits the transmitter inserts one of the opposite level, and that stuff bit counts towards the next
run (which is why the worst case is one stuff bit per four bits, not per five). A stuff bit after
the last CRC bit is sent too when those five end the CRC. The CRC delimiter, ACK and EOF are fixed
form and never stuffed. Every frame is followed by the 3-bit interframe space (intermission) before
the next one can start, so ``frame_bits`` counts it: it is bus time the next frame cannot use.

The stuff bits are counted from the frame's actual bit sequence, CRC-15 included (``bus.crc15``,
polynomial 0x4599, initial value 0, over SOF..data without stuff bits), so the count is exact, not
the worst-case bound. ``worst_case_bits`` / ``unstuffed_bits`` are the usual bounds for reference
(Davis, Burns, Bril, Lukkien 2007, "Controller Area Network (CAN) schedulability analysis: refuted,
revisited and revised", eq. (3): 8·n + g + 13 + ⌊(g + 8·n − 1)/4⌋ bits with g = 34 standard, 54
extended; the 13 there are CRC delimiter, ACK, EOF and the 3-bit interframe space).

Remote frames (RTR = 1) have no data field whatever their DLC. CAN FD and error frames are out of
scope: ``ValueError``.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache
from typing import Protocol

from acrobot_hil.bus.crc15 import CRC15_POLY, CRC15_TABLE, crc15, crc15_bits, crc15_bytes

__all__ = [
    "CRC15_POLY",
    "IFS_BITS",
    "FrameFields",
    "FrameLike",
    "crc15",
    "frame_bits",
    "frame_time_s",
    "message_bits",
    "stuff_bit_count",
    "stuffed_region",
    "unstuffed_bits",
    "worst_case_bits",
]

IFS_BITS = 3  # interframe space (intermission) after every frame
# Fixed-form tail: CRC delimiter 1, ACK slot 1, ACK delimiter 1, EOF 7.
_TAIL_BITS = 10
# Stuffed bits before the data field: SOF..DLC (19 standard, 39 extended); the CRC adds 15.
_HEADER_STD = 19
_HEADER_EXT = 39


class FrameLike(Protocol):
    """What ``message_bits`` reads from a frame (``can.Message`` has all of it)."""

    arbitration_id: int
    is_extended_id: bool
    is_remote_frame: bool
    is_fd: bool
    is_error_frame: bool
    dlc: int
    data: bytearray


@lru_cache(maxsize=1024)
def _header_crc(head: int, nhead: int) -> int:
    # SOF..DLC repeats for every frame of one COB-ID: its 19 (39) bit-serial steps are cached.
    return crc15_bits(0, head, nhead)


def _check(arbitration_id: int, length: int, extended: bool, dlc: int | None) -> int:
    limit = 0x1FFFFFFF if extended else 0x7FF
    if not 0 <= arbitration_id <= limit:
        raise ValueError(f"{'29' if extended else '11'}-bit identifier out of range: 0x{arbitration_id:X}")
    if length > 8:
        raise ValueError(f"classic CAN carries at most 8 data bytes, got {length}")
    code = length if dlc is None else dlc
    if not 0 <= code <= 15:
        raise ValueError(f"DLC must be 0..15, got {code}")
    return code


def _header(arbitration_id: int, extended: bool, remote: bool, dlc: int) -> tuple[int, int]:
    """SOF..DLC as (bits, length). SOF is dominant (0)."""
    rtr = 1 if remote else 0
    if extended:
        base, ext = arbitration_id >> 18, arbitration_id & 0x3FFFF
        # SOF 0 · base 11 · SRR 1 · IDE 1 · ext 18 · RTR · r1 0 · r0 0 · DLC 4
        bits = (((((base << 2) | 0b11) << 18 | ext) << 1 | rtr) << 2) << 4 | dlc
        return bits, _HEADER_EXT
    # SOF 0 · id 11 · RTR · IDE 0 · r0 0 · DLC 4
    bits = ((arbitration_id << 1 | rtr) << 2) << 4 | dlc
    return bits, _HEADER_STD


def stuffed_region(
    arbitration_id: int,
    data: bytes | bytearray = b"",
    *,
    extended: bool = False,
    remote: bool = False,
    dlc: int | None = None,
) -> tuple[int, int]:
    """The frame's bits from SOF to the last CRC bit, before stuffing, as (bits MSB first, length).

    ``dlc``: only for a remote frame, whose DLC says what it asks for and which carries no data."""
    if dlc is not None and not remote and dlc != len(data):
        raise ValueError(f"DLC {dlc} of a data frame must equal its {len(data)} data bytes")
    payload = b"" if remote else bytes(data)
    dlc = _check(arbitration_id, len(data), extended, dlc)
    head, nhead = _header(arbitration_id, extended, remote, dlc)
    crc = crc15_bytes(_header_crc(head, nhead), payload)
    nbits = nhead + 8 * len(payload)
    bits = (head << (8 * len(payload))) | int.from_bytes(payload, "big") if payload else head
    return (bits << 15) | crc, nbits + 15


def stuff_bit_count(bits: int | Sequence[int], nbits: int | None = None) -> int:
    """How many stuff bits a transmitter inserts into this bit sequence (a sequence of 0/1, or an
    integer of ``nbits`` bits MSB first). A stuff bit counts towards the run that follows it."""
    if isinstance(bits, int):
        if nbits is None:
            raise ValueError("nbits is required for an integer bit string")
        text = format(bits, f"0{nbits}b") if nbits else ""
        if len(text) != nbits:
            raise ValueError(f"value does not fit in {nbits} bits")
    else:
        if any(b not in (0, 1) for b in bits):
            raise ValueError("bits must be 0 or 1")
        text = "".join("1" if b else "0" for b in bits)
    stuffed = 0
    carry = 0  # 1 when the previous run ended in a stuff bit, which has this run's level
    i, n = 0, len(text)
    while i < n:
        j = i + 1
        while j < n and text[j] == text[i]:
            j += 1
        count = carry + (j - i)
        stuffed += count // 5
        carry = 1 if count % 5 == 0 else 0
        i = j
    return stuffed


def _stuff_step(state: int, bit: int) -> tuple[int, int]:
    # state = level * 5 + count: ``count`` equal bits at ``level`` on the wire so far (stuff bits
    # included), 0..4; a fifth one is followed by a stuff bit, which starts the opposite run at 1.
    level, count = divmod(state, 5)
    if bit != level:
        return bit * 5 + 1, 0
    if count + 1 == 5:
        return (1 - level) * 5 + 1, 1
    return level * 5 + count + 1, 0


def _stuff_table() -> tuple[tuple[tuple[int, int], ...], ...]:
    # Eight bits per look-up: (state after the byte, stuff bits inserted in it), per state.
    rows = []
    for state in range(10):
        row = []
        for byte in range(256):
            s, n = state, 0
            for i in range(7, -1, -1):
                s, k = _stuff_step(s, (byte >> i) & 1)
                n += k
            row.append((s, n))
        rows.append(tuple(row))
    return tuple(rows)


_STUFF = _stuff_table()
_IDLE = 5  # level 1 (the idle bus is recessive), count 0: SOF then starts the first run


@lru_cache(maxsize=1024)
def _after_header(arbitration_id: int, extended: bool, remote: bool, dlc: int) -> tuple[int, int, int, int]:
    """(CRC register, stuff state, stuff bits, length) after SOF..DLC: the same for every frame of a COB-ID."""
    head, nhead = _header(arbitration_id, extended, remote, dlc)
    state, stuffed = _IDLE, 0
    for i in range(nhead - 1, -1, -1):
        state, k = _stuff_step(state, (head >> i) & 1)
        stuffed += k
    return crc15_bits(0, head, nhead), state, stuffed, nhead


@lru_cache(maxsize=4096)
def _exact(arbitration_id: int, data: bytes, extended: bool, remote: bool, dlc: int) -> int:
    # One pass over the data bytes, CRC and stuffing together (byte tables), from the cached header
    # state; then the 15 CRC bits. Equal to stuffing ``stuffed_region`` bit by bit (tests/bus check it).
    crc, state, stuffed, nbits = _after_header(arbitration_id, extended, remote, dlc)
    table, stuff = CRC15_TABLE, _STUFF
    for byte in data:
        crc = ((crc << 8) & 0x7FFF) ^ table[((crc >> 7) ^ byte) & 0xFF]
        state, k = stuff[state][byte]
        stuffed += k
    state, k = stuff[state][crc >> 7]  # the CRC's first 8 bits, then its last 7 one by one
    stuffed += k
    for i in range(6, -1, -1):
        state, k = _stuff_step(state, (crc >> i) & 1)
        stuffed += k
    return nbits + 8 * len(data) + 15 + stuffed + _TAIL_BITS + IFS_BITS


def frame_bits(
    arbitration_id: int,
    data: bytes | bytearray = b"",
    *,
    extended: bool = False,
    remote: bool = False,
    dlc: int | None = None,
    ifs: bool = True,
) -> int:
    """Exact bits on the wire of one classic CAN frame, stuff bits from its actual content, plus the
    3-bit interframe space (``ifs=False``: the frame alone, SOF to the end of EOF).

    Results are cached (4096 frames): a control cycle repeats most of its frames (SYNC, heartbeat,
    an unchanged RPDO); an uncached count costs a few µs of CPU in pure Python."""
    if remote and data:
        raise ValueError("a remote frame carries no data (give its dlc instead)")
    code = _check(arbitration_id, len(data), extended, dlc if remote else None)
    bits = _exact(arbitration_id, bytes(data), extended, remote, code)
    return bits if ifs else bits - IFS_BITS


def message_bits(msg: FrameLike, *, ifs: bool = True) -> int:
    """``frame_bits`` of a ``can.Message`` (or anything with its fields); a remote frame has no data."""
    if msg.is_fd or msg.is_error_frame:
        raise ValueError("only classic CAN data and remote frames have a defined length here")
    return frame_bits(
        msg.arbitration_id,
        b"" if msg.is_remote_frame else msg.data,
        extended=msg.is_extended_id,
        remote=msg.is_remote_frame,
        dlc=msg.dlc if msg.is_remote_frame else None,
        ifs=ifs,
    )


FrameFields = tuple[int, bytes | bytearray] | tuple[int, bytes | bytearray, bool]


def frame_time_s(frame: FrameLike | FrameFields, bitrate: float) -> float:
    """Seconds one frame (with its interframe space) occupies the bus at ``bitrate`` bit/s.

    ``frame``: a ``can.Message`` or ``(arbitration_id, data[, extended])``."""
    if not (bitrate > 0 and bitrate < float("inf")):
        raise ValueError(f"bitrate must be a positive finite number (bit/s), got {bitrate!r}")
    if isinstance(frame, tuple):
        extended = bool(frame[2]) if len(frame) == 3 else False
        bits = frame_bits(frame[0], frame[1], extended=extended)
    else:
        bits = message_bits(frame)
    return bits / bitrate


def unstuffed_bits(length: int, *, extended: bool = False, ifs: bool = True) -> int:
    """Bits of a data frame with ``length`` data bytes and no stuff bits at all (the lower bound)."""
    if not 0 <= length <= 8:
        raise ValueError(f"classic CAN carries 0..8 data bytes, got {length}")
    g = (_HEADER_EXT if extended else _HEADER_STD) + 15
    return g + 8 * length + _TAIL_BITS + (IFS_BITS if ifs else 0)


def worst_case_bits(length: int, *, extended: bool = False, ifs: bool = True) -> int:
    """The upper bound with the most stuff bits the stuffed region can hold, ⌊(g + 8·n − 1)/4⌋
    (Davis et al. 2007, eq. 3); an actual frame's ``frame_bits`` never exceeds it."""
    g = (_HEADER_EXT if extended else _HEADER_STD) + 15
    return unstuffed_bits(length, extended=extended, ifs=ifs) + (g + 8 * length - 1) // 4
