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
whose waits advance simulated time to the next event instead of sleeping.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any, Protocol

import can
from can import BusABC, CanOperationError, Message

from acrobot_hil.bus.wire import IFS_BITS, message_bits

__all__ = [
    "INTERFACE",
    "ManualWireClock",
    "MonotonicWireClock",
    "WireBus",
    "WireClock",
    "WireMedium",
]

INTERFACE = "acrobot-wire"  # = acrobot_hil.bus.WIRE_INTERFACE


class WireClock(Protocol):
    """Where the medium takes its time (s) from, and how a receiver waits for the next event."""

    def now(self) -> float: ...
    def wait(self, cond: threading.Condition, seconds: float) -> None:
        """Wait (``cond`` held) up to ``seconds``; may return early (a send or close notifies ``cond``)."""
        ...

    def unix(self, t: float) -> float:
        """``t`` on this clock as the timestamp a received frame carries."""
        ...


class MonotonicWireClock:
    """The monotonic clock; frames are stamped in UNIX time, as SocketCAN and python-can's virtual bus do.

    ``spin`` (s): the last ``spin`` before a delivery is spent polling instead of sleeping. A sleeping
    thread wakes tens of µs late, which would add to every frame's delivery on top of its wire time;
    polling costs a core for that long (0, the default: always sleep)."""

    def __init__(self, spin: float = 0.0) -> None:
        if not (math.isfinite(spin) and 0.0 <= spin <= 0.01):
            raise ValueError(f"spin must be 0..0.01 s, got {spin!r}")
        self.spin = spin
        self._offset = time.time() - time.monotonic()

    def now(self) -> float:
        return time.monotonic()

    def wait(self, cond: threading.Condition, seconds: float) -> None:
        if not math.isfinite(seconds):
            cond.wait()
        elif seconds > self.spin:
            cond.wait(seconds - self.spin)
        else:
            # Poll: let the other nodes have the medium and the GIL once, then the caller re-checks.
            cond.release()
            try:
                time.sleep(0)
            finally:
                cond.acquire()

    def unix(self, t: float) -> float:
        return t + self._offset


class ManualWireClock:
    """Simulated time for single-threaded tests: ``wait`` jumps to the next event instead of sleeping,
    so a test sees the exact delivery times the model computes, on any machine load."""

    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def now(self) -> float:
        return self.t

    def advance(self, seconds: float) -> None:
        self.t += seconds

    def wait(self, cond: threading.Condition, seconds: float) -> None:
        if not math.isfinite(seconds):
            raise RuntimeError("recv would wait forever on a manual clock (nothing is on its way)")
        self.t += seconds

    def unix(self, t: float) -> float:
        return t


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


def _attach(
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


def _detach(medium: WireMedium, port: _Port) -> None:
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
        self._medium, self._port = _attach(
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
            _detach(self._medium, self._port)
        super().shutdown()

    @staticmethod
    def _detect_available_configs() -> list[can.typechecking.AutoDetectedConfig]:
        return []
