"""The boot's configuration pass as data: every SDO write, in order, for a bus layout (``configuration``).

Declarative, so the booter applies it, reads it back and verifies it, and the loop can check the
layout it runs against the one it configured.
"""

from __future__ import annotations

from dataclasses import dataclass

from acrobot_hil.cia import (
    COB_ID_INVALID,
    Mode,
    Obj,
    heartbeat_consumer_entry,
    mapping_value,
)
from acrobot_hil.runtime.layout import BusLayout, PdoDef

__all__ = ["SdoWrite", "configuration"]


@dataclass(frozen=True, slots=True)
class SdoWrite:
    node_id: int
    index: int
    subindex: int
    kind: str  # u8, i8, u16, i16, u32, i32
    value: int
    what: str
    verify: bool = True  # read back after the configuration pass


def _pdo_writes(p: PdoDef, rx: bool, trans_type: int, event_timer_ms: int | None) -> list[SdoWrite]:
    comm = (Obj.RPDO_COMM if rx else Obj.TPDO_COMM) + p.number - 1
    mapping = (Obj.RPDO_MAP if rx else Obj.TPDO_MAP) + p.number - 1
    n, name = p.node_id, p.name
    out = [
        # CiA 301: a PDO is disabled (COB-ID bit 31) while its mapping changes.
        SdoWrite(n, comm, 1, "u32", p.cob_id | COB_ID_INVALID, f"{name} disable", verify=False),
        SdoWrite(n, comm, 2, "u8", trans_type, f"{name} transmission type"),
        SdoWrite(n, mapping, 0, "u8", 0, f"{name} mapping count 0", verify=False),
    ]
    for i, entry in enumerate(p.map.entries, start=1):
        out.append(SdoWrite(n, mapping, i, "u32", mapping_value(entry), f"{name} mapping entry {i}"))
    out.append(SdoWrite(n, mapping, 0, "u8", len(p.map.entries), f"{name} mapping count"))
    if event_timer_ms is not None:
        out.append(SdoWrite(n, comm, 5, "u16", event_timer_ms, f"{name} timeout (event timer)"))
    out.append(SdoWrite(n, comm, 1, "u32", p.cob_id, f"{name} enable"))
    return out


def configuration(layout: BusLayout) -> list[SdoWrite]:
    """Every SDO write of the configuration pass, in order."""
    bus = layout.bus
    d, e, c = bus.drive_node_id, bus.encoder_node_id, bus.controller_node_id
    rpdo_timeout_ms = max(1, round(bus.rpdo_timeout_cycles * bus.cycle_period * 1000.0))
    writes = [SdoWrite(d, Obj.MODES_OF_OPERATION, 0, "i8", int(Mode.CYCLIC_SYNC_TORQUE), "mode CST")]
    writes += _pdo_writes(layout.drive_rpdo1, rx=True, trans_type=1, event_timer_ms=rpdo_timeout_ms)
    for p in layout.tpdos:
        writes += _pdo_writes(p, rx=False, trans_type=1, event_timer_ms=None)
    for node in (d, e):
        writes.append(SdoWrite(node, Obj.COMM_CYCLE_PERIOD, 0, "u32", bus.cycle_period_us, "cycle period 0x1006"))
        writes.append(
            SdoWrite(node, Obj.HEARTBEAT_PRODUCER, 0, "u16", bus.heartbeat_producer_ms, "heartbeat producer time")
        )
    writes.append(
        SdoWrite(
            d,
            Obj.HEARTBEAT_CONSUMER,
            1,
            "u32",
            heartbeat_consumer_entry(c, bus.heartbeat_consumer_ms),
            "heartbeat consumer of the controller",
        )
    )
    writes.append(SdoWrite(d, Obj.MAX_TORQUE, 0, "u16", bus.max_torque_permille, "max torque 0x6072"))
    writes.append(SdoWrite(d, Obj.TARGET_TORQUE, 0, "i16", 0, "target torque 0", verify=False))
    return writes
