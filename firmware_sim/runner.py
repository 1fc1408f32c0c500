"""How an emulator is driven: its own thread (``start``/``stop``) or step by step (``step``).

The loop never lets a failing bus or an emulator bug stop the time-driven work: ``step`` polls (heartbeats,
watchdogs, the torque cut they cause) whether or not the receive raised, and after a failure the thread
keeps polling while it pauses instead of sleeping.
"""

from __future__ import annotations

import threading
import time
from abc import ABC, abstractmethod
from typing import Self

import can

from acrobot_hil.bus import Transport, TransportError
from firmware_sim.counters import EmulatorCounters

_RX_RETRY_S = 0.01  # pause after a failed receive; the watchdogs still run on every retry


class Runner(ABC):
    """What ``firmware_sim.emulator.Emulator`` does per frame and per moment of time, driven."""

    transport: Transport
    counters: EmulatorCounters

    def __init__(self) -> None:
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.last_error: str | None = None
        self.booted = False

    @abstractmethod
    def boot(self) -> None: ...

    @abstractmethod
    def process_frame(self, msg: can.Message) -> None:
        """Handle one received frame; never raises."""

    @abstractmethod
    def poll(self) -> None:
        """Time-driven work at now; never raises."""

    @abstractmethod
    def idle(self, budget_s: float = 5e-5) -> int:
        """Work ahead for about ``budget_s``; the amount done (0: nothing to do now)."""

    @abstractmethod
    def _wait_budget(self, cap: float) -> float:
        """How long the thread may block in ``recv`` before idle work is due (0 when it is due now)."""

    @abstractmethod
    def _internal_error(self, err: Exception) -> None:
        """An emulator bug: count it and trip the drive."""

    def start(self) -> None:
        """Boot (if needed) and run in a daemon thread until ``stop``."""
        if self._thread is not None:
            return
        if not self.booted:
            self.boot()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="firmware-sim", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None

    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.step(self._wait_budget(0.0005))
            except TransportError as err:
                # step() has already run the watchdogs for this iteration (its finally): a dead bus
                # (peer gone, socket closed) never stops the torque cut.
                self.last_error = str(err)
                self._pause_working(_RX_RETRY_S)  # a failed bus read must not spin
            except Exception as err:  # never let the emulator thread die silently with torque on
                self._internal_error(err)
                self._pause_working(_RX_RETRY_S)

    def _pause_working(self, seconds: float) -> None:
        """Wait ``seconds`` without receiving, but with the time-driven work going on: watchdogs and
        heartbeats (``poll``) and the clock's work ahead (``idle``). A plain sleep here let the wall-clock
        plant fall a whole watchdog time behind, so the torque cut itself first had to integrate that
        backlog (0.6 s of CPU seen after a SIGKILLed peer)."""
        end = time.monotonic() + seconds
        while not self._stop.is_set():
            self.poll()
            done = self.idle()
            left = end - time.monotonic()
            if left <= 0.0:
                return
            if not done:  # nothing computable now: sleep until idle work is due (never spin)
                self._stop.wait(min(left, max(1e-4, self._wait_budget(0.0005))))

    def step(self, timeout: float) -> bool:
        """Receive at most one frame (waiting up to ``timeout`` s), process it, poll, then one slice of
        idle work. True if a frame came.

        ``poll`` (heartbeats, watchdogs, the torque cut they cause) runs even when the receive raises
        ``TransportError``, which then propagates (counted in ``counters.rx_errors``): the drive's
        safety reactions never depend on the bus still delivering frames.
        """
        msg: can.Message | None = None
        try:
            msg = self.transport.recv(timeout)
        except TransportError:
            self.counters.rx_errors += 1
            raise
        else:
            if msg is not None:
                self.process_frame(msg)  # never raises
        finally:
            self.poll()
            self.idle()
        return msg is not None
