"""Loop jitter and SYNC→RPDO latency of `acrobot-hil run` beside an obvious baseline and the host's floor.

    .venv/bin/python bench/bench_loop.py                 # 500 Hz and 1 kHz, 5 s each, 3 repeats
    .venv/bin/python bench/bench_loop.py --duration 60 --repeats 1 --rates 1000   # the 60 s target run

Both loops drive the same emulator (``firmware_sim.Emulator``, wall clock), by default in a
separate process behind a Unix-domain socket (``loopback_bus.py``; ``--emulator thread`` puts it
on an in-process virtual bus instead).

* ours: the service's loop (absolute deadlines with clock_nanosleep, SCHED_FIFO/mlockall/
  frozen GC where permitted, raw frames through the Transport), with the MCAP recorder on.
* baseline, written the obvious way: the ``canopen`` library's ``Network`` with a TPDO
  subscription callback, ``time.sleep`` pacing, same controller, no recorder.
* floor: ``bench_floor.measure``, a loop that only sleeps to its deadlines, with our loop's
  real-time setup: what the host adds before any code runs.

All three are paced on the same absolute grid t0 + k·T, and both loops treat an overrun alike:
a wake-up more than a whole period late skips the lost slots, each a miss with its true
lateness (wake-up minus its deadline) and no latency sample. Lateness ("jitter") is wake-up
minus the slot's deadline; a miss is an RPDO sent after the next deadline, or a lost slot; the
floor's miss is a wake-up more than a period late. Repeats are interleaved (ours, baseline,
floor), so all see the same machine load; per rate the figures are medians over repeats, and
each loop's misses and p99 lateness and latency are also given as multiples of the floor's in
the same run (``vs_floor``; null where the floor is 0). Drive watchdogs are relaxed so a stall
of the machine shows up as misses instead of ending the run.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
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
from acrobot_hil.bus.cycle import layout_bound
from acrobot_hil.cia import CONTROLWORD, Command
from acrobot_hil.cia.scaling import DeviceUnits
from acrobot_hil.cli.common import with_overrides
from acrobot_hil.cli.emulator import builtin_emulator
from acrobot_hil.config import AcrobotConfig, load_config
from acrobot_hil.control import make_controller
from acrobot_hil.dynamics import JointState
from acrobot_hil.runtime.boot import Booter
from acrobot_hil.runtime.layout import BusLayout
from acrobot_hil.runtime.service import RunOptions, run_service
from acrobot_hil.runtime.stats import CycleStats

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
# Register the benchmark's loopback bus as a python-can interface, so `--interface loopback` works
# through the same open_transport/can.Bus path as socketcan or pcan.
can.interfaces.BACKENDS["loopback"] = ("loopback_bus", "LoopbackBus")
# The same link with wire time at bus.bitrate (both ends must use it: its frames carry their delivery time).
can.interfaces.BACKENDS["loopback-wire"] = ("loopback_bus", "WiredLoopbackBus")
can.util.VALID_INTERFACES = frozenset(can.util.VALID_INTERFACES | {"loopback", "loopback-wire"})  # type: ignore[attr-defined]

from bench_floor import measure as measure_floor  # noqa: E402 - needs the bench folder on sys.path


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

    def __init__(self, cfg: AcrobotConfig, plumbing: Plumbing, wire: bool = False) -> None:
        rate, duration = cfg.bus.cycle_rate, cfg.runtime.duration
        cmd = [sys.executable, __file__, "--serve-emulator", "--rates", str(rate), "--duration", str(duration)]
        cmd += ["--socket", plumbing.socket]
        if wire:  # the child's end of the link with wire time at bus.bitrate (WiredLoopbackBus)
            cmd += ["--serve-wire", str(cfg.bus.bitrate)]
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
        self.report: dict[str, float] = {}  # the child's last line "report k=v ...", if it gave one

    def close(self) -> None:
        try:
            rest, _ = self.proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rest, _ = self.proc.communicate(timeout=5)
        for line in (rest or "").splitlines():
            if line.startswith("report "):
                pairs = (kv.partition("=") for kv in line.split()[1:])
                self.report = {k: float(v) for k, _, v in pairs}


def serve_emulator(
    rate: float,
    duration: float,
    realtime: bool,
    truth_frames: bool,
    socket_kind: str,
    cpu: int | None,
    spin: bool,
    wire_bitrate: float | None = None,
) -> int:
    """Child side: one connection, the emulator on it, until the peer closes (or a hard time limit).
    ``wire_bitrate``: the link takes wire time at it (``WiredLoopbackBus``), as the parent's end must."""
    from loopback_bus import LoopbackBus, WiredLoopbackBus, listen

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
    bus = (
        LoopbackBus(channel="peer", sock=conn) if wire_bitrate is None else WiredLoopbackBus("peer", conn, wire_bitrate)
    )
    transport = CanTransport(bus)
    emu = Emulator(cfg, transport)
    deadline = time.monotonic() + duration + 60

    def report() -> None:
        # The emulator's reaction on the wired link (SYNC's end → its replies queued), for the parent.
        if isinstance(bus, WiredLoopbackBus):
            gaps = np.array(bus.reply_gaps_ns, dtype=float) / 1e3
            late = np.array(bus.late_ns, dtype=float) / 1e3
            p50, p99 = (float(np.percentile(gaps, q)) if gaps.size else math.nan for q in (50, 99))
            l50, l99 = (float(np.percentile(late, q)) if late.size else math.nan for q in (50, 99))
            print(
                f"report reply_gap_p50_us={p50} reply_gap_p99_us={p99} replies={gaps.size} "
                f"rx_late_p50_us={l50} rx_late_p99_us={l99}",
                flush=True,
            )

    try:
        if spin:
            # Firmware on its own core: poll the socket in a tight loop (no sleep in the kernel, so no
            # wake-up latency), with the idle work between polls as usual.
            while time.monotonic() < deadline:
                try:
                    emu.step(0.0)
                except TransportError:
                    break  # the peer closed: the run is over
            report()
            return 0
        emu.start()
        while emu.last_error is None and time.monotonic() < deadline:
            time.sleep(0.05)
        emu.stop()
        report()
        return 0
    finally:
        with contextlib.suppress(Exception):  # the peer may be gone already; nothing left to save
            transport.close()


def bench_config(
    rate: float, duration: float, realtime: bool, log_frames: bool = True, truth_frames: bool = True
) -> AcrobotConfig:
    cfg = load_config(REPO / "configs" / "paper.yaml")
    return with_overrides(
        cfg,
        {
            "bus": {"cycle_rate": rate, "sync_timeout_cycles": 65535, "heartbeat_consumer_ms": 10000},
            # A real drive sends no ground-truth frames; --no-truth-frames measures that bus.
            "emulator": {"clock": "wall", "truth_frames": truth_frames},
            "runtime": {
                "duration": duration,
                "pacing": "wall",
                # Boot is not measured: generous waits, so a busy machine slows it instead of failing it.
                "boot_timeout": 10.0,
                "sdo_timeout": 5.0,
                "state_timeout": 5.0,
                "tpdo_timeout_cycles": 65535,
                "max_consecutive_misses": 65535,
                "scheduling": {"realtime": realtime},
                "log_frames": log_frames,
            },
        },
    )


def summarise(jitter: np.ndarray, latency: np.ndarray, miss: np.ndarray, host: np.ndarray) -> dict[str, float]:
    """Percentiles in µs over slots. ``latency``/``host``: NaN where a slot has none (a lost slot; a
    cycle that lacked a TPDO); ``miss``: per slot, lost slots included."""
    latency_all, host_all = latency, host
    latency = latency[~np.isnan(latency)]
    host = host[~np.isnan(host)]

    def p(a: np.ndarray, q: float) -> float:
        return float(np.percentile(a, q)) * 1e6 if a.size else math.nan

    def mx(a: np.ndarray) -> float:
        return float(a.max()) * 1e6 if a.size else math.nan

    return {
        **miss_causes(jitter, latency_all, miss, host_all),
        "jitter_p50_us": p(jitter, 50),
        "jitter_p99_us": p(jitter, 99),
        "jitter_max_us": mx(jitter),
        "latency_p50_us": p(latency, 50),
        "latency_p99_us": p(latency, 99),
        "latency_max_us": mx(latency),
        "host_p50_us": p(host, 50),
        "host_p99_us": p(host, 99),
        "host_max_us": mx(host),
        "misses": float(int(miss.sum())),
        "lost": float(jitter.size - latency.size),
        "cycles": float(jitter.size),
    }


def miss_causes(jitter: np.ndarray, latency: np.ndarray, miss: np.ndarray, host: np.ndarray) -> dict[str, float]:
    """Each missed slot charged to the largest of the three parts of deadline → RPDO out: the wake-up's
    lateness (``jitter``: the host's timer and scheduler, what the floor measures), SYNC → last TPDO in
    (``latency − host``: the emulator's reply, its own wake-up included, and our receive) and the host share
    (last TPDO in → RPDO out: our work). A lost slot (no latency) is ``misses_lost``; a missed cycle that lacked
    a TPDO waited for it, so it is the reply's. Arrays per slot, as ``summarise`` takes them."""
    idx = np.flatnonzero(miss)
    lat, hst, jit = latency[idx], host[idx], jitter[idx]
    lost = np.isnan(lat)
    reply = np.where(np.isnan(hst), np.inf, lat - hst)
    own = np.where(np.isnan(hst), -np.inf, hst)
    parts = np.stack([jit, reply, own])[:, ~lost]
    which = np.argmax(parts, axis=0) if parts.size else np.zeros(0, dtype=int)
    return {
        "misses_wake": float(np.count_nonzero(which == 0)),
        "misses_reply": float(np.count_nonzero(which == 1)),
        "misses_host": float(np.count_nonzero(which == 2)),
        "misses_lost": float(np.count_nonzero(lost)),
    }


def run_phase_slots(stats: CycleStats, run_cycles: int) -> int:
    """How many recorded slots the balance phase spans: its ``run_cycles`` cycles plus the lost
    slots among them (a lost slot has no latency: NaN, or 0 where the loop still records it so)."""
    if run_cycles <= 0:
        return 0
    lat = stats.latency_s()
    done = np.cumsum(~(np.isnan(lat) | (lat == 0.0)))
    return min(int(np.searchsorted(done, run_cycles, side="left")) + 1, lat.size)


def run_ours(cfg: AcrobotConfig, out_dir: Path, separate: bool, plumbing: Plumbing) -> dict[str, float]:
    path = out_dir / f"ours-{uuid.uuid4().hex[:6]}.mcap"
    child = None
    opts = RunOptions(out=path, show_status=False, emulator_factory=builtin_emulator)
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
    n = run_phase_slots(st, out.result.run_cycles)  # the balance phase only, as for the baseline
    rec = out.recorder
    if rec is not None and rec.dropped:
        print(f"warning: the recorder dropped {rec.dropped} records", file=sys.stderr)
    return summarise(st.jitter_s()[:n], st.latency_s()[:n], st.miss_flags()[:n], st.host_s()[:n])


def run_ours_wire(cfg: AcrobotConfig, out_dir: Path) -> dict[str, float]:
    """Ours on the wire-time virtual bus (``acrobot-wire`` at ``bus.bitrate``, the built-in emulator in this
    process): every frame takes its bits on the wire, so SYNC→RPDO contains the wire time its bound counts
    and ``p99 − bound`` means something (the loopback socket of the other runs has no wire time)."""
    wired = with_overrides(cfg, {"bus": {"wire_time": True}})
    path = out_dir / f"ours-wire-{uuid.uuid4().hex[:6]}.mcap"
    out = run_service(
        wired, RunOptions(out=path, show_status=False, emulator_factory=builtin_emulator), echo=lambda _l: None
    )
    if out.result is None:
        raise SystemExit(f"our loop on the wire-time bus did not run: {out.message}")
    st = out.result.stats
    n = run_phase_slots(st, out.result.run_cycles)
    return summarise(st.jitter_s()[:n], st.latency_s()[:n], st.miss_flags()[:n], st.host_s()[:n])


def run_ours_proc_wire(cfg: AcrobotConfig, out_dir: Path, plumbing: Plumbing) -> dict[str, float]:
    """Ours with the emulator in its own process, over the loopback link with wire time at ``bus.bitrate``
    (``loopback-wire``: each frame is handed to the peer no earlier than the end of its EOF, queued behind
    the frames on the wire, a burst in arbitration order). Like for like with the wire-time bound, without
    the in-process run's GIL shared with the emulator."""
    assert cfg.bus.bitrate is not None
    path = out_dir / f"ours-proc-wire-{uuid.uuid4().hex[:6]}.mcap"
    child = EmulatorProcess(cfg, plumbing, wire=True)
    opts = RunOptions(out=path, show_status=False, interface="loopback-wire", channel=child.channel)
    try:
        out = run_service(cfg, opts, echo=lambda _l: None)
    finally:
        child.close()
    if out.result is None:
        raise SystemExit(f"our loop on the wired loopback link did not run: {out.message}")
    st = out.result.stats
    n = run_phase_slots(st, out.result.run_cycles)
    res = summarise(st.jitter_s()[:n], st.latency_s()[:n], st.miss_flags()[:n], st.host_s()[:n])
    # The emulator's own reaction (not ours, not the wire's), over the whole run, boot included.
    for key in ("reply_gap_p50_us", "reply_gap_p99_us", "rx_late_p50_us", "rx_late_p99_us"):
        res[f"emulator_{key}"] = child.report.get(key, math.nan)
    return res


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
    sc = DeviceUnits.from_bus(cfg.bus)
    ctrl = make_controller(cfg.controller.kind, cfg)
    values: dict[int, bytes] = {}
    got = threading.Event()
    wanted = {p.cob_id for p in layout.tpdos}
    t_in = [0]  # when the last TPDO of the cycle came in (canopen's notifier thread), ns

    def on_tpdo(can_id: int, data: bytearray, _timestamp: float) -> None:
        values[can_id] = bytes(data)
        if wanted <= values.keys():
            t_in[0] = time.monotonic_ns()
            got.set()

    for cob in wanted:
        network.subscribe(cob, on_tpdo)
    period = cfg.bus.cycle_period
    period_ns = round(period * 1e9)
    n = max(1, round(cfg.runtime.duration / period))  # cycles to run, as our loop's duration_cycles
    # Per slot on the grid (lost slots included, as in our loop's statistics); NaN: no sample.
    jitter: list[float] = []
    latency: list[float] = []
    host: list[float] = []
    miss: list[bool] = []
    hb_next = 0
    d1, d2, e1 = (p.cob_id for p in layout.tpdos)
    rpdo = layout.drive_rpdo1.cob_id
    # The obvious sleep (time.sleep), but to the same absolute grid t0 + k·T as our loop, with the
    # same overrun rule: a wake-up whole periods late skips those slots, each a miss.
    t0 = time.monotonic_ns() + period_ns
    k = 0
    for cycle in range(n):
        deadline = t0 + k * period_ns
        time.sleep(max(0.0, (deadline - time.monotonic_ns()) / 1e9))
        wake = time.monotonic_ns()
        late_slots = (wake - deadline) // period_ns
        for j in range(late_slots):
            jitter.append((wake - deadline - j * period_ns) / 1e9)
            latency.append(math.nan)
            host.append(math.nan)
            miss.append(True)
        k += late_slots
        deadline += late_slots * period_ns
        jitter.append((wake - deadline) / 1e9)
        values.clear()
        got.clear()
        t_sync = time.monotonic_ns()  # before the call, as in our loop: the frame leaves inside it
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
            tau = max(-cfg.limits.torque, min(cfg.limits.torque, ctrl.torque(state, cycle * period)))
        network.send_message(rpdo, struct.pack("<Hh", 0x000F, sc.torque_to_permille(tau)))
        t_rpdo = time.monotonic_ns()
        latency.append((t_rpdo - t_sync) / 1e9)
        host.append((t_rpdo - t_in[0]) / 1e9 if complete else math.nan)
        miss.append(t_rpdo > deadline + period_ns)
        if wake >= hb_next:
            network.send_message(0x700 + cfg.bus.controller_node_id, b"\x05")
            hb_next = wake + 100_000_000
        k += 1
    network.send_message(rpdo, struct.pack("<Hh", CONTROLWORD[Command.DISABLE_VOLTAGE], 0))
    network.sync.transmit()
    network.disconnect()
    bus.shutdown()
    if emu is not None:
        emu.stop()
        emu_t.close()
    if child is not None:
        child.close()
    return summarise(np.array(jitter), np.array(latency), np.array(miss, dtype=bool), np.array(host))


def median_of(runs: list[dict[str, float]]) -> dict[str, float]:
    """Per key, the median over repeats of the finite values (NaN where none is)."""
    out = {}
    for k in runs[0]:
        vals = [r[k] for r in runs if isinstance(r[k], int | float) and math.isfinite(r[k])]
        out[k] = statistics.median(vals) if vals else math.nan
    return out


def floor_summary(f: dict[str, Any]) -> dict[str, float]:
    """The floor's figures under the loops' names: lateness is their jitter, a miss a late wake-up;
    ``misses_with_work``: wake-ups too late for a cycle of our loop's median SYNC→RPDO (NaN if not asked)."""
    return {
        "lateness_p50_us": float(f["lateness_p50_us"]),
        "lateness_p99_us": float(f["lateness_p99_us"]),
        "lateness_max_us": float(f["lateness_max_us"]),
        "misses": float(f["misses"]),
        "misses_with_work": float(f.get("misses_with_work", math.nan)),
    }


def wire_bound(
    cfg: AcrobotConfig,
    ours: dict[str, float],
    base: dict[str, float],
    wired: dict[str, float] | None = None,
    proc_wired: dict[str, float] | None = None,
) -> dict[str, float | None]:
    """SYNC→RPDO beside its wire-time lower bound at ``bus.bitrate`` (acrobot_hil/bus/cycle.py): SYNC and
    every TPDO on the wire before the RPDO can be queued, no stuff bits. Each loop's p99 minus the bound
    is what the host adds on top of the wire (the target: within 50 µs at 1 Mbit/s). The benchmark's
    own bus (the loopback socket, or the in-process bus) may carry frames faster than a real one does;
    the bound is the wire's, whatever the bus under test. ``wired``: ours on the wire-time bus
    (``run_ours_wire``), whose SYNC→RPDO contains the wire time; its ``ours_wire_*`` keys. ``proc_wired``: ours
    with the emulator in its own process over the loopback link with wire time (``run_ours_proc_wire``),
    the like-for-like run; its ``ours_proc_wire_*`` keys.

    Which bound: ``sync_to_rpdo_bound_us`` leaves the RPDO's own bits out (cycle.py's ``before_rpdo_s``), since
    the loop's SYNC→RPDO ends when the RPDO is queued, not when the drive has it; the issue's bound with the
    RPDO in is ``rpdo_at_drive_bound_us`` (``total_s``), RPDO bits more."""
    if cfg.bus.bitrate is None:
        return {"bitrate": None, "sync_to_rpdo_bound_us": None, "rpdo_at_drive_bound_us": None}
    bound = layout_bound(BusLayout.from_config(cfg.bus))
    lo = bound.before_rpdo_s * 1e6
    out: dict[str, float | None] = {
        "bitrate": float(cfg.bus.bitrate),
        "sync_to_rpdo_bound_us": lo,
        "rpdo_at_drive_bound_us": bound.total_s * 1e6,
        "ours_latency_p99_over_bound_us": ours["latency_p99_us"] - lo,
        "baseline_latency_p99_over_bound_us": base["latency_p99_us"] - lo,
    }
    if wired is not None:
        out["ours_wire_latency_p50_us"] = wired["latency_p50_us"]
        out["ours_wire_latency_p99_us"] = wired["latency_p99_us"]
        out["ours_wire_latency_p99_over_bound_us"] = wired["latency_p99_us"] - lo
        out["ours_wire_host_p99_us"] = wired["host_p99_us"]
        out["ours_wire_misses"] = wired["misses"]
    if proc_wired is not None:
        out["ours_proc_wire_latency_p50_us"] = proc_wired["latency_p50_us"]
        out["ours_proc_wire_latency_p99_us"] = proc_wired["latency_p99_us"]
        out["ours_proc_wire_latency_p99_over_bound_us"] = proc_wired["latency_p99_us"] - lo
        out["ours_proc_wire_latency_p99_over_rpdo_bound_us"] = proc_wired["latency_p99_us"] - bound.total_s * 1e6
        out["ours_proc_wire_host_p99_us"] = proc_wired["host_p99_us"]
        out["ours_proc_wire_misses"] = proc_wired["misses"]
        out["ours_proc_wire_emulator_reply_gap_p50_us"] = proc_wired.get("emulator_reply_gap_p50_us", math.nan)
        out["ours_proc_wire_emulator_reply_gap_p99_us"] = proc_wired.get("emulator_reply_gap_p99_us", math.nan)
        # How late the emulator's end handed frames out after their wire end (the hold's own cost).
        out["ours_proc_wire_emulator_rx_late_p50_us"] = proc_wired.get("emulator_rx_late_p50_us", math.nan)
        out["ours_proc_wire_emulator_rx_late_p99_us"] = proc_wired.get("emulator_rx_late_p99_us", math.nan)
    return out


def multiple(value: float, floor: float) -> float | None:
    """``value`` as a multiple of the floor's; None (n/a) where the floor is 0 or either is not finite."""
    if not (math.isfinite(value) and math.isfinite(floor)) or floor == 0:
        return None
    return value / floor


def vs_floor(loop: dict[str, float], floor: dict[str, float]) -> dict[str, float | None]:
    return {
        "misses_x_floor": multiple(loop["misses"], floor["misses"]),
        "lateness_p99_x_floor": multiple(loop["jitter_p99_us"], floor["lateness_p99_us"]),
        "latency_p99_x_floor": multiple(loop["latency_p99_us"], floor["lateness_p99_us"]),
    }


LABELS = {
    "jitter": ("wake-up lateness", "µs"),
    "latency": ("SYNC→RPDO latency", "µs"),
    "host": ("last TPDO in→RPDO out (the controller host's share)", "µs"),
}
BASELINE = "canopen Network + PDO callback + time.sleep, same grid"
FLOOR = "host floor (bench_floor loop, same run)"


def table_rows(result: dict[str, Any]) -> list[dict[str, Any]]:
    """Rows for run_all: ours beside the baseline, then each loop beside the floor.

    ratio = reference ÷ value as everywhere in results.md: against the baseline above 1 means ours
    is better; against the floor it is at most about 1 (1 = as good as the host allows)."""
    rows: list[dict[str, Any]] = []
    for rate, r in result["rates"].items():
        ours, base, floor = r["ours"], r["baseline"], r.get("floor")
        for kind, (label, unit) in LABELS.items():
            for stat in ("p50", "p99", "max"):
                key = f"{kind}_{stat}_us"
                rows.append(_row(f"{rate} Hz loop, {label} {stat}", ours[key], unit, BASELINE, base[key]))
        rows.append(_row(f"{rate} Hz loop, deadline misses", ours["misses"], "", BASELINE, base["misses"]))
        wire = r.get("wire") or {}
        if wire.get("sync_to_rpdo_bound_us") is not None:
            rows.append(
                _row(
                    f"{rate} Hz loop (ours), SYNC→RPDO p99",
                    ours["latency_p99_us"],
                    "µs",
                    f"wire-time lower bound at {wire['bitrate']:g} bit/s",
                    wire["sync_to_rpdo_bound_us"],
                )
            )
        if wire.get("ours_wire_latency_p99_us") is not None:
            rows.append(
                _row(
                    f"{rate} Hz loop (ours on the wire-time bus, acrobot-wire), SYNC→RPDO p99",
                    wire["ours_wire_latency_p99_us"],
                    "µs",
                    f"wire-time lower bound at {wire['bitrate']:g} bit/s (RPDO bits not in it)",
                    wire["sync_to_rpdo_bound_us"],
                )
            )
        if wire.get("ours_proc_wire_latency_p99_us") is not None:
            rows.append(
                _row(
                    f"{rate} Hz loop (ours, emulator process, loopback link with wire time), SYNC→RPDO p99",
                    wire["ours_proc_wire_latency_p99_us"],
                    "µs",
                    f"wire-time lower bound at {wire['bitrate']:g} bit/s (RPDO bits not in it)",
                    wire["sync_to_rpdo_bound_us"],
                )
            )
        if floor is None:
            continue
        for name, loop in (("ours", ours), ("baseline", base)):
            rows.append(
                _row(
                    f"{rate} Hz loop ({name}), wake-up lateness p99",
                    loop["jitter_p99_us"],
                    "µs",
                    FLOOR,
                    floor["lateness_p99_us"],
                )
            )
            rows.append(_row(f"{rate} Hz loop ({name}), deadline misses", loop["misses"], "", FLOOR, floor["misses"]))
    return rows


def _row(metric: str, value: float, unit: str, baseline: str, base: float) -> dict[str, Any]:
    ratio = multiple(base, value)
    return {
        "metric": metric,
        "value": value,
        "unit": unit,
        "baseline": baseline,
        "baseline_value": base,
        "ratio": ratio,
    }


def _json_safe(v: Any) -> Any:
    """NaN/inf are not JSON: written as null (n/a)."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _json_safe(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_json_safe(x) for x in v]
    return v


def parse_rates(text: str) -> list[float]:
    rates = []
    for part in text.split(","):
        try:
            r = float(part)
        except ValueError:
            raise ValueError(f"--rates: {part!r} is not a number") from None
        if not 1.0 <= r <= 10000.0:  # NaN fails too
            raise ValueError(f"--rates: {part!r} must be in [1, 10000] Hz")
        rates.append(r)
    return rates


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
    ap.add_argument(
        "--no-wire", action="store_true", help="skip the run of ours on the wire-time bus (acrobot-wire, in-process)"
    )
    ap.add_argument(
        "--no-proc-wire",
        action="store_true",
        help="skip the run of ours with the emulator process over the loopback link with wire time",
    )
    ap.add_argument("--serve-emulator", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--serve-wire", type=float, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    try:
        loop_cpu, _, emu_cpu = args.cpus.partition(",")
        try:
            cpus = (int(loop_cpu) if loop_cpu else None, int(emu_cpu) if emu_cpu else None)
        except ValueError:
            raise ValueError(f"--cpus: {args.cpus!r} must be LOOP,EMULATOR CPU numbers, e.g. 0,1") from None
        if any(c is not None and not 0 <= c < (os.cpu_count() or 1) for c in cpus):
            raise ValueError(f"--cpus: {args.cpus!r}: this machine has CPUs 0 to {(os.cpu_count() or 1) - 1}")
        plumbing = Plumbing(args.socket, *cpus)
        rates = parse_rates(args.rates)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if not (0 < args.duration <= 3600 and 1 <= args.repeats <= 100):
        print("error: --duration must be in (0, 3600] s and --repeats in [1, 100]", file=sys.stderr)
        return 2
    if args.serve_emulator:
        return serve_emulator(
            rates[0],
            args.duration,
            not args.no_realtime,
            not args.no_truth_frames,
            plumbing.socket,
            plumbing.emulator_cpu,
            plumbing.spin,
            args.serve_wire,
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
        for rate in rates:
            cfg = bench_config(
                rate, args.duration, not args.no_realtime, not args.no_log_frames, not args.no_truth_frames
            )
            if plumbing.loop_cpu is not None or plumbing.spin:
                pin = {"cpu": plumbing.loop_cpu, "poll_tpdos": plumbing.spin}
                cfg = with_overrides(cfg, {"runtime": {"scheduling": pin}})
            ours, base, floor, wired, proc_wired = [], [], [], [], []
            sched = cfg.runtime.scheduling
            with_wire = not args.no_wire and cfg.bus.bitrate is not None
            # Needs the emulator process (--emulator process): the wired link is the loopback socket's.
            with_proc_wire = not args.no_proc_wire and separate and cfg.bus.bitrate is not None
            for _ in range(args.repeats):  # interleaved, so all see the same machine load
                ours.append(run_ours(cfg, Path(tmp), separate, plumbing))
                base.append(run_baseline(cfg, separate, plumbing))
                # The floor charged with our cycle's work (this repeat's median SYNC→RPDO) as well as bare.
                work = ours[-1]["latency_p50_us"] / 1e6 if math.isfinite(ours[-1]["latency_p50_us"]) else None
                floor.append(floor_summary(measure_floor(args.duration, rate, sched.cpu, sched, work_s=work)))
                if with_wire:
                    wired.append(run_ours_wire(cfg, Path(tmp)))
                if with_proc_wire:
                    proc_wired.append(run_ours_proc_wire(cfg, Path(tmp), plumbing))
            r: dict[str, Any] = {"ours": median_of(ours), "baseline": median_of(base), "floor": median_of(floor)}
            r["vs_floor"] = {"ours": vs_floor(r["ours"], r["floor"]), "baseline": vs_floor(r["baseline"], r["floor"])}
            # Like for like: ours against the floor's wake-ups too late for a cycle as long as ours (median
            # SYNC→RPDO); the plain ``misses_x_floor`` charges the floor no work at all.
            r["vs_floor_with_work"] = {
                "ours_misses_x_floor": multiple(r["ours"]["misses"], r["floor"]["misses_with_work"])
            }
            r["wire"] = wire_bound(
                cfg,
                r["ours"],
                r["baseline"],
                median_of(wired) if wired else None,
                median_of(proc_wired) if proc_wired else None,
            )
            results["rates"][f"{rate:g}"] = r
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
        f = r["floor"]
        print(
            f"{rate:>6} {'floor':<9} {f['lateness_p50_us']:8.0f} {f['lateness_p99_us']:8.0f} "
            f"{f['lateness_max_us']:8.0f} {'':>8} {'':>8} {'':>8} {f['misses']:7.0f}"
        )
        w = r["wire"]
        if w["sync_to_rpdo_bound_us"] is not None:
            print(
                f"{rate:>6} SYNC→RPDO wire-time bound {w['sync_to_rpdo_bound_us']:.0f} µs at {w['bitrate']:g} bit/s: "
                f"p99 over it ours {w['ours_latency_p99_over_bound_us']:.0f} µs, "
                f"baseline {w['baseline_latency_p99_over_bound_us']:.0f} µs (their bus has no wire time); "
                f"with the RPDO {w['rpdo_at_drive_bound_us']:.0f} µs"
            )
        if w.get("ours_wire_latency_p99_us") is not None:
            print(
                f"{rate:>6} ours on the wire-time bus (acrobot-wire, in-process emulator): SYNC→RPDO p50 "
                f"{w['ours_wire_latency_p50_us']:.0f} / p99 {w['ours_wire_latency_p99_us']:.0f} µs, "
                f"p99 − bound {w['ours_wire_latency_p99_over_bound_us']:.0f} µs, host p99 "
                f"{w['ours_wire_host_p99_us']:.0f} µs, misses {w['ours_wire_misses']:.0f}"
            )
        if w.get("ours_proc_wire_latency_p99_us") is not None:
            print(
                f"{rate:>6} ours, emulator process over the loopback link with wire time: SYNC→RPDO p50 "
                f"{w['ours_proc_wire_latency_p50_us']:.0f} / p99 {w['ours_proc_wire_latency_p99_us']:.0f} µs, "
                f"p99 − bound {w['ours_proc_wire_latency_p99_over_bound_us']:.0f} µs "
                f"(− bound with the RPDO {w['ours_proc_wire_latency_p99_over_rpdo_bound_us']:.0f} µs), host p99 "
                f"{w['ours_proc_wire_host_p99_us']:.0f} µs, misses {w['ours_proc_wire_misses']:.0f}; the emulator's "
                f"reply gap (SYNC's end → its TPDOs queued) p50 {w['ours_proc_wire_emulator_reply_gap_p50_us']:.0f} / "
                f"p99 {w['ours_proc_wire_emulator_reply_gap_p99_us']:.0f} µs, its frames handed out after their wire "
                f"end p50 {w['ours_proc_wire_emulator_rx_late_p50_us']:.1f} / "
                f"p99 {w['ours_proc_wire_emulator_rx_late_p99_us']:.1f} µs"
            )
        for name in ("ours", "baseline"):
            v = r["vs_floor"][name]
            print(
                f"{rate:>6} {name} vs floor: misses ×{_fmt_x(v['misses_x_floor'])}, "
                f"p99 lateness ×{_fmt_x(v['lateness_p99_x_floor'])}, p99 latency ×{_fmt_x(v['latency_p99_x_floor'])}"
            )
        print(
            f"{rate:>6} ours vs the floor charged with our median SYNC→RPDO: floor misses "
            f"{f['misses_with_work']:.0f}, ours ×{_fmt_x(r['vs_floor_with_work']['ours_misses_x_floor'])}"
        )
        o = r["ours"]
        print(
            f"{rate:>6} ours' misses by their largest part: wake-up {o['misses_wake']:.0f}, SYNC→last TPDO "
            f"{o['misses_reply']:.0f}, host share {o['misses_host']:.0f}, lost slots {o['misses_lost']:.0f}"
        )
    print("all times in µs; × = multiple of the floor's figure in the same run (n/a: the floor's is 0)")
    results["rows"] = table_rows(results)
    where_note = f"separate process, {plumbing.socket} socket" if separate else "in-process thread, virtual bus"
    results["notes"] = [
        f"{args.duration:g} s per run, median of {args.repeats} interleaved repeats (ours, baseline, floor); "
        f"emulator: {where_note}; cpus {args.cpus or 'unpinned'}; spin {args.spin}",
        "all three paced on the same absolute grid; lost slots count as misses with their true lateness",
    ]
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(_json_safe(results), indent=2))
    print(f"json: {args.json}")
    return 0


def _fmt_x(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.2f}"


if __name__ == "__main__":
    sys.exit(main())
