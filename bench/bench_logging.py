"""Benchmark: does logging disturb a 1 kHz control loop?

A 1 kHz absolute-deadline loop (sleep to t0 + k·T, then a little control-like
work) is run alternately without the recorder and with each recorder backend
(writer thread, writer process), several times in the same process. With
logging on, every cycle logs what a real run logs: state, command, CoM, loop
timing, drive status and four CAN frames (9 records per cycle). The wake-up
jitter (actual wake-up − deadline) of every cycle is recorded; the script
reports per-mode medians over the repeats of p50/p99/max side by side, the
ratio of each backend's p99 to the p99 without logging, the drop count, the
loop thread's CPU time per record, the writer process's CPU time per record,
the open() time and the load average at start and end (the machine may be shared).

Backends: "thread", "process" (the writer process as shipped: SCHED_IDLE, a wake-up
every 20 ms when idle) and "process-nice" (the earlier setting, for an A/B in one
run: nice 19, a wake-up every 5 ms).

Target: p99 with logging at most 10 % above p99 without.

The baseline of every figure is the same loop with the recorder off, measured in the same
run; in the results table each ratio is baseline ÷ value (off ÷ on: 1.0 = no cost, below
1 the writer slows the loop; the target is a ratio of at least 1/1.10 = 0.91).

    .venv/bin/python bench/bench_logging.py [--seconds 5] [--repeats 4] [--backends thread,process]
        [--json out.json]   (also: --backends process,process-nice)
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from acrobot_hil.config import AcrobotConfig
from acrobot_hil.dynamics import AcrobotModel, com_state
from acrobot_hil.recorder import Recorder, RunMetadata, topics

PERIOD = 1e-3
VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {
    "thread": ("thread", {}),
    "process": ("process", {}),
    "process-nice": ("process", {"writer_idle": False, "writer_poll_s": 0.005}),
}


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process so far (Linux /proc), NaN where unreadable."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return math.nan
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _loop(seconds: float, rec: Recorder | None, model: AcrobotModel) -> np.ndarray:
    n = round(seconds / PERIOD)
    jitter = np.empty(n)
    t0 = time.perf_counter() + 0.01
    for k in range(n):
        deadline = t0 + k * PERIOD
        delay = deadline - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        now = time.perf_counter()
        jitter[k] = now - deadline
        # Control-like work in both modes: a CoM evaluation and a torque.
        th = 0.01 * math.sin(k * 1e-3)
        c = com_state(model, th, -th, 0.01, -0.01)
        tau = -100.0 * c.theta_s - 10.0 * c.omega_s
        if rec is not None:
            t = k * PERIOD
            rec.log(topics.STATE, t, {"theta_p": th, "theta_a": -th, "omega_p": 0.01, "omega_a": -0.01})
            rec.log(topics.COMMAND, t, {"tau_a": tau, "tau_raw": tau})
            rec.log(
                topics.COM,
                t,
                {"theta_s": c.theta_s, "r_s": c.r_s, "omega_s": c.omega_s, "r_dot": c.r_dot, "T_s": None, "R_s": None},
            )
            rec.log(
                topics.LOOP_TIMING,
                t,
                {"cycle": k, "wakeup_jitter": jitter[k], "sync_to_rpdo": 2e-4, "deadline_miss": False},
            )
            rec.log(
                topics.DRIVE_STATUS,
                t,
                {
                    "statusword": 0x0237,
                    "state": "OPERATION_ENABLED",
                    "mode_display": 10,
                    "torque_actual": tau,
                    "emcy_code": None,
                },
            )
            for cob, direction in ((0x080, "tx"), (0x201, "tx"), (0x181, "rx"), (0x182, "rx")):
                rec.log(
                    topics.CAN_FRAMES,
                    t,
                    {
                        "arbitration_id": cob,
                        "is_extended": False,
                        "dlc": 8,
                        "data": "0011223344556677",
                        "direction": direction,
                        "bus_time": t,
                    },
                )
    return jitter


def _stats(j: np.ndarray) -> dict[str, float]:
    return {
        "p50_us": float(np.percentile(j, 50) * 1e6),
        "p99_us": float(np.percentile(j, 99) * 1e6),
        "max_us": float(j.max() * 1e6),
    }


STATS = (("p50_us", "p50"), ("p99_us", "p99"), ("max_us", "max"))


def table_rows(result: dict[str, Any]) -> list[dict[str, Any]]:
    """Each backend's wake-up jitter beside the loop without logging; ratio = off ÷ on."""
    med = result["median"]
    target = result.get("target_ratio", 1.10)
    rows = []
    for b in (m for m in med if m != "off"):
        for key, label in STATS:
            on, off = med[b][key], med["off"][key]
            rows.append(
                {
                    "metric": f"1 kHz loop wake-up jitter {label}, {b} writer"
                    + (f" (target: ≤ {target:g} × off)" if key == "p99_us" else ""),
                    "value": on,
                    "unit": "µs",
                    "baseline": "recorder off",
                    "baseline_value": off,
                    "ratio": off / on if on else None,
                }
            )
        paired = result.get("p99_ratio_paired_median", {}).get(b)
        if paired is not None:
            rows.append(
                {
                    "metric": f"p99 on ÷ p99 off within each repeat, median, {b} writer",
                    "value": paired,
                    "unit": "",
                    "baseline": "target",
                    "baseline_value": target,
                    "ratio": target / paired,
                }
            )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0, help="length of each run (s)")
    ap.add_argument("--repeats", type=int, default=4, help="runs per mode, interleaved")
    ap.add_argument("--backends", default="thread,process", help="comma-separated recorder backends to compare")
    ap.add_argument("--batch", type=int, default=16, help="thread backend: records encoded per GIL hold")
    ap.add_argument("--yield-us", type=float, default=200.0, help="thread backend: pause between batches (us)")
    ap.add_argument("--json", type=Path, default=None, help="also write the results here as JSON")
    args = ap.parse_args()
    backends = [b.strip() for b in args.backends.split(",") if b.strip()]
    model = AcrobotModel.from_params(AcrobotConfig().plant)
    modes = ["off", *backends]
    runs: dict[str, list[dict[str, float]]] = {mode: [] for mode in modes}
    dropped = {b: 0 for b in backends}
    cpu_us: dict[str, list[float]] = {b: [] for b in backends}
    writer_us: dict[str, list[float]] = {b: [] for b in backends}
    open_s: dict[str, list[float]] = {b: [] for b in backends}
    load_start = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            line = [f"repeat {r + 1}:"]
            for mode in modes:
                if mode == "off":
                    runs["off"].append(_stats(_loop(args.seconds, None, model)))
                else:
                    path = Path(tmp) / f"run{r}-{mode}.mcap"
                    meta = RunMetadata.collect(command="bench")
                    backend, extra = VARIANTS[mode]
                    opts: dict[str, Any] = {"batch": args.batch, "yield_s": args.yield_us * 1e-6, **extra}
                    t_open = time.perf_counter()
                    rec = Recorder.open(path, meta, AcrobotConfig(), backend=backend, **opts)  # type: ignore[arg-type]
                    open_s[mode].append(time.perf_counter() - t_open)
                    writer_pid = getattr(rec, "writer_pid", None)
                    with rec:
                        c0 = time.thread_time()
                        w0 = _cpu_s(writer_pid) if writer_pid else math.nan
                        runs[mode].append(_stats(_loop(args.seconds, rec, model)))
                        cpu = time.thread_time() - c0
                        w1 = _cpu_s(writer_pid) if writer_pid else math.nan
                    stats = rec.stats
                    writer_us[mode].append((w1 - w0) / max(1, stats.queued) * 1e6)
                    dropped[mode] += stats.dropped
                    # Producer CPU per record: the loop thread's CPU with logging minus the bare loop's, roughly.
                    cpu_us[mode].append(cpu / max(1, stats.queued + stats.dropped) * 1e6)
                line.append(f"{mode} p99 {runs[mode][-1]['p99_us']:.0f} us")
            print(" ".join(line), flush=True)
    load_end = os.getloadavg()
    med = {mode: {k: statistics.median(s[k] for s in runs[mode]) for k in runs[mode][0]} for mode in modes}
    print(f"{'':14}{'p50 (us)':>10}{'p99 (us)':>10}{'max (us)':>10}{'p99/off':>9}")
    for mode in modes:
        m = med[mode]
        ratio = m["p99_us"] / med["off"]["p99_us"]
        name = "log off" if mode == "off" else f"log {mode}"
        print(f"{name:14}{m['p50_us']:10.0f}{m['p99_us']:10.0f}{m['max_us']:10.0f}{ratio:9.2f}")
    # Each repeat's backend run sits right next to its "off" run, so the two share the machine's load at
    # that moment: the median of these per-repeat ratios is less at the mercy of other tenants.
    paired = {
        b: statistics.median(on["p99_us"] / off["p99_us"] for on, off in zip(runs[b], runs["off"], strict=True))
        for b in backends
    }
    for b in backends:
        print(f"median over repeats of p99({b}) / p99(off) in the same repeat: {paired[b]:.2f}")
    print(f"load average (1/5/15 min): start {load_start}, end {load_end}")
    result: dict[str, Any] = {
        "median": med,
        "p99_ratio_vs_off": {b: med[b]["p99_us"] / med["off"]["p99_us"] for b in backends},
        "p99_ratio_paired_median": paired,
        "target_ratio": 1.10,
        "dropped": dropped,
        "loop_thread_cpu_us_per_record": {b: statistics.median(v) for b, v in cpu_us.items()},
        "writer_process_cpu_us_per_record": {
            b: statistics.median(v) for b, v in writer_us.items() if not any(map(math.isnan, v))
        },
        "open_s": {b: statistics.median(v) for b, v in open_s.items()},
        "records_per_cycle": 9,
        "loadavg_start": load_start,
        "loadavg_end": load_end,
        "seconds": args.seconds,
        "repeats": args.repeats,
    }
    result["rows"] = table_rows(result)
    result["notes"] = [
        f"{args.repeats} repeats × {args.seconds:g} s per mode, interleaved",
        f"{result['records_per_cycle']} records per cycle",
        "dropped records: " + ", ".join(f"{b} {n}" for b, n in dropped.items()),
        "loop-thread CPU per record: "
        + ", ".join(f"{b} {v:.2f} µs" for b, v in result["loop_thread_cpu_us_per_record"].items()),
        "Recorder.open(): " + ", ".join(f"{b} {v * 1e3:.0f} ms" for b, v in result["open_s"].items()),
        "writer-process CPU per record (during the loop): "
        + ", ".join(f"{b} {v:.2f} µs" for b, v in result["writer_process_cpu_us_per_record"].items()),
    ]
    text = json.dumps(result)
    print(text)
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
