"""Every fault the emulator can inject, and the controller side's documented reaction.

| fault (emulator.faults)  | reaction of the controller                                        | exit |
|--------------------------|-------------------------------------------------------------------|------|
| overcurrent_at           | EMCY 0x2310 → safety stop "emcy"; drive in Fault: straight to disable | 4 |
| stop_sync_after          | no TPDOs → "tpdo_timeout" after tpdo_timeout_cycles, shortest stop | 4 |
| heartbeat_loss_at        | host heartbeat consumer → "heartbeat_lost"                          | 4 |
| encoder_glitch_at        | jump beyond rate → "encoder_glitch", sample not used, run goes on   | 0 |
| drop_fraction            | missing TPDOs counted per PDO, last torque held for that cycle     | 0 |
| delay_fraction (wall)    | TPDO misses its cycle: counted missing, then counted late, unused  | 0 |
| corrupt_fraction         | garbage is caught by the envelope / drive-state checks, or absorbed | 0/4 |
Whatever happens, the run ends with the emulated drive's torque at zero and the drive disabled.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import pytest
from rt_helpers import paper_config, run
from test_boot import Capture

from acrobot_hil.cia import State
from acrobot_hil.runtime.service import EXIT_OK, EXIT_SAFETY


def _faulted(
    tmp_path: Path, duration: float = 1.0, runtime: dict[str, Any] | None = None, **faults: Any
) -> tuple[Any, Any, Capture]:
    cap = Capture()
    cfg = paper_config(emulator={"faults": faults}, runtime={"duration": duration, **(runtime or {})})
    out, logs = run(cfg, tmp_path / "run.mcap", emulator_factory=cap)
    assert cap.emulator is not None
    assert cap.emulator.motor.torque == 0.0
    assert cap.emulator.drive.state in (State.SWITCH_ON_DISABLED, State.FAULT)
    return out, logs, cap


def _kinds(logs: Any) -> list[str]:
    return [m["kind"] for _, m in logs["/safety/events"]]


def test_overcurrent_emcy_stops_the_run(tmp_path: Path) -> None:
    out, logs, cap = _faulted(tmp_path, overcurrent_at=0.3)
    assert out.exit_code == EXIT_SAFETY
    # Whichever reaches the host first: the statusword's Fault bit (TPDO) or the EMCY frame.
    assert out.result.trip.kind in ("drive_fault", "emcy")
    assert abs(out.result.trip.cycle - 300) <= 2
    emcy = [m for _, m in logs["/safety/events"] if m["kind"] == "emcy"]
    assert emcy and "0x2310" in emcy[0]["reason"]
    assert out.result.phases[0][0] == "disable"  # the drive already took the torque away
    assert cap.emulator is not None and cap.emulator.drive.state is State.FAULT
    statuses = [m for _, m in logs["/drive/status"]]
    assert any(m.get("emcy_code") == 0x2310 for m in statuses)


def test_sync_ignored_trips_tpdo_timeout(tmp_path: Path) -> None:
    # A short lockstep wait, so the host's TPDO timeout (3 cycles) comes before the drive's SYNC watchdog.
    out, _, _ = _faulted(tmp_path, runtime={"lockstep_tpdo_wait": 0.2}, stop_sync_after=200)
    assert out.exit_code == EXIT_SAFETY
    trip = out.result.trip
    assert trip.kind == "tpdo_timeout"
    assert trip.cycle == 200 + 3 - 1  # cycles 200, 201, 202 without TPDOs (tpdo_timeout_cycles = 3)


def test_heartbeat_loss_is_detected_by_the_host(tmp_path: Path) -> None:
    cap = Capture()
    cfg = paper_config(calm=False, emulator={"faults": {"heartbeat_loss_at": 0.2}}, runtime={"duration": 30.0})
    out, _logs = run(cfg, tmp_path / "run.mcap", emulator_factory=cap)
    assert out.exit_code == EXIT_SAFETY
    assert out.result.trip.kind == "heartbeat_lost", out.result.trip
    assert "heartbeat" in out.result.trip.reason
    assert cap.emulator is not None and cap.emulator.motor.torque == 0.0


def test_encoder_glitch_is_rejected_and_the_run_goes_on(tmp_path: Path) -> None:
    out, logs, _ = _faulted(tmp_path, encoder_glitch_at=0.5)
    assert out.exit_code == EXIT_OK, out.message
    glitches = [m for _, m in logs["/safety/events"] if m["kind"] == "encoder_glitch"]
    assert len(glitches) == 1 and abs(glitches[0]["cycle"] - 500) <= 2
    # The glitched sample never reached the controller.
    theta_p = [m["theta_p"] for _, m in logs["/acrobot/state"]]
    assert max(abs(a - b) for a, b in itertools.pairwise(theta_p)) < 0.05


def test_dropped_pdos_are_counted(tmp_path: Path) -> None:
    # Each lost TPDO costs the lockstep loop its gap wait: keep it short here.
    out, _, _ = _faulted(tmp_path, runtime={"lockstep_tpdo_gap": 0.05}, drop_fraction=0.01, seed=3)
    assert out.result is not None
    assert sum(out.result.missing_tpdos.values()) > 0
    if out.exit_code != EXIT_OK:  # three drops of one PDO in a row are a genuine loss of feedback
        assert out.result.trip.kind == "tpdo_timeout"


@pytest.mark.slow
def test_delayed_tpdos_are_counted_late_in_wall_clock(tmp_path: Path) -> None:
    cap = Capture()
    # What is tested is the bookkeeping of late TPDOs, not balance: the Acrobot hangs at rest with zero torque,
    # so a host that a busy machine slows down cannot turn the run into an envelope stop.
    hanging = {"theta_p": math.pi, "theta_a": 0.0, "omega_p": 0.0, "omega_a": 0.0}
    cfg = paper_config(
        # Generous drive watchdogs and heartbeat consumers: this shared test machine stalls for tens of ms, at
        # load 12+ for hundreds (the drive's consumer of the controller's heartbeat then tripped EMCY 0x8130).
        bus={"sync_timeout_cycles": 2000, "rpdo_timeout_cycles": 2000, "heartbeat_consumer_ms": 5000},
        controller={"kind": "none"},
        limits={"posture": "hanging"},
        emulator={
            "clock": "wall",
            "initial": hanging,
            "faults": {"delay_fraction": 0.05, "delay_ms": 3.0, "seed": 1},
        },
        runtime={"duration": 1.0, "tpdo_timeout_cycles": 1000, "max_consecutive_misses": 100000},
    )
    out, _ = run(cfg, tmp_path / "run.mcap", emulator_factory=cap)
    assert out.result is not None and out.exit_code == EXIT_OK, out.message
    assert sum(out.result.late_tpdos.values()) > 0
    assert sum(out.result.missing_tpdos.values()) >= sum(out.result.late_tpdos.values())


def test_corrupted_frames_end_with_torque_off(tmp_path: Path) -> None:
    out, logs, cap = _faulted(tmp_path, runtime={"lockstep_tpdo_gap": 0.05}, corrupt_fraction=0.02, seed=5)
    assert cap.emulator is not None
    faults = cap.emulator.faults.counters
    # The fault really happened, in both directions, before the run ended.
    assert faults.corrupted_rx > 0 and faults.corrupted_tx > 0, faults
    # ...and reached the host: flipped position bits are jumps that the plausibility check rejects.
    assert "encoder_glitch" in _kinds(logs)
    assert out.exit_code in (EXIT_OK, EXIT_SAFETY)
    if out.exit_code == EXIT_SAFETY:
        assert out.result.trip.kind in {
            "angle_limit",
            "velocity_limit",
            "com_limit",
            "drive_fault",
            "encoder_glitch",
            "emcy",
            "torque_tracking",  # a flipped high bit in 0x6077 is an impossible torque
        }
    assert "torque_off" in _kinds(logs)
