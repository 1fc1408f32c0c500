"""Where each cycle's slot comes from, and who puts its SYNC on the bus.

A ``Pacer`` yields one ``Slot`` per cycle: the slot's deadline, when the loop woke for it, how
many whole slots were lost before it, and when its SYNC went out. Three of them:

* ``WallPacer`` (user-space SYNC on the wall clock): slot k's deadline is ``t0 + k·T`` on the
  monotonic clock; the loop sleeps to it and sends SYNC itself. A wake-up more than a whole
  period late skips the lost slots (each a miss with its true lateness) instead of bursting SYNCs.
* ``LockstepPacer``: no sleeping; the next slot starts as soon as the last cycle is done, so with
  the emulator in lockstep the trajectory is deterministic. There are no deadlines to lose.
* ``KernelSyncPacer`` (``bus.sync_source: kernel``): the kernel's broadcast manager (CAN_BCM, via
  python-can's ``send_periodic`` on socketcan) sends SYNC on its own timer; the loop waits for
  each SYNC frame on its socket and for the TPDOs behind it. SYNC's period then does not depend on
  the loop's wake-ups. See ``acrobot_hil/runtime/kernel_sync.py``.

Before a user-space SYNC the pacer has the loop drain the frames that came since the last cycle
(heartbeats, EMCY, late TPDOs); the kernel pacer hands them over one by one while it waits.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol

import can

from acrobot_hil.bus import Transport
from acrobot_hil.cia import sync_message
from acrobot_hil.cia.sync import SyncCounter
from acrobot_hil.runtime.scheduling import sleep_until


class LoopClock(Protocol):
    """Where the loop takes its time from: the monotonic clock, or a test's clock that injects a stall."""

    def now_ns(self) -> int: ...
    def sleep_until(self, deadline_ns: int, spin_ns: int) -> None: ...


class MonotonicClock:
    def now_ns(self) -> int:
        return time.monotonic_ns()

    def sleep_until(self, deadline_ns: int, spin_ns: int) -> None:
        sleep_until(deadline_ns, spin_ns)


class SlotHooks(Protocol):
    """The loop's side of pacing, called inside ``next_slot`` in this order: ``begin`` once the slot is
    known (its lost slots are counted there, before any frame of it is routed), then ``drain`` (route
    what arrived since the last cycle, as stale); a pacer that reads the bus itself while it waits
    hands each non-SYNC frame to ``stale`` instead."""

    def begin(self, slot: Slot) -> None: ...
    def drain(self, now_s: float) -> None: ...
    def stale(self, msg: can.Message, now_s: float) -> None: ...


class NoHooks:
    """``SlotHooks`` that do nothing: for a pacer driven without a loop (``bench/sync_jitter.py``, the vcan
    kernel-SYNC helper), where no frame needs routing and no lost slot needs counting."""

    def begin(self, slot: Slot) -> None:
        pass

    def drain(self, now_s: float) -> None:
        pass

    def stale(self, msg: can.Message, now_s: float) -> None:
        pass


@dataclass(slots=True)
class Slot:
    """One cycle's place on the time grid (monotonic ns). Reused from cycle to cycle: read, don't keep."""

    k: int = 0  # index on the grid; runs ahead of the cycle count after lost slots
    deadline_ns: int = 0  # this slot's deadline (after skipping lost slots)
    wake_ns: int = 0  # when the loop started the slot
    lost: int = 0  # whole slots lost just before this one (each one a miss)
    lost_lateness_ns: int = 0  # the first lost slot's lateness (wake-up minus its deadline)
    sync_ns: int = 0  # when this slot's SYNC went out (the call, not its return)

    @property
    def jitter_ns(self) -> int:
        return self.wake_ns - self.deadline_ns


class Pacer(Protocol):
    lockstep: bool

    def start(self) -> int:
        """Arm the pacer; returns the first slot's deadline (monotonic ns)."""
        ...

    def next_slot(self, hooks: SlotHooks) -> Slot:
        """Block until the next slot begins, hand it to ``hooks``, drain stale frames, get its SYNC on the bus."""
        ...

    def close(self) -> None:
        """Stop producing SYNC. Idempotent; called on every way out of the loop."""
        ...


def wall_s(wall_ns: int) -> float:
    """Time for heartbeats (produced and consumed): the wall clock in both pacings. The controller's
    heartbeat consumer runs on it, and the nodes' producers do; in lockstep the drive's consumer
    counts a beat overdue only when it is late in SYNC time as well (firmware_sim/clock.py), so a
    slow host cannot trip it."""
    return wall_ns / 1e9


class _UserSync:
    """SYNC sent by this process, right after the drain."""

    def __init__(self, transport: Transport, counter: SyncCounter, clock: LoopClock) -> None:
        self._send, self._counter, self._now_ns = transport.send, counter, clock.now_ns

    def send(self) -> int:
        msg = sync_message(self._counter.next())
        # Timed from the call, not its return: the frame leaves inside the call, and the return
        # can come late (another thread may take the GIL meanwhile), which would flatter the latency.
        t = self._now_ns()
        self._send(msg)
        return t


class WallPacer:
    lockstep = False

    def __init__(self, transport: Transport, counter: SyncCounter, clock: LoopClock, period_ns: int, spin_ns: int):
        self._sync = _UserSync(transport, counter, clock)
        self._clock, self._now_ns = clock, clock.now_ns
        self.period_ns, self._spin_ns = period_ns, spin_ns
        self._t0 = 0
        self.slot = Slot(k=-1)

    def start(self) -> int:
        self._t0 = self._now_ns() + self.period_ns
        self.slot.k = -1
        return self._t0

    def next_slot(self, hooks: SlotHooks) -> Slot:
        s, period_ns = self.slot, self.period_ns
        s.k += 1
        deadline = self._t0 + s.k * period_ns
        self._clock.sleep_until(deadline, self._spin_ns)
        wake = self._now_ns()
        late_slots = (wake - deadline) // period_ns
        if late_slots > 0:
            # Overran whole periods: resynchronise on the grid. Each lost slot is a miss with
            # its own lateness (slot j's deadline was j periods after the first one's).
            s.lost, s.lost_lateness_ns = late_slots, wake - deadline
            s.k += late_slots
            deadline += late_slots * period_ns
        else:
            s.lost = s.lost_lateness_ns = 0
        s.deadline_ns, s.wake_ns = deadline, wake
        hooks.begin(s)
        hooks.drain(wall_s(wake))
        s.sync_ns = self._sync.send()
        return s

    def close(self) -> None:
        pass


class LockstepPacer:
    lockstep = True

    def __init__(self, transport: Transport, counter: SyncCounter, clock: LoopClock, period_ns: int) -> None:
        self._sync = _UserSync(transport, counter, clock)
        self._now_ns, self.period_ns = clock.now_ns, period_ns
        self.slot = Slot(k=-1)

    def start(self) -> int:
        self.slot.k = -1
        return self._now_ns() + self.period_ns  # as the wall pacer: the heartbeat clock starts one period out

    def next_slot(self, hooks: SlotHooks) -> Slot:
        s = self.slot
        s.k += 1
        s.wake_ns = s.deadline_ns = self._now_ns()
        hooks.begin(s)
        hooks.drain(wall_s(s.wake_ns))
        s.sync_ns = self._sync.send()
        return s

    def close(self) -> None:
        pass
