"""Seeded fault injection on the emulator's PDO traffic and timed fault events."""

from __future__ import annotations

import random
from dataclasses import dataclass

import can

from acrobot_hil.config.emulator import FaultConfig


@dataclass
class FaultCounters:
    dropped_rx: int = 0
    dropped_tx: int = 0
    corrupted_rx: int = 0
    corrupted_tx: int = 0
    delayed: int = 0
    syncs_ignored: int = 0
    events_fired: int = 0


class FaultInjector:
    """Drop/corrupt PDOs in both directions, delay TPDOs; fire the timed events once each."""

    def __init__(self, cfg: FaultConfig) -> None:
        self.cfg = cfg
        self.rng = random.Random(cfg.seed)
        self.counters = FaultCounters()
        self._pending = {
            name: at
            for name, at in (
                ("encoder_glitch", cfg.encoder_glitch_at),
                ("overcurrent", cfg.overcurrent_at),
                ("heartbeat_loss", cfg.heartbeat_loss_at),
                ("torque_actual", cfg.torque_actual_at),
            )
            if at is not None
        }

    @property
    def active(self) -> bool:
        c = self.cfg
        return bool(c.drop_fraction or c.corrupt_fraction or c.delay_fraction)

    def _corrupt(self, msg: can.Message) -> can.Message:
        data = bytearray(msg.data)
        if data:
            bit = self.rng.randrange(8 * len(data))
            data[bit // 8] ^= 1 << (bit % 8)
        return can.Message(arbitration_id=msg.arbitration_id, is_extended_id=msg.is_extended_id, data=bytes(data))

    def _filter(self, msg: can.Message, tx: bool) -> can.Message | None:
        c = self.counters
        if self.cfg.drop_fraction and self.rng.random() < self.cfg.drop_fraction:
            if tx:
                c.dropped_tx += 1
            else:
                c.dropped_rx += 1
            return None
        if self.cfg.corrupt_fraction and self.rng.random() < self.cfg.corrupt_fraction and len(msg.data):
            if tx:
                c.corrupted_tx += 1
            else:
                c.corrupted_rx += 1
            return self._corrupt(msg)
        return msg

    def filter_rx(self, msg: can.Message) -> can.Message | None:
        """An incoming PDO as the node will see it, or None when dropped."""
        return self._filter(msg, tx=False)

    def filter_tx(self, msg: can.Message) -> tuple[can.Message | None, float]:
        """(frame or None when dropped, delay in s) for an outgoing PDO."""
        out = self._filter(msg, tx=True)
        if out is None:
            return None, 0.0
        if self.cfg.delay_fraction and self.rng.random() < self.cfg.delay_fraction:
            self.counters.delayed += 1
            return out, self.cfg.delay_ms / 1000.0
        return out, 0.0

    def due_events(self, t: float) -> list[str]:
        """Timed events whose time has come (each returned once)."""
        due = [name for name, at in self._pending.items() if t >= at - 1e-12]
        for name in due:
            del self._pending[name]
        self.counters.events_fired += len(due)
        return due

    def sync_ignored(self, sync_count: int) -> bool:
        """True for every SYNC after ``stop_sync_after`` (the nodes stop answering)."""
        limit = self.cfg.stop_sync_after
        if limit is not None and sync_count > limit:
            self.counters.syncs_ignored += 1
            return True
        return False
