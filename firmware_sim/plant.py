"""The true plant behind the bus: Acrobot physics plus the motor, integrated with RK4, and what the nodes'
firmware measures of it (``firmware_sim.sensors``, realistic twin only)."""

from __future__ import annotations

import math

from acrobot_hil.config.models import PlantParams, TipForce
from acrobot_hil.dynamics import AcrobotModel, JointState, rk4_step
from acrobot_hil.dynamics.disturbance import tip_force_at
from firmware_sim.motor import Motor
from firmware_sim.sensors import Filters, Sensors

# RK4 sub-steps one ``advance`` may take (one lockstep SYNC). The handler of a single frame must stay
# short whatever the period it is asked to integrate (0x1006, the bus config): past this many the
# sub-step grows instead (coarser, counted in ``Plant.coarsened``). 1000 = a 100 ms period (the top
# of the 0x1006 range the drive accepts) at the default 1e-4 s step, so that range is never coarsened
# at the default step; ~10 ms of CPU at the ~10 µs per RK4 step of a quiet development host (a few
# times that on a loaded one), well inside the drive's wall-clock watchdog times (0.3-0.5 s by default).
MAX_SUBSTEPS_PER_ADVANCE = 1000
# Velocity samples one sub-step may take: only a coarsened advance (a 0x1006 period far above 100 ms) has
# more, and then takes its last few (an approximation: the filters restart there from their last output).
MAX_SAMPLES_PER_SUBSTEP = 4
_ON_TICK = 1e-6  # of a tick: a sub-step end this close to a velocity sample tick is on it


class Plant:
    def __init__(
        self,
        params: PlantParams,
        initial: JointState,
        step: float,
        disturbances: tuple[TipForce, ...] = (),
        sensors: Sensors | None = None,
    ) -> None:
        self.model = AcrobotModel.from_params(params)
        self.disturbances = disturbances  # tip forces on the plant's own clock (the Fig. 4 push)
        self.state = initial
        self.step = step
        self.t = 0.0  # plant time (s)
        self.diverged = False
        self.substeps = 0  # RK4 sub-steps integrated so far (wall mode: where they run is what matters)
        self.coarsened = 0  # advances whose sub-step was enlarged to stay within MAX_SUBSTEPS_PER_ADVANCE
        self.last_tau = 0.0  # joint torque applied over the last sub-step (N·m, ripple included): the truth's
        # Realistic sensing: the firmware's velocity filters after their last sample (None: exact sensing),
        # and the tick index n of the state (plant time n·step).
        self.sensors = sensors
        self.filters: Filters | None = None if sensors is None else sensors.reset(initial)
        self.n = 0

    def _substeps(self, duration: float) -> tuple[int, bool]:
        """(sub-steps for ``duration``, whether the cap enlarged them)."""
        n = max(1, round(duration / self.step))
        if n > MAX_SUBSTEPS_PER_ADVANCE:
            self.coarsened += 1
            return MAX_SUBSTEPS_PER_ADVANCE, True
        return n, False

    def advance(self, duration: float, motor: Motor, tau_demand: float) -> None:
        """Integrate ``duration`` seconds with the drive's torque demand held: RK4 sub-steps of
        duration/round(duration/step) (at most ``MAX_SUBSTEPS_PER_ADVANCE`` of them, else longer), per
        sub-step the motor first, then one RK4 step with its torque (ripple at the sub-step's θ_a) and the
        tip force at the sub-step's start, then the firmware's velocity samples due in it.

        With an ideal motor and no ripple this is exactly ``acrobot_hil.dynamics.advance`` with the motor
        torque, so a lockstep run reproduces the offline simulator bit for bit (when no coarsening was needed).
        """
        if duration <= 0.0 or not math.isfinite(duration):
            return
        n, _capped = self._substeps(duration)
        dt = duration / n
        # Sub-steps of exactly ``step`` are ticks of the grid (the usual case); a coarsened sub-step, or one
        # stretched to fit a period that is not a whole number of steps, spans dt/step ticks.
        aligned = abs(dt / self.step - 1.0) <= 1e-9
        n0 = self.n
        s = self.state
        sensors = self.sensors
        k = 1 if sensors is None else sensors.substeps_per_sample
        for j in range(n):
            motor.step(tau_demand, dt)
            tau = motor.applied(s.theta_a)
            fx, fy = tip_force_at(self.disturbances, self.t + j * dt) if self.disturbances else (0.0, 0.0)
            new = rk4_step(self.model, s, tau, dt, fx, fy)
            if sensors is not None:
                if aligned:
                    tick = n0 + j + 1
                    filters = self.filters
                    if tick % k == 0 and filters is not None and math.isfinite(new.theta_p + new.theta_a):
                        self.filters = sensors.sample(filters, tick, new)
                else:  # tick positions from plant time: a misaligned period does not drift off the grid
                    t0 = self.t + j * dt
                    self._sample_between(s, new, t0 / self.step, (t0 + dt) / self.step)
            s = new
            self.last_tau = tau
        self.substeps += n
        self.t += duration
        self.n = n0 + n if aligned else round(self.t / self.step)
        if all(math.isfinite(v) for v in s):
            self.state = s
        else:
            self.diverged = True  # hold the last finite state; the bus must keep carrying numbers

    def _sample_between(self, s0: JointState, s1: JointState, p0: float, p1: float) -> None:
        """Off the grid (a sub-step from tick position p0 to p1 that is not one tick): the velocity samples at
        the ticks q (multiples of T/step) with p0 < q ≤ p1, with the angles interpolated linearly to q (the
        state at the end when q is on it). A sub-step spanning more than ``MAX_SAMPLES_PER_SUBSTEP`` samples
        (a hugely coarsened period) takes only its last ones, the filters restarting before them from their
        last output: the work per SYNC stays bounded whatever the period."""
        sensors, filters = self.sensors, self.filters
        assert sensors is not None and filters is not None
        if not (math.isfinite(s1.theta_p) and math.isfinite(s1.theta_a)):
            return  # diverging: the firmware holds its last velocity
        k = sensors.substeps_per_sample
        first = k * math.floor(p0 / k + _ON_TICK) + k
        last = k * math.floor(p1 / k + _ON_TICK)
        if last < first:
            return

        def at(q: int) -> JointState:
            frac = (q - p0) / (p1 - p0)
            if frac >= 1.0 - _ON_TICK:
                return s1
            return JointState(
                s0.theta_p + frac * (s1.theta_p - s0.theta_p), s0.theta_a + frac * (s1.theta_a - s0.theta_a), 0, 0
            )

        if (last - first) // k >= MAX_SAMPLES_PER_SUBSTEP:
            first = last - (MAX_SAMPLES_PER_SUBSTEP - 1) * k
            filters = sensors.restart(filters, first - k, at(first - k))
        for q in range(first, last + 1, k):
            filters = sensors.sample(filters, q, at(q))
        self.filters = filters
