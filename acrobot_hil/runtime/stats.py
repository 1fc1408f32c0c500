"""Per-cycle timing kept in preallocated arrays (no allocation in the loop) and its summary."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class Percentiles:
    p50: float
    p99: float
    max: float

    @classmethod
    def of(cls, values: np.ndarray) -> Percentiles:
        if values.size == 0:
            return cls(float("nan"), float("nan"), float("nan"))
        p50, p99 = np.percentile(values, [50.0, 99.0])
        return cls(float(p50), float(p99), float(values.max()))


@dataclass(frozen=True, slots=True)
class TimingSummary:
    cycles: int
    jitter: Percentiles  # s: wake-up time minus deadline
    latency: Percentiles  # s: SYNC sent → RPDO sent
    misses: int  # cycles whose RPDO left after the next deadline

    def lines(self) -> list[str]:
        def us(p: Percentiles) -> str:
            return f"p50 {p.p50 * 1e6:8.1f} µs  p99 {p.p99 * 1e6:8.1f} µs  max {p.max * 1e6:8.1f} µs"

        return [
            f"cycles           {self.cycles}",
            f"wake-up jitter   {us(self.jitter)}",
            f"SYNC→RPDO        {us(self.latency)}",
            f"deadline misses  {self.misses}",
        ]


class CycleStats:
    """Nanosecond timings per cycle. Grows by doubling if a run outlasts its planned length."""

    def __init__(self, capacity: int) -> None:
        capacity = max(16, capacity)
        self._jitter = np.zeros(capacity, dtype=np.int64)
        self._latency = np.zeros(capacity, dtype=np.int64)
        self._miss = np.zeros(capacity, dtype=np.bool_)
        self.n = 0
        self.misses = 0
        self.consecutive_misses = 0

    def record(self, jitter_ns: int, latency_ns: int, miss: bool) -> None:
        i = self.n
        if i == self._jitter.size:
            self._jitter = np.concatenate([self._jitter, np.zeros_like(self._jitter)])
            self._latency = np.concatenate([self._latency, np.zeros_like(self._latency)])
            self._miss = np.concatenate([self._miss, np.zeros_like(self._miss)])
        self._jitter[i] = jitter_ns
        self._latency[i] = latency_ns
        self._miss[i] = miss
        self.n = i + 1
        if miss:
            self.misses += 1
            self.consecutive_misses += 1
        else:
            self.consecutive_misses = 0

    def jitter_s(self) -> np.ndarray:
        return self._jitter[: self.n] / 1e9

    def latency_s(self) -> np.ndarray:
        return self._latency[: self.n] / 1e9

    def miss_flags(self) -> np.ndarray:
        return self._miss[: self.n].copy()

    def summary(self) -> TimingSummary:
        return TimingSummary(
            self.n, Percentiles.of(self.jitter_s()), Percentiles.of(self.latency_s()), int(self.misses)
        )
