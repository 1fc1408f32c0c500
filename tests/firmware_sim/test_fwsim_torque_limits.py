"""The drive's own torque rating (0x6072 writes beyond it are refused) and the fault-injection hooks a
host-side torque monitor is tested against: torque delivered far below the command, reported
truthfully in 0x6077, and a wild 0x6077 value while the torque applied stays what it is."""

from __future__ import annotations

import pytest
from fwsim_rig import RPDO1_FMT, Rig, make_config, tpdo1

from acrobot_hil.cia import NmtCommand, SdoError
from acrobot_hil.cia.cia402 import SW

TAU_RAW = 400  # commanded per-mille: 40 N·m with the default rated torque (100 N·m)


def _run(rig: Rig, cycles: int, torque: int = TAU_RAW) -> list[tuple[int, int, int]]:
    """TPDO1 (statusword, position, 0x6077 raw) after each of ``cycles`` SYNCs, one cycle period of the
    rig's clock apart (wall mode's plant only moves with the clock)."""
    out = []
    for _ in range(cycles):
        rig.rpdo(0x0F, torque)
        got = tpdo1(rig.sync())
        assert got is not None
        out.append(got)
        rig.advance(rig.cfg.bus.cycle_period)
    return out


# ---- 0x6072 against the hardware rating ----------------------------------------------------------------
@pytest.mark.parametrize(("peak", "ok", "refused"), [(1000.0, 10_000, 10_001), (250.0, 2500, 2501)])
def test_max_torque_above_the_drive_rating_is_refused(peak: float, ok: int, refused: int) -> None:
    rig = Rig(make_config(emulator={"peak_torque": peak}))
    try:
        client = rig.sdo()
        client.write_int(0x6072, 0, "u16", ok)  # exactly the rating: taken
        assert client.read_int(0x6072, 0, "u16") == ok
        for value in (refused, 0xFFFF):
            with pytest.raises(SdoError) as err:
                client.write_int(0x6072, 0, "u16", value)
            assert err.value.code == 0x06090030  # CiA 301: value range of parameter exceeded
            assert client.read_int(0x6072, 0, "u16") == ok
    finally:
        rig.close()


def test_refused_max_torque_leaves_the_clamp_where_it_was() -> None:
    """A foreign node tries to lift 0x6072 to 3000 N·m; the drive keeps clamping at 0x6072 = 5000 ‰."""
    rig = Rig()
    try:
        rig.enable()
        with pytest.raises(SdoError):
            rig.sdo().write_int(0x6072, 0, "u16", 30_000)
        _run(rig, 2, torque=9000)
        assert rig.emu.drive.demand == pytest.approx(500.0)  # the drive's demand, before the motor
    finally:
        rig.close()


def test_max_torque_mapped_into_an_rpdo_is_range_checked_too() -> None:
    """0x6072 is PDO-mappable: a PDO carrying a value past the rating is counted and not applied."""
    rig = Rig(make_config(bus={"rpdo_timeout_cycles": 1000}))
    try:
        c = rig.sdo()
        c.write_int(0x1400, 1, "u32", 0x202 | (1 << 31))  # RPDO1 invalid while it is remapped
        c.write_int(0x1600, 0, "u8", 0)
        c.write_int(0x1600, 1, "u32", 0x60400010)  # controlword
        c.write_int(0x1600, 2, "u32", 0x60710010)  # target torque
        c.write_int(0x1600, 3, "u32", 0x60720010)  # max torque
        c.write_int(0x1600, 0, "u8", 3)
        c.write_int(0x1400, 1, "u32", 0x202)
        rig.nmt(NmtCommand.START)
        before = rig.emu.drive.counters.malformed
        rig.raw(0x202, RPDO1_FMT.pack(0x06, 0) + (20_000).to_bytes(2, "little"))
        rig.sync()
        assert rig.emu.drive.counters.malformed == before + 1
        assert rig.emu.drive.store.get_int(0x6072) == rig.cfg.bus.max_torque_permille
        rig.raw(0x202, RPDO1_FMT.pack(0x06, 0) + (7000).to_bytes(2, "little"))  # within the rating
        rig.sync()
        assert rig.emu.drive.counters.malformed == before + 1
        assert rig.emu.drive.store.get_int(0x6072) == 7000
    finally:
        rig.close()


# ---- fault injection for the host's torque monitor -------------------------------------------------------
@pytest.mark.parametrize("clock", ["lockstep", "wall"])
def test_tiny_current_limit_delivers_little_and_0x6077_says_so(clock: str) -> None:
    """``emulator.motor.current_limit: 5`` (5 A · 1 N·m/A = 5 N·m): 40 N·m commanded, 5 N·m delivered,
    and the torque actual value reports the 5 N·m (50 ‰), not the command."""
    rig = Rig(
        make_config(
            bus={"rpdo_timeout_cycles": 1000},
            emulator={"twin": {"kind": "perfect"}, "clock": clock, "motor": {"current_limit": 5.0}},
        )
    )
    try:
        rig.enable()
        samples = _run(rig, 5)
        sw, _, torque_actual = samples[-1]
        assert torque_actual == 50
        assert rig.emu.truth is not None and rig.emu.truth.tau == pytest.approx(5.0)
        assert rig.emu.drive.demand == pytest.approx(40.0)  # the drive does demand what was commanded
        assert sw & SW.INTERNAL_LIMIT
    finally:
        rig.close()


def test_zero_max_torque_delivers_nothing_and_0x6077_says_so() -> None:
    """``bus.max_torque_permille: 0``: every command is clamped to zero torque, reported as 0 ‰."""
    rig = Rig(make_config(bus={"max_torque_permille": 0, "rpdo_timeout_cycles": 1000}))
    try:
        rig.enable()
        samples = _run(rig, 4)
        assert [s[2] for s in samples] == [0, 0, 0, 0]
        assert rig.emu.truth is not None and rig.emu.truth.tau == 0.0
        assert samples[-1][0] & SW.INTERNAL_LIMIT
    finally:
        rig.close()


@pytest.mark.parametrize("clock", ["lockstep", "wall"])
def test_wild_torque_actual_injected_at_its_time(clock: str) -> None:
    """``faults.torque_actual_at: 0.005`` with the default raw -32768 (-3276.8 N·m): 0x6077 reports it
    from plant time 5 ms on; the torque applied to the plant (truth) stays the 40 N·m commanded."""
    cfg = make_config(
        bus={"rpdo_timeout_cycles": 1000},
        emulator={"twin": {"kind": "perfect"}, "clock": clock, "faults": {"torque_actual_at": 0.005}},
    )
    rig = Rig(cfg)
    try:
        rig.enable()  # plant time starts at the SYNC that enabled operation
        reported, applied, times = [], [], []
        for _ in range(10):
            rig.rpdo(0x0F, TAU_RAW)
            got = tpdo1(rig.sync())
            assert got is not None and rig.emu.truth is not None
            reported.append(got[2])
            applied.append(rig.emu.truth.tau)
            times.append(rig.emu.plant.t)
            rig.advance(rig.cfg.bus.cycle_period)
        first = next(i for i, t in enumerate(times) if t >= 0.005 - 1e-9)
        assert 1 < first < len(times) - 1
        # 0x6077 is the torque over the cycle just ended: zero over the enabling cycle, then the real one.
        assert reported[:first] == [0] + [TAU_RAW] * (first - 1)
        assert reported[first:] == [-32768] * (len(times) - first)
        assert applied[1:] == pytest.approx([40.0] * (len(applied) - 1))  # the plant never saw it
        assert rig.emu.faults.counters.events_fired == 1
    finally:
        rig.close()
