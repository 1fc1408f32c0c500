"""Wall-clock mode's plant integration: a fixed grid of RK4 ticks, computed ahead in idle time.

The plant advances on ticks n = 0, 1, 2, ... at wall time ``wall0 + n·h`` (plant time ``t0 + n·h``),
``h`` = the plant's RK4 sub-step: the drive's inner loop rate. Between two changes of the torque
input (drive demand, motor cut) every future tick is already determined, so the wall clock computes
them ahead while it has nothing else to do, and a SYNC only has to pick one (see
``firmware_sim.clock.WallClock``, which owns this grid, for the timing semantics built on ``latch``/``settle``).

Ticks kept: from the *head* (the plant state the nodes see, ``plant.state``/``plant.t``) to the
*frontier* (the last tick computed). The ``Motor`` object holds the current at the frontier, so a
``Motor.cut`` made after the frontier was computed lands on the frontier tick. Each tick also carries the
firmware's velocity filters as of its last sample (realistic sensing, ``firmware_sim.sensors``): dropping
ticks computed ahead drops their samples with them.
"""

from __future__ import annotations

import math
import time
from collections import deque
from typing import NamedTuple

from acrobot_hil.dynamics import JointState, rk4_step
from acrobot_hil.dynamics.disturbance import tip_force_at
from firmware_sim.motor import Motor
from firmware_sim.plant import Plant
from firmware_sim.sensors import Filters

_TICK_EPS = 1e-6  # of a tick: wall times that are a whole number of ticks in decimal stay on that tick


class Tick(NamedTuple):
    n: int
    state: JointState
    current: float  # motor current (A) at this tick: the one that acted over the step ending here
    tau: float  # joint torque (N·m, ripple included) applied over the step ending here
    filters: Filters | None  # velocity filters after the last sample at or before this tick (None: exact)


class TickIntegrator:
    def __init__(self, plant: Plant, motor: Motor) -> None:
        self.plant, self.motor = plant, motor
        self.h = plant.step
        self.wall0 = 0.0
        self.t0 = 0.0
        self._ticks: deque[Tick] = deque()

    @property
    def started(self) -> bool:
        return bool(self._ticks)

    def start(self, wall: float) -> None:
        """Tick 0 = the plant as it is now, at wall time ``wall``."""
        self.wall0, self.t0 = wall, self.plant.t
        plant = self.plant
        self._ticks = deque([Tick(0, plant.state, self.motor.current, self.motor.torque, plant.filters)])

    # ---- grid --------------------------------------------------------------------------------------------
    def tick_at(self, wall: float) -> int:
        """The last tick at or before ``wall``."""
        return max(0, math.floor((wall - self.wall0) / self.h + _TICK_EPS))

    def wall_of(self, n: int) -> float:
        return self.wall0 + n * self.h

    @property
    def head(self) -> Tick:
        return self._ticks[0]

    @property
    def frontier(self) -> int:
        return self._ticks[-1].n

    # ---- integration -------------------------------------------------------------------------------------
    def _sync_frontier(self) -> None:
        last = self._ticks[-1]
        if last.current != self.motor.current:  # cut since it was computed: the cut acts from here
            self._ticks[-1] = last._replace(current=self.motor.current, tau=self.motor.applied(last.state.theta_a))

    def extend(self, demand: float, steps: int, budget_s: float | None = None) -> int:
        """Compute up to ``steps`` more ticks with ``demand`` held (stop early once ``budget_s`` of CPU
        time is spent, after at least one step); returns the number computed. Same arithmetic per step
        as ``Plant.advance``: motor first, then one RK4 step with its torque (ripple at the step's θ_a) and
        the tip force at the step's start, then the velocity sample when the new tick is one."""
        if steps <= 0:
            return 0
        self._sync_frontier()
        plant, motor, h = self.plant, self.motor, self.h
        last = self._ticks[-1]
        s, n, filters = last.state, last.n, last.filters
        sensors = plant.sensors
        t_end = None if budget_s is None else time.perf_counter() + budget_s
        done = 0
        while done < steps:
            motor.step(demand, h)
            tau = motor.applied(s.theta_a)
            fx, fy = tip_force_at(plant.disturbances, self.t0 + n * h) if plant.disturbances else (0.0, 0.0)
            new = rk4_step(plant.model, s, tau, h, fx, fy)
            plant.substeps += 1
            n += 1
            if all(math.isfinite(v) for v in new):
                s = new
            else:
                plant.diverged = True  # hold the last finite state; the bus must keep carrying numbers
            if sensors is not None and filters is not None and sensors.is_sample(n):
                filters = sensors.sample(filters, n, s)
            self._ticks.append(Tick(n, s, motor.current, tau, filters))
            done += 1
            if t_end is not None and time.perf_counter() >= t_end:
                break
        return done

    def latch(self, wall: float, demand: float) -> int:
        """The torque input is about to change at ``wall`` (or a SYNC samples there): the head becomes
        tick j = ``tick_at(wall)``, tick j+1 is computed with the old input if it is not yet (the
        change acts from j+1 on), and every tick after j+1 is dropped. Returns the RK4 steps it took."""
        j = max(self.tick_at(wall), self._ticks[0].n)
        steps = self.extend(demand, j + 1 - self.frontier)
        self._sync_frontier()
        if self._ticks[-1].n > j + 1:
            while self._ticks[-1].n > j + 1:
                self._ticks.pop()
            self.motor.current = self._ticks[-1].current
        self._move_head(j)
        return steps

    def settle(self, wall: float) -> None:
        """Move the head to the last computed tick at or before ``wall``; never integrates."""
        self._move_head(min(self.tick_at(wall), self.frontier))

    def _move_head(self, j: int) -> None:
        ticks = self._ticks
        if len(ticks) > 1 and ticks[1].n <= j:
            while len(ticks) > 1 and ticks[1].n <= j:
                ticks.popleft()
        head = ticks[0]
        plant = self.plant
        plant.state, plant.n, plant.filters, plant.last_tau = head.state, head.n, head.filters, head.tau
        plant.t = self.t0 + head.n * self.h
