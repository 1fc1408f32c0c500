"""What `run --live` costs the loop: SYNC→RPDO latency and wake-up jitter with and without the live view.

    .venv/bin/python bench/bench_live.py                       # 1 kHz, 4 s runs, 5 interleaved repeats
    .venv/bin/python bench/bench_live.py --repeats 9 --duration 10 --json out.json

Each repeat is three wall-clock runs against the emulator in its own process behind a Unix socket, as
bench_loop.py runs it (``--emulator thread``: the built-in emulator in the controller's process), recorder on,
CAN frames logged, all from one config object (same seed, same everything): two without the live view ("off", "off2")
and one with ``--live`` on a free loopback port and a real client: a separate process speaking the Foxglove
WebSocket protocol (``websockets``) that subscribes to every advertised channel and reads every message, as a
Foxglove app would. The order of the three rotates from repeat to repeat (off/live/off2, live/off2/off,
off2/off/live, ...), so no kind always runs first or after the same neighbour, and all see the same load.
The client process is started and ready before its run, knocking until the server is up (as a Foxglove app
left open does), so no run waits for anything between starting its recorder and booting: an earlier version
waited there for the client, a quiet start that only the live runs had. Every run starts after the same
pause (``--settle``, 2 s).

The figures are the run's own loop statistics (``CycleStats``) over the balance phase: per run p50/p99; per
kind the median over repeats; and the ratio of median p99s, live over off (the target: SYNC→RPDO p99 with the
live view within 1.1x of without). off2 over off is the same ratio between two runs that differ in nothing:
the noise floor of this machine. A ratio closer to 1 than that floor is not a measured difference. The
machine's load (``os.getloadavg``) is printed before and after: on a shared machine, rerun it on a quiet one.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_loop import EmulatorProcess, Plumbing, bench_config, run_phase_slots, summarise

from acrobot_hil.cli.common import with_overrides
from acrobot_hil.cli.emulator import builtin_emulator
from acrobot_hil.config import AcrobotConfig
from acrobot_hil.live import LiveAddress
from acrobot_hil.recorder.topics import ALL_TOPICS
from acrobot_hil.runtime.service import RunOptions, run_service

TARGET = 1.1

# The client: like a Foxglove app left open, it is up before the server and keeps trying to connect; then it
# subscribes to the channels it is told about (all, or the topics in argv[2]) and reads until the server goes
# away.
CLIENT = r"""
import json, sys, time
from websockets.sync.client import connect
n = subs = 0
wanted = set(sys.argv[2].split(",")) if len(sys.argv) > 2 else None
print("ready", flush=True)
deadline = time.monotonic() + 120.0
while True:
    try:
        ws = connect(sys.argv[1], subprotocols=["foxglove.websocket.v1", "foxglove.sdk.v1"], max_size=None,
                     open_timeout=30)
        break
    except OSError:
        if time.monotonic() > deadline:
            raise
        time.sleep(0.02)
with ws:
    try:
        for frame in ws:
            if isinstance(frame, str):
                m = json.loads(frame)
                if m.get("op") == "advertise":
                    chans = [c for c in m["channels"] if wanted is None or c["topic"] in wanted]
                    s = [{"id": subs + i, "channelId": c["id"]} for i, c in enumerate(chans)]
                    subs += len(s)
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": s}))
            elif frame[0] == 1:
                n += 1
    except Exception:
        pass
print(json.dumps({"frames": n, "subscriptions": subs}), flush=True)
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


class Client:
    """The viewer process, started and ready before the run, so that the run waits for nothing: an off run
    and a live run go from recorder start to boot alike. It subscribes while the drive boots."""

    def __init__(self, port: int, topics: list[str] | None = None) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-c", CLIENT, f"ws://127.0.0.1:{port}", *([",".join(topics)] if topics else [])],
            stdout=subprocess.PIPE,
            text=True,
            stderr=subprocess.DEVNULL,
        )
        assert self.proc.stdout is not None
        self.proc.stdout.readline()  # "ready": its imports are done, it is knocking
        self.result: dict[str, Any] = {}

    def close(self) -> dict[str, Any]:
        try:
            out, _ = self.proc.communicate(timeout=30.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, _ = self.proc.communicate()
        for line in out.splitlines():
            if line.startswith("{"):
                self.result = json.loads(line)
        return self.result


KINDS = ("off", "live", "off2")


def one_run(
    cfg: AcrobotConfig,
    live: bool,
    out_dir: Path,
    settle: float = 0.0,
    topics: list[str] | None = None,
    separate: bool = True,
) -> dict[str, Any]:
    # The same pause before every run, whatever its kind (the live run's client is already up and knocking):
    # the previous run's processes have exited by now, and what they left behind settles.
    port = free_port() if live else 0
    client = Client(port, topics) if live else None
    time.sleep(settle)
    path = out_dir / f"{'live' if live else 'off'}-{time.monotonic_ns()}.mcap"
    address = LiveAddress("127.0.0.1", port) if live else None
    child = EmulatorProcess(cfg, Plumbing()) if separate else None
    if child is not None:  # the emulator in its own process, as bench_loop.py runs it
        opts = RunOptions(out=path, show_status=False, live=address, interface="loopback", channel=child.channel)
    else:
        opts = RunOptions(out=path, show_status=False, live=address, emulator_factory=builtin_emulator)
    try:
        out = run_service(cfg, opts, echo=lambda _l: None)
    finally:
        if child is not None:
            child.close()
    seen = client.close() if client is not None else {}
    path.unlink(missing_ok=True)
    if out.result is None:
        raise SystemExit(f"the run did not run: {out.message}")
    st = out.result.stats
    n = run_phase_slots(st, out.result.run_cycles)
    row: dict[str, Any] = summarise(st.jitter_s()[:n], st.latency_s()[:n], st.miss_flags()[:n], st.host_s()[:n])
    # A run the safety layer stopped early (a busy machine can make the loop miss enough to trip) is kept and
    # flagged: leaving it out would pick the runs that fit.
    row["ended"] = out.result.stop_reason == "end"
    row["stop_reason"] = out.result.stop_reason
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
    ap.add_argument("--repeats", type=int, default=5, help="repeats of the three runs (off, live, off2)")
    ap.add_argument("--realtime", action="store_true", help="try SCHED_FIFO etc. (needs privileges)")
    ap.add_argument("--settle", type=float, default=2.0, help="pause before every run, of every kind (s)")
    ap.add_argument(
        "--topics",
        default=None,
        help="comma-separated topics the client subscribes to (default: every channel, the worst case)",
    )
    ap.add_argument("--json", type=Path, default=None, help="write the result here too")
    ap.add_argument(
        "--emulator",
        choices=("process", "thread"),
        default="process",
        help="process (default): the emulator in its own process behind a Unix socket, as bench_loop.py runs it; "
        "thread: in the controller's process (two real-time loops share one interpreter: on a 2-core host "
        "nearly every slot misses, with or without --live)",
    )
    ap.add_argument(
        "--scenario",
        choices=("fig3", "hanging"),
        default="fig3",
        help="fig3 (default): balance from Fig. 3 (bench_loop.py's config); hanging: zero torque, hanging at "
        "rest, which cannot trip the envelope (--emulator thread only: the emulator process runs bench_loop's "
        "config)",
    )
    args = ap.parse_args(argv)
    if args.scenario == "hanging" and args.emulator == "process":
        ap.error("--scenario hanging needs --emulator thread (the emulator process starts from Fig. 3)")
    if args.repeats < 1 or not args.duration > 0 or not args.rate > 0 or not args.settle >= 0:
        ap.error("--repeats, --duration and --rate must be positive, --settle not negative")
    cfg = bench_config(args.rate, args.duration, args.realtime)  # one config for every run: same seed
    if args.scenario == "hanging":
        # The live view's cost is the records it serves, which do not depend on the law: the same topics and
        # rates flow at zero torque. Hanging at rest with the envelope measured from there cannot trip.
        hanging = {"theta_p": 3.141592653589793, "theta_a": 0.0, "omega_p": 0.0, "omega_a": 0.0}
        cfg = with_overrides(
            cfg,
            {"controller": {"kind": "none"}, "limits": {"posture": "hanging"}, "emulator": {"initial": hanging}},
        )
    wanted = None if args.topics is None else [t.strip() for t in args.topics.split(",") if t.strip()]
    unknown = sorted(set(wanted or ()) - set(ALL_TOPICS))
    if wanted is not None and (not wanted or unknown):
        ap.error(f"--topics: unknown topic(s) {unknown} (known: {', '.join(ALL_TOPICS)})")
    load_before = os.getloadavg()
    runs: dict[str, list[dict[str, Any]]] = {kind: [] for kind in KINDS}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeats):
            order = KINDS[i % 3 :] + KINDS[: i % 3]
            for kind in order:
                row = one_run(cfg, kind == "live", Path(tmp), args.settle, wanted, args.emulator == "process")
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
                    f"({row['lost']:.0f} of {row['cycles']:.0f} slots lost){extra}"
                    + ("" if row["ended"] else f"; STOPPED EARLY: {row['stop_reason']}"),
                    flush=True,
                )
    load_after = os.getloadavg()
    med = {
        kind: {
            k: statistics.median(r[k] for r in rows)
            for k in rows[0]
            if isinstance(rows[0][k], int | float) and not isinstance(rows[0][k], bool)
        }
        for kind, rows in runs.items()
    }
    early = {kind: sum(not r["ended"] for r in rows) for kind, rows in runs.items()}

    def ratio(a: str, b: str, key: str) -> float:
        return float(med[a][key] / med[b][key])

    ratio_lat = ratio("live", "off", "latency_p99_us")
    ratio_jit = ratio("live", "off", "jitter_p99_us")
    noise_lat = ratio("off2", "off", "latency_p99_us")
    noise_jit = ratio("off2", "off", "jitter_p99_us")
    # Per repeat, live against the mean of that repeat's two off runs; the median of those ratios.
    paired = statistics.median(
        lv["latency_p99_us"] / ((a["latency_p99_us"] + b["latency_p99_us"]) / 2)
        for lv, a, b in zip(runs["live"], runs["off"], runs["off2"], strict=True)
    )
    result = {
        "rate_hz": args.rate,
        "duration_s": args.duration,
        "repeats": args.repeats,
        "settle_s": args.settle,
        "topics": wanted or "all",
        "realtime": args.realtime,
        "loadavg_before": load_before,
        "loadavg_after": load_after,
        "cpus": os.cpu_count(),
        "median": med,
        "ratio_latency_p99": ratio_lat,
        "ratio_jitter_p99": ratio_jit,
        "noise_latency_p99_off2_over_off": noise_lat,
        "noise_jitter_p99_off2_over_off": noise_jit,
        "paired_latency_p99_median": paired,
        "target": TARGET,
        "met": ratio_lat <= TARGET,
        "measurable": abs(noise_lat - 1.0) < TARGET - 1.0,
        "stopped_early": early,
        "runs": runs,
    }
    print(f"load average before {load_before}, after {load_after} ({os.cpu_count()} CPUs)")
    for kind in KINDS:
        m = med[kind]
        print(
            f"{kind:4s} (median of {args.repeats}): latency p50 {m['latency_p50_us']:.1f} µs p99 "
            f"{m['latency_p99_us']:.1f} µs; jitter p50 {m['jitter_p50_us']:.1f} µs p99 {m['jitter_p99_us']:.1f} µs; "
            f"misses {m['misses']:.0f}"
        )
    verdict = "met" if result["met"] else "NOT met"
    print(f"p99 latency live/off = {ratio_lat:.3f} (target ≤ {TARGET}: {verdict}); p99 jitter = {ratio_jit:.3f}")
    print(f"paired per repeat, live / mean(off, off2), median: {paired:.3f}")
    floor = "" if result["measurable"] else f" (wider than the {TARGET - 1:.0%} target: 1.1x is not measurable here)"
    print(f"noise floor off2/off: p99 latency {noise_lat:.3f}, p99 jitter {noise_jit:.3f}{floor}")
    if any(early.values()):
        print(
            "warning: runs stopped early by the safety layer (kept in the medians): "
            + ", ".join(f"{kind} {n} of {args.repeats}" for kind, n in early.items())
            + "; the machine is too busy for these figures to mean much"
        )
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
