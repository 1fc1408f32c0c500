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

``WiredLoopbackBus`` (interface ``loopback-wire``, both ends must use it) gives the link wire time at
``bitrate``: the sender stamps each frame with its delivery time from ``acrobot_hil.bus.wirelink``
(the end of its EOF, behind the frames already on the wire as this end saw them, a burst in
arbitration order), as a u64 of ``time.monotonic_ns`` after the 13 bytes, and the receiver hands the
frame out no earlier than that. The wait is on the receiver's side, so a send returns at once, as a
CAN controller's does: it sleeps until ``spin_s`` before the delivery time, then polls
``time.monotonic_ns`` up to it (a sleeping thread wakes tens of µs late; the poll costs this end's
core for at most ``spin_s`` per frame, plus the frame's wire time if it arrived before its sleep
would have begun). A frame that reaches the receiver after its delivery time (the peer was late) is
handed out at once: that lateness is the host's, and the measurement keeps it.
"""

from __future__ import annotations

import math
import os
import select
import socket
import struct
import time
import uuid
from collections.abc import Sequence
from typing import Any

import can

from acrobot_hil.bus.wirelink import WireLink

_FRAME = struct.Struct("<IB8s")
_WIRED = struct.Struct("<IB8sQ")  # + delivery time, time.monotonic_ns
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

    @staticmethod
    def _deadline_ns(timeout: float | None) -> int | None:
        """``time.monotonic_ns`` at which a receive with ``timeout`` (s; None: none) gives up."""
        return None if timeout is None else time.monotonic_ns() + max(0, round(timeout * 1e9))

    def _fill(self, size: int, deadline_ns: int | None) -> bool:
        """Read from the socket until ``size`` bytes are buffered (True) or ``deadline_ns`` has passed (False).

        What has arrived is taken first, so a deadline already past still hands out a buffered frame."""
        while len(self._buf) < size:
            try:
                chunk = self._sock.recv(65536, socket.MSG_DONTWAIT)
                if not chunk:
                    raise can.CanOperationError("loopback bus: peer closed")
                self._buf += chunk
                continue
            except BlockingIOError:
                pass
            left = None if deadline_ns is None else (deadline_ns - time.monotonic_ns()) / 1e9
            if left is not None and left <= 0:
                return False
            select.select([self._sock], [], [], left)
        return True

    @staticmethod
    def _message(cid: int, dlc: int, data: bytes) -> can.Message:
        return can.Message(
            timestamp=time.time(),
            arbitration_id=cid & ~_EXT,
            is_extended_id=bool(cid & _EXT),
            dlc=dlc,
            data=data[:dlc],
        )

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if not self._fill(_FRAME.size, self._deadline_ns(timeout)):
            return None, False
        cid, dlc, data = _FRAME.unpack_from(self._buf)
        del self._buf[: _FRAME.size]
        return self._message(cid, dlc, data), False

    def shutdown(self) -> None:
        super().shutdown()
        self._sock.close()


class WiredLoopbackBus(LoopbackBus):
    """``LoopbackBus`` whose frames take their wire time at ``bitrate`` (bit/s); see the module's description.

    ``spin_s``: how long before a delivery the receiver stops sleeping and polls the clock.

    ``reply_gaps_ns``: for each first send after a frame with id ``reply_to`` (SYNC) was heard, how long
    the wire sat idle between that frame's interframe space and the send: the node's reaction time,
    which no wire-time bound counts. ``late_ns``: per received frame, hand-out minus delivery time (the
    hold's overshoot, or the peer's lateness where the frame came after its time); at most ``MAX_GAPS``
    of each kept."""

    MAX_GAPS = 1 << 20

    def __init__(
        self,
        channel: Any = None,
        sock: socket.socket | None = None,
        bitrate: float = 1_000_000,
        spin_s: float = 150e-6,
        reply_to: int = 0x80,
        **kwargs: Any,
    ) -> None:
        if not (math.isfinite(spin_s) and 0.0 <= spin_s <= 0.01):
            raise ValueError(f"spin_s must be 0..0.01 s, got {spin_s!r}")
        self.link = WireLink(bitrate)  # refuses a bitrate that is not positive and finite
        self._spin_ns = round(spin_s * 1e9)
        self.reply_to = reply_to
        self.reply_gaps_ns: list[int] = []
        self.late_ns: list[int] = []
        self._reply_after: int | None = None  # the bus free after the last heard ``reply_to`` frame
        super().__init__(channel=channel, sock=sock, **kwargs)
        self.channel_info = f"loopback {channel} with wire time at {bitrate:g} bit/s"

    @staticmethod
    def _pack_wired(msg: can.Message, deliver_ns: int) -> bytes:
        cid = msg.arbitration_id | (_EXT if msg.is_extended_id else 0)
        data = bytes(msg.data)
        return _WIRED.pack(cid, len(data), data, deliver_ns)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.send_many((msg,))

    def send_many(self, msgs: Sequence[can.Message]) -> None:
        now = time.monotonic_ns()
        if self._reply_after is not None:
            if len(self.reply_gaps_ns) < self.MAX_GAPS:
                self.reply_gaps_ns.append(max(0, now - self._reply_after))
            self._reply_after = None
        wired = self.link.schedule(msgs, now)
        self._sock.sendall(b"".join([self._pack_wired(m, t) for m, t in wired]))

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        deadline = self._deadline_ns(timeout)
        if not self._fill(_WIRED.size, deadline):
            return None, False
        cid, dlc, data, deliver = _WIRED.unpack_from(self._buf)
        # Not on the wire's end yet: wait for it, but no longer than the caller's timeout; the frame
        # stays in the buffer until its time has come.
        until = deliver if deadline is None else min(deliver, deadline)
        now = time.monotonic_ns()
        if until - now > self._spin_ns:
            time.sleep((until - now - self._spin_ns) / 1e9)
        while time.monotonic_ns() < until:
            pass  # the last spin_s: poll, a sleep would wake late
        if until < deliver:
            return None, False
        del self._buf[: _WIRED.size]
        if len(self.late_ns) < self.MAX_GAPS:
            self.late_ns.append(time.monotonic_ns() - deliver)
        self.link.heard(deliver)
        self._reply_after = self.link.free_ns if cid == self.reply_to else None
        return self._message(cid, dlc, data), False
