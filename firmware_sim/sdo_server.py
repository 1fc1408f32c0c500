"""SDO server of an emulated node: expedited and segmented up/download, aborts, server-side timeout.

Written here rather than taken from ``canopen.SdoServer`` because the node
needs it to be synchronous (called from the node's own frame dispatch, no
network thread), to check value ranges and write hooks before anything is
stored, and to abort a stalled segmented transfer with 0x05040000 (SDO
timeout) after ``timeout`` seconds of the node's clock.
"""

from __future__ import annotations

from collections.abc import Callable

from acrobot_hil.cia import sdo
from acrobot_hil.cia.sdo import SdoAbortCode
from firmware_sim.store import ObjectStore, SdoRefusedError


class SdoServer:
    def __init__(self, store: ObjectStore, send: Callable[[bytes], None], timeout: float = 1.0) -> None:
        self.store = store
        self._send = send
        self.timeout = timeout
        self.aborts_sent = 0
        self._mode: str | None = None  # None, "upload", "download"
        self._index = 0
        self._sub = 0
        self._buf = bytearray()
        self._size: int | None = None
        self._toggle = 0
        self._last_activity = 0.0

    def _abort(self, index: int, sub: int, code: int) -> None:
        self._mode = None
        self.aborts_sent += 1
        self._send(sdo.abort_message(index, sub, code))

    def poll(self, now: float) -> None:
        """Abort a segmented transfer the client left hanging (SDO timeout)."""
        if self._mode is not None and now - self._last_activity > self.timeout:
            self._abort(self._index, self._sub, SdoAbortCode.TIMEOUT)

    def handle(self, data: bytes, now: float) -> None:
        frame = sdo.parse_request(data)
        if frame is None:
            # SDO frames are always 8 bytes; answer with an abort if the header can be read at all.
            if len(data) >= 4:
                self._abort(int.from_bytes(data[1:3], "little"), data[3], SdoAbortCode.INVALID_COMMAND)
            return
        self._last_activity = now
        cs = frame.cs
        if cs == sdo.CS_ABORT:
            self._mode = None
            return
        if cs == sdo.CCS_INITIATE_UPLOAD:
            self._initiate_upload(frame.index or 0, frame.subindex or 0)
        elif cs == sdo.CCS_UPLOAD_SEGMENT:
            self._upload_segment(frame.toggle)
        elif cs == sdo.CCS_INITIATE_DOWNLOAD:
            self._initiate_download(frame)
        elif cs == sdo.CCS_DOWNLOAD_SEGMENT:
            self._download_segment(frame)
        else:  # block transfers and reserved specifiers
            self._abort(frame.index or 0, frame.subindex or 0, SdoAbortCode.INVALID_COMMAND)

    def _initiate_upload(self, index: int, sub: int) -> None:
        self._mode = None
        try:
            raw = self.store.sdo_read(index, sub)
        except SdoRefusedError as r:
            self._abort(index, sub, r.code)
            return
        if 1 <= len(raw) <= 4:
            self._send(sdo.upload_expedited_response(index, sub, raw))
            return
        self._mode, self._index, self._sub = "upload", index, sub
        self._buf, self._toggle = bytearray(raw), 0
        self._send(sdo.upload_segmented_response(index, sub, len(raw)))

    def _upload_segment(self, toggle: int) -> None:
        if self._mode != "upload":
            self._abort(self._index, self._sub, SdoAbortCode.INVALID_COMMAND)
            return
        if toggle != self._toggle:
            self._abort(self._index, self._sub, SdoAbortCode.TOGGLE_NOT_ALTERNATED)
            return
        chunk = bytes(self._buf[:7])
        del self._buf[:7]
        last = not self._buf
        self._send(sdo.upload_segment_response(toggle, chunk, last))
        self._toggle ^= 1
        if last:
            self._mode = None

    def _initiate_download(self, frame: sdo.SdoFrame) -> None:
        index, sub = frame.index or 0, frame.subindex or 0
        self._mode = None
        if frame.expedited:
            try:
                self.store.sdo_write(index, sub, frame.data)
            except SdoRefusedError as r:
                self._abort(index, sub, r.code)
                return
            self._send(sdo.download_response(index, sub))
            return
        try:
            var = self.store.variable(index, sub)
            if not var.writable:
                raise SdoRefusedError(SdoAbortCode.READ_ONLY)
        except SdoRefusedError as r:
            self._abort(index, sub, r.code)
            return
        self._mode, self._index, self._sub = "download", index, sub
        self._buf, self._toggle, self._size = bytearray(), 0, frame.size
        self._send(sdo.download_response(index, sub))

    def _download_segment(self, frame: sdo.SdoFrame) -> None:
        if self._mode != "download":
            self._abort(self._index, self._sub, SdoAbortCode.INVALID_COMMAND)
            return
        if frame.toggle != self._toggle:
            self._abort(self._index, self._sub, SdoAbortCode.TOGGLE_NOT_ALTERNATED)
            return
        self._buf += frame.data
        if len(self._buf) > 4096:
            self._abort(self._index, self._sub, SdoAbortCode.OUT_OF_MEMORY)
            return
        if frame.last:
            self._mode = None
            if self._size is not None and self._size != len(self._buf):
                self._abort(self._index, self._sub, SdoAbortCode.LENGTH_MISMATCH)
                return
            try:
                self.store.sdo_write(self._index, self._sub, bytes(self._buf))
            except SdoRefusedError as r:
                self._abort(self._index, self._sub, r.code)
                return
        self._send(sdo.download_segment_response(frame.toggle))
        self._toggle ^= 1
