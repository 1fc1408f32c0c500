"""A small blocking SDO client over a ``Transport`` (expedited + segmented).

Meant for configuration phases (boot, PDO mapping, diagnostics), never for the
cyclic path: each call blocks until the server answers or ``timeout`` expires,
and then raises ``SdoError`` with code ``SdoAbortCode.TIMEOUT`` after sending an
abort to the server. Frames that are not this transfer's response are handed
to ``on_other`` so heartbeats/EMCYs seen during boot are not lost.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable

import can

from acrobot_hil.bus import Transport
from acrobot_hil.cia import sdo
from acrobot_hil.cia.cob import Function, cob_id
from acrobot_hil.cia.sdo import SdoAbortCode, SdoError, SdoFrame

_FMT = {"u8": "<B", "i8": "<b", "u16": "<H", "i16": "<h", "u32": "<L", "i32": "<l"}


class SdoClient:
    def __init__(
        self,
        transport: Transport,
        node_id: int,
        timeout: float = 0.5,
        on_other: Callable[[can.Message], None] | None = None,
    ) -> None:
        self.transport = transport
        self.node_id = node_id
        self.timeout = timeout
        self.on_other = on_other
        self._rx = cob_id(Function.SDO_RX, node_id)
        self._tx = cob_id(Function.SDO_TX, node_id)

    def _send(self, payload: bytes) -> None:
        self.transport.send(can.Message(arbitration_id=self._rx, is_extended_id=False, data=payload))

    def _await(self, index: int, subindex: int) -> SdoFrame:
        deadline = time.monotonic() + self.timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                self._send(sdo.abort_message(index, subindex, SdoAbortCode.TIMEOUT))
                raise SdoError(index, subindex, SdoAbortCode.TIMEOUT, f"SDO 0x{index:04X}:{subindex:02X}: no answer "
                               f"from node {self.node_id} within {self.timeout:.3g} s")  # fmt: skip
            msg = self.transport.recv(left)
            if msg is None:
                continue
            if msg.arbitration_id != self._tx or msg.is_extended_id:
                if self.on_other is not None:
                    self.on_other(msg)
                continue
            frame = sdo.parse_response(msg.data)
            if frame is None:
                continue  # wrong DLC from the server: not a valid response, keep waiting
            if frame.cs == sdo.CS_ABORT:
                raise SdoError(index, subindex, frame.abort_code or 0)
            return frame

    def _protocol_error(self, index: int, subindex: int, what: str) -> SdoError:
        self._send(sdo.abort_message(index, subindex, SdoAbortCode.INVALID_COMMAND))
        return SdoError(index, subindex, SdoAbortCode.INVALID_COMMAND, f"SDO 0x{index:04X}:{subindex:02X}: {what}")

    def upload(self, index: int, subindex: int) -> bytes:
        """Read an object (expedited or segmented, as the server chooses)."""
        self._send(sdo.upload_request(index, subindex))
        first = self._await(index, subindex)
        if first.cs != sdo.SCS_INITIATE_UPLOAD or (first.index, first.subindex) != (index, subindex):
            raise self._protocol_error(index, subindex, "unexpected response to upload")
        if first.expedited:
            return first.data
        out = bytearray()
        toggle = 0
        while True:
            self._send(sdo.upload_segment_request(toggle))
            seg = self._await(index, subindex)
            if seg.cs != sdo.SCS_UPLOAD_SEGMENT:
                raise self._protocol_error(index, subindex, "unexpected response to segment request")
            if seg.toggle != toggle:
                self._send(sdo.abort_message(index, subindex, SdoAbortCode.TOGGLE_NOT_ALTERNATED))
                raise SdoError(index, subindex, SdoAbortCode.TOGGLE_NOT_ALTERNATED)
            out += seg.data
            if seg.last:
                break
            toggle ^= 1
        if first.size is not None and len(out) != first.size:
            raise self._protocol_error(index, subindex, f"got {len(out)} bytes, server announced {first.size}")
        return bytes(out)

    def download(self, index: int, subindex: int, data: bytes) -> None:
        """Write an object; up to 4 bytes go expedited, longer values segmented."""
        if 1 <= len(data) <= 4:
            self._send(sdo.download_expedited(index, subindex, data))
            resp = self._await(index, subindex)
            if resp.cs != sdo.SCS_INITIATE_DOWNLOAD:
                raise self._protocol_error(index, subindex, "unexpected response to download")
            return
        self._send(sdo.download_initiate_segmented(index, subindex, len(data)))
        resp = self._await(index, subindex)
        if resp.cs != sdo.SCS_INITIATE_DOWNLOAD:
            raise self._protocol_error(index, subindex, "unexpected response to download")
        toggle = 0
        for start in range(0, max(len(data), 1), 7):
            chunk = data[start : start + 7]
            last = start + 7 >= len(data)
            self._send(sdo.download_segment(toggle, chunk, last))
            seg = self._await(index, subindex)
            if seg.cs != sdo.SCS_DOWNLOAD_SEGMENT or seg.toggle != toggle:
                raise self._protocol_error(index, subindex, "bad segment acknowledgement")
            toggle ^= 1

    # typed conveniences -------------------------------------------------------------------------------------

    def read_int(self, index: int, subindex: int, kind: str) -> int:
        """Read an integer object; ``kind`` is one of u8, i8, u16, i16, u32, i32."""
        fmt = _FMT[kind]
        raw = self.upload(index, subindex)
        if len(raw) != struct.calcsize(fmt):
            raise SdoError(index, subindex, SdoAbortCode.LENGTH_MISMATCH,
                           f"SDO 0x{index:04X}:{subindex:02X}: {len(raw)} bytes, expected {kind}")  # fmt: skip
        value: int = struct.unpack(fmt, raw)[0]
        return value

    def write_int(self, index: int, subindex: int, kind: str, value: int) -> None:
        self.download(index, subindex, struct.pack(_FMT[kind], value))

    def read_str(self, index: int, subindex: int = 0) -> str:
        return self.upload(index, subindex).decode("ascii", errors="replace").rstrip("\x00")
