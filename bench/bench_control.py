"""Controller evaluation cost: can one evaluation fit easily in a 1 kHz loop?

Usage: .venv/bin/python bench/bench_control.py [--json out.json] [--rounds N]

Every method is timed in the same run, interleaved round by round, on the same seeded
states; each round times a block of calls with perf_counter_ns and the reported figure is the
median per-call time over rounds (µs). "kapitza numpy (1 state)" is the term-by-term numpy
reference evaluated on one state; "per state, N=4096" is the same code on a batch.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control import make_controller
from acrobot_hil.dynamics import JointState

BLOCK = 64
BATCH = 4096


def _block_timer(fn: Callable[[JointState], object], states: list[JointState]) -> Callable[[], float]:
    def run() -> float:
        t0 = time.perf_counter_ns()
        for s in states:
            fn(s)
        return (time.perf_counter_ns() - t0) / len(states) / 1e3

    return run


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, default=None, help="write the results here as JSON")
    ap.add_argument("--rounds", type=int, default=300, help="timed rounds per method (default 300)")
    args = ap.parse_args(argv)

    cfg = AcrobotConfig()
    rng = np.random.default_rng(0)
    raw = np.vstack([rng.uniform(-0.6, 0.6, (2, BLOCK)), rng.uniform(-2.0, 2.0, (2, BLOCK))])
    states = [JointState(*(float(v) for v in raw[:, i])) for i in range(BLOCK)]
    single = [JointState(*(np.array([v]) for v in raw[:, i])) for i in range(BLOCK)]
    big = np.vstack([rng.uniform(-0.6, 0.6, (2, BATCH)), rng.uniform(-2.0, 2.0, (2, BATCH))])
    batch = JointState(*big)

    kap = make_controller("kapitza", cfg)
    lit = make_controller("kapitza-literal", cfg)
    lqr = make_controller("lqr", cfg)
    pfl = make_controller("pfl", cfg)

    def per_state_batch() -> float:
        t0 = time.perf_counter_ns()
        kap.torque_batch(batch, 0.0)
        return (time.perf_counter_ns() - t0) / BATCH / 1e3

    methods: dict[str, Callable[[], float]] = {
        "kapitza fast (scalar math)": _block_timer(lambda s: kap.torque(s, 0.0), states),
        "kapitza-literal fast": _block_timer(lambda s: lit.torque(s, 0.0), states),
        "kapitza numpy (1 state)": _block_timer(lambda s: kap.torque_batch(s, 0.0), single[:16]),
        f"kapitza numpy, per state, N={BATCH}": per_state_batch,
        "lqr": _block_timer(lambda s: lqr.torque(s, 0.0), states),
        "pfl": _block_timer(lambda s: pfl.torque(s, 0.0), states),
    }
    for fn in methods.values():  # warm-up: imports, caches, branch predictors
        fn()
    samples: dict[str, list[float]] = {k: [] for k in methods}
    for _ in range(args.rounds):
        for name, fn in methods.items():
            samples[name].append(fn())
    med = {k: statistics.median(v) for k, v in samples.items()}
    ratio = med["kapitza numpy (1 state)"] / med["kapitza fast (scalar math)"]

    width = max(len(k) for k in med)
    print(f"{'method':<{width}}  median µs/eval   p90 µs")
    for k, v in med.items():
        p90 = float(np.percentile(samples[k], 90))
        print(f"{k:<{width}}  {v:14.3f}  {p90:8.3f}")
    print(f"numpy(1 state) / fast ratio: {ratio:.1f}x   (1 kHz budget: 1000 µs)")
    if args.json:
        out = {
            "median_us": med,
            "numpy_over_fast": ratio,
            "rounds": args.rounds,
            "block": BLOCK,
            "python": sys.version.split()[0],
            "machine": platform.machine(),
        }
        args.json.write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
