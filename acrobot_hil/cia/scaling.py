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
from dataclasses import dataclass, field

_TWO_PI = 2.0 * math.pi


def _wrap_i32(v: int) -> int:
    return (v + 0x80000000) % 0x100000000 - 0x80000000


INT16_MIN, INT16_MAX = -32768, 32767


@dataclass(frozen=True, slots=True)
class TorqueScale:
    """N·m ↔ the drive's torque unit: per mille of rated torque (CiA-402 0x6071/0x6077/0x6072 of 0x6076).

    The one implementation of the torque unit: the host's RPDO encoder and torque-tracking check
    (``acrobot_hil.command``, which re-exports it), ``DeviceUnits`` and through it the emulator."""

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


@dataclass(frozen=True, slots=True)
class DeviceUnits:
    """The devices' raw units on the bus ↔ SI, uncalibrated: every drive and encoder object listed above,
    both ways, as the firmware (the emulator) and the bus models see them.

    One of three conversions with three jobs: this one (the wire's units, for whoever stands at a device);
    ``joint.JointScale`` (one joint's counts to the host's calibrated angle: sign and zero offset, which a
    device never applies); ``TorqueScale`` (the torque unit, which this class uses rather than repeats)."""

    drive_counts_per_rev: int
    encoder_counts_per_rev: int
    rated_torque: float  # N·m at the joint
    torque: TorqueScale = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "torque", TorqueScale(self.rated_torque))

    @classmethod
    def from_bus(cls, bus: object) -> DeviceUnits:
        """From a ``BusConfig`` (any object with the three attributes)."""
        return cls(
            int(getattr(bus, "drive_counts_per_rev")),  # noqa: B009 - duck-typed on purpose
            int(getattr(bus, "encoder_counts_per_rev")),  # noqa: B009
            float(getattr(bus, "rated_torque")),  # noqa: B009
        )

    # torque ------------------------------------------------------------------------------------------------
    def torque_to_permille(self, tau: float) -> int:
        """N·m → INTEGER16 per-mille of rated torque (rounded, saturated to the type; non-finite → 0)."""
        return self.torque.to_permille(tau)

    def permille_to_torque(self, raw: int) -> float:
        return self.torque.to_newton_metre(raw)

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


__all__ = ["DeviceUnits", "TorqueScale"]
