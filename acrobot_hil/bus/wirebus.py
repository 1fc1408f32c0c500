"""A virtual CAN bus with wire time: python-can interface ``acrobot-wire``.

Every node (one ``WireBus`` per ``can.Bus(interface="acrobot-wire", channel=...)``) on one channel
shares one ``WireMedium``. A sent frame waits in its node's transmit queue; when the bus is free, the
pending frames arbitrate and the lowest identifier wins (CAN's bitwise arbitration: an 11-bit data
frame beats a 29-bit frame with the same base id; equal identifiers from two nodes, an error on a real
bus, go in sending order). The winner occupies the bus for ``wire.frame_bits`` at ``bitrate``: it is
delivered to every other node when the last bit of its EOF is on the wire, and the bus is free
again after the 3-bit interframe space. Stuff bits come from the frame's actual bits.

Transmit queues: ``tx_queue="fifo"`` (default) sends a node's frames in the order it queued them, as
a SocketCAN node does (one qdisc, one transmit buffer), so only the head of each node's queue
arbitrates; ``"priority"`` lets the node's lowest pending id go first, as a controller with several
transmit mailboxes does, or an emulator that speaks for several nodes on one bus object. FIFO order
is what keeps a lockstep run deterministic: the controller's RPDO can never be overtaken by its
next SYNC, whatever the threads' timing.

No thread of its own: whoever calls ``send``/``recv`` advances the medium to the clock's present
under one lock (a frame whose delivery time has passed is delivered, with that time as its
timestamp, at the next call of any node). A receiver blocked in ``recv`` waits until the next
delivery time, or until a send or a close wakes it.

Bounded: a node's transmit queue holds ``tx_queue_size`` frames (a full queue refuses the frame with
``CanOperationError``, as ENOBUFS does on SocketCAN); its receive queue holds ``rx_queue_size`` and a
full one drops its oldest frame (counted in ``rx_overruns``), so a receiver that stops reading never
blocks the bus or the other nodes. ``shutdown`` wakes every waiting receiver; the frames the node
queued before it still go out (as a closed SocketCAN socket's do).

Time comes from a ``WireClock``: ``MonotonicWireClock`` (default) or, for tests, ``ManualWireClock``,
whose waits advance simulated time to the next event instead of sleeping (``bus.wireclock``). The
medium itself (queues, arbitration, delivery) is ``bus.medium``; this module is the python-can face.
"""

from __future__ import annotations

import math
from typing import Any

import can
from can import BusABC, CanOperationError, Message

from acrobot_hil.bus.medium import WireMedium, attach, detach
from acrobot_hil.bus.wireclock import ManualWireClock, MonotonicWireClock, WireClock

__all__ = [
    "INTERFACE",
    "ManualWireClock",
    "MonotonicWireClock",
    "WireBus",
    "WireClock",
    "WireMedium",
]

INTERFACE = "acrobot-wire"  # = acrobot_hil.bus.WIRE_INTERFACE


class WireBus(BusABC):
    """One node on a wire-timed virtual channel (see the module's description).

    ``bitrate`` (bit/s, default 1 Mbit/s) must be the same for every node of a channel; ``clock`` is
    shared by the channel too (the first node's, else a ``MonotonicWireClock(spin)``: ``spin`` polls the
    last seconds before each delivery instead of sleeping through them)."""

    def __init__(
        self,
        channel: Any = "acrobot-wire",
        bitrate: float = 1_000_000,
        *,
        clock: WireClock | None = None,
        spin: float = 0.0,
        tx_queue: str = "fifo",
        tx_queue_size: int = 64,
        rx_queue_size: int = 4096,
        receive_own_messages: bool = False,
        **kwargs: Any,
    ) -> None:
        if not (isinstance(bitrate, int | float) and math.isfinite(bitrate) and bitrate > 0):
            raise ValueError(f"bitrate must be a positive finite number (bit/s), got {bitrate!r}")
        if tx_queue not in ("fifo", "priority"):
            raise ValueError(f"tx_queue must be 'fifo' or 'priority', got {tx_queue!r}")
        if tx_queue_size < 1 or rx_queue_size < 1:
            raise ValueError("tx_queue_size and rx_queue_size must be at least 1")
        super().__init__(channel=channel, **kwargs)
        self.channel_info = f"acrobot-wire channel {channel!r} at {bitrate:g} bit/s"
        self.channel_id = channel  # python-can's virtual bus calls it so: another node joins with it
        self.bitrate = float(bitrate)
        self._medium, self._port = attach(
            channel,
            bitrate,
            clock,
            spin,
            {
                "fifo": tx_queue == "fifo",
                "tx_size": tx_queue_size,
                "rx_size": rx_queue_size,
                "own": receive_own_messages,
            },
            self,
        )
        self._open = True

    @property
    def medium(self) -> WireMedium:
        return self._medium

    @property
    def rx_overruns(self) -> int:
        """Frames this node's full receive queue dropped (the oldest first)."""
        return self._port.rx_overruns

    @property
    def sent_bits(self) -> int:
        """Bits (interframe space included) of this node's frames that completed on the wire."""
        return self._port.sent_bits

    def send(self, msg: Message, timeout: float | None = None) -> None:
        if msg.is_fd or msg.is_error_frame:
            raise CanOperationError("acrobot-wire carries classic CAN data and remote frames only")
        medium = self._medium
        with medium.cond:
            if not self._port.open:
                raise CanOperationError("cannot send on a closed bus")
            # Only queued: arbitration and the bit count run in whoever advances the medium next (a
            # receiver, usually), so a send costs the sender no more than a copy.
            medium.queue(self._port, msg)

    def _recv_internal(self, timeout: float | None) -> tuple[Message | None, bool]:
        medium, port, clock = self._medium, self._port, self._medium.clock
        with medium.cond:
            deadline = math.inf if timeout is None else clock.now() + max(0.0, timeout)
            while True:
                if not port.open:
                    raise CanOperationError("the bus was closed")
                now = clock.now()
                medium.advance(now)
                if port.rx:
                    return port.rx.popleft(), False
                if now >= deadline:
                    return None, False
                clock.wait(medium.cond, min(deadline, medium.next_event()) - now)

    def shutdown(self) -> None:
        if self._open:
            self._open = False
            detach(self._medium, self._port)
        super().shutdown()

    @staticmethod
    def _detect_available_configs() -> list[can.typechecking.AutoDetectedConfig]:
        return []
