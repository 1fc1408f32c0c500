"""SYNC period jitter on SocketCAN, user-space SYNC beside kernel-timed SYNC (CAN_BCM), same run.

    .venv/bin/python bench/sync_jitter.py --iface vcan0 --rate 1000 --duration 5
    .venv/bin/python bench/sync_jitter.py --iface vcan0 --load 1 --json out.json   # a GIL-holding thread too

user: ``WallPacer`` as the loop runs it (``clock_nanosleep`` to ``t0 + k·T``, then ``send``), with the
loop's real-time setup where permitted. kernel: ``KernelSyncPacer``'s task (python-can ``send_periodic``
on socketcan = a CAN_BCM transmit task). A second socket records every SYNC with its kernel receive
timestamp (SO_TIMESTAMP), so the figures are the frames' own spacing, not when Python saw them.
``--load N`` runs N threads that hold the GIL in pure-Python work meanwhile, as a busy recorder,
live view or MPC thread would. Reported per mode: period error |Δt − T| p50/p99/max, and frames
more than half a period off. Needs a SocketCAN interface (the VM of scripts/vcan has one).
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from pathlib import Path
from typing import Any

import can
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from acrobot_hil.bus import open_transport
from acrobot_hil.cia.sync import SyncCounter
from acrobot_hil.config.runtime import Scheduling
from acrobot_hil.runtime.kernel_sync import kernel_sync_support, sync_frames
from acrobot_hil.runtime.pacer import MonotonicClock, NoHooks, WallPacer
from acrobot_hil.runtime.scheduling import setup_realtime


def _record(iface: str, stop: threading.Event, out: list[float]) -> None:
    with can.Bus(interface="socketcan", channel=iface, can_filters=[{"can_id": 0x080, "can_mask": 0x7FF}]) as bus:
        while not stop.is_set():
            msg = bus.recv(0.05)
            if msg is not None:
                out.append(msg.timestamp)


def _load(stop: threading.Event) -> None:
    x = 0
    while not stop.is_set():
        for i in range(10_000):  # pure Python: holds the GIL until the interpreter switches
            x += i * i


def measure(iface: str, mode: str, rate: float, duration: float, load: int) -> dict[str, Any]:
    stamps: list[float] = []
    stop = threading.Event()
    rec = threading.Thread(target=_record, args=(iface, stop, stamps), daemon=True)
    rec.start()
    time.sleep(0.2)  # the recorder's socket is bound before the first SYNC
    loaders = [threading.Thread(target=_load, args=(stop,), daemon=True) for _ in range(load)]
    for t in loaders:
        t.start()
    tp = open_transport("socketcan", iface)
    rt = setup_realtime(Scheduling(cpu=None))
    period_ns = round(1e9 / rate)
    n = round(duration * rate)
    try:
        if mode == "user":
            pacer = WallPacer(tp, SyncCounter(0), MonotonicClock(), period_ns, 0)
            pacer.start()
            hooks = NoHooks()
            for _ in range(n):
                pacer.next_slot(hooks)
        else:
            start = kernel_sync_support(tp)
            if start is None:
                raise SystemExit(f"error: {iface}: no CAN_BCM (socketcan with the can_bcm module)")
            task = start(sync_frames(0), period_ns / 1e9)
            try:
                time.sleep(duration)
            finally:
                task.stop()
    finally:
        rt.restore()
        time.sleep(0.1)
        stop.set()
        rec.join(timeout=5)
        for t in loaders:
            t.join(timeout=5)
        tp.close()
    ts = np.asarray(stamps)
    err_us = np.abs(np.diff(ts) - 1.0 / rate) * 1e6
    if err_us.size == 0:
        raise SystemExit(f"error: no SYNC frames recorded in {mode} mode")
    return {
        "mode": mode,
        "frames": int(ts.size),
        "expected": n,
        "period_err_p50_us": float(np.percentile(err_us, 50)),
        "period_err_p99_us": float(np.percentile(err_us, 99)),
        "period_err_max_us": float(err_us.max()),
        "off_by_half_period": int((err_us > 0.5e6 / rate).sum()),
        "realtime": ", ".join(rt.applied) or "off",
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iface", default="vcan0")
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--load", type=int, default=0, help="GIL-holding threads running meanwhile")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    if not (0 < args.duration <= 600 and 1 <= args.rate <= 10000 and 0 <= args.load <= 8 and 1 <= args.repeats <= 20):
        print("error: --duration (0, 600] s, --rate [1, 10000] Hz, --load 0..8, --repeats 1..20", file=sys.stderr)
        return 2
    runs = []
    for _ in range(args.repeats):  # interleaved: both modes see the same machine
        for mode in ("user", "kernel"):
            r = measure(args.iface, mode, args.rate, args.duration, args.load)
            r["load_threads"] = args.load
            runs.append(r)
            print(
                f"{mode:6s} {args.rate:g} Hz, {args.duration:g} s, load {args.load}: {r['frames']}/{r['expected']} "
                f"SYNCs, |Δt−T| p50 {r['period_err_p50_us']:.0f} µs, p99 {r['period_err_p99_us']:.0f} µs, "
                f"max {r['period_err_max_us']:.0f} µs, off by > T/2: {r['off_by_half_period']} ({r['realtime']})",
                flush=True,
            )
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(runs, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
