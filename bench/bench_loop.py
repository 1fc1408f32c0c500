"""Loop jitter and SYNC→RPDO latency of `acrobot-hil run` beside an obvious baseline, in one run.

    .venv/bin/python bench/bench_loop.py                 # 500 Hz and 1 kHz, 5 s each, 3 repeats
    .venv/bin/python bench/bench_loop.py --duration 60   # the issue's target run (60 s at 1 kHz)

Both loops drive the same emulator (``firmware_sim.Emulator``, wall clock) on a python-can
virtual bus. That bus exists inside one process only, so the emulator runs in a thread of
the benchmark process (separate processes would need SocketCAN, absent on this kernel, or
udp_multicast, which this project does not use): the emulator competes for the GIL with the
loop, which makes these numbers pessimistic for a rig, where the drive is other hardware.

* ours: the service's loop (absolute deadlines with clock_nanosleep, SCHED_FIFO/mlockall/
  frozen GC where permitted, raw frames through the Transport), with the MCAP recorder on.
* baseline, written the obvious way: the ``canopen`` library's ``Network`` with a TPDO
  subscription callback, ``time.sleep`` pacing (relative), same controller, no recorder.

Reported per rate: medians over repeats of wake-up jitter and SYNC→RPDO latency (p50, p99, max)
and deadline misses (RPDO sent after the next deadline). Drive watchdogs are relaxed so a
stall of this shared machine shows up as misses instead of ending the run.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import statistics
import struct
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can
import canopen
import numpy as np

from acrobot_hil.bus import CanTransport, open_transport
from acrobot_hil.canopen import CONTROLWORD, Command
from acrobot_hil.canopen.scaling import Scaling
from acrobot_hil.cli.common import with_overrides
from acrobot_hil.config import AcrobotConfig, load_config
from acrobot_hil.control import make_controller
from acrobot_hil.dynamics import JointState
from acrobot_hil.runtime.boot import Booter
from acrobot_hil.runtime.layout import BusLayout
from acrobot_hil.runtime.service import RunOptions, builtin_emulator, run_service

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
# Register the benchmark's loopback bus as a python-can interface, so `--interface loopback` works
# through the same open_transport/can.Bus path as socketcan or pcan.
can.interfaces.BACKENDS["loopback"] = ("loopback_bus", "LoopbackBus")
can.util.VALID_INTERFACES = frozenset(can.util.VALID_INTERFACES | {"loopback"})  # type: ignore[attr-defined]


@dataclass(frozen=True)
class Plumbing:
    """How the two processes are connected and placed: the socket kind, and the CPUs the loop
    and the emulator are pinned to (None: wherever the kernel puts them)."""

    socket: str = "unix"
    loop_cpu: int | None = None
    emulator_cpu: int | None = None
    spin: bool = False  # both sides poll instead of sleeping in the kernel (the loop only for its TPDOs)


class EmulatorProcess:
    """The emulator in a child process, reachable over one local socket connection."""

    def __init__(self, cfg: AcrobotConfig, plumbing: Plumbing) -> None:
        rate, duration = cfg.bus.cycle_rate, cfg.runtime.duration
        cmd = [sys.executable, __file__, "--serve-emulator", "--rates", str(rate), "--duration", str(duration)]
        cmd += ["--socket", plumbing.socket]
        if plumbing.spin:
            cmd.append("--spin")
        if plumbing.emulator_cpu is not None:
            cmd += ["--cpus", f",{plumbing.emulator_cpu}"]
        if not cfg.runtime.scheduling.realtime:
            cmd.append("--no-realtime")
        if not cfg.emulator.truth_frames:
            cmd.append("--no-truth-frames")
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line.startswith("channel "):
            self.proc.kill()
            raise SystemExit(f"emulator process did not start: {line!r}")
        self.channel = line.split()[1]

    def close(self) -> None:
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=5)


def serve_emulator(
    rate: float, duration: float, realtime: bool, truth_frames: bool, socket_kind: str, cpu: int | None, spin: bool
) -> int:
    """Child side: one connection, the emulator on it, until the peer closes (or a hard time limit)."""
    import os

    from loopback_bus import LoopbackBus, listen

    from acrobot_hil.bus import CanTransport, TransportError
    from firmware_sim.emulator import Emulator

    if realtime:
        with contextlib.suppress(OSError):
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(70))
    if cpu is not None:  # before emu.start(): the emulator thread inherits it
        os.sched_setaffinity(0, {cpu})
    cfg = bench_config(rate, duration, realtime, truth_frames=truth_frames)
    server, channel = listen(socket_kind)
    print(f"channel {channel}", flush=True)
    server.settimeout(30)
    conn, _ = server.accept()
    emu = Emulator(cfg, CanTransport(LoopbackBus(channel="peer", sock=conn)))
    deadline = time.monotonic() + duration + 60
    if spin:
        # Firmware on its own core: poll the socket in a tight loop (no sleep in the kernel, so no
        # wake-up latency), with the idle work between polls as usual.
        while time.monotonic() < deadline:
            try:
                emu.step(0.0)
            except TransportError:
                break  # the peer closed: the run is over
        return 0
    emu.start()
    while emu.last_error is None and time.monotonic() < deadline:
        time.sleep(0.05)
    emu.stop()
    return 0


def bench_config(
    rate: float, duration: float, realtime: bool, log_frames: bool = True, truth_frames: bool = True
) -> AcrobotConfig:
    cfg = load_config(REPO / "configs" / "paper.yaml")
    return with_overrides(
        cfg,
        {
            "bus": {"cycle_rate": rate, "sync_timeout_cycles": 100000, "heartbeat_consumer_ms": 10000},
            # A real drive sends no ground-truth frames; --no-truth-frames measures that bus.
            "emulator": {"clock": "wall", "truth_frames": truth_frames},
            "runtime": {
                "duration": duration,
                "pacing": "wall",
                "tpdo_timeout_cycles": 100000,
                "max_consecutive_misses": 100000,
                "scheduling": {"realtime": realtime},
                "log_frames": log_frames,
            },
        },
    )


def summarise(jitter: np.ndarray, latency: np.ndarray, misses: int, host: np.ndarray) -> dict[str, float]:
    """Percentiles in µs. ``host``: last TPDO in → RPDO out per cycle (NaN where a TPDO was missing)."""
    host = host[~np.isnan(host)]

    def p(a: np.ndarray, q: float) -> float:
        return float(np.percentile(a, q)) * 1e6 if a.size else math.nan

    def mx(a: np.ndarray) -> float:
        return float(a.max()) * 1e6 if a.size else math.nan

    return {
        "jitter_p50_us": p(jitter, 50),
        "jitter_p99_us": p(jitter, 99),
        "jitter_max_us": mx(jitter),
        "latency_p50_us": p(latency, 50),
        "latency_p99_us": p(latency, 99),
        "latency_max_us": mx(latency),
        "host_p50_us": p(host, 50),
        "host_p99_us": p(host, 99),
        "host_max_us": mx(host),
        "misses": float(misses),
        "cycles": float(jitter.size),
    }


def run_ours(cfg: AcrobotConfig, out_dir: Path, separate: bool, plumbing: Plumbing) -> dict[str, float]:
    path = out_dir / f"ours-{uuid.uuid4().hex[:6]}.mcap"
    child = None
    opts = RunOptions(out=path, show_status=False)
    if separate:
        child = EmulatorProcess(cfg, plumbing)
        opts = RunOptions(out=path, show_status=False, interface="loopback", channel=child.channel)
    try:
        out = run_service(cfg, opts, echo=lambda _l: None)
    finally:
        if child is not None:
            child.close()
    if out.result is None:
        raise SystemExit(f"our loop did not run: {out.message}")
    st = out.result.stats
    n = out.result.run_cycles  # the balance phase only, as for the baseline
    rec = out.recorder
    if rec is not None and rec.dropped:
        print(f"warning: the recorder dropped {rec.dropped} records", file=sys.stderr)
    return summarise(st.jitter_s()[:n], st.latency_s()[:n], int(st.miss_flags()[:n].sum()), st.host_s()[:n])


def run_baseline(cfg: AcrobotConfig, separate: bool, plumbing: Plumbing) -> dict[str, float]:
    """The obvious loop: canopen Network, PDO callback, time.sleep pacing."""
    child: EmulatorProcess | None = None
    emu: Any = None
    if separate:
        child = EmulatorProcess(cfg, plumbing)
        channel = child.channel
        bus = can.Bus(interface="loopback", channel=channel)
    else:
        channel = f"bench-base-{uuid.uuid4().hex[:8]}"
        emu_t = open_transport("virtual", channel)
        emu = builtin_emulator(cfg, emu_t, lambda _s: None)
        emu.start()
        bus = can.Bus(interface="virtual", channel=channel)
    layout = BusLayout.from_config(cfg.bus)
    booter = Booter(cfg, layout, CanTransport(bus, owns_bus=False), channel)
    booter.run()  # boot is not measured; the same sequencer brings the drive up for both loops
    booter.heartbeat.stop()
    network = canopen.Network(bus)
    network.connect()
    sc = Scaling.from_bus(cfg.bus)
    ctrl = make_controller(cfg.controller.kind, cfg)
    values: dict[int, bytes] = {}
    got = threading.Event()
    wanted = {p.cob_id for p in layout.tpdos}
    t_in = [0.0]  # when the last TPDO of the cycle came in (canopen's notifier thread)

    def on_tpdo(can_id: int, data: bytearray, _timestamp: float) -> None:
        values[can_id] = bytes(data)
        if wanted <= values.keys():
            t_in[0] = time.perf_counter()
            got.set()

    for cob in wanted:
        network.subscribe(cob, on_tpdo)
    period = cfg.bus.cycle_period
    n = round(cfg.runtime.duration / period)
    jitter = np.zeros(n)
    latency = np.zeros(n)
    host = np.full(n, np.nan)
    misses = 0
    hb_next = 0.0
    d1, d2, e1 = (p.cob_id for p in layout.tpdos)
    rpdo = layout.drive_rpdo1.cob_id
    # The obvious pacing: after each cycle's work, sleep for what is left of the period.
    t_next = time.perf_counter() + period
    for k in range(n):
        time.sleep(max(0.0, t_next - time.perf_counter()))
        wake = time.perf_counter()
        jitter[k] = wake - t_next
        deadline = t_next
        values.clear()
        got.clear()
        t_sync = time.perf_counter()  # before the call, as in our loop: the frame leaves inside it
        network.sync.transmit()
        got.wait(0.6 * period)
        tau = 0.0
        complete = wanted <= values.keys()
        if complete:
            _sw, pos_a, _tq = struct.unpack("<Hlh", values[d1])
            vel_a, _mode = struct.unpack("<lb", values[d2])
            pos_p, vel_p = struct.unpack("<Ll", values[e1])
            state = JointState(
                sc.encoder_counts_to_rad(pos_p),
                sc.drive_counts_to_rad(pos_a),
                sc.encoder_speed_to_rad_s(vel_p),
                sc.drive_velocity_to_rad_s(vel_a),
            )
            tau = max(-cfg.limits.torque, min(cfg.limits.torque, ctrl.torque(state, k * period)))
        network.send_message(rpdo, struct.pack("<Hh", 0x000F, sc.torque_to_permille(tau)))
        t_rpdo = time.perf_counter()
        latency[k] = t_rpdo - t_sync
        if complete:
            host[k] = t_rpdo - t_in[0]
        if t_rpdo > deadline + period:
            misses += 1
        if wake >= hb_next:
            network.send_message(0x700 + cfg.bus.controller_node_id, b"\x05")
            hb_next = wake + 0.1
        t_next = wake + period  # relative: each cycle's lateness is forgiven, never caught up
    network.send_message(rpdo, struct.pack("<Hh", CONTROLWORD[Command.DISABLE_VOLTAGE], 0))
    network.sync.transmit()
    network.disconnect()
    bus.shutdown()
    if emu is not None:
        emu.stop()
        emu_t.close()
    if child is not None:
        child.close()
    return summarise(jitter, latency, misses, host)


def median_of(runs: list[dict[str, float]]) -> dict[str, float]:
    return {k: statistics.median(r[k] for r in runs) for k in runs[0]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=5.0, help="seconds per run (60 for the target)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--rates", default="500,1000")
    ap.add_argument("--no-realtime", action="store_true", help="our loop without SCHED_FIFO/mlockall")
    ap.add_argument("--json", type=Path, default=REPO / "bench" / "out" / "bench_loop.json")
    ap.add_argument("--emulator", choices=("process", "thread"), default="process", help="where the emulator runs")
    ap.add_argument("--no-log-frames", action="store_true", help="our loop without /can/frames logging")
    ap.add_argument("--no-truth-frames", action="store_true", help="emulator without its debug ground-truth frames")
    ap.add_argument(
        "--socket", choices=("unix", "tcp"), default="unix", help="process plumbing: Unix-domain (default) or TCP"
    )
    ap.add_argument(
        "--cpus", default="", metavar="LOOP,EMULATOR", help="pin the loop and the emulator process, e.g. 0,1"
    )
    ap.add_argument(
        "--spin",
        action="store_true",
        help="the emulator process and our loop's TPDO wait busy-poll (runtime.scheduling.poll_tpdos); use with --cpus",
    )
    ap.add_argument("--serve-emulator", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    loop_cpu, _, emu_cpu = args.cpus.partition(",")
    plumbing = Plumbing(args.socket, int(loop_cpu) if loop_cpu else None, int(emu_cpu) if emu_cpu else None)
    if args.serve_emulator:
        return serve_emulator(
            float(args.rates),
            args.duration,
            not args.no_realtime,
            not args.no_truth_frames,
            plumbing.socket,
            plumbing.emulator_cpu,
            plumbing.spin,
        )
    separate = args.emulator == "process"
    results: dict[str, Any] = {
        "duration_s": args.duration,
        "repeats": args.repeats,
        "emulator": args.emulator,
        "log_frames": not args.no_log_frames,
        "truth_frames": not args.no_truth_frames,
        "socket": plumbing.socket,
        "cpus": args.cpus or "unpinned",
        "spin": args.spin,
        "rates": {},
    }
    with tempfile.TemporaryDirectory() as tmp:
        for rate in (float(r) for r in args.rates.split(",")):
            cfg = bench_config(
                rate, args.duration, not args.no_realtime, not args.no_log_frames, not args.no_truth_frames
            )
            if plumbing.loop_cpu is not None or plumbing.spin:
                sched = {"cpu": plumbing.loop_cpu, "poll_tpdos": plumbing.spin}
                cfg = with_overrides(cfg, {"runtime": {"scheduling": sched}})
            ours, base = [], []
            for _ in range(args.repeats):  # interleaved, so both see the same machine load
                ours.append(run_ours(cfg, Path(tmp), separate, plumbing))
                base.append(run_baseline(cfg, separate, plumbing))
            results["rates"][str(int(rate))] = {"ours": median_of(ours), "baseline": median_of(base)}
    where = f"separate process, {plumbing.socket} socket" if separate else "in-process thread, virtual bus"
    print(f"loop benchmark: {args.duration:g} s per run, median of {args.repeats} repeats (emulator: {where})")
    cols = ("jit p50", "jit p99", "jit max", "lat p50", "lat p99", "lat max")
    print(f"{'rate':>6} {'loop':<9} " + " ".join(f"{c:>8}" for c in cols) + f" {'misses':>7}")
    for rate, r in results["rates"].items():
        for name in ("ours", "baseline"):
            m = r[name]
            print(
                f"{rate:>6} {name:<9} {m['jitter_p50_us']:8.0f} {m['jitter_p99_us']:8.0f} {m['jitter_max_us']:8.0f} "
                f"{m['latency_p50_us']:8.0f} {m['latency_p99_us']:8.0f} {m['latency_max_us']:8.0f} {m['misses']:7.0f}"
            )
        ratio = r["baseline"]["latency_p99_us"] / r["ours"]["latency_p99_us"]
        print(f"{rate:>6} p99 latency baseline/ours = {ratio:.2f}; all times in µs")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(results, indent=2))
    print(f"json: {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
