"""The true plant behind the bus: Acrobot physics plus the motor, integrated with RK4."""

from __future__ import annotations

import math

from acrobot_hil.config.models import PlantParams, TipForce
from acrobot_hil.dynamics import AcrobotModel, JointState, advance, rk4_step
from acrobot_hil.dynamics.disturbance import tip_force_at
from firmware_sim.motor import Motor


class Plant:
    def __init__(
        self, params: PlantParams, initial: JointState, step: float, disturbances: tuple[TipForce, ...] = ()
    ) -> None:
        self.model = AcrobotModel.from_params(params)
        self.disturbances = disturbances  # tip forces on the plant's own clock (the Fig. 4 push)
        self.state = initial
        self.step = step
        self.t = 0.0  # plant time (s)
        self.diverged = False
        self.substeps = 0  # RK4 sub-steps integrated so far (wall mode: where they run is what matters)

    def advance(self, duration: float, motor: Motor, tau_demand: float) -> None:
        """Integrate ``duration`` seconds with the drive's torque demand held (RK4 sub-steps ≤ ``step``).

        With an ideal motor this is exactly ``acrobot_hil.dynamics.advance`` with the motor torque, so a
        lockstep run reproduces the offline simulator bit for bit.
        """
        if duration <= 0.0:
            return
        if self.disturbances:
            new = self._advance_pushed(duration, motor, tau_demand)
        elif motor.ideal:
            motor.step(tau_demand, duration)
            new = advance(self.model, self.state, motor.torque, duration, self.step)
            self.substeps += max(1, round(duration / self.step))
        else:
            n = max(1, round(duration / self.step))
            dt = duration / n
            new = self.state
            for _ in range(n):
                motor.step(tau_demand, dt)
                new = rk4_step(self.model, new, motor.torque, dt)
            self.substeps += n
        self.t += duration
        if all(math.isfinite(v) for v in new):
            self.state = new
        else:
            self.diverged = True  # hold the last finite state; the bus must keep carrying numbers

    def _advance_pushed(self, duration: float, motor: Motor, tau_demand: float) -> JointState:
        """As ``advance``, with the tip force evaluated at every sub-step, as the offline simulator does."""
        n = max(1, round(duration / self.step))
        dt = duration / n
        new = self.state
        if motor.ideal:
            motor.step(tau_demand, duration)
        for j in range(n):
            if not motor.ideal:
                motor.step(tau_demand, dt)
            fx, fy = tip_force_at(self.disturbances, self.t + j * dt)
            new = rk4_step(self.model, new, motor.torque, dt, fx, fy)
        self.substeps += n
        return new
