"""The service gets its emulator from the top: `run` hands it the built-in one, a caller without one is refused."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from acrobot_hil.bus import Transport
from acrobot_hil.cli.common import with_overrides
from acrobot_hil.cli.emulator import builtin_emulator
from acrobot_hil.config import AcrobotConfig, load_config
from acrobot_hil.runtime.service import EXIT_OK, EXIT_USAGE, EmulatorLike, RunOptions, run_service

REPO = Path(__file__).resolve().parents[2]


def _cfg() -> AcrobotConfig:
    overrides = {
        "runtime": {"duration": 0.05, "scheduling": {"realtime": False}},
        "bus": {"heartbeat_consumer_ms": 3000},
        "emulator": {"lockstep_sync_timeout_s": 3.0},
    }
    return with_overrides(load_config(REPO / "configs" / "paper.yaml"), overrides)


def test_a_built_in_run_without_an_emulator_factory_is_refused_and_writes_nothing(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    out = run_service(_cfg(), RunOptions(out=path, show_status=False), echo=lambda _line: None)
    assert out.exit_code == EXIT_USAGE
    assert out.message is not None and "emulator factory" in out.message and "\n" not in out.message
    assert not path.exists()


def test_the_factory_given_is_the_one_that_runs(tmp_path: Path) -> None:
    made: list[EmulatorLike] = []

    def factory(cfg: AcrobotConfig, transport: Transport, on_truth: Any) -> EmulatorLike:
        emu = builtin_emulator(cfg, transport, on_truth)
        made.append(emu)
        return emu

    path = tmp_path / "run.mcap"
    out = run_service(_cfg(), RunOptions(out=path, show_status=False, emulator_factory=factory), echo=lambda _l: None)
    assert out.exit_code == EXIT_OK, out.message
    assert len(made) == 1 and path.is_file()
    assert out.result is not None and out.result.run_cycles > 0
