"""A python-can bus over one local stream socket, so the benchmark can run the emulator in
another process (python-can's virtual bus is in-process only; SocketCAN is absent on this kernel;
udp_multicast is not used by this project). Frames: 13 bytes, <u32 id | flags><u8 dlc><8 data>.
Benchmark plumbing only: one peer, no reconnects, and local sockets only:

* ``unix:NAME``: a Unix-domain socket in the abstract namespace (the default of bench_loop.py). It
  is the closer stand-in for SocketCAN's vcan, a frame copy inside the kernel with no network
  stack, and costs less per frame than TCP;
* ``127.0.0.1:PORT``: loopback TCP (``TCP_NODELAY``), kept for comparison.

``send_many`` writes a burst of frames (the emulator's replies to one SYNC) with one ``sendall``:
one system call and one wake-up of the peer instead of one per frame. The socket stays blocking
(so ``sendall`` needs no mode switch); receives poll it with ``MSG_DONTWAIT``.
"""

from __future__ import annotations

import os
import select
import socket
import struct
import time
import uuid
from collections.abc import Sequence
from typing import Any

import can

_FRAME = struct.Struct("<IB8s")
_EXT = 1 << 31


def connect(channel: str) -> socket.socket:
    if channel.startswith("unix:"):
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        sock.settimeout(5.0)
        sock.connect("\0" + channel.removeprefix("unix:"))
        return sock
    host, _, port = channel.rpartition(":")
    if host not in ("127.0.0.1", "localhost"):
        raise can.CanInitializationError("loopback bus: unix:NAME or a loopback address only")
    return socket.create_connection((host, int(port)), timeout=5.0)


def listen(kind: str) -> tuple[socket.socket, str]:
    """A listening socket of ``kind`` ("unix" or "tcp") and the channel a peer connects to."""
    if kind == "unix":
        name = f"acrobot-bench-{os.getpid()}-{uuid.uuid4().hex[:8]}"
        server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        server.bind("\0" + name)
        channel = f"unix:{name}"
    else:
        server = socket.socket()
        server.bind(("127.0.0.1", 0))
        channel = f"127.0.0.1:{server.getsockname()[1]}"
    server.listen(1)
    return server, channel


class LoopbackBus(can.BusABC):
    """``channel`` = "unix:NAME" or "127.0.0.1:PORT" to connect, or an already connected socket via ``sock``."""

    def __init__(self, channel: Any = None, sock: socket.socket | None = None, **kwargs: Any) -> None:
        if sock is None:
            sock = connect(str(channel))
        if sock.family != socket.AF_UNIX:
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
