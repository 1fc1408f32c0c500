"""Motor and current loop between the drive's torque demand and the joint."""

from __future__ import annotations

import math
from collections.abc import Callable

from acrobot_hil.config.emulator import MotorModel


class Motor:
    """τ_joint = k_t · N · i, |i| ≤ i_max, i follows its demand with time constant T (0 = ideal)."""

    def __init__(self, cfg: MotorModel, gear_ratio: float) -> None:
        self.kt_joint = cfg.torque_constant * gear_ratio  # N·m of joint torque per A
        self.current_limit = cfg.current_limit
        self.time_constant = cfg.torque_time_constant
        self.current = 0.0
        self.limited = False  # the last demand hit the current limit
        self.before_cut: Callable[[], None] | None = None  # wall mode: the plant is brought up to now first

    @property
    def ideal(self) -> bool:
        return self.time_constant == 0.0

    @property
    def torque(self) -> float:
        """Joint torque (N·m) the motor produces now."""
        return self.kt_joint * self.current

    @property
    def torque_limit(self) -> float:
        return self.kt_joint * self.current_limit

    def _demand_current(self, tau_demand: float) -> float:
        i = tau_demand / self.kt_joint
        self.limited = abs(i) > self.current_limit
        return max(-self.current_limit, min(self.current_limit, i))

    def step(self, tau_demand: float, dt: float) -> None:
        """Advance the current loop by ``dt`` with the demand held (exact first-order discretisation)."""
        target = self._demand_current(tau_demand)
        if self.ideal:
            self.current = target
        else:
            self.current += (target - self.current) * (1.0 - math.exp(-dt / self.time_constant))

    def cut(self) -> None:
        """Power stage off: no current at once."""
        if self.before_cut is not None:
            self.before_cut()
        self.current = 0.0
