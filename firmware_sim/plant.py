"""The true plant behind the bus: Acrobot physics plus the motor, integrated with RK4."""

from __future__ import annotations

import math

from acrobot_hil.config.models import PlantParams, TipForce
from acrobot_hil.dynamics import AcrobotModel, JointState, advance, rk4_step
from acrobot_hil.dynamics.disturbance import tip_force_at
from firmware_sim.motor import Motor

# RK4 sub-steps one ``advance`` may take (one lockstep SYNC). The handler of a single frame must stay
# short whatever the period it is asked to integrate (0x1006, the bus config): past this many the
# sub-step grows instead (coarser, counted in ``Plant.coarsened``). 1000 = a 100 ms period (the top
# of the 0x1006 range the drive accepts) at the default 1e-4 s step, so that range is never coarsened
# at the default step; ~10 ms of CPU at the ~10 µs per RK4 step of a quiet development host (a few
# times that on a loaded one), well inside the drive's wall-clock watchdog times (0.3-0.5 s by default).
MAX_SUBSTEPS_PER_ADVANCE = 1000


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
        self.coarsened = 0  # advances whose sub-step was enlarged to stay within MAX_SUBSTEPS_PER_ADVANCE

    def _substeps(self, duration: float) -> tuple[int, bool]:
        """(sub-steps for ``duration``, whether the cap enlarged them)."""
        n = max(1, round(duration / self.step))
        if n > MAX_SUBSTEPS_PER_ADVANCE:
            self.coarsened += 1
            return MAX_SUBSTEPS_PER_ADVANCE, True
        return n, False

    def advance(self, duration: float, motor: Motor, tau_demand: float) -> None:
        """Integrate ``duration`` seconds with the drive's torque demand held (RK4 sub-steps ≤ ``step``,
        at most ``MAX_SUBSTEPS_PER_ADVANCE`` of them: beyond, equal sub-steps of duration/that).

        With an ideal motor this is exactly ``acrobot_hil.dynamics.advance`` with the motor torque, so a
        lockstep run reproduces the offline simulator bit for bit (when no coarsening was needed).
        """
        if duration <= 0.0 or not math.isfinite(duration):
            return
        n, capped = self._substeps(duration)
        if self.disturbances:
            new = self._advance_pushed(duration, motor, tau_demand, n)
        elif motor.ideal:
            motor.step(tau_demand, duration)
            # The configured step when it fits (the offline simulator's own arithmetic), else duration/n.
            step = duration / n if capped else self.step
            new = advance(self.model, self.state, motor.torque, duration, step)
            self.substeps += n
        else:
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

    def _advance_pushed(self, duration: float, motor: Motor, tau_demand: float, n: int) -> JointState:
        """As ``advance`` (``n`` sub-steps), with the tip force evaluated at every sub-step, as the offline
        simulator does."""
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
