"""Per-cycle timing kept in preallocated arrays (no allocation in the loop) and its summary."""

from __future__ import annotations

import math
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
    latency: Percentiles  # s: SYNC send called → RPDO sent, cycles that sent one (not lost slots)
    misses: int  # cycles whose RPDO left after the next deadline, plus lost slots
    host: Percentiles | None = None  # s: last TPDO received → RPDO sent, cycles that got all their TPDOs
    lost: int = 0  # slots skipped after an overrun: no SYNC, no RPDO; counted in misses and jitter
    wire_bits: Percentiles | None = None  # bits on the wire per cycle (interframe spaces included), if metered

    def bus_load(self, bitrate: float | None, period: float) -> Percentiles | None:
        """``wire_bits`` as a share of each cycle's capacity, bitrate × period (dimensionless)."""
        w = self.wire_bits
        if w is None or bitrate is None or math.isnan(w.p50):
            return None
        cap = bitrate * period
        return Percentiles(w.p50 / cap, w.p99 / cap, w.max / cap)

    def lines(self) -> list[str]:
        def us(p: Percentiles) -> str:
            return f"p50 {p.p50 * 1e6:8.1f} µs  p99 {p.p99 * 1e6:8.1f} µs  max {p.max * 1e6:8.1f} µs"

        out = [
            f"cycles           {self.cycles}",
            f"wake-up jitter   {us(self.jitter)}",
            f"SYNC→RPDO        {us(self.latency)}",
        ]
        if self.host is not None:
            out.append(f"TPDO→RPDO        {us(self.host)}")
        out.append(f"deadline misses  {self.misses}" + (f" ({self.lost} lost slots)" if self.lost else ""))
        return out


class CycleStats:
    """Nanosecond timings per cycle. Grows by doubling if a run outlasts its planned length."""

    def __init__(self, capacity: int) -> None:
        # Preallocate at most 2**20 cycles (~17 min at 1 kHz, 26 MiB) and grow by doubling past it,
        # so memory follows the cycles actually run, not the planned duration (1e7 s sized 74 GiB).
        capacity = max(16, min(capacity, 1 << 20))
        self._jitter = np.zeros(capacity, dtype=np.int64)
        self._latency = np.zeros(capacity, dtype=np.int64)
        self._miss = np.zeros(capacity, dtype=np.bool_)
        self._host = np.full(capacity, -1, dtype=np.int64)
        self._wire = np.full(capacity, -1, dtype=np.int64)  # -1: not metered (a lost slot, or no meter)
        self.n = 0
        self.misses = 0
        self.consecutive_misses = 0
        self.lost = 0

    def record(self, jitter_ns: int, latency_ns: int, miss: bool, host_ns: int = -1) -> None:
        """One cycle. ``latency_ns``: SYNC → RPDO, -1 for a slot that sent neither (a lost slot).
        ``host_ns``: last TPDO received → RPDO sent (the controller host's own share of the
        latency); -1 when the cycle did not get all its TPDOs."""
        i = self.n
        if i == self._jitter.size:
            self._reserve(i + 1)
        self._jitter[i] = jitter_ns
        self._latency[i] = latency_ns
        self._miss[i] = miss
        self._host[i] = host_ns
        self._wire[i] = -1
        self.n = i + 1
        if miss:
            self.misses += 1
            self.consecutive_misses += 1
        else:
            self.consecutive_misses = 0

    def record_lost(self, lateness_ns: int, count: int, period_ns: int) -> None:
        """``count`` slots the loop overslept entirely, the first ``lateness_ns`` late, each next one a
        period less. Each is a miss with its true lateness (more than a period) and no latency
        sample, which a lost slot does not have: a fake 0 would pull the latency percentiles down,
        and a jitter capped at one period would hide how long the stall was."""
        if count <= 0:
            return
        self._reserve(self.n + count)
        i, j = self.n, self.n + count
        self._jitter[i:j] = lateness_ns - period_ns * np.arange(count, dtype=np.int64)
        self._latency[i:j] = -1
        self._miss[i:j] = True
        self._host[i:j] = -1
        self._wire[i:j] = -1
        self.n = j
        self.misses += count
        self.consecutive_misses += count
        self.lost += count

    def _reserve(self, size: int) -> None:
        """Grow (by doubling) until ``size`` slots fit."""
        capacity = self._jitter.size
        if size <= capacity:
            return
        while capacity < size:
            capacity *= 2
        extra = capacity - self._jitter.size
        self._jitter = np.concatenate([self._jitter, np.zeros(extra, dtype=np.int64)])
        self._latency = np.concatenate([self._latency, np.zeros(extra, dtype=np.int64)])
        self._miss = np.concatenate([self._miss, np.zeros(extra, dtype=np.bool_)])
        self._host = np.concatenate([self._host, np.full(extra, -1, dtype=np.int64)])
        self._wire = np.concatenate([self._wire, np.full(extra, -1, dtype=np.int64)])

    def record_wire(self, bits: int) -> None:
        """Bits on the wire of the cycle ``record`` last stored (the frames its transport saw)."""
        if self.n > 0:
            self._wire[self.n - 1] = bits

    def wire_bits(self) -> np.ndarray:
        """Bits on the wire per cycle; -1 where none was metered."""
        return self._wire[: self.n].copy()

    def jitter_s(self) -> np.ndarray:
        return self._jitter[: self.n] / 1e9

    def latency_s(self) -> np.ndarray:
        """SYNC → RPDO per slot (s); NaN for lost slots."""
        latency = self._latency[: self.n]
        return np.where(latency >= 0, latency / 1e9, np.nan)

    def host_s(self) -> np.ndarray:
        """Last TPDO in → RPDO out per cycle (s); NaN where the cycle lacked a TPDO."""
        host = self._host[: self.n]
        return np.where(host >= 0, host / 1e9, np.nan)

    def miss_flags(self) -> np.ndarray:
        return self._miss[: self.n].copy()

    def summary(self) -> TimingSummary:
        host, latency = self.host_s(), self.latency_s()
        wire = self._wire[: self.n]
        metered = wire[wire >= 0]
        return TimingSummary(
            self.n,
            Percentiles.of(self.jitter_s()),
            Percentiles.of(latency[~np.isnan(latency)]),
            int(self.misses),
            Percentiles.of(host[~np.isnan(host)]),
            int(self.lost),
            Percentiles.of(metered.astype(np.float64)) if metered.size else None,
        )
