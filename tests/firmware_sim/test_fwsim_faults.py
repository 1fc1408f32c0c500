"""Injected faults: drop, corrupt, delay, stopped SYNC, encoder glitch, overcurrent, heartbeat loss."""

from __future__ import annotations

import itertools

import can
import pytest
from fwsim_rig import DRIVE, ENC_FMT, ENCODER, Rig, by_id, emcy_codes, make_config

from acrobot_hil.cia import EmcyCode, NmtCommand, State

PDO_IDS = (0x180 + DRIVE, 0x280 + DRIVE, 0x180 + ENCODER)


def _run(rig: Rig, cycles: int, torque: int = 100) -> list[list[can.Message]]:
    out = []
    for _ in range(cycles):
        rig.rpdo(0x0F, torque)
        out.append(rig.sync())
    return out


def _faulty(**faults: object) -> Rig:
    return Rig(make_config(bus={"rpdo_timeout_cycles": 1000}, emulator={"faults": {"seed": 7, **faults}}))


def test_drop_fraction_is_seeded_and_counted() -> None:
    n = 300
    runs = []
    for _ in range(2):
        rig = _faulty(drop_fraction=0.2)
        try:
            rig.enable()
            before = rig.emu.faults.counters.dropped_tx
            cycles = _run(rig, n)
            received = [sum(1 for f in frames if f.arbitration_id in PDO_IDS) for frames in cycles]
            dropped = rig.emu.faults.counters.dropped_tx - before
            assert sum(received) + dropped == 3 * n
            assert 0.12 < dropped / (3 * n) < 0.28
            assert rig.emu.faults.counters.dropped_rx > 0  # RPDOs are dropped too
            runs.append(received)
        finally:
            rig.close()
    assert runs[0] == runs[1]  # same seed, same frames lost


def test_corrupt_fraction_flips_exactly_one_bit() -> None:
    clean, faulty = Rig(make_config(bus={"rpdo_timeout_cycles": 1000})), _faulty(corrupt_fraction=0.1)
    try:
        # RPDOs are not corrupted here: the faulty rig is compared frame by frame with a clean one,
        # so only TPDO corruption may differ. (RPDO corruption is counted separately.)
        for r in (clean, faulty):
            r.enable()
        start = faulty.emu.faults.counters.corrupted_tx
        flips, counted = 0, 0
        for _ in range(200):
            a = [f for f in _run(clean, 1)[0] if f.arbitration_id in PDO_IDS]
            b = [f for f in _run(faulty, 1)[0] if f.arbitration_id in PDO_IDS]
            if faulty.emu.faults.counters.corrupted_rx:
                break  # a corrupted command reached the drive: from here on the plants may differ
            assert [f.arbitration_id for f in a] == [f.arbitration_id for f in b]
            for fa, fb in zip(a, b, strict=True):
                diff = int.from_bytes(bytes(fa.data), "little") ^ int.from_bytes(bytes(fb.data), "little")
                assert diff == 0 or diff.bit_count() == 1
                flips += diff != 0
            counted = faulty.emu.faults.counters.corrupted_tx - start
        assert flips == counted > 0
    finally:
        clean.close()
        faulty.close()


def test_delayed_tpdos_arrive_after_the_delay() -> None:
    rig = _faulty(delay_fraction=1.0, delay_ms=2.0)
    try:
        rig.enable()
        rig.advance(0.003)
        rig.take()
        rig.rpdo(0x0F)
        frames = rig.sync()
        assert not any(f.arbitration_id in PDO_IDS for f in frames)
        rig.advance(0.0019)
        assert not any(f.arbitration_id in PDO_IDS for f in rig.take())
        rig.advance(0.0002)
        assert sorted(f.arbitration_id for f in rig.take() if f.arbitration_id in PDO_IDS) == sorted(PDO_IDS)
    finally:
        rig.close()


def test_stop_answering_sync() -> None:
    rig = Rig(make_config(bus={"rpdo_timeout_cycles": 1000}, emulator={"faults": {"stop_sync_after": 10}}))
    try:
        rig.nmt(NmtCommand.START)
        cycles = _run(rig, 12)
        answered = [bool(by_id(frames, 0x180 + DRIVE)) for frames in cycles]
        assert answered == [True] * 10 + [False] * 2
        assert rig.emu.faults.counters.syncs_ignored == 2
        assert rig.emu.truth is not None and rig.emu.truth.sync_count == 10
    finally:
        rig.close()


def test_encoder_glitch_is_one_cycle() -> None:
    glitch = 8192
    cfg = make_config(
        bus={"rpdo_timeout_cycles": 1000},
        emulator={"faults": {"encoder_glitch_at": 0.010, "encoder_glitch_counts": glitch}},
    )
    rig = Rig(cfg)
    try:
        rig.enable()
        positions, times = [], []
        for _ in range(20):
            frames = _run(rig, 1, torque=0)[0]
            positions.append(ENC_FMT.unpack(bytes(by_id(frames, 0x180 + ENCODER)[0].data))[0])
            times.append(rig.emu.plant.t)
        k = next(i for i, t in enumerate(times) if t >= 0.010 - 1e-12)
        jumps = [(b - a) & 0xFFFFFFFF for a, b in itertools.pairwise(positions)]
        big = [i + 1 for i, j in enumerate(jumps) if min(j, 2**32 - j) > glitch // 2]
        assert big == [k, k + 1]  # up at the glitch sample, back down at the next
    finally:
        rig.close()


def test_overcurrent_trips_the_drive_at_once() -> None:
    cfg = make_config(bus={"rpdo_timeout_cycles": 1000}, emulator={"faults": {"overcurrent_at": 0.005}})
    rig = Rig(cfg)
    try:
        rig.enable()
        codes = []
        for frames in _run(rig, 10, torque=300):
            codes += emcy_codes(frames)
            if rig.emu.plant.t < 0.005 - 1e-12:
                assert rig.emu.drive.state is State.OPERATION_ENABLED
        assert codes == [EmcyCode.CONTINUOUS_OVERCURRENT]
        assert rig.emu.drive.state is State.FAULT and rig.emu.drive.demand == 0.0
        assert rig.sdo().read_int(0x603F, 0, "u16") == EmcyCode.CONTINUOUS_OVERCURRENT
        assert rig.sdo().read_int(0x1001, 0, "u8") & 0x03 == 0x03  # generic + current
    finally:
        rig.close()


@pytest.mark.parametrize("node", [DRIVE, ENCODER])
def test_heartbeat_loss(node: int) -> None:
    cfg = make_config(bus={"rpdo_timeout_cycles": 1000}, emulator={"faults": {"heartbeat_loss_at": 0.003}})
    rig = Rig(cfg)
    try:
        rig.enable()
        rig.advance(0.2)
        assert by_id(rig.take(), 0x700 + node)
        _run(rig, 5)
        rig.advance(0.5, steps=5)
        assert by_id(rig.take(), 0x700 + node) == []
    finally:
        rig.close()
