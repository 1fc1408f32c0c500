"""The actuation pipeline between the controller's command and the joint torque.

command (once per control period) → non-finite to zero → saturation → optional seeded torque noise →
command delay (whole periods) → zero-order hold → per RK4 sub-step: first-order motor (current-loop) lag,
exact discretisation → ripple
``τ·(1 + r·sin(n·θ_a))`` (cogging/torque ripple at n periods per joint revolution).

Scalar (``xp=math``) or batch (``xp=numpy``, arrays per case) through the same arithmetic, like
``closedloop.sensing``; the lag's update is written as ``firmware_sim.motor.Motor.step`` writes it, so the
emulator can use it without changing a bit.
"""

from __future__ import annotations

import math
from types import ModuleType
from typing import Any

import numpy as np

from acrobot_hil.closedloop.sensing import DelayLine, add_noise

Num = Any

CommandDelay = DelayLine  # pushed once per control period: a delay of whole periods


def finite_or_zero(tau: Num, xp: ModuleType = math) -> Num:
    """A non-finite command applies no torque (the drive refuses it), scalar or per case."""
    if xp is math:
        return tau if math.isfinite(tau) else 0.0
    return np.where(np.isfinite(tau), tau, 0.0)


def saturate(tau: Num, limit: Num, xp: ModuleType = math) -> Num:
    """Clamp to ±limit (N·m; ``math.inf`` = no limit); ``limit`` may be per case."""
    if xp is math:
        return min(max(tau, -limit), limit)
    return np.clip(tau, -limit, limit)


def ripple(tau: Num, theta_a: Num, fraction: float, per_rev: int, xp: ModuleType = math) -> Num:
    """Torque ripple/cogging of the motor: ``τ·(1 + r·sin(n·θ_a))``; ``r`` = 0 returns ``tau`` unchanged."""
    if fraction == 0.0:
        return tau
    return tau * (1.0 + fraction * xp.sin(per_rev * theta_a))


def lag_gain(step: float, time_constant: float) -> float:
    """``1 − exp(−h/T)``: the fraction of the way to its demand a first-order lag moves in one step ``h``
    (exact for a demand held over the step); T = 0 → 1 (ideal)."""
    if step <= 0.0 or not math.isfinite(step):
        raise ValueError(f"step must be a positive finite number of seconds, got {step}")
    if time_constant < 0.0 or not math.isfinite(time_constant):
        raise ValueError(f"time constant must be a finite number of seconds ≥ 0, got {time_constant}")
    return 1.0 - math.exp(-step / time_constant) if time_constant > 0.0 else 1.0


class MotorLag:
    """First-order torque (current-loop) lag advanced once per sub-step of ``step`` seconds."""

    def __init__(self, time_constant: float, step: float) -> None:
        self.time_constant = time_constant
        self.step = step
        self.k = lag_gain(step, time_constant)
        self._y: Num = 0.0

    @property
    def ideal(self) -> bool:
        return self.time_constant == 0.0

    @property
    def torque(self) -> Num:
        return self._y

    def reset(self, torque: Num = 0.0) -> None:
        self._y = torque + 0.0  # copies an array

    def update(self, demand: Num) -> Num:
        """Advance one sub-step with ``demand`` held; return the torque for that sub-step."""
        self._y = demand + 0.0 if self.ideal else self._y + (demand - self._y) * self.k
        return self._y


class ZeroOrderHold:
    """Holds the last sample between samples: ``due(j)`` on plant step ``j`` every ``period_steps`` steps."""

    def __init__(self, period_steps: int, initial: Num = 0.0) -> None:
        if period_steps < 1:
            raise ValueError(f"a hold period is at least one step, got {period_steps}")
        self.period_steps = period_steps
        self.value: Num = initial

    def due(self, step_index: int) -> bool:
        return step_index % self.period_steps == 0

    def sample(self, value: Num) -> Num:
        self.value = value
        return value


class Actuator:
    """The whole chain for one run (scalar) or one batch (arrays; ``limit`` may be per case).

    ``command(tau)`` once per control period (returns the held demand that will reach the motor, after the
    command delay); ``torque(theta_a)`` once per RK4 sub-step (returns the joint torque for that sub-step).
    """

    def __init__(
        self,
        *,
        limit: Num = math.inf,
        delay_periods: int | np.ndarray = 0,
        lag_time_constant: float = 0.0,
        substep: float = 1e-4,
        ripple_fraction: float = 0.0,
        ripple_per_rev: int = 60,
        noise_std: Num = 0.0,
        rng: np.random.Generator | None = None,
        always_draw: bool = False,
        initial: Num = 0.0,
        xp: ModuleType = math,
    ) -> None:
        self.xp = xp
        self.noise_std = noise_std
        self.rng = rng
        self.always_draw = always_draw
        self.limit = limit
        self.ripple_fraction = ripple_fraction
        self.ripple_per_rev = ripple_per_rev
        self.delay = CommandDelay(delay_periods, initial)
        self.lag = MotorLag(lag_time_constant, substep)
        self.hold = ZeroOrderHold(1, initial)
        self.lag.reset(initial)

    def reset(self, initial: Num = 0.0) -> None:
        self.delay.reset(initial)
        self.lag.reset(initial)
        self.hold.value = initial

    def command(self, tau: Num) -> Num:
        demand = saturate(finite_or_zero(tau, self.xp), self.limit, self.xp)
        if self.rng is not None:
            demand = add_noise(demand, self.noise_std, self.rng, self.xp, always=self.always_draw)
        return self.hold.sample(self.delay.push(demand))

    def torque(self, theta_a: Num) -> Num:
        return ripple(self.lag.update(self.hold.value), theta_a, self.ripple_fraction, self.ripple_per_rev, self.xp)
