"""Run-time monitors: TPDO freshness (counted in cycles), heartbeat consumers, commanded vs
measured torque, and foreign SDO writes.

They take time from the caller, so the same code serves the wall-clock loop
(monotonic seconds) and the lockstep loop (nominal cycle time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from acrobot_hil.safety.events import SafetyEvent, SafetyLog

NMT_NAMES = {0x00: "boot-up", 0x04: "stopped", 0x05: "operational", 0x7F: "pre-operational"}
# CiA 301 client command specifiers (bits 7..5 of an SDO request's first byte).
_CCS_INITIATE_DOWNLOAD = 1
_CCS_BLOCK_DOWNLOAD = 6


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


@dataclass(slots=True)
class TorqueTracking:
    """Commanded vs measured drive torque (0x6071 sent vs 0x6077 reported).

    A CST drive applies the RPDO at the SYNC after it was sent and reports the torque that acted
    over a cycle in the TPDO of the SYNC after that, so the measured torque of cycle k answers the
    command of cycle ``k − lag_cycles`` (2 on the CiA-402 timing the emulator follows). The
    measured value is compared with the band spanned by the commands of cycles ``k − lag_cycles``
    and ``k − lag_cycles − 1`` (an RPDO that just missed its SYNC is applied one cycle later); the
    drive's current-loop lag shows as a short excursion outside that band, which ``hold_time``
    absorbs. Trips when the error stays above ``tolerance`` for longer than ``hold_time``, and at
    once on a measured value no drive can deliver: non-finite, the int16 saturation sentinel, or
    beyond the drive's configured max torque (0x6072) by more than ``tolerance``.

    Time comes from the caller (seconds on the loop's slot grid); one trip signal per monitor.
    """

    tolerance: float  # N·m
    hold_time: float  # s
    lag_cycles: int
    max_torque: float  # N·m: the drive's own limit (0x6072 × 0x6076)
    tripped: bool = False
    _commanded: list[float] = field(default_factory=list)
    _since: float | None = None  # when the error last rose above the tolerance
    _worst: float = 0.0

    def __post_init__(self) -> None:
        if self.lag_cycles < 1:
            raise ValueError("lag_cycles must be at least 1: a TPDO cannot report the RPDO sent after it")
        # Before the first RPDO the drive holds the zero target torque the boot wrote.
        self._commanded = [0.0] * (self.lag_cycles + 2)

    def commanded(self, tau: float) -> None:
        """The torque this cycle's RPDO carried (after the host's clamp, as the drive received it)."""
        history = self._commanded
        history.pop(0)
        history.append(tau)

    def check(self, measured: float, now: float, cycle: int, log: SafetyLog, *, saturated: bool = False) -> bool:
        """Judge this cycle's measured torque (N·m) before this cycle's command is recorded.
        ``saturated``: the raw 0x6077 value was an int16 extreme. False once it has tripped."""
        if self.tripped:
            return False
        if saturated or not math.isfinite(measured) or abs(measured) > self.max_torque + self.tolerance:
            what = "saturated (int16 sentinel)" if saturated else "implausible"
            reason = (
                f"drive reports {measured:.1f} N·m torque actual, {what}: "
                f"the drive's limit is ±{self.max_torque:.1f} N·m"
            )
            return self._trip(reason, cycle, log)
        history = self._commanded
        # history[-j] is the command of cycle k − j (this cycle's is not recorded yet).
        a, b = history[-self.lag_cycles], history[-self.lag_cycles - 1]
        low, high = min(a, b), max(a, b)
        error = low - measured if measured < low else measured - high if measured > high else 0.0
        if error <= self.tolerance:
            self._since = None
            self._worst = 0.0
            return True
        self._worst = max(self._worst, error)
        if self._since is None:
            self._since = now
            return True
        if now - self._since <= self.hold_time:
            return True
        reason = (
            f"measured torque {measured:.1f} N·m off the commanded {low:.1f}..{high:.1f} N·m "
            f"by up to {self._worst:.1f} N·m for {now - self._since:.3f} s "
            f"(tolerance {self.tolerance:.1f} N·m, {self.hold_time:.3f} s)"
        )
        return self._trip(reason, cycle, log)

    def _trip(self, reason: str, cycle: int, log: SafetyLog) -> bool:
        self.tripped = True
        log.add(SafetyEvent("torque_tracking", reason, cycle, trip=True))
        return False


@dataclass(slots=True)
class SdoGuard:
    """Foreign SDO downloads to the nodes' SDO servers while the loop runs.

    The host sends no SDO request once the loop runs, and a bus interface does not hand a
    node its own frames back (python-can marks an echo ``is_rx=False``), so every SDO download
    request the host receives on 0x600 + node came from another client. One that targets an
    object the boot configured (0x6072 max torque among them) could undo a limit the host relies
    on and cannot re-read cyclically: it trips. A download to any other object is logged.
    """

    servers: dict[int, int]  # SDO request COB-ID (0x600 + node) → node id
    guarded: dict[int, frozenset[int]]  # node id → object indices the boot configured
    names: dict[int, str] = field(default_factory=dict)
    foreign: int = 0  # foreign SDO downloads seen

    def check(self, cob: int, data: bytes | bytearray, cycle: int, log: SafetyLog) -> None:
        node = self.servers.get(cob)
        if node is None or len(data) != 8:
            return
        cmd = data[0]
        cs = cmd >> 5
        # Initiate download (expedited or segmented), or initiate block download (sub-command bit 0 clear):
        # both name the object. Segments carry no index and belong to an initiate already judged.
        if not (cs == _CCS_INITIATE_DOWNLOAD or (cs == _CCS_BLOCK_DOWNLOAD and not cmd & 0x01)):
            return
        index, sub = int.from_bytes(data[1:3], "little"), data[3]
        self.foreign += 1
        value = f" = 0x{int.from_bytes(data[4:8], 'little'):08X}" if cs == _CCS_INITIATE_DOWNLOAD and cmd & 0x02 else ""
        who = f"{self.names.get(node, 'node')} (node {node})"
        if index in self.guarded.get(node, frozenset()):
            reason = f"foreign SDO write to {who} 0x{index:04X}:{sub:02X}{value}, an object the boot configured"
            log.add(SafetyEvent("foreign_sdo", reason, cycle, trip=True))
        else:
            log.add(SafetyEvent("foreign_sdo", f"foreign SDO write to {who} 0x{index:04X}:{sub:02X}{value}", cycle))
