"""Run-time monitors on the bus: torque tracking, foreign SDO writes, and a stall past the miss limit.

Each runs the real service against the built-in emulator (lockstep plant) and checks the trip,
the exit code and that the emulated drive ends with its torque off.
"""

from __future__ import annotations

import struct
import threading
import time
from pathlib import Path
from typing import Any

import can
import numpy as np
from rt_helpers import paper_config, run
from test_boot import Capture

from acrobot_hil.bus import Transport
from acrobot_hil.bus.wirebus import WireBus
from acrobot_hil.cia import Obj, State
from acrobot_hil.cia.sdo import download_expedited
from acrobot_hil.runtime.scheduling import sleep_until
from acrobot_hil.runtime.service import EXIT_OK, EXIT_SAFETY
from firmware_sim.emulator import Emulator


def _kinds(logs: Any) -> list[str]:
    return [m["kind"] for _, m in logs["/safety/events"]]


def _torque_off(cap: Capture) -> Emulator:
    emu = cap.emulator
    assert emu is not None
    assert emu.motor.torque == 0.0
    assert emu.drive.state in (State.SWITCH_ON_DISABLED, State.FAULT)
    return emu


# --- commanded vs measured torque ------------------------------------------------------------------------


def test_drive_that_delivers_no_torque_trips_tracking(tmp_path: Path) -> None:
    # 0x6072 = 0: the drive clamps every command to 0 N·m while the law asks for tens to hundreds.
    cap = Capture()
    cfg = paper_config(bus={"max_torque_permille": 0}, runtime={"duration": 3.0})
    out, logs = run(cfg, tmp_path / "run.mcap", emulator_factory=cap)
    assert out.exit_code == EXIT_SAFETY, out.message
    assert out.result is not None and out.result.trip is not None
    assert out.result.trip.kind == "torque_tracking", out.result.trip
    # Long before the falling links reach the envelope (cycle ~486 without the monitor).
    assert out.result.trip.cycle < 300
    assert "torque_off" in _kinds(logs)
    # The raw log shows what the monitor saw: commands far from zero, a drive reporting zero.
    commands = [m["tau_a"] for _, m in logs["/acrobot/command"]]
    actual = [m["torque_actual"] for _, m in logs["/drive/status"]]
    trip = out.result.trip.cycle
    assert max(abs(c) for c in commands[:trip]) > 50.0 and max(abs(a) for a in actual[:trip]) == 0.0
    _torque_off(cap)


def test_current_limited_drive_trips_tracking(tmp_path: Path) -> None:
    cap = Capture()
    cfg = paper_config(emulator={"motor": {"current_limit": 1.0}}, runtime={"duration": 3.0})
    out, _ = run(cfg, tmp_path / "run.mcap", emulator_factory=cap)
    assert out.exit_code == EXIT_SAFETY, out.message
    assert out.result is not None and out.result.trip is not None
    assert out.result.trip.kind == "torque_tracking", out.result.trip
    _torque_off(cap)


def test_saturated_torque_actual_trips_at_once(tmp_path: Path) -> None:
    # From t = 0.3 s the drive reports 0x6077 = -32768 (-3276.8 N·m at 100 N·m rated): a sentinel.
    cap = Capture()
    cfg = paper_config(emulator={"faults": {"torque_actual_at": 0.3, "torque_actual_raw": -32768}})
    out, logs = run(cfg, tmp_path / "run.mcap", emulator_factory=cap)
    assert out.exit_code == EXIT_SAFETY, out.message
    assert out.result is not None and out.result.trip is not None
    assert out.result.trip.kind == "torque_tracking" and "sentinel" in out.result.trip.reason
    assert abs(out.result.trip.cycle - 300) <= 2  # no hold time for an impossible value
    assert any(m["torque_actual"] == -3276.8 for _, m in logs["/drive/status"])
    _torque_off(cap)


def test_lagging_current_loop_does_not_trip(tmp_path: Path) -> None:
    # A 2 ms current loop: the measured torque trails every change (the first command, a step from 0 to
    # ~33 N·m, by more than the tight 2 N·m tolerance for several cycles); the hold time rides it out.
    cap = Capture()
    cfg = paper_config(
        emulator={"motor": {"torque_time_constant": 0.002}},
        limits={"torque_tracking_tolerance": 2.0},
        runtime={"duration": 1.0},
    )
    out, logs = run(cfg, tmp_path / "run.mcap", emulator_factory=cap)
    assert out.exit_code == EXIT_OK, out.message
    assert "torque_tracking" not in _kinds(logs)
    # ...and the comparison had something to compare: the lag is visible in the raw log.
    commands = np.array([m["tau_a"] for _, m in logs["/acrobot/command"]])
    actual = np.array([m["torque_actual"] for _, m in logs["/drive/status"]])
    n = min(len(commands), len(actual)) - 2
    assert np.max(np.abs(actual[2 : n + 2] - commands[:n])) > 2.0


# --- foreign SDO writes ----------------------------------------------------------------------------------


class ForeignWriter(Capture):
    """The built-in emulator, plus a second client on the same virtual bus that writes 0x6072 over SDO
    once the loop has sent ``after`` RPDOs (so the write lands mid-run, not during boot)."""

    def __init__(self, value: int, after: int = 100) -> None:
        super().__init__()
        self.value, self.after = value, after
        self.sent = threading.Event()
        self._thread: threading.Thread | None = None

    def __call__(self, cfg: Any, transport: Transport, on_truth: Any) -> Emulator:
        emu = super().__call__(cfg, transport, on_truth)
        channel = transport.bus.channel_id  # type: ignore[attr-defined]
        rpdo = 0x200 + cfg.bus.drive_node_id
        sdo = 0x600 + cfg.bus.drive_node_id
        frame = download_expedited(Obj.MAX_TORQUE, 0, struct.pack("<H", self.value))

        def writer() -> None:
            # The same kind of bus as the emulator's: acrobot-wire (bus.wire_time), else python-can's virtual.
            wired = isinstance(transport.bus, WireBus)  # type: ignore[attr-defined]
            bus = can.Bus(interface="acrobot-wire" if wired else "virtual", channel=channel, bitrate=cfg.bus.bitrate)
            try:
                seen, deadline = 0, time.monotonic() + 60.0
                while seen < self.after and time.monotonic() < deadline:
                    msg = bus.recv(0.1)
                    if msg is not None and msg.arbitration_id == rpdo:
                        seen += 1
                if seen >= self.after:
                    bus.send(can.Message(arbitration_id=sdo, data=frame, is_extended_id=False))
                    self.sent.set()
            finally:
                bus.shutdown()

        self._thread = threading.Thread(target=writer, name="foreign-sdo", daemon=True)
        self._thread.start()
        return emu

    def join(self) -> None:
        if self._thread is not None:
            self._thread.join(timeout=60.0)


def test_foreign_write_to_max_torque_trips(tmp_path: Path) -> None:
    # Someone raises 0x6072 past the configured 5000 ‰: the host's own clamp still holds, so without
    # the guard the run would end cleanly with the drive's limit silently gone.
    cap = ForeignWriter(value=10000)
    # A long run: the writer thread may fall behind the lockstep loop on a busy machine; the trip ends it.
    out, logs = run(paper_config(runtime={"duration": 5.0}), tmp_path / "run.mcap", emulator_factory=cap)
    cap.join()
    assert cap.sent.is_set()
    assert out.exit_code == EXIT_SAFETY, out.message
    assert out.result is not None and out.result.trip is not None
    trip = out.result.trip
    assert trip.kind == "foreign_sdo" and "0x6072:00" in trip.reason, trip
    assert trip.cycle >= 100  # not before the write: the writer waited for 100 RPDOs
    assert out.result.run_cycles == trip.cycle < 5000  # the trip ended the balance phase at once
    events = [m for _, m in logs["/safety/events"] if m["kind"] == "foreign_sdo"]
    assert len(events) == 1 and events[0]["trip"] is True
    emu = _torque_off(cap)
    assert emu.drive.store.get_int(Obj.MAX_TORQUE) == 10000  # the write was real: the drive took it


# --- a stall longer than the miss limit ------------------------------------------------------------------


class StallClock:
    """The monotonic clock, jumped forward by ``stall_ns`` after the ``after``-th sleep: the loop wakes as
    if the process had been frozen that long, without anyone sleeping for it."""

    def __init__(self, after: int, stall_ns: int) -> None:
        self.after, self.stall_ns = after, stall_ns
        self.offset = 0
        self.sleeps = 0

    def now_ns(self) -> int:
        return time.monotonic_ns() + self.offset

    def sleep_until(self, deadline_ns: int, spin_ns: int) -> None:
        sleep_until(deadline_ns - self.offset, spin_ns)
        self.sleeps += 1
        if self.sleeps == self.after:
            self.offset += self.stall_ns


def test_stall_longer_than_the_miss_limit_stops_the_run(tmp_path: Path) -> None:
    # Wall-clock pacing at 100 Hz: a false trip would need a real 0.5 s freeze (50 slots), and the
    # lockstep plant only moves per SYNC, so the 80 lost slots cost it nothing. A 1 ms plant step and
    # a long TPDO wait keep the emulator's per-SYNC work well inside a period on a busy machine.
    period = 0.01
    lost = 80
    clock = StallClock(after=20, stall_ns=round(lost * period * 1e9))
    cap = Capture()
    cfg = paper_config(
        bus={"cycle_rate": 1.0 / period},
        controller={"kind": "none"},
        emulator={"step": 1e-3},
        runtime={
            "pacing": "wall",
            "duration": 0.4,
            "max_consecutive_misses": 50,
            "tpdo_wait": 0.9,
            "tpdo_timeout_cycles": 10,
        },
    )
    out, logs = run(cfg, tmp_path / "run.mcap", emulator_factory=cap, clock=clock)
    assert out.exit_code == EXIT_SAFETY, out.message
    assert out.result is not None and out.result.trip is not None
    trip = out.result.trip
    assert trip.kind == "deadline_miss" and trip.cycle == 19, trip
    assert out.result.stop_reason == "deadline_miss"
    assert out.result.phases[0][0] == "torque_off"
    kinds = _kinds(logs)
    assert kinds.count("deadline_miss") == 1 and kinds.index("deadline_miss") < kinds.index("torque_off")
    # The statistics carry the stall as it was: 80 lost slots (more if the busy host overslept a real
    # period besides), each with its true lateness and no latency sample.
    stats = out.result.stats
    assert stats.lost >= lost
    jitter, latency = stats.jitter_s(), stats.latency_s()
    assert int(np.isnan(latency).sum()) == stats.lost
    assert float(jitter.max()) >= lost * period  # the first lost slot's deadline was 80 periods ago
    summary = stats.summary()
    assert summary.lost == stats.lost and summary.misses >= stats.lost
    assert summary.jitter.max == float(jitter.max())
    _torque_off(cap)
