"""The issue's reproduction, end to end: a controller in its own process drives the emulator over a
socket-backed bus (bench/loopback_bus.py, a Unix-domain socket) and is SIGKILLed while commanding
20 N·m. From then on every receive of the emulator fails ("peer closed"); its watchdogs must still
run and take the torque off (before the fix the drive stayed in Operation enabled for good).

Timing is bounded, not asserted tight: the deadline (20 s) is far past the watchdog time (1 s), so a
busy host cannot fail the test, and a drive that never trips cannot pass it."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from acrobot_hil.bus import CanTransport
from acrobot_hil.cia import State
from acrobot_hil.config.models import AcrobotConfig
from bench.loopback_bus import LoopbackBus, listen
from firmware_sim import Emulator

REPO = Path(__file__).resolve().parents[2]
CONTROLLER = Path(__file__).with_name("sigkill_controller.py")
TORQUE_PERMILLE = 200  # 20 N·m with the default rated torque (100 N·m)

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="abstract Unix sockets are Linux-only")


@pytest.mark.parametrize("clock", ["lockstep", "wall"])
def test_sigkilled_controller_leaves_the_drive_without_torque(clock: str) -> None:
    cfg = AcrobotConfig.model_validate(
        {
            # Generous watchdogs: a stall of this shared machine must not trip the healthy phase.
            "bus": {"heartbeat_consumer_ms": 1000, "sync_timeout_cycles": 1000, "rpdo_timeout_cycles": 1000},
            # The perfect twin's ideal motor: the first torque seen is the 20 N·m commanded, not its lagged rise.
            "emulator": {
                "twin": {"kind": "perfect"},
                "clock": clock,
                "lockstep_sync_timeout_s": 1.0,
                "abort_connection_option": 1,
            },
        }
    )
    server, channel = listen("unix")
    server.settimeout(30.0)
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen(
        [sys.executable, str(CONTROLLER), channel, str(TORQUE_PERMILLE)], env=env, stdout=subprocess.DEVNULL
    )
    emu: Emulator | None = None
    try:
        conn, _ = server.accept()
        emu = Emulator(cfg, CanTransport(LoopbackBus(channel="controller", sock=conn)))
        emu.start()
        deadline = time.monotonic() + 30.0
        while emu.drive.state is not State.OPERATION_ENABLED or emu.motor.torque == 0.0:
            assert proc.poll() is None, f"controller exited with {proc.returncode}"
            assert time.monotonic() < deadline, f"drive never enabled (state {emu.drive.state.name})"
            time.sleep(0.005)
        assert emu.motor.torque == pytest.approx(20.0)
        assert emu.drive.watchdog_events == [] and emu.counters.rx_errors == 0
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10.0)
        t_kill = time.monotonic()
        deadline = t_kill + 20.0
        while emu.drive.state is State.OPERATION_ENABLED or emu.motor.current != 0.0:
            assert time.monotonic() < deadline, f"drive still {emu.drive.state.name} after the controller was killed"
            time.sleep(0.005)
        print(f"{clock}: torque off {time.monotonic() - t_kill:.3f} s after SIGKILL (watchdogs 1 s)")
        assert emu.drive.demand == 0.0
        assert emu.drive.state in (State.FAULT_REACTION_ACTIVE, State.FAULT)  # 0x6007 = 1: fault
        kinds = [kind for kind, _ in emu.drive.watchdog_events]
        assert kinds and kinds[0] in ("sync_controller", "heartbeat"), kinds
        assert emu.counters.rx_errors > 0 and emu.last_error is not None and "peer closed" in emu.last_error
        assert emu.counters.internal_errors == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10.0)
        if emu is not None:
            emu.stop()
            emu.transport.close()
        server.close()
