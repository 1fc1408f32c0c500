"""The shared wire of one ``acrobot-wire`` channel: each node's transmit and receive queues (``_Port``),
arbitration by identifier, the frame's bits on the wire at the bit rate, delivery at its EOF, and the
registry of channels that nodes attach to and detach from (see ``bus.wirebus`` for the behaviour)."""

from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from can import CanOperationError, Message

from acrobot_hil.bus.wire import IFS_BITS, message_bits
from acrobot_hil.bus.wireclock import MonotonicWireClock, WireClock

if TYPE_CHECKING:
    from acrobot_hil.bus.wirebus import WireBus

__all__ = ["WireMedium", "attach", "detach"]


def _arbitration_key(msg: Message) -> tuple[int, ...]:
    """The arbitration field as CAN compares it (dominant 0 wins, so the smaller key wins): base id,
    then RTR (11-bit) or SRR = 1 (29-bit), then IDE, then the 18 extension bits and RTR."""
    rtr = 1 if msg.is_remote_frame else 0
    if msg.is_extended_id:
        ident = msg.arbitration_id
        return (ident >> 18, 1, 1, ident & 0x3FFFF, rtr)
    return (msg.arbitration_id, rtr, 0)


@dataclass(slots=True, eq=False)  # identity: deque.remove must find this very frame
class _Pending:
    msg: Message  # the medium's own copy, taken at send
    key: tuple[int, ...]
    seq: int
    queued: float  # clock time the node queued it


@dataclass(slots=True)
class _OnWire:
    frame: _Pending
    sender: _Port
    bits: int
    start: float
    delivered: float  # last EOF bit on the wire
    free: float  # end of the interframe space


class _Port:
    """One node's side of the medium: its transmit and receive queues."""

    def __init__(self, owner: WireBus, fifo: bool, tx_size: int, rx_size: int, own: bool) -> None:
        self.owner = owner
        self.fifo = fifo
        self.tx: deque[_Pending] = deque()
        self.tx_size = tx_size
        self.rx: deque[Message] = deque(maxlen=rx_size)
        self.own = own
        self.open = True
        self.rx_overruns = 0
        self.sent_bits = 0  # bits of this node's frames that completed on the wire
        self.sent_frames = 0

    def candidate(self, start: float) -> _Pending | None:
        """The frame this node puts into arbitration at ``start``: its oldest (FIFO) or its lowest id
        among those queued by then (priority)."""
        if not self.tx or self.tx[0].queued > start:
            return None
        if self.fifo:
            return self.tx[0]
        best = self.tx[0]
        for p in self.tx:
            if p.queued > start:
                break
            if (p.key, p.seq) < (best.key, best.seq):
                best = p
        return best


def _copy(msg: Message, timestamp: float, channel: Any) -> Message:
    return Message(
        timestamp=timestamp,
        arbitration_id=msg.arbitration_id,
        is_extended_id=msg.is_extended_id,
        is_remote_frame=msg.is_remote_frame,
        dlc=msg.dlc,
        data=None if msg.is_remote_frame else bytes(msg.data),
        channel=channel,
        check=False,
    )


class WireMedium:
    """The shared wire of one channel: arbitration, transmission and delivery, under one condition."""

    def __init__(self, channel: Any, bitrate: float, clock: WireClock) -> None:
        self.channel = channel
        self.bitrate = float(bitrate)
        self.clock = clock
        self.cond = threading.Condition()
        self.ports: list[_Port] = []
        self._seq = 0
        self._wire: _OnWire | None = None
        self._free = -math.inf  # when the bus is next free (end of the last interframe space)
        self.bits_total = 0  # bits of every frame delivered, interframe space included
        self.frames_total = 0

    # --- called with ``cond`` held ---------------------------------------------------------------------

    def queue(self, port: _Port, msg: Message) -> None:
        if len(port.tx) >= port.tx_size:
            raise CanOperationError(f"transmit queue full ({port.tx_size} frames waiting for the bus)")
        copy = _copy(msg, 0.0, self.channel)
        self._seq += 1
        port.tx.append(_Pending(copy, _arbitration_key(copy), self._seq, self.clock.now()))
        self.cond.notify_all()

    def advance(self, now: float) -> None:
        """Play the wire forward to ``now``: deliver what has finished, start what has won."""
        while True:
            wire = self._wire
            if wire is not None:
                if wire.delivered > now:
                    return
                self._deliver(wire)
                self._wire = None
            if not self._start(now):
                return

    def next_event(self) -> float:
        """Clock time of the next delivery or start, ``inf`` when nothing is queued or on the wire."""
        if self._wire is not None:
            return self._wire.delivered
        # Each transmit queue is in queueing order (queued under the lock from one clock): its head is
        # its earliest frame. A frame queued on an idle bus starts at once; on a busy one, when it frees.
        queued = [port.tx[0].queued for port in self.ports if port.tx]
        return max(self._free, min(queued)) if queued else math.inf

    def _start(self, now: float) -> bool:
        queued = [port.tx[0].queued for port in self.ports if port.tx]
        if not queued:
            return False
        start = max(self._free, min(queued))
        if start > now:
            return False
        # Arbitration among the frames pending when the bus freed; a frame queued later waits for the next.
        best: tuple[_Pending, _Port] | None = None
        for port in self.ports:
            c = port.candidate(start)
            if c is not None and (best is None or (c.key, c.seq) < (best[0].key, best[0].seq)):
                best = (c, port)
        assert best is not None  # the port with the earliest frame has a candidate at ``start``
        frame, port = best
        if port.fifo:
            port.tx.popleft()
        else:
            port.tx.remove(frame)
        if not port.open and not port.tx:
            self.ports.remove(port)  # a closed node's last frame: it leaves the bus
        bits = message_bits(frame.msg)
        rate = self.bitrate
        self._wire = _OnWire(frame, port, bits, start, start + (bits - IFS_BITS) / rate, start + bits / rate)
        self._free = start + bits / rate
        return True

    def _deliver(self, wire: _OnWire) -> None:
        stamp = self.clock.unix(wire.delivered)
        msg = wire.frame.msg
        msg.timestamp = stamp
        first = True
        for port in self.ports:
            if not port.open or (port is wire.sender and not port.own):
                continue
            if len(port.rx) == port.rx.maxlen:
                port.rx_overruns += 1  # deque(maxlen) drops the oldest: a slow reader loses, nobody waits
            # The medium's copy goes to the first receiver, a fresh one to each other: no shared objects.
            port.rx.append(msg if first else _copy(msg, stamp, self.channel))
            first = False
        wire.sender.sent_bits += wire.bits
        wire.sender.sent_frames += 1
        self.bits_total += wire.bits
        self.frames_total += 1
        self.cond.notify_all()


_media: dict[Any, WireMedium] = {}
_media_lock = threading.Lock()


def attach(
    channel: Any, bitrate: float, clock: WireClock | None, spin: float, port_args: dict[str, Any], bus: WireBus
) -> tuple[WireMedium, _Port]:
    with _media_lock:
        medium = _media.get(channel)
        if medium is None:
            # The first node's clock (its spin) is the channel's; a later node's spin is not used.
            medium = WireMedium(channel, bitrate, clock or MonotonicWireClock(spin))
            _media[channel] = medium
        elif medium.bitrate != float(bitrate):
            raise ValueError(
                f"channel {channel!r} runs at {medium.bitrate:g} bit/s; a node cannot join at {bitrate:g} bit/s"
            )
        elif clock is not None and clock is not medium.clock:
            raise ValueError(f"channel {channel!r} already has a clock; every node of a channel shares it")
        port = _Port(bus, **port_args)
        with medium.cond:
            medium.ports.append(port)
    return medium, port


def detach(medium: WireMedium, port: _Port) -> None:
    with _media_lock:
        with medium.cond:
            port.open = False
            port.rx.clear()
            # Frames it queued still go out, as a closed SocketCAN socket's do; the port leaves with its last one.
            if not port.tx and port in medium.ports:
                medium.ports.remove(port)
            medium.cond.notify_all()  # wakes this node's receivers (they raise) and the others (they re-check)
            alive = any(p.open for p in medium.ports)
        if not alive and _media.get(medium.channel) is medium:
            del _media[medium.channel]
