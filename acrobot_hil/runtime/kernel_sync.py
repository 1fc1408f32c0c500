"""Kernel-timed SYNC: the broadcast manager sends SYNC, the loop follows it (``bus.sync_source``).

On SocketCAN python-can's ``send_periodic`` is a CAN_BCM transmit task: the kernel's hrtimer sends
SYNC every period, whatever the Python process is doing, so a late wake-up of the loop is no
longer a late SYNC on the bus (which a CST drive would see as SYNC jitter). The loop's raw socket
receives each SYNC like any other frame (the kernel loops frames sent on the interface back to
every other socket on the host), so ``KernelSyncPacer.next_slot`` waits for the next SYNC frame,
routes everything before it as stale, and starts the slot at that SYNC's receive timestamp; the
sampler then waits for the TPDOs behind it as usual.

SYNC counter (0x1019): BCM repeats a fixed list of frames. With ``bus.sync_counter_overflow`` = 0
(the default) that is one DLC-0 frame; with an overflow N in 2..240 it is the N frames carrying
1..N, which BCM sends in turn (one task, ``nframes`` = N), so the counter cycles as CiA 301 says.

Lost slots: a SYNC older than a whole period when the loop reads it (the loop fell behind) is a
lost slot (a miss, no latency sample); its TPDOs are routed as stale. The loop never answers a
SYNC it was too late for, which would burst RPDOs.

Stopping: ``close`` deletes the BCM task; ``CyclicLoop.run`` calls it in a ``finally``, so a
normal end, an exception and a signal all stop it. A process that dies without running it
(SIGKILL) has its sockets closed by the kernel, and closing a BCM socket deletes its transmit
tasks; should SYNC still keep coming (the socket shared with a surviving process, or another SYNC
producer on the bus), no RPDO follows it and the drive's RPDO watchdog (0x1400:05,
``bus.rpdo_timeout_cycles``) cuts the torque. ``tests/vcan/test_vcan_kernel_sync.py`` covers both.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import can

from acrobot_hil.bus import CanTransport, Transport, TransportError
from acrobot_hil.cia import sync_message
from acrobot_hil.cia.cob import SYNC_COB_ID
from acrobot_hil.cia.sync import SyncCounter
from acrobot_hil.runtime.pacer import LoopClock, Slot, SlotHooks

StartPeriodic = Callable[[Sequence[can.Message], float], Any]  # (frames, period s) → a task with stop()


class _Task(Protocol):
    def stop(self) -> None: ...


def sync_frames(overflow: int) -> list[can.Message]:
    """The frames one BCM task cycles through: one DLC-0 SYNC, or the counter's values 1..overflow."""
    counter = SyncCounter(overflow)
    return [sync_message(counter.next()) for _ in range(max(1, overflow))]


def kernel_sync_support(transport: Transport) -> StartPeriodic | None:
    """``send_periodic`` of the transport's bus where it is kernel-timed (socketcan, and the kernel has
    CAN_BCM: a BCM socket can be opened); else None."""
    bus = getattr(transport, "bus", None) if isinstance(transport, CanTransport) else None
    try:
        from can.interfaces.socketcan import SocketcanBus
    except ImportError:  # python-can without the socketcan backend (not Linux)
        return None
    if not isinstance(bus, SocketcanBus):
        return None
    try:  # a kernel without the can_bcm module refuses the socket (EPROTONOSUPPORT)
        socket.socket(socket.PF_CAN, socket.SOCK_DGRAM, socket.CAN_BCM).close()
    except (OSError, AttributeError):
        return None

    def start(frames: Sequence[can.Message], period: float) -> Any:
        return bus.send_periodic(list(frames), period, store_task=False)

    return start


class KernelSyncPacer:
    lockstep = False

    def __init__(
        self,
        transport: Transport,
        start_periodic: StartPeriodic,
        overflow: int,
        clock: LoopClock,
        period_ns: int,
        sync_timeout_s: float,
        max_age_ns: int | None = None,
    ) -> None:
        self._recv, self._start_periodic = transport.recv, start_periodic
        self._frames = sync_frames(overflow)
        self._now_ns, self.period_ns = clock.now_ns, period_ns
        self._timeout_ns = round(sync_timeout_s * 1e9)
        # The oldest SYNC still answered (default one period: an older one is a lost slot).
        self._max_age_ns = period_ns if max_age_ns is None else max_age_ns
        self._task: _Task | None = None
        self.stop_error: str | None = None  # why stopping the task failed, if it did
        self._first_ns = -1  # the first SYNC's time: slot k's deadline is first + k·T
        self.slot = Slot(k=-1)

    def start(self) -> int:
        if self._task is None:
            try:
                self._task = self._start_periodic(self._frames, self.period_ns / 1e9)
            except (can.CanError, OSError, ValueError) as err:
                raise TransportError(f"kernel SYNC: cannot start the CAN_BCM task: {err}") from None
        self._first_ns = -1
        self.slot.k = -1
        return self._now_ns() + self.period_ns

    def next_slot(self, hooks: SlotHooks) -> Slot:
        s, period_ns = self.slot, self.period_ns
        lost, first_lateness = 0, 0
        give_up = self._now_ns() + self._timeout_ns
        while True:
            left = give_up - self._now_ns()
            msg = self._recv(max(0.0, left / 1e9)) if left > 0 else None
            if msg is None:
                raise TransportError(f"kernel SYNC: no SYNC frame on the bus for {self._timeout_ns / 1e9:g} s")
            now = self._now_ns()
            if msg.arbitration_id != SYNC_COB_ID or msg.is_extended_id or msg.is_remote_frame:
                hooks.stale(msg, now / 1e9)
                continue
            # The frame's age by the receive timestamp (UNIX time on SocketCAN): its time on our clock.
            age = max(0, round((time.time() - msg.timestamp) * 1e9)) if msg.timestamp else 0
            t_sync = now - age
            if self._first_ns < 0:
                self._first_ns = t_sync
            if age > self._max_age_ns:
                # Too late to answer this one: a lost slot, its TPDOs routed as stale.
                if lost == 0:
                    first_lateness = age
                lost += 1
                continue
            break
        k = max(s.k + 1, round((t_sync - self._first_ns) / period_ns))
        s.k = k
        s.deadline_ns = self._first_ns + k * period_ns
        # Lost slots: the SYNCs read too late, and any the grid shows were never seen at all.
        s.lost = lost
        s.lost_lateness_ns = first_lateness
        s.wake_ns = t_sync  # the slot starts with its SYNC: wake-up jitter is the SYNC's own, on the grid
        s.sync_ns = t_sync
        hooks.begin(s)
        return s

    def close(self) -> None:
        task, self._task = self._task, None
        if task is not None:
            try:
                task.stop()
            except (can.CanError, OSError) as err:
                # Runs in the loop's finally: it must not hide the error that ended the loop. A task that
                # survives goes with the socket when the bus closes, and the drive's RPDO watchdog cuts the
                # torque meanwhile (no RPDO follows these SYNCs).
                self.stop_error = f"{type(err).__name__}: {err}"
