"""A node's heartbeat consumer (CiA 301 0x1016): the heartbeats it monitors, on the plant clock's time.

Each entry is armed by the first heartbeat of its node and fires once per loss. Whether a heartbeat is
overdue is the plant clock's question (``PlantClock.overdue``): wall time on the wall clock, wall *and*
SYNC time in lockstep, so a slow host does not trip it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from acrobot_hil.cia.nmt import decode_heartbeat_consumer_entry
from firmware_sim.store import ObjectStore, SdoRefusedError

if TYPE_CHECKING:
    from firmware_sim.clock import PlantClock, Stamp

HB_CONSUMER = 0x1016


class HeartbeatMonitor:
    """One 0x1016 entry: armed by the first heartbeat, fires once per loss."""

    def __init__(self, node_id: int, timeout_ms: int, clock: PlantClock) -> None:
        self.node_id, self.timeout_ms, self.clock = node_id, timeout_ms, clock
        self.last_seen: Stamp | None = None
        self.lost = False

    def seen(self, now: float) -> None:
        self.last_seen, self.lost = self.clock.stamp(now), False

    def check(self, now: float) -> bool:
        """True exactly once when the heartbeat has been missing longer than the timeout."""
        if self.timeout_ms == 0 or self.last_seen is None or self.lost:
            return False
        if self.clock.overdue(self.last_seen, now, self.timeout_ms):
            self.lost = True
            return True
        return False


class HeartbeatConsumer:
    """The monitors of one node, rebuilt from 0x1016 whenever it changes."""

    def __init__(self, store: ObjectStore, clock: PlantClock) -> None:
        self.store, self.clock = store, clock
        self.monitors: dict[int, HeartbeatMonitor] = {}
        store.write_hooks[HB_CONSUMER] = self._hook

    def rebuild(self) -> None:
        self.monitors = {}
        od: Any = self.store.od
        if HB_CONSUMER not in od:
            return
        for sub in od[HB_CONSUMER]:
            if sub == 0:
                continue
            node, ms = decode_heartbeat_consumer_entry(self.store.get_int(HB_CONSUMER, sub))
            if node != 0 and ms != 0:
                self.monitors[node] = HeartbeatMonitor(node, ms, self.clock)

    def _hook(self, index: int, sub: int, value: object) -> None:
        assert isinstance(value, int)
        if sub == 0:
            return
        node, ms = decode_heartbeat_consumer_entry(value)
        for other in self.store.od[HB_CONSUMER]:
            if other in (0, sub):
                continue
            other_node, other_ms = decode_heartbeat_consumer_entry(self.store.get_int(HB_CONSUMER, other))
            if node != 0 and ms != 0 and other_node == node and other_ms != 0:
                raise SdoRefusedError(0x06040043)  # the same node monitored twice
        self.store.set(index, sub, value)
        self.rebuild()

    def lost(self, now: float) -> list[int]:
        """The nodes whose heartbeat was just found missing (each once per loss)."""
        return [mon.node_id for mon in self.monitors.values() if mon.check(now)]
