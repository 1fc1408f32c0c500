"""CiA 301 SDO codec: expedited and segmented transfers, abort codes.

Pure functions that build and parse the 8-byte SDO payloads, for both the
client (controller) and the server (emulator) side. Block transfer is not
implemented; a server answers it with abort 0x05040001 and a client never
starts one. ``SdoClient`` (in ``acrobot_hil.cia.sdo_client``) runs the
client protocol over a ``Transport``.

Command byte layout (byte 0):
  client: 0x00 | t<<4 | n<<1 | c   download segment
          0x20 | n<<2 | e<<1 | s   initiate download
          0x40                     initiate upload
          0x60 | t<<4              upload segment
          0x80                     abort
  server: 0x00 | t<<4 | n<<1 | c   upload segment
          0x20 | t<<4              download segment response
          0x40 | n<<2 | e<<1 | s   initiate upload response
          0x60                     initiate download response
          0x80                     abort
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum

# Command specifiers (bits 7..5 of byte 0).
CCS_DOWNLOAD_SEGMENT = 0
CCS_INITIATE_DOWNLOAD = 1
CCS_INITIATE_UPLOAD = 2
CCS_UPLOAD_SEGMENT = 3
CS_ABORT = 4
CCS_BLOCK_UPLOAD = 5
CCS_BLOCK_DOWNLOAD = 6
SCS_UPLOAD_SEGMENT = 0
SCS_DOWNLOAD_SEGMENT = 1
SCS_INITIATE_UPLOAD = 2
SCS_INITIATE_DOWNLOAD = 3


class SdoAbortCode(IntEnum):
    """SDO abort codes (CiA 301 table 22)."""

    TOGGLE_NOT_ALTERNATED = 0x05030000
    TIMEOUT = 0x05040000
    INVALID_COMMAND = 0x05040001
    INVALID_BLOCK_SIZE = 0x05040002
    OUT_OF_MEMORY = 0x05040005
    UNSUPPORTED_ACCESS = 0x06010000
    WRITE_ONLY = 0x06010001  # attempt to read a write-only object
    READ_ONLY = 0x06010002  # attempt to write a read-only object
    OBJECT_DOES_NOT_EXIST = 0x06020000
    NOT_MAPPABLE = 0x06040041
    PDO_LENGTH_EXCEEDED = 0x06040042
    PARAMETER_INCOMPATIBLE = 0x06040043
    INTERNAL_INCOMPATIBILITY = 0x06040047
    HARDWARE_ERROR = 0x06060000
    LENGTH_MISMATCH = 0x06070010
    LENGTH_TOO_HIGH = 0x06070012
    LENGTH_TOO_LOW = 0x06070013
    SUBINDEX_DOES_NOT_EXIST = 0x06090011
    INVALID_VALUE = 0x06090030  # value range of parameter exceeded
    VALUE_TOO_HIGH = 0x06090031
    VALUE_TOO_LOW = 0x06090032
    GENERAL_ERROR = 0x08000000
    CANNOT_STORE = 0x08000020
    CANNOT_STORE_LOCAL_CONTROL = 0x08000021
    CANNOT_STORE_DEVICE_STATE = 0x08000022  # e.g. PDO change while operational
    NO_DATA = 0x08000024


def abort_name(code: int) -> str:
    try:
        return SdoAbortCode(code).name.lower()
    except ValueError:
        return f"0x{code:08X}"


class SdoError(Exception):
    """An SDO transfer failed. ``code`` is the abort code (TIMEOUT when no answer came)."""

    def __init__(self, index: int, subindex: int, code: int, message: str | None = None) -> None:
        self.index, self.subindex, self.code = index, subindex, code
        text = message or f"SDO 0x{index:04X}:{subindex:02X} aborted: {abort_name(code)} (0x{code:08X})"
        super().__init__(text)


_HDR = struct.Struct("<BHB")


def _frame(command: int, index: int, subindex: int, payload: bytes = b"") -> bytes:
    return _HDR.pack(command, index, subindex) + payload.ljust(4, b"\x00")[:4]


# ---- client requests ---------------------------------------------------------------------------------------


def upload_request(index: int, subindex: int) -> bytes:
    return _frame(CCS_INITIATE_UPLOAD << 5, index, subindex)


def upload_segment_request(toggle: int) -> bytes:
    return bytes([CCS_UPLOAD_SEGMENT << 5 | (toggle & 1) << 4]) + bytes(7)


def download_expedited(index: int, subindex: int, data: bytes) -> bytes:
    """Initiate download carrying 1..4 bytes, size indicated."""
    if not 1 <= len(data) <= 4:
        raise ValueError(f"expedited download carries 1..4 bytes, got {len(data)}")
    return _frame(CCS_INITIATE_DOWNLOAD << 5 | (4 - len(data)) << 2 | 0b11, index, subindex, data)


def download_initiate_segmented(index: int, subindex: int, size: int) -> bytes:
    return _frame(CCS_INITIATE_DOWNLOAD << 5 | 0b01, index, subindex, struct.pack("<L", size))


def download_segment(toggle: int, chunk: bytes, last: bool) -> bytes:
    if not 0 <= len(chunk) <= 7:
        raise ValueError("a segment carries 0..7 bytes")
    cmd = CCS_DOWNLOAD_SEGMENT << 5 | (toggle & 1) << 4 | (7 - len(chunk)) << 1 | int(last)
    return bytes([cmd]) + chunk.ljust(7, b"\x00")


def abort_message(index: int, subindex: int, code: int) -> bytes:
    return _HDR.pack(CS_ABORT << 5, index, subindex) + struct.pack("<L", code & 0xFFFFFFFF)


# ---- server responses --------------------------------------------------------------------------------------


def upload_expedited_response(index: int, subindex: int, data: bytes) -> bytes:
    if not 1 <= len(data) <= 4:
        raise ValueError("expedited upload carries 1..4 bytes")
    return _frame(SCS_INITIATE_UPLOAD << 5 | (4 - len(data)) << 2 | 0b11, index, subindex, data)


def upload_segmented_response(index: int, subindex: int, size: int) -> bytes:
    return _frame(SCS_INITIATE_UPLOAD << 5 | 0b01, index, subindex, struct.pack("<L", size))


def upload_segment_response(toggle: int, chunk: bytes, last: bool) -> bytes:
    if not 0 <= len(chunk) <= 7:
        raise ValueError("a segment carries 0..7 bytes")
    cmd = SCS_UPLOAD_SEGMENT << 5 | (toggle & 1) << 4 | (7 - len(chunk)) << 1 | int(last)
    return bytes([cmd]) + chunk.ljust(7, b"\x00")


def download_response(index: int, subindex: int) -> bytes:
    return _frame(SCS_INITIATE_DOWNLOAD << 5, index, subindex)


def download_segment_response(toggle: int) -> bytes:
    return bytes([SCS_DOWNLOAD_SEGMENT << 5 | (toggle & 1) << 4]) + bytes(7)


# ---- parsing -----------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SdoFrame:
    """A parsed SDO payload (either direction).

    ``cs`` is the command specifier (bits 7..5). For initiate frames ``index``/
    ``subindex`` are set; ``expedited`` and ``data`` hold an expedited value;
    ``size`` is the indicated size (None if not indicated). For segments
    ``toggle``, ``data`` (the valid bytes) and ``last`` are set. For aborts
    ``abort_code`` is set.
    """

    cs: int
    index: int | None = None
    subindex: int | None = None
    expedited: bool = False
    size: int | None = None
    data: bytes = b""
    toggle: int = 0
    last: bool = False
    abort_code: int | None = None


def _parse_initiate(data: bytes, cmd: int, cs: int) -> SdoFrame:
    _, index, sub = _HDR.unpack_from(data)
    e, s = bool(cmd & 0b10), bool(cmd & 0b01)
    if e:
        n = 4 - ((cmd >> 2) & 0b11) if s else 4
        return SdoFrame(cs, index, sub, True, n, bytes(data[4 : 4 + n]))
    size = struct.unpack_from("<L", data, 4)[0] if s else None
    return SdoFrame(cs, index, sub, False, size)


def _parse(data: bytes | bytearray, client_side: bool) -> SdoFrame | None:
    if len(data) != 8:
        return None
    data = bytes(data)
    cmd = data[0]
    cs = cmd >> 5
    if cs == CS_ABORT:
        _, index, sub = _HDR.unpack_from(data)
        return SdoFrame(cs, index, sub, abort_code=struct.unpack_from("<L", data, 4)[0])
    segment_cs = CCS_DOWNLOAD_SEGMENT if client_side else SCS_UPLOAD_SEGMENT
    if cs == segment_cs:
        n = (cmd >> 1) & 0b111
        return SdoFrame(cs, data=data[1 : 8 - n], toggle=(cmd >> 4) & 1, last=bool(cmd & 1))
    if client_side:
        if cs == CCS_INITIATE_DOWNLOAD:
            return _parse_initiate(data, cmd, cs)
        if cs in (CCS_INITIATE_UPLOAD, CCS_BLOCK_UPLOAD, CCS_BLOCK_DOWNLOAD):
            _, index, sub = _HDR.unpack_from(data)
            return SdoFrame(cs, index, sub)
        if cs == CCS_UPLOAD_SEGMENT:
            return SdoFrame(cs, toggle=(cmd >> 4) & 1)
        return SdoFrame(cs)
    if cs == SCS_INITIATE_UPLOAD:
        return _parse_initiate(data, cmd, cs)
    if cs == SCS_INITIATE_DOWNLOAD:
        _, index, sub = _HDR.unpack_from(data)
        return SdoFrame(cs, index, sub)
    if cs == SCS_DOWNLOAD_SEGMENT:
        return SdoFrame(cs, toggle=(cmd >> 4) & 1)
    return SdoFrame(cs)


def parse_request(data: bytes | bytearray) -> SdoFrame | None:
    """Parse a client→server payload; ``None`` unless the DLC is 8."""
    return _parse(data, client_side=True)


def parse_response(data: bytes | bytearray) -> SdoFrame | None:
    """Parse a server→client payload; ``None`` unless the DLC is 8."""
    return _parse(data, client_side=False)
