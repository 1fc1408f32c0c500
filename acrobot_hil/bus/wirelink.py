"""Wire time for a point-to-point link between two processes (the benchmark's loopback socket).

``bus.medium`` is the shared wire of nodes in one process. Across processes nothing is shared, so each
end keeps its own view of the wire, ``WireLink``: when the bus is next free, from the frames this end
sent and the frames it heard from the peer. A frame (or a burst queued at one instant) starts when the
bus is free, the burst in arbitration order (``bus.medium``'s key: the lowest identifier first), each
frame ``wire.message_bits`` long at ``bitrate``; its delivery time is the end of its EOF, the bus free
again after the 3-bit interframe space, as in ``bus.medium``.

Times are ``time.monotonic_ns`` (CLOCK_MONOTONIC, one clock for every process of the host), so the
sender can stamp each frame with its delivery time and the receiver holds the frame until then.

What it does not model: two ends that send at the same instant without having heard each other's
frames (each believes the bus is free, and their frames overlap). The benchmark's cycle is causal
(SYNC, then the replies to it, then the RPDO), so that only touches frames outside the cycle's chain
(heartbeats). No error frames, no bit-level arbitration between the two ends.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from can import Message

from acrobot_hil.bus.medium import _arbitration_key
from acrobot_hil.bus.wire import IFS_BITS, message_bits

__all__ = ["WireLink"]


class WireLink:
    """One end's view of the wire at ``bitrate`` bit/s: when it is next free, and when each sent frame ends."""

    def __init__(self, bitrate: float) -> None:
        if not (isinstance(bitrate, int | float) and math.isfinite(bitrate) and bitrate > 0):
            raise ValueError(f"bitrate must be a positive finite number (bit/s), got {bitrate!r}")
        self.bitrate = float(bitrate)
        self._ns_per_bit = 1e9 / self.bitrate
        self.free_ns = 0  # when the bus is next free (end of the last interframe space), monotonic ns

    def _ns(self, bits: int) -> int:
        return round(bits * self._ns_per_bit)

    def schedule(self, msgs: Sequence[Message], now_ns: int) -> list[tuple[Message, int]]:
        """Frames queued together at ``now_ns``, in the order the wire carries them, each with its
        delivery time (ns): behind what is already on the wire, the lowest identifier first."""
        order = sorted(range(len(msgs)), key=lambda i: (_arbitration_key(msgs[i]), i))
        out = []
        start = max(now_ns, self.free_ns)
        for i in order:
            bits = message_bits(msgs[i])
            out.append((msgs[i], start + self._ns(bits - IFS_BITS)))
            start += self._ns(bits)
        self.free_ns = start
        return out

    def heard(self, delivered_ns: int) -> None:
        """A frame from the peer ended at ``delivered_ns``: the bus is busy until its interframe space ends."""
        self.free_ns = max(self.free_ns, delivered_ns + self._ns(IFS_BITS))
