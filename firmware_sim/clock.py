"""The emulator's plant clock: when the plant advances, and what time the nodes' watchdogs count in.

One ``PlantClock`` per emulator, chosen once from ``emulator.clock``; the nodes, their watchdogs and ramps
ask it and never learn which one it is.

``LockstepClock``: the plant advances exactly one communication period (0x1006, default the bus cycle
period) per SYNC received, with RK4 sub-steps of ``emulator.step`` (at most
``plant.MAX_SUBSTEPS_PER_ADVANCE`` of them, so one SYNC's work is bounded whatever the period), and *then*
both nodes sample it. Nothing depends on the machine's speed, so a lockstep run is a deterministic function
of the frames received. Time is SYNC periods: a host slower or faster than real time changes nothing.

``WallClock``: the plant follows the wall clock on a fixed grid of ticks, one per RK4 sub-step h
(``emulator.step``): tick n is at wall time w0 + n·h and plant time n·h, w0 = the release (below). Exact
semantics:

* The torque input (drive demand, motor current) changes only at a SYNC or at an asynchronous event
  (SDO/NMT/asynchronous-RPDO controlword, watchdog, fault, wall-clock stop ramp, reset). One that happens
  at wall time w acts from tick j+1 on, j = floor((w - w0)/h): the step in progress at w finishes with the
  old input, as a drive takes a new set-point at its next current-loop tick (``input_changing``). The
  motor's first-order lag is stepped per tick, from the latched demand.
* A SYNC arriving at w samples tick j: the state at plant time j·h, with w - h < w0 + j·h <= w, i.e. the
  state at the SYNC's arrival time to within one sub-step, older by less than h (a drive latching its inner
  loop's latest sample). ``Truth.t`` is j·h; its ``tau`` is the torque over the step that ended at tick j.
* Ticks are therefore fixed as soon as the last input change is known, and the clock computes them
  *ahead*, in idle time (``idle``: slices of ~50 µs between frames, so a frame waits at most one slice):
  after SYNC k up to the nominal next SYNC (arrival + 0x1006 period, the period capped at 100 ms) plus two
  leads, and always at least a lead ahead of now (lead = max(h, period/10); when it has to wake up for
  that, it computes three leads ahead), so a late SYNC finds its ticks ready too. Two leads, not one: the
  wake-up for more idle work then falls a lead after the nominal SYNC instead of on it, where it would
  delay the reply to an on-time SYNC by a slice. A SYNC then only picks tick j; the ticks after j+1,
  computed with the old input, are dropped. If tick j+1 is not computed yet (a SYNC later than the lead,
  no idle time) the SYNC handler integrates the missing ticks itself (``counters.sync_substeps``). Either
  way the numbers are the same: results depend only on the arrival times of frames, not on how much idle
  work ran or how it was sliced.
* ``settle`` (every poll and frame) moves ``plant.state``/``plant.t`` to the last computed tick at or
  before now (never integrating), so timed faults fire at the first poll at or after their plant time, and
  an SDO (encoder preset) sees the state within one tick of now. ``plant.diverged`` is set when the first
  non-finite tick is computed, possibly ahead of now.

With ``hold_until_enabled`` (default) the plant is held at its initial state - a hand holding the
pendulum - until ``release`` (the SYNC at which the drive first reaches Operation enabled); plant time
(and every ``*_at`` fault time) counts from there.

What stays on the wall clock in both modes, and why: the nodes' heartbeat *producers* (the controller
consumes them on its wall clock), the EMCY inhibit time and SDO timeouts (bus matters between frames).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import NamedTuple

from acrobot_hil.config.bus import BusConfig
from acrobot_hil.config.emulator import EmulatorConfig
from firmware_sim.motor import Motor
from firmware_sim.node import COMM_CYCLE_MAX_US
from firmware_sim.plant import Plant
from firmware_sim.ticks import TickIntegrator

_CHUNK_LEADS = 3  # idle work, once woken, runs this many leads ahead of now
_SYNC_LEADS = 2  # after a SYNC, idle work runs this many leads past the nominal next one


class Stamp(NamedTuple):
    """When something happened, on both of the clock's time lines: wall (s) and SYNC time (µs)."""

    wall: float
    sync_us: int


class SyncStep(NamedTuple):
    """What advancing the plant to a SYNC left: the torques over the cycle that just ended (N·m)."""

    tau_applied: float  # at the joint, ripple included: the truth's
    tau_measured: float  # of the motor current: what the drive reports (0x6077)
    substeps: int  # RK4 steps the SYNC handler integrated itself (wall mode, none ahead of time)


class PlantClock(ABC):
    """The strategy: the plant's advance (``sync``, ``settle``, ``idle``) and the watchdogs' time."""

    def __init__(
        self, plant: Plant, motor: Motor, bus: BusConfig, emu: EmulatorConfig, wall: Callable[[], float]
    ) -> None:
        self.plant, self.motor, self.bus, self.emu = plant, motor, bus, emu
        self.wall = wall  # seconds, monotonic
        self.released = not emu.hold_until_enabled
        self.now: float | None = None  # wall time of the frame or poll being handled (None: ask ``wall``)
        self.period_us: Callable[[], int] = lambda: 0  # 0x1006 as the drive holds it (0: the bus period)
        self._sync_us = 0  # SYNC time: the communication periods of the SYNCs the nodes handled

    def comm_period_us(self) -> int:
        return self.period_us() or self.bus.cycle_period_us

    # ---- the plant ---------------------------------------------------------------------------------------
    @abstractmethod
    def boot(self, now: float) -> None:
        """The nodes powered on at ``now``."""

    @abstractmethod
    def sync(self, now: float, demand: float) -> SyncStep:
        """A SYNC arrived at ``now``: the plant to it, with ``demand`` held over the cycle just ended."""

    @abstractmethod
    def sync_done(self, now: float) -> None:
        """The nodes have handled the SYNC that arrived at ``now``."""

    def release(self, now: float) -> None:
        """The hand lets go of the pendulum: the plant moves from here on."""
        self.released = True

    def settle(self, now: float) -> bool:
        """The plant to ``now`` without integrating (a frame or poll at ``now``); True when it may have
        moved (timed faults are then due)."""
        return False

    @property
    def computes_ahead(self) -> bool:
        """Whether ``idle`` has work: plant ticks to compute ahead of now."""
        return False

    def idle(self, demand: float, budget_s: float) -> int:
        """Compute ahead for about ``budget_s`` of CPU; the ticks computed (0: nothing to do now)."""
        return 0

    def wait_budget(self, cap: float) -> float:
        """How long the emulator may block in ``recv`` before ``idle`` has work (0: now)."""
        return cap

    @abstractmethod
    def input_changing(self, demand: float) -> None:
        """The torque input (drive ``demand`` or the motor current) is about to change now."""

    # ---- the watchdogs' time ------------------------------------------------------------------------------
    def stamp(self, now: float) -> Stamp:
        """``now`` (wall) on both time lines, for ``overdue``."""
        return Stamp(now, self._sync_us)

    @abstractmethod
    def overdue(self, since: Stamp, now: float, timeout_ms: int) -> bool:
        """Whether more than ``timeout_ms`` passed since ``since``: the heartbeat consumer's question."""

    @property
    @abstractmethod
    def sync_loss_timeout(self) -> float:
        """The SYNC-loss watchdog (s of wall time without a SYNC while Operation enabled)."""

    @property
    @abstractmethod
    def cuts_at_once(self) -> bool:
        """Whether a reaction to a watchdog that fires between SYNCs (SYNC or heartbeat loss) cuts the
        torque at once instead of ramping it over ``stop_ramp_cycles``."""

    @abstractmethod
    def own_cycle_due(self, last: float, now: float) -> float | None:
        """With no SYNC coming, the wall time of the drive's next cycle of its own at ``now`` (the last
        one at ``last``), or None when none is due."""


class LockstepClock(PlantClock):
    def boot(self, now: float) -> None:
        """Nothing: the plant waits for the first SYNC."""

    def sync_done(self, now: float) -> None:
        """Nothing: the next SYNC comes when the master sends it, and nothing is computed ahead."""

    def input_changing(self, demand: float) -> None:
        """Nothing: the plant advances only at SYNC, with the demand held then."""

    def sync(self, now: float, demand: float) -> SyncStep:
        period_us = self.comm_period_us()
        self._sync_us += period_us
        if not self.released:
            return SyncStep(self.motor.torque, self.motor.torque, 0)
        self.plant.advance(period_us * 1e-6, self.motor, demand)
        return SyncStep(self.plant.last_tau, self.motor.torque, 0)

    def overdue(self, since: Stamp, now: float, timeout_ms: int) -> bool:
        """Overdue on BOTH time lines. SYNC time alone is the plant's: a heartbeat that a slow host sends late
        in wall time is on time there, so a loaded host never trips the watchdog (EMCY 0x8130 was seen in
        lockstep runs on a busy machine when this was wall time only). Wall time too, because the controller
        produces its heartbeat on the wall clock (``runtime.pacer.wall_s``): on a host faster than real time
        a heartbeat every 100 ms of wall time is several hundred ms of SYNC time apart. A controller that
        keeps sending SYNC but no heartbeat is overdue on both; one that sends nothing at all freezes SYNC
        time, and the SYNC-loss fallback (``sync_loss_timeout``) catches it."""
        return now - since.wall > timeout_ms / 1000.0 and self._sync_us - since.sync_us > timeout_ms * 1000

    @property
    def sync_loss_timeout(self) -> float:
        """``emulator.lockstep_sync_timeout_s`` of wall time: SYNC time stands still without SYNC, so only the
        wall clock can tell a dead master (no SYNC at all) from a slow one; the bound is generous for that."""
        return self.emu.lockstep_sync_timeout_s

    @property
    def cuts_at_once(self) -> bool:
        """True: the drive's cycles (and its ramps) advance only at SYNC, and a watchdog that fires between
        SYNCs means none may come; a ramp would hold torque on for as long as the master stays away."""
        return True

    def own_cycle_due(self, last: float, now: float) -> float | None:
        """None: a lockstep drive has no cycles of its own; every cycle is a SYNC."""
        return None


class WallClock(PlantClock):
    def __init__(
        self, plant: Plant, motor: Motor, bus: BusConfig, emu: EmulatorConfig, wall: Callable[[], float]
    ) -> None:
        super().__init__(plant, motor, bus, emu, wall)
        self._ticks = TickIntegrator(plant, motor)  # the precomputed ticks: state of this clock alone
        self._next_sync_wall: float | None = None
        self.suspended = False  # the emulator's last-resort torque cut: the tick bookkeeping is not trusted

    @property
    def ticks(self) -> TickIntegrator:
        """The tick grid (read-only use: tests and diagnostics)."""
        return self._ticks

    # ---- the plant ---------------------------------------------------------------------------------------
    def boot(self, now: float) -> None:
        if self.released and not self._ticks.started:
            self._ticks.start(now)

    def sync(self, now: float, demand: float) -> SyncStep:
        self._sync_us += self.comm_period_us()
        if not self.released:
            return SyncStep(self.motor.torque, self.motor.torque, 0)
        if not self._ticks.started:
            self._ticks.start(now)
        substeps = self._ticks.latch(now, demand)
        # The torque that acted over the cycle just ended (before this SYNC's commands change it).
        head = self._ticks.head
        return SyncStep(head.tau, self.motor.kt_joint * head.current, substeps)

    def sync_done(self, now: float) -> None:
        self._next_sync_wall = now + self._period()

    def release(self, now: float) -> None:
        super().release(now)
        self._ticks.start(now)

    def settle(self, now: float) -> bool:
        if not self.released:
            return False
        if not self._ticks.started:
            self._ticks.start(now)
        self._ticks.settle(now)
        return True

    @property
    def computes_ahead(self) -> bool:
        return self.released and self._ticks.started

    def _period(self) -> float:
        """The nominal SYNC period for the look-ahead (s), capped at the top of the 0x1006 range: idle work
        never computes (and keeps) more than ~0.1 s of ticks ahead, whatever the period."""
        return min(self.comm_period_us(), COMM_CYCLE_MAX_US) * 1e-6

    def _lead(self) -> float:
        return max(self.plant.step, 0.1 * self._period())

    def _target_tick(self, now: float, ahead_of_now: float) -> int:
        """The frontier idle work aims at: a SYNC up to the horizon finds its ticks j and j+1 ready."""
        horizon = now + ahead_of_now
        if self._next_sync_wall is not None:
            horizon = max(horizon, self._next_sync_wall + _SYNC_LEADS * self._lead())
        return self._ticks.tick_at(horizon) + 1

    def idle(self, demand: float, budget_s: float) -> int:
        """At least one tick when any is due. Past the nominal SYNC it works in chunks of a few ticks: one
        wake-up per tick would cost more than the tick itself on a loaded machine."""
        if not self.computes_ahead:
            return 0
        now = self.now if self.now is not None else self.wall()
        target = self._target_tick(now, _CHUNK_LEADS * self._lead())
        done = self._ticks.extend(demand, target - self._ticks.frontier, budget_s)
        if done:
            self._ticks.settle(now)
        return done

    def wait_budget(self, cap: float) -> float:
        if not self.computes_ahead:
            return cap
        now = self.wall()
        if self._target_tick(now, self._lead()) > self._ticks.frontier:
            return 0.0
        due = self._ticks.wall_of(self._ticks.frontier) - self._lead()
        return max(0.0, min(cap, due - now))

    def input_changing(self, demand: float) -> None:
        """The change acts from the next tick on: ticks computed ahead with the old input past it go."""
        if not self.computes_ahead or self.suspended:
            return
        self._ticks.latch(self.now if self.now is not None else self.wall(), demand)

    # ---- the watchdogs' time ------------------------------------------------------------------------------
    def overdue(self, since: Stamp, now: float, timeout_ms: int) -> bool:
        """Wall time: the plant runs in real time, so wall time is plant time."""
        return now - since.wall > timeout_ms / 1000.0

    @property
    def sync_loss_timeout(self) -> float:
        """``bus.sync_timeout_cycles`` configured periods: SYNC is due on the wall clock."""
        return self.bus.sync_timeout_cycles * self.bus.cycle_period_us * 1e-6

    @property
    def cuts_at_once(self) -> bool:
        """False: the drive's own cycle clock (``own_cycle_due``) carries the ramp on without SYNC."""
        return False

    def own_cycle_due(self, last: float, now: float) -> float | None:
        """One configured period after ``last``, once half a period more has passed: a late SYNC gets that
        long to be the cycle instead."""
        period = self.bus.cycle_period_us * 1e-6
        return last + period if now - last >= 1.5 * period else None


def plant_clock(
    plant: Plant, motor: Motor, bus: BusConfig, emu: EmulatorConfig, wall: Callable[[], float]
) -> PlantClock:
    """The clock ``emulator.clock`` names."""
    cls = LockstepClock if emu.clock == "lockstep" else WallClock
    return cls(plant, motor, bus, emu, wall)


__all__ = ["LockstepClock", "PlantClock", "Stamp", "SyncStep", "WallClock", "plant_clock"]
