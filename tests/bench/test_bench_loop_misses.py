"""bench_loop's attribution of each miss to the largest part of deadline → RPDO out (``miss_causes``)."""

from __future__ import annotations

import math

import numpy as np
from bench_support import load

bench_loop = load("bench_loop")
NAN = math.nan


def test_each_miss_goes_to_its_largest_part() -> None:
    # Slots (s): on time; late wake-up; slow reply; slow host; a cycle that lacked a TPDO; a lost slot.
    jitter = np.array([10e-6, 900e-6, 50e-6, 50e-6, 30e-6, 1.2e-3])
    latency = np.array([300e-6, 300e-6, 980e-6, 1000e-6, 600e-6, NAN])
    host = np.array([40e-6, 40e-6, 40e-6, 700e-6, NAN, NAN])
    miss = np.array([False, True, True, True, True, True])
    c = bench_loop.miss_causes(jitter, latency, miss, host)
    assert c == {"misses_wake": 1.0, "misses_reply": 2.0, "misses_host": 1.0, "misses_lost": 1.0}
    # The causes partition the misses: summarise reports both, and they add up.
    out = bench_loop.summarise(jitter, latency, miss, host)
    assert out["misses"] == 5.0
    assert sum(out[k] for k in ("misses_wake", "misses_reply", "misses_host", "misses_lost")) == out["misses"]


def test_no_misses_no_causes() -> None:
    z = np.zeros(3)
    c = bench_loop.miss_causes(z, z + 1e-4, np.zeros(3, dtype=bool), z + 1e-5)
    assert c == {"misses_wake": 0.0, "misses_reply": 0.0, "misses_host": 0.0, "misses_lost": 0.0}
