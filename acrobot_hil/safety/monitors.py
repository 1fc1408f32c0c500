"""Communication monitors: TPDO freshness (counted in cycles) and heartbeat consumers.

Both take time from the caller, so the same code serves the wall-clock loop
(monotonic seconds) and the lockstep loop (nominal cycle time).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from acrobot_hil.safety.events import SafetyEvent, SafetyLog

NMT_NAMES = {0x00: "boot-up", 0x04: "stopped", 0x05: "operational", 0x7F: "pre-operational"}


@dataclass(slots=True)
class TpdoWatch:
    """Per TPDO: consecutive cycles without a fresh frame. ``timeout_cycles`` in a row trips a stop."""

    nodes: dict[int, str]  # COB-ID → name, e.g. "drive TPDO1"
    timeout_cycles: int
    missing: dict[int, int] = field(default_factory=dict)  # total cycles without a fresh TPDO
    late: dict[int, int] = field(default_factory=dict)  # TPDOs that arrived after their cycle closed
    _run: dict[int, int] = field(default_factory=dict)
    _fresh: set[int] = field(default_factory=set)

    def __post_init__(self) -> None:
        for node in self.nodes:
            self.missing.setdefault(node, 0)
            self.late.setdefault(node, 0)
            self._run.setdefault(node, 0)

    def fresh(self, node: int) -> None:
        self._fresh.add(node)

    def stale(self, node: int, cycle: int, log: SafetyLog) -> None:
        """A TPDO from an earlier cycle found when the next cycle starts: counted and logged, never used."""
        self.late[node] = self.late.get(node, 0) + 1
        log.add(SafetyEvent("tpdo_late", f"late {self.nodes.get(node, 'TPDO')} (COB-ID 0x{node:03X}) ignored", cycle))

    def lost(self) -> bool:
        """True while some PDO has been missing for at least ``timeout_cycles`` cycles in a row."""
        return any(run >= self.timeout_cycles for run in self._run.values())

    def all_fresh(self) -> bool:
        return len(self._fresh) == len(self.nodes)

    def end_cycle(self, cycle: int, log: SafetyLog) -> bool:
        """Close the cycle; True when every node delivered."""
        ok = True
        for node, name in self.nodes.items():
            if node in self._fresh:
                self._run[node] = 0
                continue
            ok = False
            self.missing[node] += 1
            self._run[node] += 1
            if self._run[node] == self.timeout_cycles:
                reason = f"no {name} (COB-ID 0x{node:03X}) for {self.timeout_cycles} cycles"
                log.add(SafetyEvent("tpdo_timeout", reason, cycle, trip=True))
        self._fresh.clear()
        return ok


@dataclass(slots=True)
class HeartbeatWatch:
    """Heartbeat consumer for each node: silence longer than its consumer time, or a node that
    leaves Operational (a reset shows as a boot-up), trips a stop."""

    consumer_time: dict[int, float]  # node id → s
    names: dict[int, str]
    last: dict[int, float] = field(default_factory=dict)
    state: dict[int, int] = field(default_factory=dict)
    _lost: set[int] = field(default_factory=set)

    def start(self, now: float) -> None:
        """Arm the consumers: silence is measured from here."""
        for node in self.consumer_time:
            self.last[node] = now
        self._lost.clear()

    def beat(self, node: int, nmt_state: int, now: float, cycle: int, log: SafetyLog) -> None:
        if node not in self.consumer_time:
            return
        self.last[node] = now
        previous = self.state.get(node)
        self.state[node] = nmt_state
        if nmt_state != 0x05 and previous != nmt_state:
            what = NMT_NAMES.get(nmt_state, f"0x{nmt_state:02X}")
            reason = f"{self.names.get(node, node)} (node {node}) reports NMT {what}"
            log.add(SafetyEvent("heartbeat_lost", reason, cycle, trip=True))

    def check(self, now: float, cycle: int, log: SafetyLog) -> bool:
        ok = True
        for node, limit in self.consumer_time.items():
            if limit <= 0.0:
                continue
            age = now - self.last.get(node, now)
            if age > limit:
                ok = False
                if node not in self._lost:
                    self._lost.add(node)
                    reason = (
                        f"no heartbeat from {self.names.get(node, node)} (node {node}) for {age:.3f} s > {limit:.3f} s"
                    )
                    log.add(SafetyEvent("heartbeat_lost", reason, cycle, trip=True))
        return ok
