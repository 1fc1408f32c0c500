"""Unit conversions between SI quantities and the raw values carried on the bus.

Units on the bus (all joint-side: the drive's position factor and gear are
applied inside the drive):
  drive 0x6064 position actual   INTEGER32 counts, ``drive_counts_per_rev`` per joint revolution
  drive 0x606C velocity actual   INTEGER32 counts/s (same counts)
  drive 0x6071/0x6077 torque     INTEGER16 per-mille of rated torque 0x6076 (joint side)
  encoder 0x6004 position value  UNSIGNED32 counts, ``encoder_counts_per_rev`` per revolution,
                                 read as two's-complement signed (total range 2^32, 0 = upright)
  encoder 0x6030:01 speed value  INTEGER32 counts/s

With the defaults (131072 and 65536 counts/rev) 30 rad/s is 625 k and 313 k
counts/s, far inside INTEGER32, with a resolution of 4.8e-5 and 9.6e-5 rad/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

_TWO_PI = 2.0 * math.pi


def _wrap_i32(v: int) -> int:
    return (v + 0x80000000) % 0x100000000 - 0x80000000


@dataclass(frozen=True, slots=True)
class Scaling:
    drive_counts_per_rev: int
    encoder_counts_per_rev: int
    rated_torque: float  # N·m at the joint

    @classmethod
    def from_bus(cls, bus: object) -> Scaling:
        """From a ``BusConfig`` (any object with the three attributes)."""
        return cls(
            int(getattr(bus, "drive_counts_per_rev")),  # noqa: B009 - duck-typed on purpose
            int(getattr(bus, "encoder_counts_per_rev")),  # noqa: B009
            float(getattr(bus, "rated_torque")),  # noqa: B009
        )

    # torque ------------------------------------------------------------------------------------------------
    def torque_to_permille(self, tau: float) -> int:
        """N·m → INTEGER16 per-mille of rated torque (rounded, saturated to the type)."""
        if not math.isfinite(tau):
            return 0
        return max(-32768, min(32767, round(tau * 1000.0 / self.rated_torque)))

    def permille_to_torque(self, raw: int) -> float:
        return raw * self.rated_torque / 1000.0

    # drive (active joint) ----------------------------------------------------------------------------------
    def drive_counts_to_rad(self, counts: int) -> float:
        return counts * _TWO_PI / self.drive_counts_per_rev

    def rad_to_drive_counts(self, theta: float) -> int:
        return _wrap_i32(math.floor(theta * self.drive_counts_per_rev / _TWO_PI + 0.5))

    def drive_velocity_to_rad_s(self, counts_per_s: int) -> float:
        return counts_per_s * _TWO_PI / self.drive_counts_per_rev

    def rad_s_to_drive_velocity(self, omega: float) -> int:
        return _wrap_i32(math.floor(omega * self.drive_counts_per_rev / _TWO_PI + 0.5))

    # encoder (passive joint) -------------------------------------------------------------------------------
    def encoder_counts_to_rad(self, raw_u32: int) -> float:
        signed = raw_u32 - 0x100000000 if raw_u32 & 0x80000000 else raw_u32
        return signed * _TWO_PI / self.encoder_counts_per_rev

    def rad_to_encoder_counts(self, theta: float) -> int:
        return math.floor(theta * self.encoder_counts_per_rev / _TWO_PI + 0.5) & 0xFFFFFFFF

    def encoder_speed_to_rad_s(self, counts_per_s: int) -> float:
        return counts_per_s * _TWO_PI / self.encoder_counts_per_rev

    def rad_s_to_encoder_speed(self, omega: float) -> int:
        return _wrap_i32(math.floor(omega * self.encoder_counts_per_rev / _TWO_PI + 0.5))
