"""The live one-line status (state, angles, torque, jitter, misses) and the end-of-run table."""

from __future__ import annotations

import math
import sys
import time
from typing import TextIO


class StatusLine:
    """Rewrites one terminal line at ``rate_hz`` (wall clock). Off a terminal it prints a plain line
    every ``plain_period`` seconds instead, so a CI log stays readable."""

    def __init__(self, rate_hz: float, stream: TextIO | None = None, plain_period: float = 1.0) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.period = 1.0 / rate_hz if self.tty else plain_period
        self._next = 0.0
        self._width = 0

    def due(self) -> bool:
        now = time.monotonic()
        if now < self._next:
            return False
        self._next = now + self.period
        return True

    def show(self, text: str) -> None:
        if self.tty:
            pad = max(0, self._width - len(text))
            self.stream.write("\r" + text + " " * pad)
            self._width = len(text)
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def finish(self) -> None:
        if self.tty and self._width:
            self.stream.write("\n")
            self.stream.flush()
            self._width = 0


def format_status(
    t: float,
    phase: str,
    drive_state: str,
    theta_p: float,
    theta_a: float,
    tau: float,
    jitter_s: float,
    misses: int,
    missing_tpdos: int,
) -> str:
    def deg(x: float) -> str:
        return f"{math.degrees(x):+7.2f}°" if math.isfinite(x) else "    nan"

    return (
        f"t {t:6.2f} s  {phase:<10} {drive_state:<18} θp {deg(theta_p)}  θa {deg(theta_a)}  "
        f"τ {tau:+7.1f} N·m  jitter {jitter_s * 1e6:6.0f} µs  misses {misses}  lost TPDO {missing_tpdos}"
    )


def table(rows: list[tuple[str, str]]) -> str:
    width = max((len(k) for k, _ in rows), default=0)
    return "\n".join(f"  {k:<{width}}  {v}" for k, v in rows)
