"""A python-can bus over one loopback TCP connection, so the benchmark can run the emulator in
another process (python-can's virtual bus is in-process only; SocketCAN is absent on this kernel;
udp_multicast is not used by this project). Frames: 13 bytes, <u32 id | flags><u8 dlc><8 data>.
Benchmark plumbing only: 127.0.0.1, one peer, no reconnects.

``send_many`` writes a burst of frames (the emulator's replies to one SYNC) with one ``sendall``:
one system call and one wake-up of the peer instead of one per frame. The socket stays blocking
(so ``sendall`` needs no mode switch); receives poll it with ``MSG_DONTWAIT``.
"""

from __future__ import annotations

import select
import socket
import struct
import time
from collections.abc import Sequence
from typing import Any

import can

_FRAME = struct.Struct("<IB8s")
_EXT = 1 << 31


class LoopbackBus(can.BusABC):  # type: ignore[misc]
    """``channel`` = "127.0.0.1:PORT" to connect, or an already connected socket via ``sock``."""

    def __init__(self, channel: Any = None, sock: socket.socket | None = None, **kwargs: Any) -> None:
        if sock is None:
            host, _, port = str(channel).rpartition(":")
            if host not in ("127.0.0.1", "localhost"):
                raise can.CanInitializationError("loopback bus: loopback addresses only")
            sock = socket.create_connection((host, int(port)), timeout=5.0)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.setblocking(True)
        self._sock = sock
        self._buf = bytearray()
        self.channel_info = f"loopback {channel}"
        super().__init__(channel=channel, **kwargs)

    @staticmethod
    def _pack(msg: can.Message) -> bytes:
        cid = msg.arbitration_id | (_EXT if msg.is_extended_id else 0)
        data = bytes(msg.data)
        return _FRAME.pack(cid, len(data), data)  # "8s" pads with zeros

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._sock.sendall(self._pack(msg))

    def send_many(self, msgs: Sequence[can.Message]) -> None:
        self._sock.sendall(b"".join([self._pack(m) for m in msgs]))

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        deadline = None if timeout is None else time.monotonic() + timeout
        while len(self._buf) < _FRAME.size:
            try:
                chunk = self._sock.recv(65536, socket.MSG_DONTWAIT)
                if not chunk:
                    raise can.CanOperationError("loopback bus: peer closed")
                self._buf += chunk
                continue
            except BlockingIOError:
                pass
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                return None, False
            select.select([self._sock], [], [], left)
        cid, dlc, data = _FRAME.unpack_from(self._buf)
        del self._buf[: _FRAME.size]
        msg = can.Message(
            timestamp=time.time(),
            arbitration_id=cid & ~_EXT,
            is_extended_id=bool(cid & _EXT),
            dlc=dlc,
            data=data[:dlc],
        )
        return msg, False

    def shutdown(self) -> None:
        super().shutdown()
        self._sock.close()
