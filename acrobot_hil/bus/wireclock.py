"""Where a wire-timed channel (``bus.wirebus``) takes its time from: the host's monotonic clock, or a manual
clock for tests whose waits advance simulated time to the next event instead of sleeping."""

from __future__ import annotations

import math
import threading
import time
from typing import Protocol

__all__ = ["ManualWireClock", "MonotonicWireClock", "WireClock"]


class WireClock(Protocol):
    """Where the medium takes its time (s) from, and how a receiver waits for the next event."""

    def now(self) -> float: ...
    def wait(self, cond: threading.Condition, seconds: float) -> None:
        """Wait (``cond`` held) up to ``seconds``; may return early (a send or close notifies ``cond``)."""
        ...

    def unix(self, t: float) -> float:
        """``t`` on this clock as the timestamp a received frame carries."""
        ...


class MonotonicWireClock:
    """The monotonic clock; frames are stamped in UNIX time, as SocketCAN and python-can's virtual bus do.

    ``spin`` (s): the last ``spin`` before a delivery is spent polling instead of sleeping. A sleeping
    thread wakes tens of µs late, which would add to every frame's delivery on top of its wire time;
    polling costs a core for that long (0, the default: always sleep)."""

    def __init__(self, spin: float = 0.0) -> None:
        if not (math.isfinite(spin) and 0.0 <= spin <= 0.01):
            raise ValueError(f"spin must be 0..0.01 s, got {spin!r}")
        self.spin = spin
        self._offset = time.time() - time.monotonic()

    def now(self) -> float:
        return time.monotonic()

    def wait(self, cond: threading.Condition, seconds: float) -> None:
        if not math.isfinite(seconds):
            cond.wait()
        elif seconds > self.spin:
            cond.wait(seconds - self.spin)
        else:
            # Poll: let the other nodes have the medium and the GIL once, then the caller re-checks.
            cond.release()
            try:
                time.sleep(0)
            finally:
                cond.acquire()

    def unix(self, t: float) -> float:
        return t + self._offset


class ManualWireClock:
    """Simulated time for single-threaded tests: ``wait`` jumps to the next event instead of sleeping,
    so a test sees the exact delivery times the model computes, on any machine load."""

    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def now(self) -> float:
        return self.t

    def advance(self, seconds: float) -> None:
        self.t += seconds

    def wait(self, cond: threading.Condition, seconds: float) -> None:
        if not math.isfinite(seconds):
            raise RuntimeError("recv would wait forever on a manual clock (nothing is on its way)")
        self.t += seconds

    def unix(self, t: float) -> float:
        return t
