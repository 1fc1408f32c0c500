"""Controller evaluation cost: can one evaluation fit easily in a 1 kHz loop?

Usage: .venv/bin/python bench/bench_control.py [--json out.json] [--rounds N]

Every method is timed in the same run, interleaved round by round, on the same seeded
states; each round times a block of calls with perf_counter_ns and the reported figure is the
median per-call time over rounds (µs). Each law's baseline is its own numpy implementation
(``torque_batch``, the term-by-term vectorised twin used by batch simulation) called on one
state at a time: what one would get by running the batch code inside the loop. "per state,
N=4096" is that numpy code on a batch, set beside the same code on one state.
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
from typing import Any

import numpy as np

from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control import make_controller
from acrobot_hil.dynamics import JointState

BLOCK = 64
BATCH = 4096
NUMPY_BLOCK = 16  # the numpy path is ~30x slower: fewer calls per block keep rounds short
# (candidate, its baseline, what the baseline is): the rows of the results table.
PAIRS = (
    ("kapitza fast (scalar math)", "kapitza numpy (1 state)", "numpy implementation, 1 state"),
    ("kapitza-literal fast", "kapitza-literal numpy (1 state)", "numpy implementation, 1 state"),
    ("lqr", "lqr numpy (1 state)", "numpy implementation, 1 state"),
    ("pfl", "pfl numpy (1 state)", "numpy implementation, 1 state"),
    (f"kapitza numpy, per state, N={BATCH}", "kapitza numpy (1 state)", "same numpy code, 1 state per call"),
)


def table_rows(result: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per candidate beside its baseline; ratio = baseline ÷ candidate (> 1: candidate faster)."""
    med = result["median_us"]
    rows = []
    for cand, base, label in PAIRS:
        if cand in med and base in med:
            rows.append(
                {
                    "metric": f"{cand}, per evaluation",
                    "value": med[cand],
                    "unit": "µs",
                    "baseline": label,
                    "baseline_value": med[base],
                    "ratio": med[base] / med[cand],
                }
            )
    return rows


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
        "kapitza numpy (1 state)": _block_timer(lambda s: kap.torque_batch(s, 0.0), single[:NUMPY_BLOCK]),
        f"kapitza numpy, per state, N={BATCH}": per_state_batch,
        "lqr": _block_timer(lambda s: lqr.torque(s, 0.0), states),
        "pfl": _block_timer(lambda s: pfl.torque(s, 0.0), states),
        "kapitza-literal numpy (1 state)": _block_timer(lambda s: lit.torque_batch(s, 0.0), single[:NUMPY_BLOCK]),
        "lqr numpy (1 state)": _block_timer(lambda s: lqr.torque_batch(s, 0.0), single[:NUMPY_BLOCK]),
        "pfl numpy (1 state)": _block_timer(lambda s: pfl.torque_batch(s, 0.0), single[:NUMPY_BLOCK]),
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
    out: dict[str, Any] = {
        "median_us": med,
        "p90_us": {k: float(np.percentile(v, 90)) for k, v in samples.items()},
        "numpy_over_fast": ratio,
        "rounds": args.rounds,
        "block": BLOCK,
        "numpy_block": NUMPY_BLOCK,
        "python": sys.version.split()[0],
        "machine": platform.machine(),
    }
    out["rows"] = table_rows(out)
    out["notes"] = [f"{args.rounds} interleaved rounds of {BLOCK}-call blocks ({NUMPY_BLOCK} for numpy on one state)"]
    for r in out["rows"]:
        print(f"{r['metric']}: {r['value']:.3f} µs vs {r['baseline']} {r['baseline_value']:.3f} µs: {r['ratio']:.1f}x")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
