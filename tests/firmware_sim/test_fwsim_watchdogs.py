"""The drive's own watchdogs: RPDO deadline, SYNC loss (both clock modes), controller heartbeat loss.

Timing is counted in SYNC cycles (lockstep) or on the rig's manual clock: nothing here is timed.
"""

from __future__ import annotations

import can
import pytest
from fwsim_rig import DRIVE, Rig, emcy_codes, make_config

from acrobot_hil.cia import EmcyCode, NmtCommand, NmtState, State, heartbeat_message

TAU_RAW = 400  # per-mille → 40 N·m with the default rated torque


def _run_enabled(rig: Rig, cycles: int, torque: int = TAU_RAW) -> list[can.Message]:
    frames: list[can.Message] = []
    for _ in range(cycles):
        rig.rpdo(0x0F, torque)
        frames += rig.sync()
    return frames


@pytest.mark.parametrize(
    ("option", "final"),
    [(1, State.FAULT), (2, State.SWITCH_ON_DISABLED), (3, State.SWITCH_ON_DISABLED)],
)
def test_rpdo_timeout_fires_after_configured_cycles_and_ramps_torque(option: int, final: State) -> None:
    n, ramp = 5, 3
    rig = Rig(
        make_config(
            bus={"rpdo_timeout_cycles": n},
            emulator={
                "twin": {"kind": "perfect"},
                "abort_connection_option": option,
                "quick_stop_option": 2,
                "stop_ramp_cycles": ramp,
            },
        )
    )
    try:
        rig.enable()
        _run_enabled(rig, 10)
        tau0 = rig.emu.drive.demand
        assert tau0 == pytest.approx(40.0)
        applied = []
        for k in range(1, n + ramp + 4):
            frames = rig.sync()  # controller silent: no RPDO
            codes = emcy_codes(frames)
            assert (EmcyCode.RPDO_TIMEOUT in codes) == (k == n), f"EMCY at missed cycle {k}"
            applied.append(rig.emu.truth.tau if rig.emu.truth else None)
        # truth τ at SYNC j is the demand set at SYNC j-1; the timeout is detected at SYNC n.
        assert applied[:n] == pytest.approx([tau0] * n)
        after = applied[n:]
        if option == 2:
            assert after == [0.0] * len(after)  # disable voltage: off at once
        else:
            assert after[: ramp - 1] == pytest.approx([tau0 * (1 - i / ramp) for i in range(1, ramp)])
            assert after[ramp - 1 :] == [0.0] * (len(after) - ramp + 1)
        assert rig.emu.drive.state is final
        assert rig.emu.drive.watchdog_events == [("rpdo_timeout", 10 + 3 + n)]
    finally:
        rig.close()


def test_torque_stays_zero_until_fault_reset() -> None:
    rig = Rig(make_config(bus={"rpdo_timeout_cycles": 2}, emulator={"abort_connection_option": 1}))
    try:
        rig.enable()
        _run_enabled(rig, 3)
        rig.sync()
        rig.sync()
        assert rig.emu.drive.state is State.FAULT
        _run_enabled(rig, 5)  # the controller comes back commanding torque: ignored while in Fault
        assert rig.emu.drive.demand == 0.0 and rig.emu.drive.state is State.FAULT
        rig.rpdo(0x80)
        frames = rig.sync()
        assert rig.emu.drive.state is State.SWITCH_ON_DISABLED
        assert EmcyCode.NO_ERROR not in emcy_codes(frames)  # held back by the 0x1015 inhibit time (10 ms)
        rig.advance(0.011)
        assert emcy_codes(rig.take()) == [EmcyCode.NO_ERROR]  # "error reset"
        for cw in (0x06, 0x07, 0x0F):
            rig.rpdo(cw, TAU_RAW)
            rig.sync()
        _run_enabled(rig, 1)
        assert rig.emu.drive.demand == pytest.approx(40.0)
    finally:
        rig.close()


def test_rpdo_timeout_disarmed_outside_operation_enabled(rig: Rig) -> None:
    rig.nmt(NmtCommand.START)
    for _ in range(50):
        assert EmcyCode.RPDO_TIMEOUT not in emcy_codes(rig.sync())
    assert rig.emu.drive.state is State.SWITCH_ON_DISABLED


def test_sync_loss_in_wall_clock_mode() -> None:
    cfg = make_config(bus={"sync_timeout_cycles": 20}, emulator={"clock": "wall", "abort_connection_option": 1})
    rig = Rig(cfg)
    try:
        rig.enable()
        for _ in range(10):
            rig.advance(0.001)
            _run_enabled(rig, 1)
        for _ in range(19):
            rig.advance(0.001)
            assert EmcyCode.SYNC_CONTROLLER not in emcy_codes(rig.take())
        rig.advance(0.0015)
        assert EmcyCode.SYNC_CONTROLLER in emcy_codes(rig.take())
        assert rig.emu.drive.state is State.FAULT  # the wall-clock ramp ran without SYNC
        assert rig.emu.drive.demand == 0.0
        t_before = rig.emu.plant.t
        rig.advance(0.010)
        assert rig.emu.plant.t == pytest.approx(t_before + 0.010)  # wall mode: the plant keeps running
    finally:
        rig.close()


def test_sync_loss_in_lockstep_mode_uses_a_wall_clock_watchdog() -> None:
    rig = Rig(make_config(emulator={"lockstep_sync_timeout_s": 0.2, "stop_ramp_cycles": 10}))
    try:
        rig.enable()
        _run_enabled(rig, 5)
        assert rig.emu.drive.demand != 0.0
        rig.advance(0.19)
        assert emcy_codes(rig.take()) == []
        rig.advance(0.02)
        assert EmcyCode.SYNC_CONTROLLER in emcy_codes(rig.take())
        # No further cycles will come: torque is cut at once, not ramped over 10 cycles.
        assert rig.emu.drive.state is State.FAULT
        assert rig.emu.drive.demand == 0.0 and rig.emu.motor.torque == 0.0
    finally:
        rig.close()


@pytest.mark.parametrize("clock", ["lockstep", "wall"])
def test_controller_heartbeat_loss(clock: str) -> None:
    cfg = make_config(
        bus={"heartbeat_consumer_ms": 100, "controller_node_id": 1},
        emulator={"clock": clock, "lockstep_sync_timeout_s": 10.0},
    )
    rig = Rig(cfg)
    try:
        rig.enable()
        last_hb = detected = None
        for ms in range(300):
            if ms % 50 == 0 and ms <= 100:
                rig.send(heartbeat_message(1, NmtState.OPERATIONAL))
                last_hb = rig.clock.t
            rig.advance(0.001)
            if EmcyCode.HEARTBEAT in emcy_codes(rig.take() + _run_enabled(rig, 1)):
                detected = rig.clock.t
                break
        assert last_hb is not None and detected is not None
        assert 0.100 < detected - last_hb <= 0.101 + 1e-9  # first poll after the 100 ms timeout
        assert rig.emu.drive.state in (State.FAULT, State.FAULT_REACTION_ACTIVE)
        _run_enabled(rig, 2)
        assert rig.emu.drive.state is State.FAULT and rig.emu.drive.demand == 0.0
    finally:
        rig.close()


@pytest.mark.parametrize("clock", ["lockstep", "wall"])
def test_heartbeat_monitoring_starts_with_the_first_heartbeat(clock: str) -> None:
    rig = Rig(make_config(emulator={"clock": clock}))  # default consumer timeout 300 ms
    try:
        rig.enable()

        def run_ms(ms: int) -> list[int]:  # wall and SYNC time advance together, one SYNC per ms
            codes: list[int] = []
            for _ in range(ms):
                rig.advance(0.001)
                codes += emcy_codes(rig.take() + _run_enabled(rig, 1))
            return codes

        assert EmcyCode.HEARTBEAT not in run_ms(50)
        assert rig.emu.drive.watchdog_events == []  # not armed since boot either (an EMCY then would be lost)
        rig.send(heartbeat_message(1, NmtState.OPERATIONAL))
        assert EmcyCode.HEARTBEAT not in run_ms(290)
        assert EmcyCode.HEARTBEAT in run_ms(20)
    finally:
        rig.close()


def _lockstep_on_a_host(wall_per_cycle: float, hb_every: int, beats: int) -> tuple[int, int | None]:
    """A lockstep run with a 100 ms heartbeat consumer on a host that takes ``wall_per_cycle`` s per 1 ms
    cycle; the controller beats every ``hb_every`` cycles, ``beats`` times, then goes silent while SYNC and
    RPDOs go on. (cycle of the last heartbeat, cycle at which EMCY 0x8130 came or None)."""
    cfg = make_config(bus={"heartbeat_consumer_ms": 100, "rpdo_timeout_cycles": 10}, emulator={"clock": "lockstep"})
    rig = Rig(cfg)
    try:
        rig.enable()
        last = 0
        for cycle in range(hb_every * beats + 2000):
            if cycle % hb_every == 0 and cycle // hb_every < beats:
                rig.send(heartbeat_message(1, NmtState.OPERATIONAL))
                last = cycle
            rig.advance(wall_per_cycle)
            codes = emcy_codes(rig.take() + _run_enabled(rig, 1))
            assert EmcyCode.RPDO_TIMEOUT not in codes and EmcyCode.SYNC_CONTROLLER not in codes
            if EmcyCode.HEARTBEAT in codes:
                return last, cycle
        return last, None
    finally:
        rig.close()


def test_lockstep_heartbeat_on_time_in_plant_time_does_not_trip_on_a_slow_host() -> None:
    # Host 5x slower than real time: beats every 25 cycles are 125 ms of wall time apart (past the 100 ms
    # timeout, which tripped EMCY 0x8130 when the consumer ran on the wall clock) but 25 ms of SYNC time.
    last, tripped = _lockstep_on_a_host(wall_per_cycle=0.005, hb_every=25, beats=40)
    assert last == 25 * 39
    # Silent: found at the first SYNC past 100 ms of SYNC time (the wall time was long past it).
    assert tripped is not None and tripped - last == 100


def test_lockstep_heartbeat_on_time_in_wall_time_does_not_trip_on_a_fast_host() -> None:
    # Host 5x faster: the controller beats on the wall clock, every 50 ms of wall time = 250 SYNCs; SYNC time
    # alone would call that 250 ms late.
    last, tripped = _lockstep_on_a_host(wall_per_cycle=0.0002, hb_every=250, beats=8)
    assert last == 250 * 7
    # Silent: found once 100 ms of wall time have passed too (500 cycles, give or take the float sum).
    assert tripped is not None and 499 <= tripped - last <= 501


def test_lockstep_without_sync_is_the_sync_loss_watchdogs_business() -> None:
    """No SYNC at all: SYNC time stands still, so the heartbeat watchdog cannot call a beat late; the
    wall-clock SYNC-loss fallback (``lockstep_sync_timeout_s``) cuts the torque instead."""
    rig = Rig(make_config(bus={"heartbeat_consumer_ms": 100}, emulator={"lockstep_sync_timeout_s": 0.5}))
    try:
        rig.enable()
        rig.send(heartbeat_message(1, NmtState.OPERATIONAL))
        _run_enabled(rig, 3)
        rig.advance(0.45, steps=45)
        assert emcy_codes(rig.take()) == []
        rig.advance(0.1, steps=10)
        assert EmcyCode.SYNC_CONTROLLER in emcy_codes(rig.take(), DRIVE)
        assert rig.emu.drive.state is State.FAULT and rig.emu.motor.torque == 0.0
    finally:
        rig.close()
