"""A CiA 301 slave node: NMT, boot-up, heartbeat producer/consumer, EMCY producer, SDO server, PDOs.

The node is passive and synchronous: the emulator hands it frames
(``handle``), SYNCs (``on_sync``) and the passage of time (``poll``); the node
answers through its ``send`` callable. Nothing here blocks or starts threads,
so the cyclic path stays deterministic.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import can

from acrobot_hil.cia import cob
from acrobot_hil.cia.emcy import EmcyCode, ErrorRegister
from acrobot_hil.cia.nmt import (
    NmtCommand,
    NmtState,
    bootup_message,
    decode_heartbeat,
    heartbeat_message,
)
from acrobot_hil.cia.sdo import SdoAbortCode
from firmware_sim.emcy_producer import EmcyProducer
from firmware_sim.heartbeat import HeartbeatConsumer
from firmware_sim.pdo_config import PdoConfig, PdoRuntime
from firmware_sim.sdo_server import SdoServer
from firmware_sim.store import ObjectStore, SdoRefusedError

if TYPE_CHECKING:
    from firmware_sim.clock import PlantClock

SendFn = Callable[[can.Message, str], None]  # (frame, kind: "pdo"|"emcy"|"heartbeat"|"sdo"|"bootup")

COMM_CYCLE_PERIOD = 0x1006
# 0x1006 values (µs) the nodes accept over SDO/PDO, besides 0 (CiA 301: "not used"; the emulator then
# falls back to the configured bus period): 100 µs (10 kHz, beyond any rate this service runs) to
# 100 ms (10 Hz, far too slow to balance the Acrobot). Anything else is refused with 0x06090030, so a
# single write cannot hand the lockstep plant hours of integration per SYNC.
COMM_CYCLE_MIN_US = 100
COMM_CYCLE_MAX_US = 100_000
HB_PRODUCER = 0x1017
STATS = 0x2000


@dataclass
class NodeCounters:
    """Frames that reached the node but could not be used, by reason."""

    malformed: int = 0  # wrong DLC on NMT/SDO/PDO/SYNC/heartbeat
    unknown_cob_id: int = 0  # addressed to this node's range but not configured
    ignored_nmt_state: int = 0  # valid, but not allowed in the current NMT state
    emcy_sent: int = 0
    emcy_suppressed: int = 0


class Node:
    def __init__(self, node_id: int, od: Any, send: SendFn, clock: PlantClock, sdo_timeout: float = 1.0) -> None:
        self.node_id = node_id
        self.clock = clock  # time and the plant's advance: the node never learns the clock mode
        self.store = ObjectStore(od)
        self.pdo = PdoConfig(self.store)
        self._send_fn = send
        self.sdo = SdoServer(self.store, self._send_sdo, sdo_timeout)
        self.nmt_state = NmtState.BOOTUP
        self.counters = NodeCounters()
        self.heartbeat_enabled = True  # fault injection switches this off
        self.heartbeats = HeartbeatConsumer(self.store, clock)  # 0x1016 (installs its write hook)
        self._next_heartbeat = 0.0
        self.emcy_producer = EmcyProducer(node_id, self.store, lambda m: self._send(m, "emcy"), self.counters)
        self.rpdo_since_sync = False  # an RPDO of valid length arrived since the last SYNC
        self._pending_rpdo: dict[int, tuple[PdoRuntime, tuple[int | float | bool, ...]]] = {}
        self.store.write_hooks[COMM_CYCLE_PERIOD] = self._comm_cycle_hook
        self.store.read_hooks[(STATS, 1)] = lambda: self.counters.malformed
        self.store.read_hooks[(STATS, 2)] = lambda: self.counters.unknown_cob_id
        self.store.read_hooks[(STATS, 3)] = lambda: self.sdo.aborts_sent
        self.store.read_hooks[(STATS, 4)] = lambda: self.counters.emcy_sent
        self._sdo_rx = cob.cob_id(cob.Function.SDO_RX, node_id)
        self._sdo_tx = cob.cob_id(cob.Function.SDO_TX, node_id)
        self._own_range = {f.value + node_id for f in cob.Function if f.name.startswith("RPDO")}

    # ---- overridables --------------------------------------------------------------------------------------
    def apply_deployment(self) -> None:
        """Write the configured communication values (0x1000-0x1FFF) over the EDS defaults."""

    def on_reset_application(self) -> None:
        """Reset node: application state and configured application values (0x2000-) back to power-on."""

    def on_leave_operational(self) -> None:
        """NMT took the node out of OPERATIONAL."""

    def sync_begin(self, counter: int | None, now: float) -> None:
        """At SYNC, before the pending synchronous RPDOs are applied."""

    def sync_end(self, counter: int | None, now: float) -> None:
        """At SYNC, after RPDOs are applied and before TPDOs are sampled."""

    # ---- send helpers --------------------------------------------------------------------------------------
    def _send(self, msg: can.Message, kind: str) -> None:
        self._send_fn(msg, kind)

    def _send_sdo(self, payload: bytes) -> None:
        self._send(can.Message(arbitration_id=self._sdo_tx, is_extended_id=False, data=payload), "sdo")

    def emcy(self, code: int, register_bits: int = 0, data: bytes = b"") -> None:
        """Queue an EMCY (sent in PRE-OPERATIONAL/OPERATIONAL, spaced by the 0x1015 inhibit time)."""
        if self.nmt_state not in (NmtState.PRE_OPERATIONAL, NmtState.OPERATIONAL):
            self.counters.emcy_suppressed += 1
            return
        self.emcy_producer.queue(code, register_bits, data)

    # ---- NMT -----------------------------------------------------------------------------------------------
    def boot(self, now: float) -> None:
        """Power-on / reset node: every object to its default, boot-up message, PRE-OPERATIONAL."""
        self.store.reset_range(0x0000, 0xFFFF)
        self.on_reset_application()
        self._reset_comm(now)

    def _reset_comm(self, now: float) -> None:
        self.store.reset_range(0x1000, 0x1FFF)
        self.apply_deployment()
        self.pdo.dirty = True
        self.heartbeats.rebuild()
        self._pending_rpdo.clear()
        self.emcy_producer.clear()
        self.nmt_state = NmtState.BOOTUP
        self._send(bootup_message(self.node_id), "bootup")
        self.nmt_state = NmtState.PRE_OPERATIONAL
        self._next_heartbeat = now + self.store.get_int(HB_PRODUCER) / 1000.0  # first one a period after boot-up

    def on_nmt(self, command: NmtCommand, now: float) -> None:
        was = self.nmt_state
        if command is NmtCommand.START:
            self.nmt_state = NmtState.OPERATIONAL
            self.pdo.rebuild()
        elif command is NmtCommand.STOP:
            self.nmt_state = NmtState.STOPPED
        elif command is NmtCommand.ENTER_PRE_OPERATIONAL:
            self.nmt_state = NmtState.PRE_OPERATIONAL
        elif command is NmtCommand.RESET_NODE:
            if was is NmtState.OPERATIONAL:
                self.on_leave_operational()
            self.boot(now)
            return
        elif command is NmtCommand.RESET_COMMUNICATION:
            if was is NmtState.OPERATIONAL:
                self.on_leave_operational()
            self._reset_comm(now)
            return
        if was is NmtState.OPERATIONAL and self.nmt_state is not NmtState.OPERATIONAL:
            self._pending_rpdo.clear()
            self.on_leave_operational()

    # ---- heartbeat -----------------------------------------------------------------------------------------
    def _comm_cycle_hook(self, index: int, sub: int, value: object) -> None:
        assert isinstance(value, int)
        if value != 0 and not COMM_CYCLE_MIN_US <= value <= COMM_CYCLE_MAX_US:
            raise SdoRefusedError(SdoAbortCode.INVALID_VALUE)  # 0x06090030 value range exceeded

    def heartbeat_lost(self, node_id: int, now: float) -> None:
        """A monitored heartbeat stopped (0x1016). Default: EMCY 0x8130."""
        self.emcy(EmcyCode.HEARTBEAT, ErrorRegister.COMMUNICATION)

    # ---- frames --------------------------------------------------------------------------------------------
    def handle(self, msg: can.Message, now: float) -> bool:
        """Process a frame addressed to this node; False when it is not this node's business."""
        can_id = msg.arbitration_id
        data = bytes(msg.data)
        if can_id == self._sdo_rx:
            if self.nmt_state is NmtState.STOPPED:
                self.counters.ignored_nmt_state += 1
            else:
                if len(data) != 8:
                    self.counters.malformed += 1
                self.sdo.handle(data, now)
            return True
        if cob.Function.HEARTBEAT < can_id <= cob.Function.HEARTBEAT + 127:
            mon = self.heartbeats.monitors.get(can_id - cob.Function.HEARTBEAT)
            if mon is None:
                return False
            if decode_heartbeat(data) is None:
                self.counters.malformed += 1
            else:
                mon.seen(now)
            return True
        if self.pdo.dirty:
            self.pdo.rebuild()
        rt = self.pdo.rpdos.get(can_id)
        if rt is not None:
            self._on_rpdo(rt, data, now)
            return True
        if can_id in self._own_range:
            self.counters.unknown_cob_id += 1  # an RPDO slot of ours that is not configured/valid
            return True
        return False

    def _on_rpdo(self, rt: PdoRuntime, data: bytes, now: float) -> None:
        if self.nmt_state is not NmtState.OPERATIONAL:
            self.counters.ignored_nmt_state += 1
            return
        if len(data) != rt.pdo_map.size:
            self.counters.malformed += 1
            short = len(data) < rt.pdo_map.size
            self.emcy(EmcyCode.PDO_LENGTH if short else EmcyCode.PDO_LENGTH_EXCEEDED, ErrorRegister.COMMUNICATION)
            return
        values = rt.pdo_map.unpack(data)
        self.rpdo_since_sync = True
        if rt.transmission_type <= 240:
            self._pending_rpdo[rt.number] = (rt, values)  # takes effect at the next SYNC
        else:
            self._apply_rpdo(rt, values)

    def _apply_rpdo(self, rt: PdoRuntime, values: tuple[int | float | bool, ...]) -> None:
        variables = rt.variables
        if variables is None:  # the mapping's OD entries, looked up once per mapping (every SYNC uses them)
            variables = rt.variables = tuple(self.store.variable(e.index, e.subindex) for e in rt.pdo_map.entries)
        for entry, var, value in zip(rt.pdo_map.entries, variables, values, strict=True):
            try:
                self.store.write_value(entry.index, entry.subindex, value, var)
            except SdoRefusedError:
                self.counters.malformed += 1  # out-of-range value in a PDO: no abort channel, count it

    def on_sync(self, counter: int | None, now: float) -> None:
        if self.nmt_state not in (NmtState.PRE_OPERATIONAL, NmtState.OPERATIONAL):
            return
        self.sync_begin(counter, now)
        pending = sorted(self._pending_rpdo.values(), key=lambda p: p[0].number)
        self._pending_rpdo.clear()
        self.rpdo_since_sync = False
        for rt, values in pending:
            self._apply_rpdo(rt, values)
        self.sync_end(counter, now)
        if self.nmt_state is NmtState.OPERATIONAL:
            self._transmit_sync_tpdos(counter, now)

    def sample_tpdo(self, rt: PdoRuntime) -> bytes:
        getters = rt.getters
        if getters is None:
            getters = rt.getters = tuple(self.store.getter(e.index, e.subindex) for e in rt.pdo_map.entries)
        values = [g() for g in getters]
        return rt.pdo_map.pack([v if isinstance(v, int | float) else 0 for v in values])

    def _transmit_sync_tpdos(self, counter: int | None, now: float) -> None:
        if self.pdo.dirty:
            self.pdo.rebuild()
        for rt in self.pdo.tpdos:
            tt = rt.transmission_type
            if tt > 240:
                payload = self.sample_tpdo(rt)
                if payload != rt.last_payload and now - rt.last_sent >= rt.inhibit_100us * 1e-4:
                    self._send_tpdo(rt, payload, now)
                continue
            if not rt.started:
                if rt.sync_start and counter is not None and counter != rt.sync_start:
                    continue
                rt.started, rt.sync_count = True, tt - 1 if tt > 0 else 0
            rt.sync_count += 1
            if tt == 0:
                payload = self.sample_tpdo(rt)
                if payload != rt.last_payload:
                    self._send_tpdo(rt, payload, now)
            elif rt.sync_count >= tt:
                rt.sync_count = 0
                self._send_tpdo(rt, self.sample_tpdo(rt), now)

    def _send_tpdo(self, rt: PdoRuntime, payload: bytes, now: float) -> None:
        rt.last_payload, rt.last_sent = payload, now
        self._send(can.Message(arbitration_id=rt.cob_id, is_extended_id=False, data=payload), "pdo")

    # ---- time ----------------------------------------------------------------------------------------------
    def poll(self, now: float) -> None:
        """Heartbeat production and consumption, EMCY inhibit queue, SDO timeout, event-timer TPDOs."""
        period_ms = self.store.get_int(HB_PRODUCER)
        if period_ms and self.nmt_state is not NmtState.BOOTUP and now >= self._next_heartbeat:
            if self.heartbeat_enabled:
                self._send(heartbeat_message(self.node_id, self.nmt_state), "heartbeat")
            self._next_heartbeat = max(self._next_heartbeat + period_ms / 1000.0, now)
        for node_id in self.heartbeats.lost(now):
            self.heartbeat_lost(node_id, now)
        if self.emcy_producer.pending:
            self.emcy_producer.flush(now)
        self.sdo.poll(now)
        if self.nmt_state is NmtState.OPERATIONAL:
            for rt in self.pdo.tpdos:
                if rt.transmission_type > 240 and rt.event_timer_ms and now - rt.last_sent >= rt.event_timer_ms / 1000:
                    self._send_tpdo(rt, self.sample_tpdo(rt), now)
