"""The emulator's way onto the bus: single frames, the per-SYNC burst, and frames that fault injection delays.

While a SYNC is handled, frames collect and leave as one burst (``Transport.send_many``): the nodes' replies
to a SYNC reach the master together, as from a drive that answers within its cycle. A failed send is
counted, never raised: the emulator's safety reactions do not depend on the bus accepting frames.
"""

from __future__ import annotations

import heapq
import itertools

import can

from acrobot_hil.bus import Transport, TransportError
from firmware_sim.counters import EmulatorCounters


class Output:
    def __init__(self, transport: Transport, counters: EmulatorCounters) -> None:
        self.transport, self.counters = transport, counters
        self._burst: list[can.Message] | None = None
        self._delayed: list[tuple[float, int, can.Message]] = []
        self._seq = itertools.count()  # ties in the delay heap leave in the order they were queued

    def transmit(self, msg: can.Message) -> None:
        if self._burst is not None:
            self._burst.append(msg)
            return
        try:
            self.transport.send(msg)
        except TransportError:
            self.counters.tx_errors += 1

    def send_burst(self, msgs: list[can.Message]) -> None:
        try:
            self.transport.send_many(msgs)
        except TransportError:
            self.counters.tx_errors += len(msgs)

    def begin_burst(self) -> None:
        self._burst = []

    def end_burst(self) -> None:
        """Send what collected since ``begin_burst`` (if anything) in one go."""
        burst, self._burst = self._burst, None
        if burst:
            self.send_burst(burst)

    def delay(self, due: float, msg: can.Message) -> None:
        """Send ``msg`` at the first ``release_due`` at or after wall time ``due``."""
        heapq.heappush(self._delayed, (due, next(self._seq), msg))

    def release_due(self, now: float) -> None:
        delayed = self._delayed
        while delayed and delayed[0][0] <= now:
            self.transmit(heapq.heappop(delayed)[2])
