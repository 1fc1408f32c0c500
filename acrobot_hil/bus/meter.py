"""Bus load as the controller sees it: the bits on the wire of the frames its transport passed, per cycle.

``BusMeter.tap`` is a ``Transport`` tap. It only keeps a reference to each frame (the transport calls
it inline, inside SYNC→RPDO); the bits are counted by ``take``, which the loop calls once per cycle
after the RPDO is out. On CAN every node sees every frame, so the frames a controller's transport
received plus those it sent are the bus's traffic, on any interface (the wire-timed virtual bus,
SocketCAN, a lab adapter). A frame that arrives after the loop's last read of the cycle counts in
the next cycle. Bus load = bits / (bitrate × period): the share of the cycle the bus was busy.

Bounded: past ``capacity`` frames held between two takes (a run that stops taking, or a flood
during boot) each further frame is counted as it comes, so memory stays fixed and the count exact.
A frame the wire model cannot size (CAN FD, an error frame) counts 0 bits and is counted in
``unsized``.
"""

from __future__ import annotations

import math

import can

from acrobot_hil.bus.wire import message_bits

__all__ = ["BusMeter"]


class BusMeter:
    def __init__(self, bitrate: float | None, period: float, capacity: int = 4096) -> None:
        if bitrate is not None and not (math.isfinite(bitrate) and bitrate > 0):
            raise ValueError(f"bitrate must be a positive finite number (bit/s), got {bitrate!r}")
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"period must be a positive finite number (s), got {period!r}")
        self.bitrate = bitrate
        self.period = period
        # Bits one cycle can hold; None without a bit rate (bus load undefined, bits still counted).
        self.cycle_capacity_bits = bitrate * period if bitrate is not None else None
        self.capacity = capacity
        self._frames: list[can.Message] = []
        self._overflow_bits = 0
        self.unsized = 0
        self.total_bits = 0

    def tap(self, msg: can.Message, direction: str) -> None:
        """``Transport`` tap: keep the frame for ``take`` (no counting inside the send/receive path)."""
        frames = self._frames
        if len(frames) < self.capacity:
            frames.append(msg)
        else:
            self._overflow_bits += self._bits(msg)

    def _bits(self, msg: can.Message) -> int:
        try:
            return message_bits(msg)
        except ValueError:
            self.unsized += 1
            return 0

    def take(self) -> int:
        """Bits (interframe spaces included) of the frames seen since the last take; starts a new count."""
        bits = self._overflow_bits
        self._overflow_bits = 0
        frames = self._frames
        for msg in frames:
            bits += self._bits(msg)
        frames.clear()  # the same list every cycle: no allocation
        self.total_bits += bits
        return bits

    def load(self, bits: int) -> float | None:
        """``bits`` as a share of one cycle's bus capacity (dimensionless); None without a bit rate."""
        cap = self.cycle_capacity_bits
        return None if cap is None else bits / cap

    def fields(self, bits: int) -> dict[str, int | float | None]:
        """The /loop/timing fields of one cycle's count (``bus_load`` None, so omitted, without a bit rate)."""
        return {"wire_bits": bits, "bus_load": self.load(bits)}
