"""BusMeter (bits per cycle from a transport's frames), the cycle statistics' bus load, the cycle CLI."""

from __future__ import annotations

import can
import numpy as np
import pytest

from acrobot_hil.bus.cycle import _main as cycle_main
from acrobot_hil.bus.meter import BusMeter
from acrobot_hil.bus.wire import frame_bits
from acrobot_hil.runtime.stats import CycleStats


def frames() -> list[can.Message]:
    return [
        can.Message(arbitration_id=0x080, data=b"", is_extended_id=False),
        can.Message(arbitration_id=0x182, data=bytes(range(8)), is_extended_id=False),
        can.Message(arbitration_id=0x202, data=b"\x0f\x00\x10\x00", is_extended_id=False),
    ]


def test_take_counts_what_the_tap_saw_then_starts_again() -> None:
    meter = BusMeter(1_000_000, 1e-3)
    for m in frames():
        meter.tap(m, "rx")
    want = frame_bits(0x080) + frame_bits(0x182, bytes(range(8))) + frame_bits(0x202, b"\x0f\x00\x10\x00")
    assert meter.take() == want
    assert meter.take() == 0
    assert meter.load(want) == pytest.approx(want / 1000.0)
    assert meter.fields(want) == {"wire_bits": want, "bus_load": pytest.approx(want / 1000.0)}
    assert meter.total_bits == want


def test_past_capacity_frames_are_still_counted_exactly() -> None:
    meter = BusMeter(500_000, 1e-3, capacity=2)
    for m in frames() * 3:
        meter.tap(m, "tx")
    assert len(meter._frames) == 2  # bounded
    one = sum(frame_bits(m.arbitration_id, bytes(m.data)) for m in frames())
    assert meter.take() == 3 * one


def test_no_bitrate_and_unsized_frames() -> None:
    meter = BusMeter(None, 1e-3)
    meter.tap(can.Message(arbitration_id=1, data=bytes(12), is_fd=True), "rx")
    meter.tap(frames()[0], "rx")
    assert meter.take() == frame_bits(0x080)
    assert meter.unsized == 1
    assert meter.load(100) is None and meter.fields(100) == {"wire_bits": 100, "bus_load": None}
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError):
            BusMeter(bad, 1e-3)
    with pytest.raises(ValueError):
        BusMeter(1e6, float("inf"))


def test_cycle_stats_summarise_the_metered_cycles_only() -> None:
    stats = CycleStats(4)
    for bits in (400, 500, 600):
        stats.record(0, 1000, False)
        stats.record_wire(bits)
    stats.record_lost(2_000_000, 2, 1_000_000)  # lost slots have no frames: not metered
    stats.record(0, 1000, False)  # a cycle without a meter reading
    assert stats.wire_bits().tolist() == [400, 500, 600, -1, -1, -1]
    s = stats.summary()
    assert s.wire_bits is not None
    assert (s.wire_bits.p50, s.wire_bits.max) == (500.0, 600.0)
    load = s.bus_load(1_000_000, 1e-3)
    assert load is not None and (load.p50, load.max) == (0.5, 0.6)
    assert load.p99 == pytest.approx(float(np.percentile([0.4, 0.5, 0.6], 99)))
    assert s.bus_load(None, 1e-3) is None
    assert CycleStats(4).summary().wire_bits is None


def test_cycle_cli(capsys: pytest.CaptureFixture[str]) -> None:
    assert cycle_main(["--bitrate", "500000"]) == 0
    out = capsys.readouterr().out
    assert "SYNC 47, TPDOs 111+87+111, RPDO 79 bits" in out and "→RPDO at the drive 864 µs" in out
    for argv in (["--config", "/nonexistent.yaml"], ["--bitrate", "-1"], ["--bitrate", "nan"]):
        assert cycle_main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and err.count("\n") == 1, err
