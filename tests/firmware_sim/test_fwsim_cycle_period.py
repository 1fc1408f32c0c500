"""0x1006 (communication cycle period): range-checked on write, and however large the period the
plant ends up with, the work one frame may cost is bounded (no SYNC can stall the watchdogs).

Before: ``0x1006 = 0xFFFFFFFF`` and one SYNC made the lockstep plant integrate 4295 s in RK4 steps
of 1e-4 s inside the SYNC handler, over 20 s with no watchdog running."""

from __future__ import annotations

import itertools
import time

import can
import pytest
from fwsim_rig import DRIVE, ENCODER, RPDO1_FMT, Rig, make_config, wall_ticks

from acrobot_hil.bus import CanTransport
from acrobot_hil.cia import NmtCommand, SdoClient, SdoError, State, nmt_message, sync_message
from firmware_sim import Emulator
from firmware_sim.node import COMM_CYCLE_MAX_US
from firmware_sim.plant import MAX_SUBSTEPS_PER_ADVANCE

_ids = itertools.count()
HUGE_US = 0xFFFFFFFF  # 4294.967295 s


@pytest.mark.parametrize("node", [DRIVE, ENCODER])
@pytest.mark.parametrize("value", [HUGE_US, 100_001, 99, 1])
def test_out_of_range_cycle_period_is_refused(rig: Rig, node: int, value: int) -> None:
    client = rig.sdo(node)
    before = client.read_int(0x1006, 0, "u32")
    with pytest.raises(SdoError) as err:
        client.write_int(0x1006, 0, "u32", value)
    assert err.value.code == 0x06090030  # CiA 301: value range of parameter exceeded
    assert client.read_int(0x1006, 0, "u32") == before


@pytest.mark.parametrize("value", [100, 250, 100_000, 0])
def test_cycle_period_in_range_or_zero_is_taken(rig: Rig, value: int) -> None:
    client = rig.sdo()
    client.write_int(0x1006, 0, "u32", value)
    assert client.read_int(0x1006, 0, "u32") == value


def test_lockstep_sync_work_is_bounded_whatever_the_period() -> None:
    """A period that did get in (written past the SDO check, as a config could) costs at most
    MAX_SUBSTEPS_PER_ADVANCE RK4 steps per SYNC; the plant still advances the whole period."""
    rig = Rig(make_config(emulator={"hold_until_enabled": False}))
    try:
        rig.enable()
        plant = rig.emu.plant
        rig.emu.drive.store.set(0x1006, 0, HUGE_US)
        for k in range(3):
            t0, n0 = plant.t, plant.substeps
            rig.rpdo(0x0F, 100)
            rig.sync()
            assert plant.substeps - n0 == MAX_SUBSTEPS_PER_ADVANCE
            assert plant.t - t0 == pytest.approx(HUGE_US * 1e-6)
            assert plant.coarsened == k + 1
        # Inside the accepted range at the default step nothing is coarsened: 1000 steps of 1e-4 s.
        rig.emu.drive.store.set(0x1006, 0, COMM_CYCLE_MAX_US)
        n0 = plant.substeps
        rig.sync()
        assert plant.substeps - n0 == round(COMM_CYCLE_MAX_US * 1e-6 / plant.step) and plant.coarsened == 3
        assert rig.emu.counters.internal_errors == 0
    finally:
        rig.close()


def test_wall_look_ahead_is_bounded_whatever_the_period() -> None:
    """Wall mode computes ticks ahead up to the nominal next SYNC: with a 10 s period that used to be
    ~120 000 ticks kept in memory after one SYNC; the horizon is capped at the top of the 0x1006 range."""
    rig = Rig(make_config(emulator={"clock": "wall"}))
    try:
        rig.enable()
        rig.emu.drive.store.set(0x1006, 0, 10_000_000)  # 10 s
        rig.rpdo(0x0F, 100)
        rig.sync()  # the rig then runs idle work until nothing is left to compute
        ticks = wall_ticks(rig.emu)
        ahead = ticks.frontier - ticks.head.n
        # 100 ms to the (capped) nominal next SYNC + 2 leads of 10 ms, in 1e-4 s ticks, plus a tick or two.
        assert 0 < ahead <= round((0.1 + 2 * 0.01) / rig.emu.plant.step) + 2
    finally:
        rig.close()


def test_huge_period_cannot_stall_the_watchdogs() -> None:
    """The emulator thread on the wall clock: 0x1006 forced to 0xFFFFFFFF, SYNCs keep coming for a
    while, then the controller goes silent. The SYNC watchdog must still trip (before the cap the
    first SYNC alone held the thread for minutes). Bounded wait, no timing claim."""
    cfg = make_config(
        bus={"heartbeat_consumer_ms": 0, "rpdo_timeout_cycles": 1000},
        emulator={"lockstep_sync_timeout_s": 1.0, "abort_connection_option": 1},
    )
    ch = f"fwsim-period-{next(_ids)}"
    emu_tp = CanTransport(can.Bus(interface="virtual", channel=ch))
    master = CanTransport(can.Bus(interface="virtual", channel=ch))
    emu = Emulator(cfg, emu_tp)
    try:
        emu.start()
        SdoClient(master, DRIVE, timeout=5.0).write_int(0x6060, 0, "i8", 10)
        master.send(nmt_message(NmtCommand.START))
        deadline = time.monotonic() + 20.0
        k = 0
        while emu.drive.state is not State.OPERATION_ENABLED:
            assert time.monotonic() < deadline, "drive never enabled"
            cw = (0x06, 0x07)[k] if k < 2 else 0x0F
            master.send(can.Message(arbitration_id=0x202, data=RPDO1_FMT.pack(cw, 100), is_extended_id=False))
            master.send(sync_message())
            k += 1
            time.sleep(0.002)
        emu.drive.store.set(0x1006, 0, HUGE_US)
        for _ in range(3):
            master.send(can.Message(arbitration_id=0x202, data=RPDO1_FMT.pack(0x0F, 100), is_extended_id=False))
            master.send(sync_message())
            time.sleep(0.002)
        deadline = time.monotonic() + 20.0  # the watchdog time is 1 s
        while emu.drive.state is State.OPERATION_ENABLED or emu.motor.current != 0.0:
            assert time.monotonic() < deadline, f"drive still {emu.drive.state.name}: the thread is stalled"
            time.sleep(0.005)
        assert [kind for kind, _ in emu.drive.watchdog_events] == ["sync_controller"]
        assert emu.plant.coarsened >= 1
    finally:
        emu.stop()
        emu_tp.close()
        master.close()
