"""Kernel-timed SYNC (CAN_BCM) over a real vcan: that every exit of the loop stops it, and that a SIGKILLed
controller's drive goes torque-off through its RPDO watchdog (with the counter the task cycles checked first).

The controller is tests/vcan/kernel_sync_controller.py (our ``KernelSyncPacer`` on SocketCAN, one RPDO
per kernel SYNC); the drive is ``firmware-sim`` in lockstep (one plant step per SYNC, whoever sends it).
"""

from __future__ import annotations

import itertools
import os
import signal
import struct
import sys
import time
from pathlib import Path

import can
import pytest
from vcan_support import (
    EMULATOR_READY,
    SLOW,
    STARTUP_TIMEOUT,
    Child,
    Procs,
    relaxed_timing,
    start_emulator,
    write_config,
)

pytestmark = [pytest.mark.vcan, pytest.mark.slow, pytest.mark.timeout(240 + 480 * (SLOW > 1))]

DRIVE = 2
SYNC, EMCY_DRIVE, TPDO1_DRIVE, RPDO1_DRIVE = 0x080, 0x080 + DRIVE, 0x180 + DRIVE, 0x200 + DRIVE
HELPER = Path(__file__).with_name("kernel_sync_controller.py")
TORQUE_PERMILLE = 200  # 20 N·m with the default rated torque (100 N·m)
OVERFLOW = 4  # SYNC counter 1..4: BCM cycles four frames
RPDO_CYCLES = 4
# 50 Hz: the RPDO watchdog's 4 cycles are 80 ms, which the helper's replies keep inside even on the VM's
# emulated CPU (at 250 Hz a 16 ms stall of the helper would trip it in the healthy phase).
RATE = 50.0


def _statusword_enabled(sw: int) -> bool:
    return sw & 0x6F == 0x27  # CiA 402: operation enabled


def _watch(channel: str) -> can.BusABC:
    ids = (SYNC, EMCY_DRIVE, TPDO1_DRIVE, RPDO1_DRIVE)
    return can.Bus(interface="socketcan", channel=channel, can_filters=[{"can_id": i, "can_mask": 0x7FF} for i in ids])


def _helper(procs: Procs, channel: str, end: str) -> Child:
    return procs.start(
        "kernel-sync-controller",
        [sys.executable, "-u", str(HELPER), channel, f"{RATE:g}", str(TORQUE_PERMILLE), str(OVERFLOW), end],
    )


def _setup(tmp_path: Path, procs: Procs, channel: str) -> None:
    # Heartbeat and SYNC-loss watchdogs far out: the RPDO watchdog is the one under test.
    overrides = relaxed_timing(heartbeat_ms=60_000, sync_loss_s=60.0, rpdo_cycles=RPDO_CYCLES)
    overrides["emulator"]["abort_connection_option"] = 2  # disable voltage
    overrides["bus"]["cycle_rate"] = RATE
    emulator = start_emulator(procs, channel, write_config(tmp_path / "vcan.yaml", overrides))
    emulator.wait_for(EMULATOR_READY, STARTUP_TIMEOUT)


def _until_torque(bus: can.BusABC, helper: Child, cycles: int) -> list[int]:
    """Wait for ``cycles`` TPDOs in Operation enabled carrying torque; returns the SYNC counters seen."""
    counters: list[int] = []
    enabled, deadline = 0, time.monotonic() + STARTUP_TIMEOUT + 90.0 * SLOW
    while enabled < cycles:
        assert time.monotonic() < deadline, f"the drive never carried torque for {cycles} cycles:\n{helper.text()}"
        assert helper.proc.poll() is None, helper.text()
        msg = bus.recv(timeout=1.0)
        if msg is None:
            continue
        if msg.arbitration_id == SYNC:
            assert msg.dlc == 1, f"SYNC without its counter: {msg}"
            counters.append(msg.data[0])
        elif msg.arbitration_id == TPDO1_DRIVE:
            sw, _pos, torque = struct.unpack("<Hih", bytes(msg.data))
            enabled += _statusword_enabled(sw) and torque != 0
    return counters


def _syncs_within(bus: can.BusABC, seconds: float) -> int:
    n, end = 0, time.monotonic() + seconds
    while (left := end - time.monotonic()) > 0:
        msg = bus.recv(timeout=left)
        n += msg is not None and msg.arbitration_id == SYNC
    return n


@pytest.mark.parametrize("end", ["signal", "raise:300"])
def test_every_exit_of_the_loop_stops_the_kernel_task(vcan_channel: str, tmp_path: Path, end: str) -> None:
    procs = Procs(tmp_path)
    try:
        _setup(tmp_path, procs, vcan_channel)
        with _watch(vcan_channel) as bus:
            helper = _helper(procs, vcan_channel, end)
            _until_torque(bus, helper, 20)
            if end == "signal":
                helper.proc.send_signal(signal.SIGINT)
            helper.wait_for("pacer closed", 60.0 * SLOW)
            procs.mark(f"{end}: pacer closed")
            assert "stop failed" not in helper.text(), helper.text()
            time.sleep(0.2 * SLOW)  # frames sent before the TX_DELETE are delivered by now
            while bus.recv(timeout=0.0) is not None:
                pass
            quiet = _syncs_within(bus, 1.0 * SLOW)
            # The helper still has its bus (and BCM socket) open: only the stopped task explains the silence.
            assert helper.proc.poll() is None, helper.text()
            assert quiet == 0, f"{quiet} SYNCs after the pacer closed ({end})"
    finally:
        procs.close()


def test_sigkill_with_kernel_sync_ends_in_torque_off_by_the_rpdo_watchdog(vcan_channel: str, tmp_path: Path) -> None:
    procs = Procs(tmp_path)
    survivor = None
    try:
        _setup(tmp_path, procs, vcan_channel)
        with _watch(vcan_channel) as bus, can.Bus(interface="socketcan", channel=vcan_channel) as master:
            helper = _helper(procs, vcan_channel, "kill")
            counters = _until_torque(bus, helper, 100)
            # The kernel task cycles the counter: 1, 2, 3, 4, 1, ... (no gap, no repeat).
            assert len(counters) >= 100 and set(counters) == {1, 2, 3, 4}
            assert all(b == a % OVERFLOW + 1 for a, b in itertools.pairwise(counters)), counters[:40]
            os.kill(helper.proc.pid, signal.SIGKILL)
            assert helper.wait(30.0) == -signal.SIGKILL
            dead_at = time.time()  # receive timestamps are on this clock; from here on nothing of it runs
            procs.mark("kernel-sync controller SIGKILLed")
            # In bus order (the drive's order too): TPDO1s after the last RPDO are the SYNCs the drive
            # answered without one. Does the dead process's BCM task still send? (Linux deletes a BCM
            # socket's tasks on close.) Wait until the drive has answered every SYNC it had (the emulated
            # CPU lags the bus): no TPDO for a second. An RPDO-timeout EMCY meanwhile: SYNC never stopped.
            seen = {"after_kill": 0, "unanswered": 0}
            emcy: can.Message | None = None
            tpdo_after: can.Message | None = None

            def see(msg: can.Message) -> None:
                nonlocal emcy, tpdo_after
                cob = msg.arbitration_id
                if cob == RPDO1_DRIVE:
                    seen["unanswered"] = 0
                elif cob == SYNC and msg.timestamp > dead_at:
                    seen["after_kill"] += 1
                elif cob == EMCY_DRIVE and struct.unpack_from("<H", msg.data)[0] == 0x8250 and emcy is None:
                    emcy = msg
                elif cob == TPDO1_DRIVE:
                    if emcy is None:
                        seen["unanswered"] += 1
                    elif tpdo_after is None:
                        tpdo_after = msg

            quiet_since, deadline = time.monotonic(), time.monotonic() + 120.0 * SLOW
            while emcy is None and time.monotonic() - quiet_since < 1.0 * SLOW:
                assert time.monotonic() < deadline, "the drive never went quiet after the kill"
                msg = bus.recv(timeout=0.1)
                if msg is not None:
                    see(msg)
                    quiet_since = time.monotonic() if msg.arbitration_id == TPDO1_DRIVE else quiet_since
            after_kill = seen["after_kill"]
            how = "the dead process's kernel task kept sending" if after_kill else "kernel deleted the task"
            procs.mark(f"after SIGKILL: {after_kill} SYNCs ({how})")
            try:
                if emcy is None:
                    # Be the SYNC that outlives the controller (a shared socket, a second SYNC producer):
                    # a kernel task of this test's own, same rate, no RPDO behind it.
                    survivor = master.send_periodic(
                        can.Message(arbitration_id=SYNC, is_extended_id=False), 1 / RATE, store_task=False
                    )
                deadline = time.monotonic() + 60.0 * SLOW
                while tpdo_after is None and time.monotonic() < deadline:
                    msg = bus.recv(timeout=0.1)
                    if msg is not None:
                        see(msg)
            finally:
                if survivor is not None:
                    survivor.stop()  # while its bus is still open
                    survivor = None
            n = seen["unanswered"]
            (tmp_path / "kernel_sigkill.txt").write_text(f"{how}; {n} SYNCs answered without RPDO before EMCY\n")
            procs.mark(f"{how}; {n} SYNCs answered without an RPDO before the EMCY")
            # Bounded in time (the deadlines above: 60 s on a host, x4 in the VM), not in cycles: on the VM's
            # emulated CPU the helper answered SYNCs tens of cycles late, so "TPDOs since the last RPDO" on the
            # bus is no cycle count (62 seen). The exact cycle count of the RPDO watchdog is
            # test_vcan_e2e.py::test_sigkill_then_rpdo_watchdog_cuts_torque_within_its_cycles.
            assert emcy is not None, "no RPDO-timeout EMCY (0x8250) while SYNC kept coming without RPDOs"
            assert tpdo_after is not None, "no TPDO after the EMCY"
            sw, _pos, torque = struct.unpack("<Hih", bytes(tpdo_after.data))
            assert torque == 0 and not _statusword_enabled(sw), f"statusword 0x{sw:04x}, torque {torque} ‰"
    finally:
        if survivor is not None:
            survivor.stop()
        procs.close()
