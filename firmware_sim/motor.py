"""Motor and current loop between the drive's torque demand and the joint.

The arithmetic is the closed-loop core's (``acrobot_hil.closedloop.actuation``): saturation of the current
demand, the first-order current-loop lag stepped per plant sub-step (exact discretisation), and the torque
ripple ``τ·(1 + r·sin(n·θ_a))``. This class only adds what a drive has on top: currents in amperes, the
torque constant and gear, and the cut of the power stage.
"""

from __future__ import annotations

from acrobot_hil.closedloop.actuation import MotorLag, lag_gain, ripple, saturate
from acrobot_hil.config.emulator import MotorModel


class Motor:
    """τ_joint = k_t · N · i · (1 + r·sin(n·θ_a)), |i| ≤ i_max, i follows its demand with time constant T
    (0 = ideal)."""

    def __init__(self, cfg: MotorModel, gear_ratio: float, step: float) -> None:
        self.kt_joint = cfg.torque_constant * gear_ratio  # N·m of joint torque per A
        self.current_limit = cfg.current_limit
        if cfg.torque_time_constant is None or cfg.ripple_fraction is None:
            raise ValueError("Motor needs a resolved MotorModel (EmulatorConfig.resolved_motor())")
        self.time_constant: float = cfg.torque_time_constant
        self.ripple_fraction: float = cfg.ripple_fraction
        self.ripple_per_rev = cfg.ripple_per_rev
        # The lag runs on the current (A); its gain is the plant sub-step's, recomputed for another step.
        self._lag = MotorLag(self.time_constant, step)
        self._lag_step = step
        self.limited = False  # the last demand hit the current limit

    @property
    def ideal(self) -> bool:
        return self.time_constant == 0.0

    @property
    def current(self) -> float:
        """Motor current (A) now: what the drive measures."""
        value: float = self._lag.torque
        return value

    @current.setter
    def current(self, value: float) -> None:
        self._lag.reset(value)

    @property
    def torque(self) -> float:
        """Joint torque (N·m) of the current now, without ripple: what the drive reports (0x6077)."""
        return self.kt_joint * self.current

    def applied(self, theta_a: float) -> float:
        """Joint torque (N·m) the motor actually produces at joint angle ``theta_a``: with its ripple."""
        value: float = ripple(self.torque, theta_a, self.ripple_fraction, self.ripple_per_rev)
        return value

    @property
    def torque_limit(self) -> float:
        return self.kt_joint * self.current_limit

    def _demand_current(self, tau_demand: float) -> float:
        i = tau_demand / self.kt_joint
        self.limited = abs(i) > self.current_limit
        value: float = saturate(i, self.current_limit)
        return value

    def step(self, tau_demand: float, dt: float) -> None:
        """Advance the current loop by ``dt`` with the demand held (exact first-order discretisation)."""
        if dt != self._lag_step and not self.ideal:
            self._lag.k = lag_gain(dt, self.time_constant)
            self._lag_step = dt
        self._lag.update(self._demand_current(tau_demand))

    def cut(self) -> None:
        """Power stage off: no current at once (the drive tells the plant clock first)."""
        self.current = 0.0
