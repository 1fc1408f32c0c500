"""A failing bus receive must not keep the drive's torque on: the watchdogs, and the torque cut they
cause, run on every iteration of the emulator even when ``recv`` raises ``TransportError``.

The issue's reproduction: the controller's process is SIGKILLed, the socket-backed bus then fails
every receive, and the drive stayed in Operation enabled with its torque (see also
tests/e2e/test_controller_sigkill.py for the subprocess version)."""

from __future__ import annotations

import itertools
import time

import can
import pytest
from fwsim_rig import DRIVE, RPDO1_FMT, Rig, emcy_codes, make_config

from acrobot_hil.bus import CanTransport, Transport, TransportError
from acrobot_hil.cia import EmcyCode, NmtCommand, SdoClient, State, nmt_message, sync_message
from firmware_sim import Emulator

_ids = itertools.count()
TAU_RAW = 400  # per-mille → 40 N·m with the default rated torque


class FailingRecv(Transport):
    """Wraps a transport; once ``failing`` is set every receive raises ``TransportError`` (a socket
    whose peer died), while sends still work, so the EMCY the drive raises can be observed."""

    def __init__(self, inner: Transport) -> None:
        super().__init__()
        self.inner = inner
        self.failing = False
        self.failed = 0

    def _send(self, msg: can.Message) -> None:
        self.inner.send(msg)

    def _recv(self, timeout: float) -> can.Message | None:
        if self.failing:
            self.failed += 1
            raise TransportError("receive failed: loopback bus: peer closed")
        return self.inner.recv(timeout)

    def _close(self) -> None:
        self.inner.close()


@pytest.mark.parametrize("clock", ["lockstep", "wall"])
def test_watchdog_cuts_torque_although_every_receive_raises(clock: str) -> None:
    """Manual clock, no thread: each ``step`` raises, yet the SYNC watchdog trips on time."""
    cfg = make_config(emulator={"twin": {"kind": "perfect"}, "clock": clock, "lockstep_sync_timeout_s": 0.2})
    rig = Rig(cfg)
    failing = FailingRecv(rig.emu_tp)
    try:
        rig.enable()
        for _ in range(5):
            rig.rpdo(0x0F, TAU_RAW)
            rig.sync()
        emu = rig.emu
        assert emu.drive.state is State.OPERATION_ENABLED and emu.motor.torque == pytest.approx(40.0)
        rig.take()
        emu.transport = failing
        failing.failing = True
        timeout = 0.2 if clock == "lockstep" else cfg.bus.sync_timeout_cycles * cfg.bus.cycle_period
        dt = 0.001
        t_last_sync = rig.clock.t
        tripped_after = None
        for _ in range(1000):  # 1 s of manual clock, far past either watchdog time
            rig.clock.t += dt
            with pytest.raises(TransportError):
                emu.step(0.0)
            if emu.drive.state is not State.OPERATION_ENABLED and tripped_after is None:
                tripped_after = rig.clock.t - t_last_sync
        assert failing.failed == 1000 and emu.counters.rx_errors == 1000
        # Tripped at the first poll past the watchdog time (the last SYNC was at the start), not later.
        assert tripped_after is not None, "drive still in Operation enabled with every receive failing"
        assert timeout < tripped_after <= timeout + 2 * dt
        assert emu.drive.state is State.FAULT  # 0x6007 = 1 (fault)
        assert emu.motor.current == 0.0 and emu.drive.demand == 0.0
        assert [kind for kind, _ in emu.drive.watchdog_events] == ["sync_controller"]
        frames = []
        while (m := rig.master.recv(0.0)) is not None:
            frames.append(m)
        assert EmcyCode.SYNC_CONTROLLER in emcy_codes(frames)
        assert emu.counters.internal_errors == 0
    finally:
        rig.close()


@pytest.mark.parametrize("clock", ["lockstep", "wall"])
def test_emulator_thread_cuts_torque_when_the_bus_receive_dies(clock: str) -> None:
    """The emulator's own thread on the wall clock (``Emulator._run``): the controller is healthy,
    then every receive fails; the drive must leave Operation enabled with torque zero."""
    cfg = make_config(
        # Generous cycle watchdogs so a stall of this shared machine cannot trip the healthy phase.
        bus={"heartbeat_consumer_ms": 0, "sync_timeout_cycles": 1000, "rpdo_timeout_cycles": 1000},
        emulator={"clock": clock, "lockstep_sync_timeout_s": 1.0, "abort_connection_option": 1},
    )
    ch = f"fwsim-rxfail-{next(_ids)}"
    failing = FailingRecv(CanTransport(can.Bus(interface="virtual", channel=ch)))
    master = CanTransport(can.Bus(interface="virtual", channel=ch))
    emu = Emulator(cfg, failing)
    try:
        emu.start()
        SdoClient(master, DRIVE, timeout=2.0).write_int(0x6060, 0, "i8", 10)
        master.send(nmt_message(NmtCommand.START))
        deadline = time.monotonic() + 20.0
        k = 0
        while emu.drive.state is not State.OPERATION_ENABLED or emu.motor.torque == 0.0:
            assert time.monotonic() < deadline, "drive never enabled"
            cw = (0x06, 0x07)[k] if k < 2 else 0x0F
            master.send(can.Message(arbitration_id=0x202, data=RPDO1_FMT.pack(cw, TAU_RAW), is_extended_id=False))
            master.send(sync_message())
            k += 1
            time.sleep(0.002)
        assert emu.drive.watchdog_events == []
        failing.failing = True  # from now on every receive raises
        deadline = time.monotonic() + 20.0  # bounded, not a timing claim: the watchdog time is 1 s
        while emu.drive.state is State.OPERATION_ENABLED or emu.motor.current != 0.0:
            assert time.monotonic() < deadline, f"drive still {emu.drive.state.name} with every receive failing"
            time.sleep(0.005)
        assert emu.drive.demand == 0.0
        assert emu.drive.watchdog_events and emu.drive.watchdog_events[0][0] == "sync_controller"
        assert emu.counters.rx_errors > 0 and emu.last_error is not None and "peer closed" in emu.last_error
        assert emu.counters.internal_errors == 0
    finally:
        emu.stop()
        failing.close()
        master.close()


def test_wall_plant_keeps_pace_while_every_receive_fails() -> None:
    """Wall mode, emulator thread, manual clock: while the bus is dead the plant's ticks are still
    computed between retries (the physics does not stop with the bus), so a torque cut never has to
    integrate a backlog of a whole watchdog time first. Counted in failed receives, not seconds: a
    plain sleep between retries computes one idle slice (a few ticks) per failed receive."""
    cfg = make_config(
        bus={"sync_timeout_cycles": 1000},  # 1 s of the manual clock: no trip during the 0.2 s below
        # The perfect twin's cheaper ticks (no friction, ideal motor): the count below still grows with host load.
        emulator={"twin": {"kind": "perfect"}, "clock": "wall"},
    )
    rig = Rig(cfg)
    failing = FailingRecv(rig.emu_tp)
    emu = rig.emu
    try:
        rig.enable()
        rig.rpdo(0x0F, TAU_RAW)
        rig.sync()
        assert emu.drive.state is State.OPERATION_ENABLED
        emu.transport = failing
        failing.failing = True
        h = emu.plant.step
        target_t = emu.plant.t + 0.2 - h  # 2000 ticks of 1e-4 s
        rig.clock.t += 0.2
        emu.start()
        deadline = time.monotonic() + 20.0
        while emu.plant.t < target_t:
            assert time.monotonic() < deadline, f"plant at {emu.plant.t} s, {target_t} s due"
            time.sleep(0.005)
        assert failing.failed < 100, f"{failing.failed} failed receives before the plant caught up"
        assert emu.drive.state is State.OPERATION_ENABLED  # no trip: only 0.2 s of the 1 s watchdog
    finally:
        emu.stop()
        rig.close()
