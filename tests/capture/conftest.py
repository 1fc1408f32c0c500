"""Real `run` logs on the built-in emulator (lockstep, virtual bus), made once per test session."""

from __future__ import annotations

from pathlib import Path

import pytest
from capture_helpers import paper_config

from acrobot_hil.cli.emulator import builtin_emulator
from acrobot_hil.config import AcrobotConfig
from acrobot_hil.runtime.service import RunOptions, run_service


def _run(cfg: AcrobotConfig, path: Path) -> int:
    out = run_service(
        cfg, RunOptions(out=path, show_status=False, emulator_factory=builtin_emulator), echo=lambda _line: None
    )
    assert path.is_file(), out.message
    return out.exit_code


@pytest.fixture(scope="session")
def run_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("capture") / "run.mcap"
    assert _run(paper_config(), path) == 0
    return path


@pytest.fixture(scope="session")
def fault_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A run the drive trips at 0.1 s with an overcurrent EMCY (0x2310): the loop stops, exit 4."""
    path = tmp_path_factory.mktemp("capture") / "fault.mcap"
    cfg = paper_config(emulator={"lockstep_sync_timeout_s": 3.0, "faults": {"overcurrent_at": 0.1}})
    assert _run(cfg, path) == 4
    return path
