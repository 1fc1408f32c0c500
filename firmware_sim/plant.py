"""The true plant behind the bus: Acrobot physics plus the motor, integrated with RK4."""

from __future__ import annotations

import math

from acrobot_hil.config.models import PlantParams
from acrobot_hil.dynamics import AcrobotModel, JointState, advance, rk4_step
from firmware_sim.motor import Motor


class Plant:
    def __init__(self, params: PlantParams, initial: JointState, step: float) -> None:
        self.model = AcrobotModel.from_params(params)
        self.state = initial
        self.step = step
        self.t = 0.0  # plant time (s)
        self.diverged = False

    def advance(self, duration: float, motor: Motor, tau_demand: float) -> None:
        """Integrate ``duration`` seconds with the drive's torque demand held (RK4 sub-steps ≤ ``step``).

        With an ideal motor this is exactly ``acrobot_hil.dynamics.advance`` with the motor torque, so a
        lockstep run reproduces the offline simulator bit for bit.
        """
        if duration <= 0.0:
            return
        if motor.ideal:
            motor.step(tau_demand, duration)
            new = advance(self.model, self.state, motor.torque, duration, self.step)
        else:
            n = max(1, round(duration / self.step))
            dt = duration / n
            new = self.state
            for _ in range(n):
                motor.step(tau_demand, dt)
                new = rk4_step(self.model, new, motor.torque, dt)
        self.t += duration
        if all(math.isfinite(v) for v in new):
            self.state = new
        else:
            self.diverged = True  # hold the last finite state; the bus must keep carrying numbers
