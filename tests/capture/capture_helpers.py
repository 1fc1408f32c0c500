"""Helpers for the capture tests: the paper config with CI-proof watchdogs."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from acrobot_hil.cli.common import with_overrides
from acrobot_hil.config import AcrobotConfig, load_config

REPO = Path(__file__).resolve().parents[2]


def paper_config(**sections: Any) -> AcrobotConfig:
    """configs/paper.yaml, real-time setup off, watchdogs that a stalled CI host does not trip."""
    cfg = load_config(REPO / "configs" / "paper.yaml")
    overrides: dict[str, Any] = {
        "runtime": {"scheduling": {"realtime": False}, "duration": 0.3},
        "bus": {"heartbeat_consumer_ms": 3000},
        "emulator": {"lockstep_sync_timeout_s": 3.0},
    }
    for key, value in sections.items():
        overrides[key] = {**overrides.get(key, {}), **value}
    return with_overrides(cfg, overrides)
