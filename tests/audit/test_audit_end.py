"""The proven end on real runs: the service against the emulator on a virtual bus, audited from its log.

Runs that trip (a lost heartbeat, an encoder glitch) go through the loop's stop sequence and log
it: their end is proven. (A recovered log of a killed run fails: tests/audit/test_audit_checks.py.)
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from typer.testing import CliRunner

from acrobot_hil.cli.app import app
from acrobot_hil.cli.common import with_overrides
from acrobot_hil.cli.emulator import builtin_emulator
from acrobot_hil.config import load_config
from acrobot_hil.runtime.service import EXIT_SAFETY, RunOptions, run_service

REPO = Path(__file__).resolve().parents[2]
PROVEN_END = "proven end (stop with torque off)"


def _run(path: Path, calm: bool = True, **sections: dict[str, Any]) -> int:
    overrides: dict[str, Any] = {"runtime": {"scheduling": {"realtime": False}, "pacing": "lockstep"}}
    if calm:  # robust to stalls of a shared machine
        overrides["bus"] = {"heartbeat_consumer_ms": 3000}
        overrides["emulator"] = {"lockstep_sync_timeout_s": 3.0}
    for key, value in sections.items():
        overrides[key] = {**overrides.get(key, {}), **value}
    cfg = with_overrides(load_config(REPO / "configs" / "paper.yaml"), overrides)
    return run_service(
        cfg, RunOptions(out=path, show_status=False, emulator_factory=builtin_emulator), echo=lambda _line: None
    ).exit_code


def _checks(path: Path) -> tuple[int, dict[str, dict[str, str]]]:
    res = CliRunner().invoke(app, ["audit", "--json", str(path)])
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
    return res.exit_code, {c["name"]: c for c in json.loads(res.stdout)["checks"]}


def test_heartbeat_loss_trip_shows_its_stop(tmp_path: Path) -> None:
    path = tmp_path / "hb.mcap"
    code = _run(
        path,
        calm=False,
        emulator={"faults": {"heartbeat_loss_at": 0.2}},
        runtime={"duration": 30.0},
    )
    assert code == EXIT_SAFETY
    code, checks = _checks(path)
    assert checks[PROVEN_END]["status"] == "pass", checks[PROVEN_END]
    assert checks["deadline misses"]["status"] == "n/a"  # lockstep
    assert code == 0


def test_encoder_glitch_trip_shows_its_stop(tmp_path: Path) -> None:
    path = tmp_path / "glitch.mcap"
    # One rejected sample trips when the run of glitches allowed is 1 cycle.
    code = _run(
        path, emulator={"faults": {"encoder_glitch_at": 0.3}}, runtime={"duration": 0.6, "tpdo_timeout_cycles": 1}
    )
    assert code == EXIT_SAFETY
    code, checks = _checks(path)
    assert checks[PROVEN_END]["status"] == "pass", checks[PROVEN_END]
    assert code == 0, checks
