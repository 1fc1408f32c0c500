"""Controlword + torque (N·m) → the drive's RPDO1 frame, in the configured mapping order."""

from __future__ import annotations

import can

from acrobot_hil.cia.cia402 import Obj
from acrobot_hil.cia.pdo import PdoMap
from acrobot_hil.command.torque import TorqueScale


class RpdoEncoder:
    """Builds the cyclic RPDO. Objects other than controlword and target torque are sent as 0."""

    def __init__(self, cob_id: int, pdo: PdoMap, scale: TorqueScale) -> None:
        self.cob_id, self.pdo, self.scale = cob_id, pdo, scale
        keys = [(e.index, e.subindex) for e in pdo.entries]
        try:
            self._cw = keys.index((Obj.CONTROLWORD, 0))
            self._tq = keys.index((Obj.TARGET_TORQUE, 0))
        except ValueError:
            raise ValueError(f"RPDO {pdo!r} must map the controlword 0x6040 and target torque 0x6071") from None
        self._values: list[int | float | bool] = [0] * len(keys)

    def payload(self, controlword: int, torque_permille: int) -> bytes:
        self._values[self._cw] = controlword & 0xFFFF
        self._values[self._tq] = torque_permille
        return self.pdo.pack(self._values)

    def payload_into(self, buffer: bytearray, controlword: int, torque_permille: int) -> None:
        """``payload`` written into ``buffer`` in place: the loop refills one RPDO frame's data every cycle."""
        self._values[self._cw] = controlword & 0xFFFF
        self._values[self._tq] = torque_permille
        self.pdo.pack_into(buffer, self._values)

    def message(self, controlword: int, tau: float) -> tuple[can.Message, int]:
        """The frame and the per-mille value it carries (what the drive will apply)."""
        permille = self.scale.to_permille(tau)
        data = self.payload(controlword, permille)
        return can.Message(arbitration_id=self.cob_id, is_extended_id=False, data=data), permille
