"""The drive's own watchdogs, so that a dead controller always ends in torque zero.

  * RPDO deadline: ``rpdo_timeout_cycles`` consecutive SYNCs without an RPDO → EMCY 0x8250 (counted in
    SYNCs, so in plant time in both clock modes);
  * SYNC loss: ``PlantClock.sync_loss_timeout`` of wall time without SYNC while Operation enabled → EMCY
    0x8700 (a dead master sends no SYNC, so only the wall clock can tell);
  * between SYNCs, where the drive has a cycle clock of its own (``PlantClock.own_cycle_due``), the
    quick-stop and fault-reaction ramps go on without SYNC.
The heartbeat consumer (0x1016) is the node's (``firmware_sim.heartbeat``). Each watchdog is armed only
while Operation enabled and triggers the 0x6007 reaction (``abort_connection``); whether that ramps or cuts
at once between SYNCs is the clock's (``PlantClock.cuts_at_once``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

from acrobot_hil.cia.cia402 import State
from acrobot_hil.cia.emcy import EmcyCode

if TYPE_CHECKING:
    from firmware_sim.clock import PlantClock

RAMP_STATES = (State.QUICK_STOP_ACTIVE, State.FAULT_REACTION_ACTIVE)


class Watched(Protocol):
    """What the watchdogs need of the drive."""

    @property
    def state(self) -> State: ...

    def abort_connection(self, code: int, immediate: bool) -> None: ...

    def cycle(self) -> None: ...


class DriveWatchdogs:
    def __init__(self, drive: Watched, clock: PlantClock, rpdo_timeout_cycles: int) -> None:
        self.drive, self.clock = drive, clock
        self.rpdo_timeout_cycles = rpdo_timeout_cycles  # 0x1400:05 in cycles (0: off)
        self._rpdo_missed = 0
        self.last_sync_wall: float | None = None
        self.last_tick_wall: float | None = None  # the drive's last cycle (SYNC or its own)

    def arm(self) -> None:
        """Operation enabled (again): the deadlines start afresh."""
        self._rpdo_missed = 0
        self.last_sync_wall = None  # re-armed by the next SYNC or poll

    def at_sync(self, now: float, rpdo_seen: bool) -> None:
        """A SYNC, before its RPDOs are applied; ``rpdo_seen``: an RPDO came since the last one."""
        self.last_sync_wall = now
        if self.drive.state is State.OPERATION_ENABLED and self.rpdo_timeout_cycles > 0:
            self._rpdo_missed = 0 if rpdo_seen else self._rpdo_missed + 1
            if self._rpdo_missed >= self.rpdo_timeout_cycles:
                self._rpdo_missed = 0
                self.drive.abort_connection(EmcyCode.RPDO_TIMEOUT, immediate=False)

    def cycled(self, now: float) -> None:
        """The drive ran its cycle at a SYNC."""
        self.last_tick_wall = now

    def between_syncs(self, now: float) -> None:
        """A poll: SYNC loss, and the drive's own cycles where no SYNC comes."""
        drive, clock = self.drive, self.clock
        if drive.state is State.OPERATION_ENABLED:
            if self.last_sync_wall is None:
                self.last_sync_wall = now
            if now - self.last_sync_wall > clock.sync_loss_timeout:
                self.last_sync_wall = now
                drive.abort_connection(EmcyCode.SYNC_CONTROLLER, immediate=clock.cuts_at_once)
        if drive.state in RAMP_STATES:
            if self.last_tick_wall is None:
                self.last_tick_wall = now
            while drive.state in RAMP_STATES and (due := clock.own_cycle_due(self.last_tick_wall, now)) is not None:
                self.last_tick_wall = due
                drive.cycle()
