"""Exit paths: signals, exceptions, NaN torque, envelope trips, dry run; and the drive-side watchdogs."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import can
import pytest
from rt_helpers import REPO, Logs, paper_config, run
from test_boot import Capture

from acrobot_hil.bus import open_transport
from acrobot_hil.cia import Obj, State, decode_emcy, sync_message
from acrobot_hil.cia.nmt import NmtCommand, NmtRequest, decode_nmt
from acrobot_hil.cli.emulator import builtin_emulator
from acrobot_hil.config import AcrobotConfig
from acrobot_hil.control import registry
from acrobot_hil.control.base import Controller
from acrobot_hil.dynamics import JointState
from acrobot_hil.runtime.boot import Booter
from acrobot_hil.runtime.layout import BusLayout
from acrobot_hil.runtime.service import EXIT_EXCEPTION, EXIT_OK, EXIT_SAFETY
from firmware_sim.emulator import Emulator


class Scripted(Controller):
    """A controller that misbehaves at cycle ``at``: returns NaN, raises, or hangs for ``hang`` s."""

    name = "scripted"

    def __init__(self, mode: str, at: int = 50, hang: float = 2.0) -> None:
        self.mode, self.at, self.hang, self.n = mode, at, hang, 0

    def torque(self, state: JointState, t: float) -> float:
        self.n += 1
        if self.n == self.at:
            if self.mode == "nan":
                return float("nan")
            if self.mode == "raise":
                raise RuntimeError("controller bug")
            if self.mode == "hang":
                time.sleep(self.hang)
        return 0.0


@pytest.fixture
def scripted(monkeypatch: pytest.MonkeyPatch) -> dict[str, Scripted]:
    made: dict[str, Scripted] = {}

    def factory(mode: str) -> Any:
        def build(_cfg: AcrobotConfig) -> Controller:
            made[mode] = Scripted(mode)
            return made[mode]

        return build

    for mode in ("nan", "raise", "hang"):
        monkeypatch.setitem(registry.CONTROLLERS, mode, factory(mode))
    return made


def _kinds(logs: Any) -> list[str]:
    return [m["kind"] for _, m in logs["/safety/events"]]


def test_sigint_in_process_gives_a_controlled_stop(tmp_path: Path) -> None:
    cap = Capture()
    before = signal.getsignal(signal.SIGINT)
    done = threading.Event()

    def interrupt_once_running() -> None:
        # Not after a fixed delay: on a busy machine the service may still be opening the recorder,
        # before its handlers are installed. Operation enabled means the boot is over and the loop runs.
        deadline = time.monotonic() + 60.0
        while not done.is_set() and time.monotonic() < deadline:
            emu = cap.emulator
            if emu is not None and emu.drive.state is State.OPERATION_ENABLED and emu.drive.sync_count > 100:
                os.kill(os.getpid(), signal.SIGINT)
                return
            time.sleep(0.01)

    sender = threading.Thread(target=interrupt_once_running, daemon=True)
    sender.start()
    try:
        out, logs = run(paper_config(runtime={"duration": 60.0}), tmp_path / "run.mcap", emulator_factory=cap)
    finally:
        done.set()
        sender.join(timeout=5.0)
    assert out.exit_code == EXIT_OK and out.result is not None
    assert out.result.stop_reason == "signal"
    assert [p for p, _ in out.result.phases] == ["torque_off", "quick_stop", "disable", "done"]
    kinds = _kinds(logs)
    assert kinds.index("signal") < kinds.index("torque_off") < kinds.index("quick_stop")
    assert cap.emulator is not None and cap.emulator.drive.state is State.SWITCH_ON_DISABLED
    assert cap.emulator.motor.torque == 0.0
    assert signal.getsignal(signal.SIGINT) is before


@pytest.mark.slow
def test_sigterm_to_the_cli_stops_it_cleanly(tmp_path: Path) -> None:
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "acrobot_hil.cli",
            "run",
            "--config",
            str(REPO / "configs" / "paper.yaml"),
            "--duration",
            "120",
            "--out",
            str(tmp_path / "run.mcap"),
            "--no-status",
            "--no-realtime",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stderr is not None
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            line = proc.stderr.readline()
            if "operation_enabled" in line or not line:
                break
        time.sleep(0.3)
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    assert proc.returncode == 0, stderr
    assert "signal" in stdout and "switch_on_disabled" in stdout
    assert f"log: {tmp_path / 'run.mcap'}" in stdout
    assert (tmp_path / "run.mcap").stat().st_size > 0


def test_nan_torque_trips_the_guard(tmp_path: Path, scripted: dict[str, Scripted]) -> None:
    cap = Capture()
    cfg = paper_config(runtime={"duration": 5.0})
    cfg = cfg.model_copy(update={"controller": cfg.controller.model_copy(update={"kind": "nan"})})  # type: ignore[dict-item]
    out, logs = run(cfg, tmp_path / "nan.mcap", emulator_factory=cap)
    assert out.exit_code == EXIT_SAFETY and out.result is not None
    assert out.result.trip is not None and out.result.trip.kind == "nan_guard" and out.result.trip.cycle == 49
    commands = [m for _, m in logs["/acrobot/command"]]
    # NaN is never logged as a number (null, or left out where the recorder omits absent values).
    assert commands[49]["tau_a"] == 0.0 and commands[49].get("tau_raw") is None
    assert cap.emulator is not None and cap.emulator.motor.torque == 0.0


def test_exception_in_the_loop_switches_the_torque_off(tmp_path: Path, scripted: dict[str, Scripted]) -> None:
    cap = Capture()
    cfg = paper_config(runtime={"duration": 5.0})
    cfg = cfg.model_copy(update={"controller": cfg.controller.model_copy(update={"kind": "raise"})})  # type: ignore[dict-item]
    out, logs = run(cfg, tmp_path / "run.mcap", emulator_factory=cap)
    assert out.exit_code == EXIT_EXCEPTION
    assert out.message is not None and "RuntimeError: controller bug" in out.message and "torque off" in out.message
    assert {"exception", "torque_off"} <= set(_kinds(logs))
    emu = cap.emulator
    assert emu is not None and emu.motor.torque == 0.0
    assert emu.drive.state is not State.OPERATION_ENABLED


def test_falling_acrobot_trips_the_envelope(tmp_path: Path) -> None:
    cap = Capture()
    out, _logs = run(
        paper_config(controller={"kind": "none"}, runtime={"duration": 10.0}),
        tmp_path / "run.mcap",
        emulator_factory=cap,
    )
    assert out.exit_code == EXIT_SAFETY and out.result is not None and out.result.trip is not None
    assert out.result.trip.kind in ("com_limit", "angle_limit", "velocity_limit")
    assert out.result.cycles < 5000
    assert cap.emulator is not None and cap.emulator.motor.torque == 0.0


def test_dry_run_commands_zero_and_reports_violations_once(tmp_path: Path) -> None:
    cap = Capture()
    out, logs = run(paper_config(runtime={"duration": 1.0}), tmp_path / "run.mcap", emulator_factory=cap, dry_run=True)
    assert out.exit_code == EXIT_OK, out.message
    commands = [m for _, m in logs["/acrobot/command"]]
    assert all(m["tau_a"] == 0.0 for m in commands)
    assert any(abs(m["tau_raw"] or 0.0) > 1.0 for m in commands)  # the law still ran, for the record
    # The pendulum fell freely: it left the envelope and stayed out for many cycles, which the dry run
    # reports once per kind, never as a trip.
    theta_a_max = paper_config().limits.theta_a_max
    outside = [m for _, m in logs["/acrobot/state"] if abs(m["theta_a"]) > theta_a_max]
    assert len(outside) > 10
    envelope = [m for _, m in logs["/safety/events"] if m["kind"] in ("com_limit", "angle_limit", "velocity_limit")]
    kinds = [m["kind"] for m in envelope]
    assert "angle_limit" in kinds and len(kinds) == len(set(kinds))
    assert not any(m["trip"] for m in envelope)


# --- drive-side watchdogs: the controller dies or hangs -------------------------------------------------


def _booted(channel: str, cfg: AcrobotConfig) -> tuple[Emulator, Any, Any, list[can.Message]]:
    emu_t = open_transport("virtual", channel)
    emu = builtin_emulator(cfg, emu_t, lambda _s: None)
    assert isinstance(emu, Emulator)
    emu.start()
    host = open_transport("virtual", channel)
    seen: list[can.Message] = []
    booter = Booter(cfg, BusLayout.from_config(cfg.bus), host, channel, on_frame=seen.append)
    booter.run()
    booter.heartbeat.stop()
    return emu, emu_t, host, seen


def _emcy_codes(host: Any, seen: list[can.Message], timeout: float) -> set[int]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = host.recv(0.05)
        if msg is not None:
            seen.append(msg)
    return {e.code for m in seen if m.arbitration_id == 0x82 and (e := decode_emcy(m.data)) is not None}


def test_rpdo_watchdog_stops_the_torque_when_the_controller_stops_sending(tmp_path: Path) -> None:
    cfg = paper_config()
    emu, emu_t, host, seen = _booted(f"wd-rpdo-{os.getpid()}", cfg)
    try:
        assert emu.drive.state is State.OPERATION_ENABLED
        # SYNCs keep coming (say a separate SYNC master) but the controller's RPDOs stop.
        for _ in range(cfg.bus.rpdo_timeout_cycles + 1):
            host.send(sync_message())
            time.sleep(0.002)
        codes = _emcy_codes(host, seen, 0.5)
        assert 0x8250 in codes
        assert emu.drive.state is State.FAULT and emu.motor.torque == 0.0
        assert emu.drive.store.get_int(Obj.ERROR_CODE) == 0x8250
    finally:
        emu.stop()
        host.close()
        emu_t.close()


def test_hung_controller_is_stopped_by_the_drive(tmp_path: Path, scripted: dict[str, Scripted]) -> None:
    # Real watchdog times (calm=False): heartbeat consumer 300 ms, lockstep SYNC watchdog 0.5 s.
    cap = Capture()
    cfg = paper_config(calm=False, runtime={"duration": 5.0})
    cfg = cfg.model_copy(update={"controller": cfg.controller.model_copy(update={"kind": "hang"})})  # type: ignore[dict-item]
    seen: list[tuple[float, State, float]] = []

    def watch() -> None:
        while cap.emulator is None:
            time.sleep(0.01)
        while scripted.get("hang") is None or scripted["hang"].n < 50:
            time.sleep(0.001)
        start = time.monotonic()
        while time.monotonic() - start < 1.5:
            seen.append((time.monotonic() - start, cap.emulator.drive.state, cap.emulator.motor.torque))
            time.sleep(0.01)

    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    out, _logs = run(cfg, tmp_path / "run.mcap", emulator_factory=cap)
    watcher.join(timeout=5)
    # Within the watchdog time (0.3 s heartbeat, 0.5 s SYNC, plus slack) the drive had cut the torque,
    # while the controller was still stuck inside its 2 s hang.
    off = [t for t, state, tau in seen if state is State.FAULT and tau == 0.0]
    assert off and off[0] < 1.0, seen[-1]
    assert cap.emulator is not None and cap.emulator.drive.watchdog_events
    # When the controller came back it saw the fault and stopped.
    assert out.exit_code == EXIT_SAFETY and out.result is not None and out.result.trip is not None
    assert out.result.trip.kind in ("drive_fault", "emcy")


def _nmt_commands(logs: Logs) -> list[NmtRequest]:
    """Every NMT request the host sent, in log order."""
    out = []
    for _, m in logs.get("/can/frames", []):
        if m["arbitration_id"] == 0x000 and m["direction"] == "tx":
            req = decode_nmt(bytes.fromhex(m["data"]))
            assert req is not None, m
            out.append(req)
    return out


def test_the_closing_nmt_frames_are_in_the_log(tmp_path: Path) -> None:
    # The service sends NMT "enter pre-operational" after the last cycle; the log must hold it too.
    out, logs = run(paper_config(runtime={"duration": 0.2}), tmp_path / "run.mcap")
    assert out.exit_code == EXIT_OK, out.message
    nmt = _nmt_commands(logs)
    assert nmt and nmt[-1].command is NmtCommand.ENTER_PRE_OPERATIONAL, nmt


def test_the_emergency_off_frames_of_an_exception_are_in_the_log(tmp_path: Path, scripted: dict[str, Scripted]) -> None:
    cfg = paper_config(runtime={"duration": 5.0})
    cfg = cfg.model_copy(update={"controller": cfg.controller.model_copy(update={"kind": "raise"})})  # type: ignore[dict-item]
    out, logs = run(cfg, tmp_path / "run.mcap")
    assert out.exit_code == EXIT_EXCEPTION
    assert _nmt_commands(logs)[-1].command is NmtCommand.ENTER_PRE_OPERATIONAL
