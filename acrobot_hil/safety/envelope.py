"""Per-cycle checks on the computed torque and on the measured state."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from acrobot_hil.config.models import Limits
from acrobot_hil.dynamics.model import AcrobotModel
from acrobot_hil.dynamics.state import JointState
from acrobot_hil.safety.events import SafetyEvent, SafetyLog

_TWO_PI = 2.0 * math.pi


@dataclass(slots=True)
class TorqueGuard:
    """NaN/inf guard (trips: a controller that emits garbage is not trusted again) and a clamp.

    Clamping is logged on its rising edge only, so a saturating law does not flood the
    log; ``clamped_cycles`` still counts every clamped cycle.
    """

    limit: float
    clamped_cycles: int = 0
    _clamping: bool = False

    def apply(self, tau: float, cycle: int, log: SafetyLog) -> float:
        if not math.isfinite(tau):
            log.add(SafetyEvent("nan_guard", f"controller returned {tau!r}; commanding 0 N·m", cycle, trip=True))
            return 0.0
        if -self.limit <= tau <= self.limit:
            self._clamping = False
            return tau
        self.clamped_cycles += 1
        if not self._clamping:
            self._clamping = True
            log.add(SafetyEvent("torque_clamp", f"|{tau:.1f}| N·m clamped to {self.limit:.1f} N·m", cycle))
        return math.copysign(self.limit, tau)


def from_equilibrium(angle: Any, posture: str) -> Any:
    """An absolute angle (θ_p or θ_s, from the upward vertical) as a deviation from the posture's equilibrium.

    Hanging, the equilibrium is π: a sysid run swings about it, and its envelope must be measured there (the
    shortest way round, so a swing through ±π is small). θ_a is relative and zero in both postures. Plain
    arithmetic (floor modulo), so it serves a float in the loop and a numpy column in the audit alike."""
    return angle if posture == "upright" else angle % _TWO_PI - math.pi


@dataclass(frozen=True, slots=True)
class Envelope:
    """Joint velocity, joint angle and CoM angle limits; leaving any of them trips a quick stop."""

    limits: Limits
    model: AcrobotModel
    # The CoM's lever arms (m), read off the model once: the check needs only θ_s, not ``com_state``'s eight
    # fields (it runs before the RPDO every cycle).
    _k_p: float = field(init=False, repr=False)
    _k_a: float = field(init=False, repr=False)
    # The limits as one flat tuple, read once per check (velocity, θ_p, θ_a, θ_s, upright): the check runs
    # before every RPDO, and the config model's attributes cost more to read than the comparisons.
    _flat: tuple[float, float, float, float, bool] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        m = self.model
        ms = m.total_mass
        object.__setattr__(self, "_k_p", (m.m_p * m.lc_p + m.m_a * m.l_p) / ms)
        object.__setattr__(self, "_k_a", m.m_a * m.lc_a / ms)
        lim = self.limits
        flat = (lim.joint_velocity, lim.theta_p_max, lim.theta_a_max, lim.com_angle_max, lim.posture == "upright")
        object.__setattr__(self, "_flat", flat)

    def check(self, s: JointState, cycle: int, log: SafetyLog, trip: bool = True) -> bool:
        """True when the state is inside. With ``trip=False`` (dry run) violations are only logged."""
        v, p_max, a_max, s_max, upright = self._flat
        tp, ta, wp, wa = s
        # A NaN state fails every comparison below, so test finiteness first.
        isfinite = math.isfinite  # four calls, not a generator: this runs before every RPDO
        if not (isfinite(tp) and isfinite(ta) and isfinite(wp) and isfinite(wa)):
            log.add(SafetyEvent("nan_guard", f"non-finite measured state {tuple(s)}", cycle, trip=trip))
            return False
        if abs(wp) > v or abs(wa) > v:
            reason = f"joint velocity ({wp:.2f}, {wa:.2f}) rad/s beyond ±{v:.2f} rad/s"
            log.add(SafetyEvent("velocity_limit", reason, cycle, trip=trip))
            return False
        # θ_s of ``com_state`` (the same expressions, so the same bits), without its velocities.
        k_p, k_a, q = self._k_p, self._k_a, tp + ta
        theta_s = -math.atan2(-k_p * math.sin(tp) - k_a * math.sin(q), k_p * math.cos(tp) + k_a * math.cos(q))
        # Upright, ``from_equilibrium`` is the angle itself: the common case (inside) needs no call per angle.
        if upright and abs(tp) <= p_max and abs(ta) <= a_max and abs(theta_s) <= s_max:
            return True
        return self._outside(s, theta_s, cycle, log, trip)

    def _outside(self, s: JointState, theta_s: float, cycle: int, log: SafetyLog, trip: bool) -> bool:
        """The angle checks in full, in their order, with the reason of the first one that fails."""
        lim = self.limits
        theta_p = from_equilibrium(s.theta_p, lim.posture)
        if abs(theta_p) > lim.theta_p_max:
            reason = f"|θ_p| = {math.degrees(abs(theta_p)):.1f}° beyond {math.degrees(lim.theta_p_max):.1f}°"
            if lim.posture != "upright":
                reason += f" from {lim.posture}"
            log.add(SafetyEvent("angle_limit", reason, cycle, trip=trip))
            return False
        if abs(s.theta_a) > lim.theta_a_max:
            reason = f"|θ_a| = {math.degrees(abs(s.theta_a)):.1f}° beyond {math.degrees(lim.theta_a_max):.1f}°"
            log.add(SafetyEvent("angle_limit", reason, cycle, trip=trip))
            return False
        theta_s = from_equilibrium(theta_s, lim.posture)
        if abs(theta_s) > lim.com_angle_max:
            reason = f"|θ_s| = {math.degrees(abs(theta_s)):.1f}° beyond {math.degrees(lim.com_angle_max):.1f}°"
            log.add(SafetyEvent("com_limit", reason, cycle, trip=trip))
            return False
        return True
