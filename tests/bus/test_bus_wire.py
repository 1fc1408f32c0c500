"""Frame length on the wire: textbook bounds, CRC-15 against its catalogue value and an independent
polynomial division, stuff bits against a literal transmitter simulation and two hand-worked frames."""

from __future__ import annotations

import random

import can
import pytest

from acrobot_hil.bus import wire

CAN_POLY = 0xC599  # x^15 + x^14 + x^10 + x^8 + x^7 + x^4 + x^3 + 1, written out (not taken from wire.py)


def bits_of(value: int, n: int) -> list[int]:
    return [(value >> i) & 1 for i in range(n - 1, -1, -1)]


def crc_by_division(bits: list[int]) -> int:
    """CRC as the textbook defines it: the remainder of message·x^15 divided by the generator (mod 2)."""
    rem = 0
    for b in [*bits, *([0] * 15)]:
        rem = (rem << 1) | b
        if rem >> 15:
            rem ^= CAN_POLY
    return rem


def transmit(bits: list[int]) -> list[int]:
    """What a transmitter puts on the wire for the stuffed region: the bits, with a complement
    inserted after every five equal wire bits (stuff bits included in the count)."""
    out: list[int] = []
    run = 0
    for b in bits:
        run = run + 1 if out and out[-1] == b else 1
        out.append(b)
        if run == 5:
            out.append(1 - b)
            run = 1
    return out


def frame_region_bits(arbitration_id: int, data: bytes, extended: bool = False) -> list[int]:
    """SOF..data, built field by field from the standard's layout (not from wire.py's header code)."""
    if extended:
        fields = [
            (0, 1),
            (arbitration_id >> 18, 11),
            (1, 1),  # SRR recessive
            (1, 1),  # IDE recessive
            (arbitration_id & 0x3FFFF, 18),
            (0, 1),  # RTR: data frame
            (0, 2),  # r1, r0
            (len(data), 4),
        ]
    else:
        fields = [(0, 1), (arbitration_id, 11), (0, 1), (0, 1), (0, 1), (len(data), 4)]
    out: list[int] = []
    for value, n in fields:
        out += bits_of(value, n)
    for byte in data:
        out += bits_of(byte, 8)
    return out


def reference_bits(arbitration_id: int, data: bytes, extended: bool = False) -> int:
    body = frame_region_bits(arbitration_id, data, extended)
    region = body + bits_of(crc_by_division(body), 15)
    return len(transmit(region)) + 10 + 3  # CRC delimiter, ACK 2, EOF 7; interframe space 3


def test_textbook_bounds() -> None:
    # 8 data bytes, 11-bit id: 108 bits without stuffing, 111 with the interframe space; Davis et al.'s
    # worst case 135 with it (24 stuff bits). 29-bit: 128 / 131 and 160.
    assert wire.unstuffed_bits(8, ifs=False) == 108
    assert wire.unstuffed_bits(8) == 111
    assert wire.worst_case_bits(8) == 135
    assert wire.worst_case_bits(8, ifs=False) == 132
    assert wire.unstuffed_bits(0) == 47
    assert wire.worst_case_bits(0) == 55
    assert wire.unstuffed_bits(8, extended=True) == 131
    assert wire.worst_case_bits(8, extended=True) == 160


def test_crc15_catalogue_check_value() -> None:
    # CRC-15/CAN in the CRC catalogue (poly 0x4599, init 0, no reflection): check("123456789") = 0x059E.
    assert wire.crc15(int.from_bytes(b"123456789", "big"), 72) == 0x059E
    assert crc_by_division(bits_of(int.from_bytes(b"123456789", "big"), 72)) == 0x059E


def test_stuffing_hand_sequences() -> None:
    assert wire.stuff_bit_count([0, 0, 0, 0]) == 0
    assert wire.stuff_bit_count([0] * 5) == 1  # a stuff bit follows the fifth, even at the end
    assert wire.stuff_bit_count([0] * 10) == 2
    # 00000 [1] 1111 [0]: the stuff bit 1 makes the following four 1s a run of five.
    assert wire.stuff_bit_count([0] * 5 + [1] * 4) == 2
    assert wire.stuff_bit_count([0, 1] * 20) == 0
    assert wire.stuff_bit_count(0b000001111, 9) == 2


def test_hand_worked_frames() -> None:
    # id 0, no data: SOF..DLC is 19 zeros, the CRC of zeros is 0, so 34 zeros: a stuff bit after each
    # five, 6 in all. 34 + 6 + 10 + 3 = 53.
    assert wire.stuffed_region(0) == (0, 34)
    assert wire.frame_bits(0) == 53
    # SYNC (0x080, no data): 0 00010000000 0 0 0 0000, CRC 0x1C05 = 001110000000101.
    # Runs: 0×4, 1, 0×16 (stuff after 5, 10, 15), 1×3, 0×7 (stuff after 5), 1, 0, 1 → 4 stuff bits.
    region, n = wire.stuffed_region(0x080)
    assert format(region, f"0{n}b") == "0000100000000000000" + "001110000000101"
    assert wire.stuff_bit_count(region, n) == 4
    assert wire.frame_bits(0x080) == 34 + 4 + 10 + 3
    assert wire.frame_bits(0x080, ifs=False) == 48


def test_exact_count_matches_transmitter_and_bounds() -> None:
    rng = random.Random(12)
    for _ in range(600):
        extended = rng.random() < 0.3
        ident = rng.getrandbits(29 if extended else 11)
        n = rng.randint(0, 8)
        data = bytes(rng.getrandbits(8) for _ in range(n))
        got = wire.frame_bits(ident, data, extended=extended)
        assert got == reference_bits(ident, data, extended), (hex(ident), data.hex())
        assert wire.unstuffed_bits(n, extended=extended) <= got <= wire.worst_case_bits(n, extended=extended)


def test_runs_of_equal_bytes() -> None:
    # The densest stuffing: long runs (0x00 / 0xFF payloads, ids of all ones) against the reference.
    for ident in (0x000, 0x7FF, 0x0F0, 0x555):
        for data in (b"", b"\x00" * 8, b"\xff" * 8, b"\x0f\xf0" * 4, b"\x07\xc1\xf0\x7c" * 2):
            assert wire.frame_bits(ident, data) == reference_bits(ident, data)


def test_message_and_time() -> None:
    msg = can.Message(arbitration_id=0x182, data=bytes([0x37, 0x02, 0x10, 0, 0, 0, 0xE8, 0x03]), is_extended_id=False)
    bits = wire.message_bits(msg)
    assert bits == reference_bits(0x182, bytes(msg.data))
    assert wire.frame_time_s(msg, 1_000_000) == pytest.approx(bits * 1e-6, rel=1e-12)
    assert wire.frame_time_s((0x182, bytes(msg.data)), 500_000) == pytest.approx(bits * 2e-6, rel=1e-12)
    ext = can.Message(arbitration_id=0x18FF50E5, data=b"\x01\x02", is_extended_id=True)
    assert wire.message_bits(ext) == reference_bits(0x18FF50E5, b"\x01\x02", extended=True)
    assert wire.frame_time_s((0x18FF50E5, b"\x01\x02", True), 1e6) == pytest.approx(wire.message_bits(ext) * 1e-6)


def test_remote_frame_has_no_data_field() -> None:
    # RTR recessive, DLC 4, no data: 19 + 15 bits stuffed, against the reference with the RTR bit set.
    msg = can.Message(arbitration_id=0x702, is_remote_frame=True, dlc=4, is_extended_id=False)
    body = bits_of(0, 1) + bits_of(0x702, 11) + [1, 0, 0] + bits_of(4, 4)
    want = len(transmit(body + bits_of(crc_by_division(body), 15))) + 13
    assert wire.message_bits(msg) == want


@pytest.mark.parametrize(
    "call",
    [
        lambda: wire.frame_bits(0x800),
        lambda: wire.frame_bits(1 << 29, extended=True),
        lambda: wire.frame_bits(-1),
        lambda: wire.frame_bits(0x100, bytes(9)),
        lambda: wire.frame_bits(0x100, b"\x01", remote=True),
        lambda: wire.message_bits(can.Message(arbitration_id=1, data=bytes(12), is_fd=True)),
        lambda: wire.frame_time_s((0x100, b""), 0.0),
        lambda: wire.frame_time_s((0x100, b""), float("nan")),
        lambda: wire.frame_time_s((0x100, b""), float("inf")),
        lambda: wire.unstuffed_bits(9),
        lambda: wire.stuff_bit_count([0, 2]),
    ],
)
def test_bad_input_is_value_error(call: object) -> None:
    with pytest.raises(ValueError):
        call()  # type: ignore[operator]
