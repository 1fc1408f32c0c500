"""/can/frames has one bus clock: sent and received frames, boot and stop frames included, are all stamped.

A real `run` (service, emulator, virtual bus) logs every frame. A received frame carries the bus's
receive timestamp (UNIX time on the virtual bus and on SocketCAN); a sent frame is stamped by the
loop's tap right after the send, on the same clock. So every frame's bus_time lies between the
wall-clock readings taken before and after the run, whatever its direction (a sent frame used to say
0.0). The bounds are the test's own clock readings, not durations, so a slow machine cannot break it.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import pytest
from conftest import raw_messages

from acrobot_hil.cli.common import with_overrides
from acrobot_hil.cli.emulator import builtin_emulator
from acrobot_hil.config import load_config
from acrobot_hil.recorder import topics
from acrobot_hil.runtime.service import RunOptions, run_service

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("recorder_backend", ["process"], indirect=True)
def test_sent_and_received_frames_share_one_bus_clock(tmp_path: Path) -> None:
    cfg = with_overrides(
        load_config(REPO / "configs" / "paper.yaml"),
        {
            "runtime": {"duration": 0.3, "scheduling": {"realtime": False}, "log_frames": True},
            "bus": {"heartbeat_consumer_ms": 3000},  # a stalled CI host must not end the run early
            "emulator": {"lockstep_sync_timeout_s": 3.0},
        },
    )
    path = tmp_path / "run.mcap"
    before = time.time()
    out = run_service(
        cfg, RunOptions(out=path, show_status=False, emulator_factory=builtin_emulator), echo=lambda _line: None
    )
    after = time.time()
    assert out.exit_code == 0, out.message
    frames: list[dict[str, Any]] = [m for _, _, m in raw_messages(path, [topics.CAN_FRAMES])]
    by_direction = {d: [f for f in frames if f["direction"] == d] for d in ("tx", "rx")}
    assert len(by_direction["tx"]) > 300 and len(by_direction["rx"]) > 300  # SYNC/RPDO out, TPDOs in
    outside = [f for f in frames if not before <= f["bus_time"] <= after]
    assert outside == [], f"{len(outside)} of {len(frames)} frames off the bus clock, e.g. {outside[:2]}"
    # Boot frames (SDO, NMT) come before the first cycle's and keep their own, earlier, times.
    nmt_start = [f for f in by_direction["tx"] if f["arbitration_id"] == 0x000 and f["data"].startswith("01")]
    syncs = [f for f in by_direction["tx"] if f["arbitration_id"] == 0x080]
    assert nmt_start and syncs and nmt_start[0]["bus_time"] <= syncs[0]["bus_time"]
