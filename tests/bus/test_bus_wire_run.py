"""`acrobot-hil run` on the wire-timed bus (lockstep): bus load in the log, determinism kept, the cycle bound."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from acrobot_hil.bus.cycle import layout_bound, layout_worst_case, of_frames
from acrobot_hil.bus.wire import frame_bits
from acrobot_hil.cia import sync_message
from acrobot_hil.cli.common import with_overrides
from acrobot_hil.cli.emulator import builtin_emulator
from acrobot_hil.config import AcrobotConfig, load_config
from acrobot_hil.config.bus import BusConfig
from acrobot_hil.recorder import topics
from acrobot_hil.recorder.reader import read_log
from acrobot_hil.runtime.layout import BusLayout
from acrobot_hil.runtime.service import RunOptions, RunOutcome, run_service

REPO = Path(__file__).resolve().parents[2]
Logs = dict[str, list[tuple[int, dict[str, Any]]]]


def config(wire_time: bool = True, duration: float = 0.3) -> AcrobotConfig:
    cfg = load_config(REPO / "configs" / "paper.yaml")
    return with_overrides(
        cfg,
        {
            # Lockstep, real-time setup off (tests share the process), calm watchdogs for a loaded machine.
            "runtime": {"duration": duration, "pacing": "lockstep", "scheduling": {"realtime": False}},
            "bus": {"wire_time": wire_time, "heartbeat_consumer_ms": 3000},
            "emulator": {"clock": "lockstep", "lockstep_sync_timeout_s": 3.0},
        },
    )


def run(cfg: AcrobotConfig, path: Path) -> tuple[RunOutcome, Logs]:
    out = run_service(
        cfg, RunOptions(out=path, show_status=False, emulator_factory=builtin_emulator), echo=lambda _line: None
    )
    logs: Logs = {}
    for topic, t_ns, msg in read_log(path):
        logs.setdefault(topic, []).append((t_ns, msg))
    return out, logs


@pytest.fixture(scope="module")
def wire_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[RunOutcome, Logs]:
    return run(config(), tmp_path_factory.mktemp("wire") / "run.mcap")


def test_bus_load_in_the_log_is_the_cycle_frames_bits(wire_run: tuple[RunOutcome, Logs]) -> None:
    out, logs = wire_run
    assert out.exit_code == 0, out.message
    assert dict(out.summary)["bus"].startswith("acrobot-wire ")
    frames: dict[int, int] = {}
    for t_ns, f in logs[topics.CAN_FRAMES]:
        frames[t_ns] = frames.get(t_ns, 0) + frame_bits(f["arbitration_id"], bytes.fromhex(f["data"]))
    timing = logs[topics.LOOP_TIMING]
    assert len(timing) >= 300
    capacity = 1_000_000 * 1e-3
    checked = 0
    for t_ns, rec in timing:
        if rec["cycle"] == 0:
            continue  # /can/frames at cycle 0 also holds the boot's frames, which are no cycle's
        assert rec["wire_bits"] == frames[t_ns], rec
        assert rec["bus_load"] == pytest.approx(rec["wire_bits"] / capacity, rel=1e-12)
        # At least SYNC and three TPDOs and the RPDO went by each cycle: more than the layout's bound.
        assert rec["wire_bits"] >= 47 + 111 + 87 + 111 + 79
        checked += 1
    assert checked >= 299
    loads = sorted(rec["bus_load"] for _, rec in timing if rec["cycle"] > 0)
    row = dict(out.summary)["bus load"]
    assert f"max {loads[-1]:.1%}" in row, row


def test_lockstep_stays_deterministic(wire_run: tuple[RunOutcome, Logs], tmp_path: Path) -> None:
    # The plant ignores wall time in lockstep: wire time may only delay frames, never change the
    # trajectory. Same run again, and the same run without wire time: the same states, bit for bit.
    _, logs = wire_run
    states = [m for _, m in logs[topics.STATE]]
    again, logs2 = run(config(), tmp_path / "again.mcap")
    plain, logs3 = run(config(wire_time=False), tmp_path / "plain.mcap")
    assert again.exit_code == 0 and plain.exit_code == 0
    assert dict(plain.summary)["bus"].startswith("virtual ")
    assert [m for _, m in logs2[topics.STATE]] == states
    assert [m for _, m in logs3[topics.STATE]] == states
    assert len(states) >= 300


def test_cycle_bound_of_the_default_layout() -> None:
    layout = BusLayout.from_config(BusConfig())
    b = layout_bound(layout)
    # SYNC 0 bytes, TPDOs 8 + 5 + 8, RPDO 4: 47, 111, 87, 111, 79 bits without stuffing (IFS included).
    assert (b.sync_bits, b.tpdo_bits, b.rpdo_bits) == (47, (111, 87, 111), 79)
    assert b.before_rpdo_s == pytest.approx((47 + 111 + 87 + 111 - 3) * 1e-6)
    assert b.total_s == pytest.approx((47 + 111 + 87 + 111 + 79 - 3) * 1e-6)
    assert b.share(1e-3) == pytest.approx(0.435)
    w = layout_worst_case(layout, bitrate=500_000)
    # Davis et al.: + ⌊(34 + 8n − 1)/4⌋ stuff bits: 8, 24, 18, 24, 16.
    assert w.total_s == pytest.approx((55 + 135 + 105 + 135 + 95 - 3) * 2e-6)
    # A SYNC with its counter (0x1019 > 0) is one byte longer.
    counted = layout_bound(BusLayout.from_config(BusConfig(sync_counter_overflow=10)))
    assert counted.sync_bits == 55
    exact = of_frames(sync_message(), [], sync_message(3), 1e6)
    assert exact.total_bits == frame_bits(0x080) + frame_bits(0x080, b"\x03") - 3
    with pytest.raises(ValueError, match="bitrate"):
        layout_bound(BusLayout.from_config(BusConfig(bitrate=None)))
