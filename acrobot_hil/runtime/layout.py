"""The network as the controller sees it: node ids, COB-IDs and typed PDO layouts.

Types of the mapped objects come from the nodes' EDS files (through the codec's
``load_od``/``pdo_entry``), so a rig whose drive maps other objects only needs
a different EDS and ``bus.pdo`` section, not new code.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from acrobot_hil.cia import OdError, PdoEntry, PdoMap, load_od, parse_entry_spec, pdo_entry
from acrobot_hil.cia.cia402 import Obj
from acrobot_hil.cia.cob import Function, cob_id, rpdo_cob_id, tpdo_cob_id
from acrobot_hil.config.bus import BusConfig


class LayoutError(Exception):
    """The configured PDO layout cannot work; one-line ``str()``."""


@dataclass(frozen=True)
class PdoDef:
    """One PDO: which node, which number (1..4), which COB-ID and what it carries."""

    name: str
    node_id: int
    number: int
    cob_id: int
    map: PdoMap

    def position(self, index: int, subindex: int = 0) -> int | None:
        for i, e in enumerate(self.map.entries):
            if (e.index, e.subindex) == (index, subindex):
                return i
        return None


@dataclass(frozen=True)
class BusLayout:
    bus: BusConfig
    drive_rpdo1: PdoDef
    drive_tpdos: tuple[PdoDef, ...]
    encoder_tpdos: tuple[PdoDef, ...]

    @property
    def tpdos(self) -> tuple[PdoDef, ...]:
        return self.drive_tpdos + self.encoder_tpdos

    @property
    def nodes(self) -> dict[int, str]:
        return {self.bus.drive_node_id: "drive", self.bus.encoder_node_id: "encoder"}

    def locate(self, index: int, subindex: int = 0) -> tuple[PdoDef, int] | None:
        """Which TPDO carries (index, subindex), and where in it."""
        for p in self.tpdos:
            pos = p.position(index, subindex)
            if pos is not None:
                return p, pos
        return None

    @classmethod
    def from_config(cls, bus: BusConfig) -> BusLayout:
        try:
            drive_od = load_od(bus.eds_path("drive"), bus.drive_node_id)
            encoder_od = load_od(bus.eds_path("encoder"), bus.encoder_node_id)
        except OdError as err:
            raise LayoutError(str(err)) from None
        d, e = bus.drive_node_id, bus.encoder_node_id
        layout = cls(
            bus=bus,
            drive_rpdo1=PdoDef(
                "drive RPDO1", d, 1, rpdo_cob_id(1, d), _typed(drive_od, bus.pdo.drive_rpdo1, "drive RPDO1")
            ),
            drive_tpdos=tuple(
                PdoDef(f"drive TPDO{n}", d, n, tpdo_cob_id(n, d), _typed(drive_od, spec, f"drive TPDO{n}"))
                for n, spec in ((1, bus.pdo.drive_tpdo1), (2, bus.pdo.drive_tpdo2))
                if spec
            ),
            encoder_tpdos=(
                PdoDef(
                    "encoder TPDO1", e, 1, tpdo_cob_id(1, e), _typed(encoder_od, bus.pdo.encoder_tpdo1, "encoder TPDO1")
                ),
            ),
        )
        layout._require()
        return layout

    def _require(self) -> None:
        """Every quantity the loop needs must be mapped exactly where the loop will look for it."""
        needs = {
            "statusword 0x6041": (Obj.STATUSWORD, 0),
            "position actual 0x6064": (Obj.POSITION_ACTUAL, 0),
            "velocity actual 0x606C": (Obj.VELOCITY_ACTUAL, 0),
            "encoder position 0x6004": (Obj.ENC_POSITION, 0),
            "encoder speed 0x6030:01": (Obj.ENC_SPEED, 1),
        }
        for what, (index, sub) in needs.items():
            if self.locate(index, sub) is None:
                raise LayoutError(f"bus.pdo: no TPDO maps the {what}")
        for what, index in (("controlword 0x6040", Obj.CONTROLWORD), ("target torque 0x6071", Obj.TARGET_TORQUE)):
            if self.drive_rpdo1.position(index) is None:
                raise LayoutError(f"bus.pdo.drive_rpdo1 must map the {what}")

    @property
    def emcy_ids(self) -> dict[int, int]:
        return {cob_id(Function.EMCY, n): n for n in self.nodes}

    @property
    def heartbeat_ids(self) -> dict[int, int]:
        return {cob_id(Function.HEARTBEAT, n): n for n in self.nodes}


def _typed(od: Any, specs: tuple[str, ...], what: str) -> PdoMap:
    entries: list[PdoEntry] = []
    for spec in specs:
        index, sub = parse_entry_spec(spec)
        try:
            entries.append(pdo_entry(od, index, sub))
        except OdError as err:
            raise LayoutError(f"bus.pdo ({what}): {err}") from None
    try:
        return PdoMap(entries)
    except ValueError as err:
        raise LayoutError(f"bus.pdo ({what}): {err}") from None
