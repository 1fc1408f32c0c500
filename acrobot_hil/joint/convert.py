"""Counts → rad and counts/s → rad/s for the passive and the active joint.

The conversion is the only place that knows encoder signs and zero offsets, so a
rig with a mirrored encoder is fixed in the config, never in the control law.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from acrobot_hil.config.runtime import JointCalibration
from acrobot_hil.dynamics.state import JointState

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True, slots=True)
class JointScale:
    """One joint: θ = sign·counts·2π/cpr − offset; ω = sign·(counts/s)·2π/cpr.

    The host's calibrated view of one joint (sign, zero offset), which no device applies: not
    ``cia.scaling.DeviceUnits`` (the devices' own raw units, uncalibrated) nor its torque unit ``TorqueScale``."""

    counts_per_rev: int
    sign: int = 1
    offset: float = 0.0

    @classmethod
    def from_config(cls, counts_per_rev: int, cal: JointCalibration) -> JointScale:
        if counts_per_rev <= 0:
            raise ValueError(f"counts_per_rev must be positive, got {counts_per_rev}")
        return cls(counts_per_rev, cal.sign, cal.offset)

    @property
    def rad_per_count(self) -> float:
        return TWO_PI / self.counts_per_rev

    def angle(self, counts: int) -> float:
        return self.sign * counts * self.rad_per_count - self.offset

    def rate(self, counts_per_s: int | float) -> float:
        return self.sign * counts_per_s * self.rad_per_count

    def counts(self, angle: float) -> int:
        """Inverse of ``angle``, rounded to the nearest count (what an ideal encoder reports)."""
        return round(self.sign * (angle + self.offset) / self.rad_per_count)

    def counts_per_s(self, rate: float) -> int:
        return round(self.sign * rate / self.rad_per_count)


@dataclass(frozen=True, slots=True)
class JointConverter:
    """Both joints: passive (proximal, θ_p) from the encoder node, active (θ_a) from the drive."""

    proximal: JointScale
    active: JointScale

    def state(self, pos_p: int, vel_p: int | float, pos_a: int, vel_a: int | float) -> JointState:
        p, a = self.proximal, self.active
        return JointState(p.angle(pos_p), a.angle(pos_a), p.rate(vel_p), a.rate(vel_a))

    def quantise(self, s: JointState) -> JointState:
        """The state as the encoders would report it: the reference for closed-loop comparisons."""
        p, a = self.proximal, self.active
        return self.state(
            p.counts(s.theta_p), p.counts_per_s(s.omega_p), a.counts(s.theta_a), a.counts_per_s(s.omega_a)
        )
