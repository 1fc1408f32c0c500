"""The machine's own floor for a 1 kHz loop: a bare SCHED_FIFO loop that only sleeps to deadlines.

    .venv/bin/python bench/bench_floor.py                # 60 s at 1 kHz
    .venv/bin/python bench/bench_floor.py --duration 10 --json out.json

Nothing runs in the loop but the absolute-deadline sleep our controller loop uses
(``acrobot_hil.runtime.scheduling.sleep_until``, clock_nanosleep TIMER_ABSTIME), with the same
real-time setup (SCHED_FIFO 80, mlockall, frozen GC, pinned to ``--cpu``). Its wake-up lateness
is what the host adds before any of our code runs: every wake-up later than a period is a
deadline that no loop on this machine could have kept, and the p99 lateness is a lower bound
on any loop's p99 latency. ``bench_loop.py`` runs the same ``measure`` beside its two loops in
the same run, with its loop's scheduling, and reports its misses and p99 lateness against it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from acrobot_hil.config.runtime import Scheduling
from acrobot_hil.runtime.scheduling import setup_realtime, sleep_until


def measure(
    duration: float, rate: float, cpu: int | None, scheduling: Scheduling | None = None, work_s: float | None = None
) -> dict[str, Any]:
    """Wake-up lateness of a loop that only sleeps to ``t0 + k·T``; ``scheduling`` (default: real-time,
    pinned to ``cpu``) is the real-time setup, the same one our loop applies.

    ``work_s``: also count ``misses_with_work``, the wake-ups later than one period minus ``work_s``: the
    misses of a loop that needs ``work_s`` after its wake-up to finish a cycle. A loop's miss is its RPDO
    after the next deadline, i.e. wake-up lateness + SYNC→RPDO > T; the floor's plain ``misses`` (lateness
    > T) charges the floor no cycle at all, so only ``misses_with_work`` at the loop's SYNC→RPDO is like
    for like (``bench_loop`` passes its own median)."""
    sched = Scheduling(cpu=cpu) if scheduling is None else scheduling
    rt = setup_realtime(sched)
    period_ns = round(1e9 / rate)
    n = max(1, round(duration * rate))
    spin_ns = round(sched.spin * 1e9)
    late = np.zeros(n, dtype=np.int64)
    try:
        t0 = time.monotonic_ns() + period_ns
        for k in range(n):
            deadline = t0 + k * period_ns
            sleep_until(deadline, spin_ns)
            # No slot is skipped: after a stall, each deadline already past is one more late wake-up,
            # as each lost slot is one more miss in bench_loop's loops.
            late[k] = time.monotonic_ns() - deadline
    finally:
        rt.restore()
    us = late / 1e3
    refused = {"not_permitted": "; ".join(rt.unavailable)} if rt.unavailable else {}
    return {
        "duration_s": duration,
        "rate_hz": rate,
        "realtime": ", ".join(rt.applied) or "off",
        "lateness_p50_us": float(np.percentile(us, 50)),
        "lateness_p99_us": float(np.percentile(us, 99)),
        "lateness_max_us": float(us.max()),
        "later_than_300us": int((us > 300).sum()),
        "later_than_one_period": int((late > period_ns).sum()),
        "misses": int((late > period_ns).sum()),  # the same count, under bench_loop's name for it
        **(
            {"work_us": work_s * 1e6, "misses_with_work": int((late > period_ns - round(work_s * 1e9)).sum())}
            if work_s is not None
            else {}
        ),
        **refused,
    }


def table_rows(result: dict[str, Any]) -> list[dict[str, Any]]:
    """No baseline: the floor is itself the reference for the loop rows; listed as a note."""
    return []


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--cpu", type=int, default=0, help="CPU to pin to (-1: leave as is)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    if not (0 < args.duration <= 3600 and 1 <= args.rate <= 20000):  # NaN fails both
        print("error: --duration must be in (0, 3600] s and --rate in [1, 20000] Hz", file=sys.stderr)
        return 2
    if args.cpu >= (os.cpu_count() or 1):
        print(f"error: --cpu {args.cpu}: this machine has {os.cpu_count()} CPUs", file=sys.stderr)
        return 2
    result = measure(args.duration, args.rate, None if args.cpu < 0 else args.cpu)
    print(
        f"bare {args.rate:g} Hz loop, {args.duration:g} s ({result['realtime']}): wake-up lateness "
        f"p50 {result['lateness_p50_us']:.0f} µs, p99 {result['lateness_p99_us']:.0f} µs, "
        f"max {result['lateness_max_us']:.0f} µs; later than 300 µs: {result['later_than_300us']}, "
        f"later than a period: {result['later_than_one_period']}"
    )
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
