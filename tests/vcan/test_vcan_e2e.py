"""End to end over a real vcan: `firmware-sim` and `acrobot-hil run` as separate processes, in lockstep.

The bus is also recorded by python-can's own logger (candump `.log` format), independently of both
programs, and that capture is the reference the MCAP log and the drive's reactions are checked against.
"""

from __future__ import annotations

import json
import math
import os
import signal
import struct
import subprocess
import time
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

import can
import pytest
from mcap.reader import make_reader
from vcan_support import (
    CAPTURE_READY,
    EMULATOR_READY,
    RATE_HZ,
    SLOW,
    STARTUP_TIMEOUT,
    Procs,
    console_script,
    controller_argv,
    read_capture,
    relaxed_timing,
    start_capture,
    start_emulator,
    write_config,
)

# Each wait below has its own, shorter deadline; this only backs them up (the VM is slow).
pytestmark = [pytest.mark.vcan, pytest.mark.slow, pytest.mark.timeout(240 + 480 * (SLOW > 1))]

DRIVE, ENCODER, CONTROLLER = 2, 3, 1  # node ids of configs/paper.yaml (bus defaults)
SYNC = 0x080
EMCY_DRIVE = 0x080 + DRIVE
TPDO1_DRIVE = 0x180 + DRIVE
RPDO1_DRIVE = 0x200 + DRIVE
TRUTH_ANGLES, TRUTH_TAU = 0x7A0, 0x7A2
SENTINEL = 0x7FD  # not a CANopen COB-ID any node here uses: marks the end of a capture
DURATION = 3.0  # s of plant time (lockstep: independent of how slow the machine is)
RUN_TIMEOUT = 90.0 * SLOW
FIG3 = (math.radians(10.0), math.radians(-35.0))


def _flush_capture(channel: str, capture: Path, timeout: float) -> None:
    """Make sure the logger has written everything up to now.

    can.logger buffers its file; frames sent after the traffic of interest push that traffic out,
    and seeing the sentinel in the file proves the logger has read its socket up to there.
    """
    deadline = time.monotonic() + timeout
    with can.Bus(interface="socketcan", channel=channel) as bus:
        while time.monotonic() < deadline:
            for i in range(64):
                bus.send(can.Message(arbitration_id=SENTINEL, is_extended_id=False, data=struct.pack("<H", i)))
            time.sleep(0.25)
            if capture.exists() and f"{SENTINEL:03X}#" in capture.read_text(errors="replace"):
                return
    raise AssertionError(f"the capture never showed the sentinel frame within {timeout:.0f} s")


def _mcap_messages(path: Path, topic: str) -> list[dict[str, object]]:
    with path.open("rb") as fh:
        return [json.loads(m.data) for _, _, m in make_reader(fh).iter_messages(topics=[topic])]


def _by_id(frames: Sequence[tuple[int, bytes]]) -> dict[int, list[bytes]]:
    out: dict[int, list[bytes]] = defaultdict(list)
    for cob, data in frames:
        out[cob].append(data)
    return out


def _is_contiguous_run(part: list[bytes], whole: list[bytes]) -> bool:
    n = len(part)
    return any(whole[i : i + n] == part for i in range(len(whole) - n + 1))


def _statusword_state(sw: int) -> str:
    """CiA 402 statusword decode (table of the standard, written out here to stay independent)."""
    if sw & 0x4F == 0x08:
        return "fault"
    if sw & 0x4F == 0x0F:
        return "fault_reaction_active"
    if sw & 0x4F == 0x40:
        return "switch_on_disabled"
    if sw & 0x6F == 0x27:
        return "operation_enabled"
    if sw & 0x6F == 0x07:
        return "quick_stop_active"
    if sw & 0x6F == 0x23:
        return "switched_on"
    if sw & 0x6F == 0x21:
        return "ready_to_switch_on"
    return f"other(0x{sw:04x})"


def test_lockstep_balance_log_audit_and_capture(vcan_channel: str, tmp_path: Path) -> None:
    cfg = write_config(tmp_path / "vcan.yaml", relaxed_timing())
    capture, log = tmp_path / "capture.log", tmp_path / "run.mcap"
    procs = Procs(tmp_path)
    try:
        logger = start_capture(procs, vcan_channel, capture)
        logger.wait_for(CAPTURE_READY, STARTUP_TIMEOUT)
        procs.mark("capture ready")
        # Emulator and controller start together, as when the rig powers up with the service: the
        # controller's NMT reset, or else the emulator's own boot-up, gets its boot going.
        emulator = start_emulator(procs, vcan_channel, cfg)
        controller = procs.start("acrobot-hil-run", controller_argv(vcan_channel, cfg, log, DURATION))
        rc = controller.wait(STARTUP_TIMEOUT + RUN_TIMEOUT)
        procs.mark("controller exited")
        assert rc == 0, controller.text()
        assert EMULATOR_READY in emulator.text()
        _flush_capture(vcan_channel, capture, 60.0 * SLOW)
        assert logger.interrupt(30.0 * SLOW) == 0, logger.text()
        assert emulator.interrupt(30.0 * SLOW) == 0, emulator.text()
        procs.mark("capture closed")
    finally:
        procs.close()

    # The log exists and the audit passes on it.
    assert log.stat().st_size > 0
    audit = subprocess.run(
        [console_script("acrobot-hil"), "audit", str(log)], capture_output=True, text=True, timeout=300 * SLOW
    )
    procs.mark("audit done")
    assert audit.returncode == 0, audit.stdout + audit.stderr

    bus = [m for m in read_capture(capture) if m.arbitration_id != SENTINEL]
    frames = [(m.arbitration_id, bytes(m.data)) for m in bus]
    cycles = sum(1 for cob, _ in frames if cob == SYNC)
    assert cycles >= DURATION * RATE_HZ, f"only {cycles} SYNCs on the bus for {DURATION} s at {RATE_HZ:g} Hz"

    # Balanced from Fig. 3 (10°, -35°), judged on the emulator's ground truth as captured from the bus.
    truth = [struct.unpack("<ff", d) for cob, d in frames if cob == TRUTH_ANGLES]
    assert truth[0] == pytest.approx(FIG3, abs=1e-6)
    worst_p = max(abs(tp) for tp, _ in truth)
    assert worst_p < math.radians(15.0), f"passive link swung to {math.degrees(worst_p):.1f}°"
    tail = truth[-round(0.1 * RATE_HZ) :]
    # Converging: the last 0.1 s sits within a quarter of the initial deviation of each joint.
    assert max(abs(tp) for tp, _ in tail) < abs(FIG3[0]) / 4
    assert max(abs(ta) for _, ta in tail) < abs(FIG3[1]) / 4

    # The MCAP's raw frames are the bus as captured, over the run window: everything up to the
    # last SYNC of the run. Frames after it (the final TPDOs and truth frames, the NMT stop) may
    # leave after the controller closed its log. Heartbeats run on their own timers before and
    # after the log is open, so they must be one contiguous run of the capture; every other COB-ID
    # (NMT, SDO, SYNC, PDOs, EMCY, truth) must match the capture frame for frame, in order.
    logged = [
        (int(str(f["arbitration_id"])), bytes.fromhex(str(f["data"])))
        for f in _mcap_messages(log, "/can/frames")
        if not f["is_extended"]
    ]
    assert logged, "no /can/frames in the log"
    last_sync = max(i for i, (cob, _) in enumerate(frames) if cob == SYNC)
    window = _by_id(frames[: last_sync + 1])
    want, have = _by_id(frames), _by_id(logged)
    assert set(have) <= set(want), f"ids logged but never on the bus: {sorted(set(have) - set(want))}"
    for cob in sorted(want):
        got = have.get(cob, [])
        if 0x701 <= cob <= 0x77F:
            assert _is_contiguous_run(got, want[cob]), f"heartbeat 0x{cob:03X} differs from the capture"
            continue
        assert got == want[cob][: len(got)], f"0x{cob:03X}: logged frames differ from the captured ones"
        assert len(got) >= len(window.get(cob, [])), (
            f"0x{cob:03X}: {len(got)} logged, {len(window.get(cob, []))} on the bus during the run"
        )
    assert len(have[SYNC]) == cycles


def test_sigkill_of_the_controller_trips_the_drive(vcan_channel: str, tmp_path: Path) -> None:
    # A SIGKILLed controller stops its SYNCs and its heartbeat at once. In lockstep the drive's cycles are
    # SYNC time, which then stands still, so the heartbeat consumer (overdue in SYNC time and in wall time,
    # firmware_sim/clock.py) cannot see the silence: the lockstep SYNC-loss watchdog, on the wall clock, is
    # what must cut the torque (EMCY 0x8700), with 0x6007 = 1 taking the drive to fault. The heartbeat time is
    # far beyond the test so that only the SYNC-loss path can trip.
    sync_loss_s = 10.0
    overrides = relaxed_timing(heartbeat_ms=60_000, sync_loss_s=sync_loss_s)
    overrides["emulator"]["abort_connection_option"] = 1
    cfg = write_config(tmp_path / "vcan.yaml", overrides)
    capture, log = tmp_path / "capture.log", tmp_path / "run.mcap"
    procs = Procs(tmp_path)
    try:
        logger = start_capture(procs, vcan_channel, capture)
        logger.wait_for(CAPTURE_READY, STARTUP_TIMEOUT)
        emulator = start_emulator(procs, vcan_channel, cfg)
        controller = procs.start("acrobot-hil-run", controller_argv(vcan_channel, cfg, log, 60.0))
        with can.Bus(
            interface="socketcan",
            channel=vcan_channel,
            can_filters=[{"can_id": TPDO1_DRIVE, "can_mask": 0x7FF}, {"can_id": EMCY_DRIVE, "can_mask": 0x7FF}],
        ) as watch:
            # Mid-run: 100 cycles of torque-carrying operation seen on the bus, then SIGKILL.
            enabled = 0
            deadline = time.monotonic() + STARTUP_TIMEOUT + RUN_TIMEOUT
            while enabled < 100:
                assert time.monotonic() < deadline, "the drive never reached 100 enabled cycles"
                assert controller.proc.poll() is None, controller.text()
                msg = watch.recv(timeout=1.0)
                if msg is not None and msg.arbitration_id == TPDO1_DRIVE:
                    enabled += _statusword_state(struct.unpack_from("<H", msg.data)[0]) == "operation_enabled"
            os.kill(controller.proc.pid, signal.SIGKILL)
            killed_at = time.monotonic()
            procs.mark("controller SIGKILLed")
            assert controller.wait(30.0) == -signal.SIGKILL
            emcy = None
            while emcy is None and time.monotonic() < killed_at + sync_loss_s + 30.0 * SLOW:
                msg = watch.recv(timeout=1.0)
                if msg is not None and msg.arbitration_id == EMCY_DRIVE:
                    emcy = msg
            assert emcy is not None, "no EMCY from the drive after the controller died"
            code, register = struct.unpack_from("<HB", emcy.data)
            assert code == 0x8700, f"EMCY 0x{code:04X}, expected SYNC loss 0x8700"
            assert register & 0x10, "communication bit of the error register not set"
            # Be the SYNC master for one cycle to read the drive's state and torque from its TPDO.
            watch.send(can.Message(arbitration_id=SYNC, is_extended_id=False, data=b""))
            tpdo = None
            t_end = time.monotonic() + 30.0 * SLOW
            while tpdo is None and time.monotonic() < t_end:
                msg = watch.recv(timeout=1.0)
                if msg is not None and msg.arbitration_id == TPDO1_DRIVE:
                    tpdo = msg
            assert tpdo is not None, "the drive sent no TPDO1 after a SYNC"
            statusword, _position, torque_permille = struct.unpack("<Hih", bytes(tpdo.data))
            assert _statusword_state(statusword) == "fault", f"statusword 0x{statusword:04x}"
            assert torque_permille == 0
        _flush_capture(vcan_channel, capture, 60.0 * SLOW)
        logger.interrupt(30.0 * SLOW)
        emulator.interrupt(30.0 * SLOW)
    finally:
        procs.close()

    # From the independent capture: the truth torque is zero in every cycle after the EMCY.
    frames = [(m.arbitration_id, bytes(m.data)) for m in read_capture(capture)]
    sync_loss = struct.pack("<H", 0x8700)  # the EMCY code asserted above, as it is on the wire
    at = max(i for i, (cob, d) in enumerate(frames) if cob == EMCY_DRIVE and d[:2] == sync_loss)
    before = [struct.unpack("<fL", d)[0] for cob, d in frames[:at] if cob == TRUTH_TAU]
    after = [struct.unpack("<fL", d)[0] for cob, d in frames[at:] if cob == TRUTH_TAU]
    assert any(abs(t) > 0.0 for t in before), "torque never flowed before the kill"
    assert after and all(t == 0.0 for t in after)


def _sync_and_read(bus: can.BusABC, timeout: float) -> tuple[int, int, list[can.Message]]:
    """Be the SYNC master for one cycle: (statusword, torque per-mille) of the drive's TPDO1, and any EMCY."""
    bus.send(can.Message(arbitration_id=SYNC, is_extended_id=False, data=b""))
    emcys: list[can.Message] = []
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        msg = bus.recv(timeout=1.0)
        if msg is None:
            continue
        if msg.arbitration_id == EMCY_DRIVE:
            emcys.append(msg)
        elif msg.arbitration_id == TPDO1_DRIVE:
            statusword, _position, torque = struct.unpack("<Hih", bytes(msg.data))
            return statusword, torque, emcys
    raise AssertionError("the drive sent no TPDO1 after a SYNC")


def test_sigkill_then_rpdo_watchdog_cuts_torque_within_its_cycles(vcan_channel: str, tmp_path: Path) -> None:
    # RPDO watchdog (0x1400:05 from bus.rpdo_timeout_cycles) with 0x6007 = 2 (disable voltage): after
    # the kill this test keeps the SYNCs coming, as a surviving SYNC master would, and counts cycles.
    rpdo_cycles = 4
    overrides = relaxed_timing(heartbeat_ms=60_000, sync_loss_s=60.0, rpdo_cycles=rpdo_cycles)
    overrides["emulator"]["abort_connection_option"] = 2
    cfg = write_config(tmp_path / "vcan.yaml", overrides)
    procs = Procs(tmp_path)
    try:
        logger = start_capture(procs, vcan_channel, tmp_path / "capture.log")
        logger.wait_for(CAPTURE_READY, STARTUP_TIMEOUT)
        start_emulator(procs, vcan_channel, cfg)
        controller = procs.start("acrobot-hil-run", controller_argv(vcan_channel, cfg, tmp_path / "run.mcap", 60.0))
        with can.Bus(
            interface="socketcan",
            channel=vcan_channel,
            can_filters=[{"can_id": TPDO1_DRIVE, "can_mask": 0x7FF}, {"can_id": EMCY_DRIVE, "can_mask": 0x7FF}],
        ) as bus:
            enabled, torque_seen = 0, False
            deadline = time.monotonic() + STARTUP_TIMEOUT + RUN_TIMEOUT
            while enabled < 100 or not torque_seen:
                assert time.monotonic() < deadline, "the drive never carried torque for 100 cycles"
                assert controller.proc.poll() is None, controller.text()
                msg = bus.recv(timeout=1.0)
                if msg is not None and msg.arbitration_id == TPDO1_DRIVE:
                    sw, _pos, torque = struct.unpack("<Hih", bytes(msg.data))
                    enabled += _statusword_state(sw) == "operation_enabled"
                    torque_seen |= enabled >= 100 and torque != 0
            os.kill(controller.proc.pid, signal.SIGKILL)
            assert controller.wait(30.0) == -signal.SIGKILL
            procs.mark("controller SIGKILLed")
            time.sleep(0.5)  # frames the controller had queued are on the bus by now
            while bus.recv(timeout=0.2) is not None:
                pass
            emcy_at = None
            history = []
            for n in range(1, rpdo_cycles + 6):
                sw, torque, emcys = _sync_and_read(bus, 30.0 * SLOW)
                history.append((n, _statusword_state(sw), torque))
                if emcy_at is None and any(struct.unpack_from("<H", m.data)[0] == 0x8250 for m in emcys):
                    emcy_at = n
            trip_at = next((n for n, state, _ in history if state != "operation_enabled"), None)
            zero_at = next((n for n, _, t in history if t == 0), None)
            procs.mark(f"after the kill: trip at SYNC {trip_at}, EMCY 0x8250 by SYNC {emcy_at}: {history}")
            # The drive holds the dead controller's last torque until its watchdog trips, after the
            # configured cycles (one more if the kill fell between a SYNC and its RPDO)...
            assert history[0][2] != 0, history
            assert trip_at is not None and rpdo_cycles <= trip_at <= rpdo_cycles + 1, history
            # ...then the torque is zero over the very next cycle (a TPDO reports the cycle just ended),
            # and the EMCY leaves right behind the tripping cycle's TPDOs.
            assert zero_at is not None and zero_at <= trip_at + 1, history
            assert all(t == 0 for n, _, t in history if n >= zero_at), history
            assert emcy_at is not None and emcy_at <= trip_at + 1, history
            assert history[-1][1] == "switch_on_disabled", history
    finally:
        procs.close()


def test_boot_against_a_missing_node_fails_with_one_line(vcan_channel: str, tmp_path: Path) -> None:
    # Nothing but the controller on the bus: no drive, no encoder answers the NMT reset.
    overrides = relaxed_timing()
    overrides["runtime"]["boot_timeout"] = 2.0
    cfg = write_config(tmp_path / "vcan.yaml", overrides)
    res = subprocess.run(
        controller_argv(vcan_channel, cfg, tmp_path / "run.mcap", 1.0),
        capture_output=True,
        text=True,
        timeout=300 * SLOW,
        cwd=tmp_path,
    )
    assert res.returncode == 3, res.stdout + res.stderr
    errors = [line for line in res.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, res.stderr
    assert "no boot-up from node" in errors[0] and vcan_channel in errors[0], errors[0]
    assert "Traceback" not in res.stderr
