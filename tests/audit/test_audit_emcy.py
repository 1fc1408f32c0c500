"""The audit's "EMCY frames" check: error resets (code 0x0000) are information, every other EMCY a fault."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from test_audit_checks import Hook, _audit, _run_log
from typer.testing import CliRunner

from acrobot_hil.bus import open_transport
from acrobot_hil.cli.app import app
from acrobot_hil.cli.common import with_overrides
from acrobot_hil.cli.emulator import builtin_emulator
from acrobot_hil.config import load_config
from acrobot_hil.recorder import topics
from acrobot_hil.runtime.service import EXIT_OK, EXIT_SAFETY, RunOptions, run_service

REPO = Path(__file__).resolve().parents[2]
NAME = "EMCY frames"


def _emcy_frame(data: str | None, node: int = 2) -> Hook:
    """A hook adding one EMCY frame from ``node`` at cycle 88 (``data`` None: no data field at all)."""

    def hook(i: int, msgs: dict[str, dict[str, Any]], extra: list[tuple[str, dict[str, Any]]]) -> None:
        if i == 88:
            frame = dict(msgs[topics.CAN_FRAMES], arbitration_id=0x080 + node)
            if data is None:
                frame.pop("data", None)
            else:
                frame.update(data=data, dlc=len(data) // 2)
            extra.append((topics.CAN_FRAMES, frame))

    return hook


def _check(data: dict[str, Any] | None) -> dict[str, str]:
    assert data is not None
    return next(c for c in data["checks"] if c["name"] == NAME)


def test_error_reset_alone_passes_and_is_reported(tmp_path: Path) -> None:
    code, _, data = _audit(str(_run_log(tmp_path / "reset.mcap", _emcy_frame("0000000000000000"))))
    check = _check(data)
    assert check["status"] == "pass"
    assert check["value"] == "0 faults, 1 error reset (informational), 0 events"
    assert code == 0


def test_fault_code_fails_and_is_named(tmp_path: Path) -> None:
    code, _, data = _audit(str(_run_log(tmp_path / "fault.mcap", _emcy_frame("1023030000000000"))))
    check = _check(data)
    assert check["status"] == "fail"
    assert check["value"].startswith("1 fault, 0 error resets (informational), 0 events")
    assert "EMCY continuous_overcurrent (0x2310)" in check["value"]
    # The runtime would have tripped on it; this log holds no trip, so nothing covers it.
    assert check["detail"].startswith("1 of 1 not followed by a tripping safety event; first: ")
    assert "from node 2 at 0.088 s" in check["detail"]
    assert code == 1


def test_fault_followed_by_its_trip_is_counted_as_handled(tmp_path: Path) -> None:
    frame = _emcy_frame("1023030000000000")

    def hook(i: int, msgs: dict[str, dict[str, Any]], extra: list[tuple[str, dict[str, Any]]]) -> None:
        frame(i, msgs, extra)
        if i == 88:
            event = {"kind": "emcy", "reason": "EMCY 0x2310", "cycle": i, "trip": True}
            extra += [(topics.SAFETY_EVENTS, event), (topics.SAFETY_EVENTS, {**event, "kind": "torque_off"})]
        if i >= 88:
            msgs[topics.COMMAND]["tau_a"] = 0.0

    code, _, data = _audit(str(_run_log(tmp_path / "tripped.mcap", hook)))
    check = _check(data)
    assert check["status"] == "fail"  # a fault is a fault, handled or not
    assert check["value"].startswith("1 fault, 0 error resets (informational), 1 event")
    assert check["detail"].startswith("0 of 1 not followed by a tripping safety event")
    assert data is not None and [c["name"] for c in data["checks"] if c["status"] == "fail"] == [NAME]
    assert code == 1


def test_malformed_emcy_frame_fails(tmp_path: Path) -> None:
    code, _, data = _audit(str(_run_log(tmp_path / "short.mcap", _emcy_frame("102303"))))
    check = _check(data)
    assert check["status"] == "fail"
    assert "EMCY of unknown code (malformed: 3 bytes, not 8)" in check["value"]
    assert code == 1


def test_log_without_frame_data_still_audits(tmp_path: Path) -> None:
    """An older log whose /can/frames carry no ``data``: an EMCY's code is unknown, so it is a fault."""

    def strip(i: int, msgs: dict[str, dict[str, Any]], extra: list[tuple[str, dict[str, Any]]]) -> None:
        del msgs[topics.CAN_FRAMES]["data"]

    code, _, data = _audit(str(_run_log(tmp_path / "nodata.mcap", strip)))
    assert code == 0 and _check(data)["status"] == "pass"

    def strip_and_emcy(i: int, msgs: dict[str, dict[str, Any]], extra: list[tuple[str, dict[str, Any]]]) -> None:
        strip(i, msgs, extra)
        _emcy_frame(None)(i, msgs, extra)

    code, _, data = _audit(str(_run_log(tmp_path / "nodata-emcy.mcap", strip_and_emcy)))
    check = _check(data)
    assert check["status"] == "fail" and "unknown code (no frame data in the log)" in check["value"]
    assert code == 1


def test_status_code_without_frames_is_one_fault(tmp_path: Path) -> None:
    """Frames not logged: /drive/status's sticky emcy_code is the evidence, counted once per new code."""

    def hook(i: int, msgs: dict[str, dict[str, Any]], extra: list[tuple[str, dict[str, Any]]]) -> None:
        del msgs[topics.CAN_FRAMES]
        if i >= 150:
            msgs[topics.DRIVE_STATUS]["emcy_code"] = 0x8130 if i < 300 else 0x8250

    code, _, data = _audit(str(_run_log(tmp_path / "status.mcap", hook)))
    check = _check(data)
    assert check["status"] == "fail"
    assert check["value"].startswith("2 faults, 0 error resets (informational), 0 events: ")
    assert "(0x8130)" in check["value"] and "(0x8250)" in check["value"]
    assert "from /drive/status at 0.15 s" in check["detail"]
    assert code == 1


def test_cli_summary_line_follows_the_emcy_verdict(tmp_path: Path) -> None:
    reset = _run_log(tmp_path / "reset.mcap", _emcy_frame("0000000000000000"))
    fault = _run_log(tmp_path / "fault.mcap", _emcy_frame("1023030000000000"))
    res = CliRunner().invoke(app, ["audit", str(reset)])
    assert res.exit_code == 0
    lines = res.stdout.splitlines()
    assert any(line.startswith(NAME) and " PASS " in line and "1 error reset (informational)" in line for line in lines)
    assert lines[-1] == "audit PASS (13 checks pass, 0 fail, 0 not applicable)"
    res = CliRunner().invoke(app, ["audit", str(fault)])
    assert res.exit_code == 1
    lines = res.stdout.splitlines()
    assert any(line.startswith(NAME) and " FAIL " in line and "(0x2310)" in line for line in lines)
    assert lines[-1] == "audit FAIL (12 checks pass, 1 fail, 0 not applicable)"


def test_run_after_a_drive_fault_audits_clean(tmp_path: Path) -> None:
    """One emulator, two runs. The first ends in an overcurrent fault (EMCY 0x2310) and fails the audit;
    the second boots, clears the fault (the drive answers the fault reset with EMCY 0x0000, logged in its
    /can/frames) and runs clean: its audit passes."""
    cfg = with_overrides(
        load_config(REPO / "configs" / "paper.yaml"),
        {
            "runtime": {"scheduling": {"realtime": False}, "duration": 0.3, "pacing": "lockstep"},
            "bus": {"heartbeat_consumer_ms": 3000},  # robust to stalls of this shared machine
            "emulator": {"lockstep_sync_timeout_s": 3.0, "faults": {"overcurrent_at": 0.1}},  # fires once
        },
    )
    channel = f"audit-emcy-{tmp_path.name}"
    emu_bus = open_transport("virtual", channel)
    emulator = builtin_emulator(cfg, emu_bus, lambda _sample: None)
    emulator.start()
    try:
        outcomes = []
        for name in ("first", "second"):
            opts = RunOptions(interface="virtual", channel=channel, out=tmp_path / f"{name}.mcap", show_status=False)
            outcomes.append(run_service(cfg, opts, echo=lambda _line: None).exit_code)
    finally:
        emulator.stop()
        emu_bus.close()
    assert outcomes == [EXIT_SAFETY, EXIT_OK]

    code, _, data = _audit(str(tmp_path / "first.mcap"))
    check = _check(data)
    assert code == 1 and check["status"] == "fail"
    # One fault although both the frame and /drive/status's emcy_code show it; the run tripped on it.
    assert check["value"].startswith("1 fault, 0 error resets (informational), 1 event: ")
    assert "(0x2310)" in check["value"]
    assert check["detail"].startswith("0 of 1 not followed by a tripping safety event")

    code, out, data = _audit(str(tmp_path / "second.mcap"))
    check = _check(data)
    assert check["status"] == "pass"
    assert check["value"] == "0 faults, 1 error reset (informational), 0 events"
    assert data is not None and data["passed"], out
    assert code == 0
