"""What `run --live` costs the loop: SYNC→RPDO latency and wake-up jitter with and without the live view.

    .venv/bin/python bench/bench_live.py                       # 1 kHz, 4 s runs, 5 interleaved pairs
    .venv/bin/python bench/bench_live.py --repeats 9 --duration 10 --json out.json

Each repeat is a pair of wall-clock runs on the built-in emulator (in process, virtual bus, recorder on, CAN
frames logged), one without the live view and one with ``--live`` on a free loopback port and a real client:
a separate process speaking the Foxglove WebSocket protocol (``websockets``) that subscribes to every
advertised channel and reads every message, as a Foxglove app would. The two kinds alternate (off, live, off,
live, ...), so both see the same machine load. The figures are the run's own loop statistics (``CycleStats``)
over the balance phase; per kind the median over repeats of each run's p50/p99, and the ratio live/off of the
median p99s. The target: p99 SYNC→RPDO latency with the live view within 1.1x of without. The machine's load
(``os.getloadavg``) is printed before and after: on a shared machine, rerun it on a quiet one.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_loop import bench_config, run_phase_slots, summarise

from acrobot_hil.live import LiveAddress
from acrobot_hil.runtime.service import RunOptions, run_service

TARGET = 1.1

# The client: connect, subscribe to every channel it is told about, read until the server goes away.
CLIENT = r"""
import json, sys
from websockets.sync.client import connect
n = subs = 0
with connect(sys.argv[1], subprotocols=["foxglove.websocket.v1", "foxglove.sdk.v1"], max_size=None,
             open_timeout=30) as ws:
    try:
        for frame in ws:
            if isinstance(frame, str):
                m = json.loads(frame)
                if m.get("op") == "advertise":
                    s = [{"id": subs + i, "channelId": c["id"]} for i, c in enumerate(m["channels"])]
                    subs += len(s)
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": s}))
                    print("subscribed", flush=True)
            elif frame[0] == 1:
                n += 1
    except Exception:
        pass
print(json.dumps({"frames": n, "subscriptions": subs}), flush=True)
"""


class Client:
    """The viewer process; started from the service's ``live:`` line, before the loop runs."""

    def __init__(self) -> None:
        self.proc: subprocess.Popen[str] | None = None
        self.subscribed = threading.Event()
        self.result: dict[str, Any] = {}

    def echo(self, line: str) -> None:
        if line.startswith("live: ") and self.proc is None:
            url = line.split()[1]
            self.proc = subprocess.Popen(
                [sys.executable, "-c", CLIENT, url], stdout=subprocess.PIPE, text=True, stderr=subprocess.DEVNULL
            )
            threading.Thread(target=self._read, daemon=True).start()
            # Boot runs meanwhile; wait for the subscription so the whole balance phase is served.
            self.subscribed.wait(30.0)

    def _read(self) -> None:
        assert self.proc is not None and self.proc.stdout is not None
        for line in self.proc.stdout:
            if line.startswith("subscribed"):
                self.subscribed.set()
            elif line.startswith("{"):
                self.result = json.loads(line)

    def close(self) -> dict[str, Any]:
        if self.proc is not None:
            try:
                self.proc.wait(30.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return self.result


def one_run(rate: float, duration: float, live: bool, out_dir: Path, realtime: bool) -> dict[str, Any]:
    cfg = bench_config(rate, duration, realtime)
    path = out_dir / f"{'live' if live else 'off'}-{time.monotonic_ns()}.mcap"
    client = Client()
    opts = RunOptions(out=path, show_status=False, live=LiveAddress("127.0.0.1", 0) if live else None)
    out = run_service(cfg, opts, echo=client.echo if live else (lambda _l: None))
    seen = client.close() if live else {}
    path.unlink(missing_ok=True)
    if out.result is None:
        raise SystemExit(f"the run did not run: {out.message}")
    st = out.result.stats
    n = run_phase_slots(st, out.result.run_cycles)
    row: dict[str, Any] = summarise(st.jitter_s()[:n], st.latency_s()[:n], st.miss_flags()[:n], st.host_s()[:n])
    if out.recorder is not None:
        row["recorder_dropped"] = out.recorder.dropped
    if out.live is not None:
        lv = out.live
        row |= {"live_sent": lv.published, "live_dropped": lv.dropped, "live_unsubscribed": lv.unsubscribed}
        row["client_frames"] = seen.get("frames", 0)
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--duration", type=float, default=4.0, help="balance phase of each run (s)")
    ap.add_argument("--repeats", type=int, default=5, help="pairs of runs (off, live)")
    ap.add_argument("--realtime", action="store_true", help="try SCHED_FIFO etc. (needs privileges)")
    ap.add_argument("--json", type=Path, default=None, help="write the result here too")
    args = ap.parse_args(argv)
    load_before = os.getloadavg()
    runs: dict[str, list[dict[str, Any]]] = {"off": [], "live": []}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeats):
            for kind in ("off", "live"):
                row = one_run(args.rate, args.duration, kind == "live", Path(tmp), args.realtime)
                runs[kind].append(row)
                extra = (
                    f", live sent {row['live_sent']} (no subscriber {row['live_unsubscribed']}), "
                    f"dropped {row['live_dropped']}, client got {row['client_frames']}"
                    if kind == "live"
                    else ""
                )
                print(
                    f"[{i + 1}/{args.repeats}] {kind:4s}: latency p99 {row['latency_p99_us']:8.1f} µs, "
                    f"jitter p99 {row['jitter_p99_us']:8.1f} µs, misses {row['misses']:.0f} "
                    f"({row['lost']:.0f} of {row['cycles']:.0f} slots lost){extra}",
                    flush=True,
                )
    load_after = os.getloadavg()
    med = {
        kind: {k: statistics.median(r[k] for r in rows) for k in rows[0] if isinstance(rows[0][k], int | float)}
        for kind, rows in runs.items()
    }
    ratio_lat = med["live"]["latency_p99_us"] / med["off"]["latency_p99_us"]
    ratio_jit = med["live"]["jitter_p99_us"] / med["off"]["jitter_p99_us"]
    result = {
        "rate_hz": args.rate,
        "duration_s": args.duration,
        "repeats": args.repeats,
        "loadavg_before": load_before,
        "loadavg_after": load_after,
        "cpus": os.cpu_count(),
        "median": med,
        "ratio_latency_p99": ratio_lat,
        "ratio_jitter_p99": ratio_jit,
        "target": TARGET,
        "met": ratio_lat <= TARGET,
        "runs": runs,
    }
    print(f"load average before {load_before}, after {load_after} ({os.cpu_count()} CPUs)")
    for kind in ("off", "live"):
        m = med[kind]
        print(
            f"{kind:4s} (median of {args.repeats}): latency p50 {m['latency_p50_us']:.1f} µs p99 "
            f"{m['latency_p99_us']:.1f} µs; jitter p50 {m['jitter_p50_us']:.1f} µs p99 {m['jitter_p99_us']:.1f} µs; "
            f"misses {m['misses']:.0f}"
        )
    verdict = "met" if result["met"] else "NOT met"
    print(f"p99 latency live/off = {ratio_lat:.3f} (target ≤ {TARGET}: {verdict}); p99 jitter = {ratio_jit:.3f}")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
