"""A node's EMCY producer (CiA 301): a short queue, coalesced per error code, spaced by the 0x1015 inhibit
time (wall clock: the inhibit time protects the bus), sent on the COB-ID in 0x1014."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import can

from acrobot_hil.cia.emcy import EmcyCode, ErrorRegister, emcy_message
from acrobot_hil.cia.pdo import COB_ID_INVALID
from firmware_sim.store import ObjectStore

EMCY_COB_ID = 0x1014
EMCY_INHIBIT = 0x1015
_QUEUE_MAX = 8


class EmcyCounters(Protocol):
    emcy_sent: int
    emcy_suppressed: int


class EmcyProducer:
    def __init__(
        self, node_id: int, store: ObjectStore, send: Callable[[can.Message], None], counters: EmcyCounters
    ) -> None:
        self.node_id, self.store, self._send, self.counters = node_id, store, send, counters
        self._queue: list[tuple[int, int, bytes]] = []
        self._last = -1e9  # wall time of the last EMCY sent

    @property
    def pending(self) -> bool:
        return bool(self._queue)

    def clear(self) -> None:
        self._queue.clear()

    def queue(self, code: int, register_bits: int, data: bytes) -> None:
        """Queue one EMCY (the node has checked that its NMT state allows it)."""
        reg = register_bits | (ErrorRegister.GENERIC if code != EmcyCode.NO_ERROR and register_bits else 0)
        if any(q[0] == code for q in self._queue) or len(self._queue) >= _QUEUE_MAX:
            self.counters.emcy_suppressed += 1  # the same error is already waiting: coalesce
            return
        self._queue.append((code, reg, data))

    def flush(self, now: float) -> None:
        inhibit = self.store.get_int(EMCY_INHIBIT) * 1e-4
        while self._queue and now - self._last >= inhibit:
            code, reg, data = self._queue.pop(0)
            cob_value = self.store.get_int(EMCY_COB_ID)
            if cob_value & COB_ID_INVALID:
                continue
            msg = emcy_message(self.node_id, code, reg, data)
            self._send(can.Message(arbitration_id=cob_value & 0x7FF, is_extended_id=False, data=msg.data))
            self.counters.emcy_sent += 1
            self._last = now
