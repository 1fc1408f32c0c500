"""SIGINT/SIGTERM → a stop request that the loop honours at the next cycle boundary.

The handler only sets a flag: the loop itself then runs the controlled stop
(zero torque, quick stop, disable, NMT pre-operational). A second signal marks
the request urgent, which shortens the stop's waits but never skips the torque-off
frames.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from types import FrameType


@dataclass(slots=True)
class StopRequest:
    reason: str | None = None
    signum: int | None = None
    urgent: bool = False

    def request(self, reason: str, signum: int | None = None) -> None:
        if self.reason is not None:
            self.urgent = True
            return
        self.reason = reason
        self.signum = signum

    @property
    def requested(self) -> bool:
        return self.reason is not None


@contextmanager
def stop_on_signals(
    stop: StopRequest, signums: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM)
) -> Iterator[StopRequest]:
    """Route ``signums`` to ``stop`` while inside; previous handlers come back on exit.

    Python delivers signals to the main thread only, so outside it this installs
    nothing and the caller must stop the loop another way (``stop.request``).
    """
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return

    def handler(signum: int, _frame: FrameType | None) -> None:
        stop.request(f"received {signal.Signals(signum).name}", signum)

    previous = {s: signal.signal(s, handler) for s in signums}
    try:
        yield stop
    finally:
        for s, old in previous.items():
            signal.signal(s, old)
