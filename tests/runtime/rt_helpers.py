"""Helpers for on-bus runtime tests: the real service against the real emulator on a virtual bus."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from acrobot_hil.cli.common import with_overrides
from acrobot_hil.cli.emulator import builtin_emulator
from acrobot_hil.config import AcrobotConfig, load_config
from acrobot_hil.recorder.reader import read_log
from acrobot_hil.runtime.service import RunOptions, RunOutcome, run_service

REPO = Path(__file__).resolve().parents[2]

# Robust to machine stalls: a loaded CI box can freeze a process for ~0.3 s, which is not what
# most tests are about (the watchdog tests keep the real times).
CALM_BUS = {"heartbeat_consumer_ms": 3000}
CALM_EMU = {"lockstep_sync_timeout_s": 3.0}


# The perfect twin with the measurement handed to the law as is: the exact-model case. The bus reference
# (rt_bus_model, on the closed-loop core) models it and the default realistic twin with its Kalman stage
# alike; the MPC's bus test (test_mpc_service) and the 500 Hz test use this one.
PERFECT: dict[str, Any] = {"emulator": {"twin": {"kind": "perfect"}}, "estimator": {"kind": "none"}}


def perfect_paper_config(calm: bool = True, **sections: Any) -> AcrobotConfig:
    """``paper_config`` on the perfect twin with no estimator."""
    merged: dict[str, Any] = {k: dict(v) for k, v in PERFECT.items()}
    for key, value in sections.items():
        merged[key] = {**merged.get(key, {}), **value}
    return paper_config(calm, **merged)


def paper_config(calm: bool = True, **sections: Any) -> AcrobotConfig:
    """configs/paper.yaml with nested overrides; real-time setup off (tests share the process)."""
    cfg = load_config(REPO / "configs" / "paper.yaml")
    overrides: dict[str, Any] = {"runtime": {"scheduling": {"realtime": False}}}
    if calm:
        overrides["bus"] = dict(CALM_BUS)
        overrides["emulator"] = dict(CALM_EMU)
    for key, value in sections.items():
        overrides[key] = {**overrides.get(key, {}), **value}
    return with_overrides(cfg, overrides)


Logs = dict[str, list[tuple[int, dict[str, Any]]]]


def read_all(path: Path) -> Logs:
    logs: Logs = {}
    for topic, t_ns, msg in read_log(path):
        logs.setdefault(topic, []).append((t_ns, msg))
    return logs


def run(cfg: AcrobotConfig, path: Path, **opts: Any) -> tuple[RunOutcome, Logs]:
    opts.setdefault("emulator_factory", builtin_emulator)  # no bus named: the built-in emulator
    out = run_service(cfg, RunOptions(out=path, show_status=False, **opts), echo=lambda _line: None)
    return out, (read_all(path) if path.exists() else {})
