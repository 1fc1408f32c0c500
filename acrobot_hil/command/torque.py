"""N·m ↔ the drive's torque unit: per mille of rated torque (CiA-402 0x6071/0x6077/0x6072)."""

from __future__ import annotations

import math
from dataclasses import dataclass

INT16_MIN, INT16_MAX = -32768, 32767


@dataclass(frozen=True, slots=True)
class TorqueScale:
    rated_torque: float  # N·m that 1000 per mille stands for

    def __post_init__(self) -> None:
        if not (self.rated_torque > 0.0 and math.isfinite(self.rated_torque)):
            raise ValueError(f"rated torque must be positive and finite, got {self.rated_torque}")

    @property
    def resolution(self) -> float:
        """N·m per per-mille step: the command quantisation the bus adds."""
        return self.rated_torque / 1000.0

    def to_permille(self, tau: float) -> int:
        """Nearest per-mille value, saturated to int16. Non-finite input gives 0: never a wild command."""
        if not math.isfinite(tau):
            return 0
        value = round(tau * 1000.0 / self.rated_torque)
        return INT16_MIN if value < INT16_MIN else INT16_MAX if value > INT16_MAX else value

    def to_newton_metre(self, permille: int) -> float:
        return permille * self.rated_torque / 1000.0
