"""Boot failures: missing node, SDO abort, refused mode. Each is one line, exit 3, drive left off."""

from __future__ import annotations

import subprocess
import sys
import uuid
from pathlib import Path
from typing import Any

from rt_helpers import REPO, paper_config, run

from acrobot_hil.bus import Transport
from acrobot_hil.cia import NmtState, Obj, SdoAbortCode, State
from acrobot_hil.cli.emulator import builtin_emulator
from acrobot_hil.config import AcrobotConfig
from acrobot_hil.runtime.boot import BOOT_EXIT_CODE, configuration
from acrobot_hil.runtime.layout import BusLayout
from firmware_sim.emulator import Emulator
from firmware_sim.store import SdoRefusedError


class Capture:
    """Emulator factory that keeps the emulator, optionally altering it before it starts."""

    def __init__(self, alter: Any = None, cfg: AcrobotConfig | None = None) -> None:
        self.alter, self.cfg = alter, cfg
        self.emulator: Emulator | None = None

    def __call__(self, cfg: AcrobotConfig, transport: Transport, on_truth: Any) -> Emulator:
        emu = builtin_emulator(self.cfg or cfg, transport, on_truth)
        assert isinstance(emu, Emulator)
        if self.alter is not None:
            self.alter(emu)
        self.emulator = emu
        return emu


def _refuse(index: int, code: int) -> Any:
    def alter(emu: Emulator) -> None:
        def hook(_index: int, _sub: int, _value: object) -> None:
            raise SdoRefusedError(code)

        emu.drive.store.write_hooks[index] = hook

    return alter


def _assert_left_off(emu: Emulator | None) -> None:
    assert emu is not None
    assert emu.drive.state is not State.OPERATION_ENABLED
    assert emu.motor.torque == 0.0
    assert {n.nmt_state for n in emu.nodes} <= {NmtState.PRE_OPERATIONAL}


def test_missing_node_names_node_channel_and_timeout(tmp_path: Path) -> None:
    cfg = paper_config(bus={"encoder_node_id": 5}, runtime={"boot_timeout": 0.3})
    cap = Capture(cfg=paper_config())  # the emulator's encoder answers as node 3
    out, _ = run(cfg, tmp_path / "run.mcap", emulator_factory=cap)
    assert out.exit_code == BOOT_EXIT_CODE
    assert out.message is not None and out.message.startswith("no boot-up from node 5 on acrobot-hil-")
    assert out.message.endswith("within 0.3 s") and "\n" not in out.message
    _assert_left_off(cap.emulator)


def test_sdo_abort_is_reported_with_object_and_code(tmp_path: Path) -> None:
    cap = Capture(_refuse(Obj.HEARTBEAT_PRODUCER, SdoAbortCode.INVALID_VALUE))
    out, logs = run(paper_config(), tmp_path / "run.mcap", emulator_factory=cap)
    assert out.exit_code == BOOT_EXIT_CODE
    assert out.message == "drive (node 2) refused heartbeat producer time 0x1017:00 = 100 (SDO abort 0x06090030)"
    _assert_left_off(cap.emulator)
    assert any(m["kind"] == "torque_off" for _, m in logs["/safety/events"])
    # The boot's frames are in the log, down to the aborted SDO (server→client 0x582, command 0x80).
    sdo_aborts = [m for _, m in logs["/can/frames"] if m["arbitration_id"] == 0x582 and m["data"].startswith("80")]
    assert sdo_aborts and sdo_aborts[0]["data"].endswith("30000906")


def test_refused_mode_cst(tmp_path: Path) -> None:
    cap = Capture(_refuse(Obj.MODES_OF_OPERATION, SdoAbortCode.INVALID_VALUE))
    out, _ = run(paper_config(), tmp_path / "run.mcap", emulator_factory=cap)
    assert out.exit_code == BOOT_EXIT_CODE
    assert out.message == "drive refused mode CST (SDO abort 0x06090030)"
    _assert_left_off(cap.emulator)


def test_enable_failure_leaves_the_drive_disabled(tmp_path: Path) -> None:
    # The drive accepts every write but never leaves Switched on: the last boot step fails, after
    # "switch on" went out. Safe-off must still bring it back to Switch on disabled.
    def alter(emu: Emulator) -> None:
        original = emu.drive.controlword

        def stuck(cw: int) -> None:
            if cw & 0x0F != 0x0F:
                original(cw)

        emu.drive.store.write_hooks[Obj.CONTROLWORD] = lambda _i, _s, v: stuck(int(v))  # type: ignore[arg-type]

    cap = Capture(alter)
    out, _ = run(paper_config(runtime={"state_timeout": 0.2}), tmp_path / "run.mcap", emulator_factory=cap)
    assert out.exit_code == BOOT_EXIT_CODE
    assert out.message is not None and out.message.startswith("drive did not reach operation_enabled")
    assert cap.emulator is not None and cap.emulator.drive.state is State.SWITCH_ON_DISABLED
    _assert_left_off(cap.emulator)


def test_configuration_covers_the_issue_list() -> None:
    writes = configuration(BusLayout.from_config(paper_config().bus))
    objects = {(w.node_id, w.index) for w in writes}
    for needed in (0x6060, 0x1400, 0x1600, 0x1800, 0x1A00, 0x1801, 0x1A01, 0x1006, 0x1017, 0x1016, 0x6072):
        assert (2, needed) in objects, hex(needed)
    for needed in (0x1800, 0x1A00, 0x1006, 0x1017):
        assert (3, needed) in objects, hex(needed)
    assert writes[0].index == Obj.MODES_OF_OPERATION and writes[0].value == 10


def test_cli_exit_code_and_one_line_error_without_any_node(tmp_path: Path) -> None:
    channel = f"nobody-{uuid.uuid4().hex[:6]}"
    cfg = tmp_path / "fast.yaml"
    cfg.write_text((REPO / "configs" / "paper.yaml").read_text() + "runtime:\n  boot_timeout: 0.2\n")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "acrobot_hil.cli",
            "run",
            "--config",
            str(cfg),
            "--interface",
            "virtual",
            "--iface",
            channel,
            "--out",
            str(tmp_path / "x.mcap"),
            "--no-status",
        ],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    assert proc.returncode == BOOT_EXIT_CODE, proc.stderr
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert errors == [f"error: no boot-up from node 2 on {channel} within 0.2 s"]
    assert "Traceback" not in proc.stderr
