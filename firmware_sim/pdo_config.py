"""PDO communication/mapping parameters of a node, checked like a CiA 301 device checks them.

Rules enforced on SDO writes (CiA 301 §7.4.8):
  * the COB-ID (sub 1) may change only while the PDO is invalid (bit 31 set) or to invalidate it;
  * mapping entries (sub 1..8) may be written only while sub 0 is 0, and sub 0 only while the PDO
    is invalid;
  * sub 0 = n validates entries 1..n: each object must exist (0x06020000), be PDO-mappable with
    the right bit length and access (0x06040041), and all together fit 64 bits (0x06040042);
  * transmission types 0..240, 254, 255 only (RTR types 252/253 are refused, 0x06090030).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from acrobot_hil.cia.pdo import COB_ID_INVALID, DataType, PdoEntry, PdoMap, decode_mapping_value
from acrobot_hil.cia.sdo import SdoAbortCode
from firmware_sim.store import ObjectStore, SdoRefusedError, Value

RPDO_COMM, RPDO_MAP, TPDO_COMM, TPDO_MAP = 0x1400, 0x1600, 0x1800, 0x1A00


@dataclass
class PdoRuntime:
    """A PDO as the node uses it in the cyclic path (rebuilt whenever its parameters change)."""

    number: int  # 1-based
    cob_id: int
    valid: bool
    transmission_type: int
    event_timer_ms: int
    inhibit_100us: int
    sync_start: int
    pdo_map: PdoMap
    sync_count: int = 0  # SYNCs since last TPDO transmission
    started: bool = False
    last_payload: bytes | None = None
    last_sent: float = field(default=-1e9)
    getters: tuple[Callable[[], Value], ...] | None = None  # TPDO: one reader per entry, made at first use
    variables: tuple[Any, ...] | None = None  # RPDO: the mapped ODVariables, looked up at first use


def _entry_from_value(store: ObjectStore, value: int, receive: bool) -> PdoEntry:
    index, sub, bits = decode_mapping_value(value)
    try:
        var = store.variable(index, sub)
    except SdoRefusedError:
        raise SdoRefusedError(SdoAbortCode.OBJECT_DOES_NOT_EXIST) from None
    if not var.pdo_mappable or len(var) != bits or (receive and not var.writable) or (not receive and not var.readable):
        raise SdoRefusedError(SdoAbortCode.NOT_MAPPABLE)
    try:
        dtype = DataType(var.data_type)
    except ValueError:
        raise SdoRefusedError(SdoAbortCode.NOT_MAPPABLE) from None
    return PdoEntry(index, sub, dtype)


class PdoConfig:
    """Owns the 0x14xx/0x16xx (RPDO) and 0x18xx/0x1Axx (TPDO) objects of one node."""

    def __init__(self, store: ObjectStore) -> None:
        self.store = store
        od: Any = store.od
        self.n_rpdo = sum(1 for n in range(4) if RPDO_COMM + n in od and RPDO_MAP + n in od)
        self.n_tpdo = sum(1 for n in range(4) if TPDO_COMM + n in od and TPDO_MAP + n in od)
        for n in range(self.n_rpdo):
            store.write_hooks[RPDO_COMM + n] = self._comm_hook
            store.write_hooks[RPDO_MAP + n] = self._map_hook
        for n in range(self.n_tpdo):
            store.write_hooks[TPDO_COMM + n] = self._comm_hook
            store.write_hooks[TPDO_MAP + n] = self._map_hook
        self.dirty = True
        self.rpdos: dict[int, PdoRuntime] = {}  # by CAN id, valid ones only
        self.tpdos: list[PdoRuntime] = []

    # ---- SDO write checks ----------------------------------------------------------------------------------
    def _comm_hook(self, index: int, sub: int, value: Value) -> None:
        assert isinstance(value, int)
        if sub == 1:
            old = self.store.get_int(index, 1)
            old_valid, new_valid = not old & COB_ID_INVALID, not value & COB_ID_INVALID
            if value & (1 << 29):
                raise SdoRefusedError(SdoAbortCode.INVALID_VALUE)  # 29-bit ids not supported
            if old_valid and new_valid and (old & 0x7FF) != (value & 0x7FF):
                raise SdoRefusedError(SdoAbortCode.INVALID_VALUE)
            if new_valid and not old_valid:
                self._check_mapping(index - RPDO_COMM + RPDO_MAP if index < TPDO_COMM else index - TPDO_COMM + TPDO_MAP)
        elif sub == 2 and not (value <= 240 or value in (254, 255)):
            raise SdoRefusedError(SdoAbortCode.INVALID_VALUE)
        self.dirty = True

    def _pdo_valid(self, map_index: int) -> bool:
        comm = map_index - 0x200
        return not self.store.get_int(comm, 1) & COB_ID_INVALID

    def _check_mapping(self, map_index: int, count: int | None = None) -> None:
        receive = map_index < TPDO_MAP
        n = self.store.get_int(map_index, 0) if count is None else count
        bits = 0
        for i in range(1, n + 1):
            bits += _entry_from_value(self.store, self.store.get_int(map_index, i), receive).bits
        if bits > 64:
            raise SdoRefusedError(SdoAbortCode.PDO_LENGTH_EXCEEDED)

    def _map_hook(self, index: int, sub: int, value: Value) -> None:
        assert isinstance(value, int)
        if self._pdo_valid(index):
            raise SdoRefusedError(SdoAbortCode.UNSUPPORTED_ACCESS)
        if sub == 0:
            if value > 8:
                raise SdoRefusedError(SdoAbortCode.VALUE_TOO_HIGH)
            self._check_mapping(index, value)
        else:
            if self.store.get_int(index, 0) != 0:
                raise SdoRefusedError(SdoAbortCode.UNSUPPORTED_ACCESS)
            if value != 0:
                _entry_from_value(self.store, value, index < TPDO_MAP)
        self.dirty = True

    # ---- configuration from the node itself ----------------------------------------------------------------
    def configure(self, kind: str, number: int, cob_id: int, entries: list[PdoEntry], trans_type: int = 1) -> None:
        """Set a PDO's layout directly (deployment defaults), bypassing the SDO ordering rules."""
        comm = (RPDO_COMM if kind == "rpdo" else TPDO_COMM) + number - 1
        mapi = (RPDO_MAP if kind == "rpdo" else TPDO_MAP) + number - 1
        PdoMap(entries)  # raises if > 8 bytes
        for i in range(1, 9):
            e = entries[i - 1] if i <= len(entries) else None
            self.store.set(mapi, i, 0 if e is None else (e.index << 16 | e.subindex << 8 | e.bits))
        self.store.set(mapi, 0, len(entries))
        self.store.set(comm, 1, cob_id)
        self.store.set(comm, 2, trans_type)
        self.dirty = True

    # ---- runtime -------------------------------------------------------------------------------------------
    def rebuild(self) -> None:
        if not self.dirty:
            return
        self.dirty = False
        rpdos: dict[int, PdoRuntime] = {}
        tpdos: list[PdoRuntime] = []
        for kind, count, comm_base, map_base in (
            ("rpdo", self.n_rpdo, RPDO_COMM, RPDO_MAP),
            ("tpdo", self.n_tpdo, TPDO_COMM, TPDO_MAP),
        ):
            for n in range(count):
                comm, mapi = comm_base + n, map_base + n
                cob = self.store.get_int(comm, 1)
                entries = []
                try:
                    for i in range(1, self.store.get_int(mapi, 0) + 1):
                        entries.append(_entry_from_value(self.store, self.store.get_int(mapi, i), kind == "rpdo"))
                    pdo_map = PdoMap(entries)
                except (SdoRefusedError, ValueError):
                    continue  # an unusable mapping makes the PDO inactive
                od: Any = self.store.od
                obj = od[comm]
                rt = PdoRuntime(
                    number=n + 1,
                    cob_id=cob & 0x7FF,
                    valid=not cob & COB_ID_INVALID,
                    transmission_type=self.store.get_int(comm, 2),
                    event_timer_ms=self.store.get_int(comm, 5) if 5 in obj else 0,
                    inhibit_100us=self.store.get_int(comm, 3) if 3 in obj else 0,
                    sync_start=self.store.get_int(comm, 6) if 6 in obj else 0,
                    pdo_map=pdo_map,
                )
                if not rt.valid:
                    continue
                if kind == "rpdo":
                    rpdos[rt.cob_id] = rt
                else:
                    tpdos.append(rt)
        self.rpdos, self.tpdos = rpdos, tpdos
