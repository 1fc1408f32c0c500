"""`acrobot-hil audit` on real MCAP logs: each check passes on a clean run and fails on its violation."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml
from typer.testing import CliRunner

from acrobot_hil.cli.app import app
from acrobot_hil.config import AcrobotConfig, dump_config
from acrobot_hil.recorder import Recorder, RunMetadata, topics

CFG = AcrobotConfig()
N = 400
Hook = Callable[[int, dict[str, dict[str, Any]], list[tuple[str, dict[str, Any]]]], None]


def _run_log(path: Path, hook: Hook | None = None, run_topics: bool = True, cfg: AcrobotConfig = CFG) -> Path:
    """A short, clean 1 kHz run; ``hook(cycle, msgs, extra)`` may alter this cycle's messages or add some."""
    with Recorder.open(path, RunMetadata.collect(command="run", interface="virtual", channel="x"), cfg) as rec:
        for i in range(N):
            t = i * 1e-3
            th = 0.01 * math.sin(t)
            msgs: dict[str, dict[str, Any]] = {
                topics.STATE: {"theta_p": th, "theta_a": -th, "omega_p": 0.01, "omega_a": -0.01},
                topics.COMMAND: {"tau_a": 2.0, "tau_raw": 2.0},
                topics.COM: {"theta_s": th / 2, "r_s": 1.0, "omega_s": 0.0, "r_dot": 0.0, "T_s": None, "R_s": None},
            }
            if run_topics:
                msgs[topics.LOOP_TIMING] = {
                    "cycle": i,
                    "wakeup_jitter": 1e-5,
                    "sync_to_rpdo": 2e-4,
                    "deadline_miss": False,
                }
                msgs[topics.DRIVE_STATUS] = {
                    "statusword": 0x0237,
                    "state": "OPERATION_ENABLED",
                    "mode_display": 10,
                    "torque_actual": 2.0,
                    "emcy_code": None,
                }
                msgs[topics.CAN_FRAMES] = {
                    "arbitration_id": 0x181,
                    "is_extended": False,
                    "dlc": 8,
                    "data": "0011223344556677",
                    "direction": "rx",
                    "bus_time": t,
                }
            extra: list[tuple[str, dict[str, Any]]] = []
            if hook is not None:
                hook(i, msgs, extra)
            for topic, msg in list(msgs.items()) + extra:
                rec.log(topic, t, msg)
    return path


def _audit(*args: str) -> tuple[int, str, dict[str, Any] | None]:
    res = CliRunner().invoke(app, ["audit", *args, "--json"])
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    try:
        data = json.loads(res.stdout)
    except ValueError:
        data = None
    return res.exit_code, res.output, data


def _status(data: dict[str, Any] | None, name: str) -> str:
    assert data is not None
    return next(c["status"] for c in data["checks"] if c["name"] == name)


def test_clean_run_passes_every_check(tmp_path: Path) -> None:
    code, _, data = _audit(str(_run_log(tmp_path / "clean.mcap")))
    assert code == 0
    assert data is not None and data["passed"]
    assert data["counts"]["fail"] == 0 and data["counts"]["n/a"] == 0


def test_simulator_log_marks_runtime_checks_not_applicable(tmp_path: Path) -> None:
    code, _, data = _audit(str(_run_log(tmp_path / "sim.mcap", run_topics=False)))
    assert code == 0
    for name in ("deadline misses", "TPDO timeouts", "drive faults", "EMCY frames", "torque off after safety events"):
        assert _status(data, name) == "n/a"
    assert _status(data, "commanded torque |tau_a|") == "pass"


def _torque_spike(i: int, msgs: dict[str, dict[str, Any]], extra: list[tuple[str, dict[str, Any]]]) -> None:
    if i == 123:
        msgs[topics.COMMAND]["tau_a"] = CFG.limits.torque + 1.0


def _fast_joint(i: int, msgs: dict[str, dict[str, Any]], extra: list[tuple[str, dict[str, Any]]]) -> None:
    if i == 50:
        msgs[topics.STATE]["omega_a"] = -(CFG.limits.joint_velocity + 0.5)


def _lean(i: int, msgs: dict[str, dict[str, Any]], extra: list[tuple[str, dict[str, Any]]]) -> None:
    if i == 60:
        msgs[topics.STATE]["theta_p"] = CFG.limits.theta_p_max * 1.01


def _elbow(i: int, msgs: dict[str, dict[str, Any]], extra: list[tuple[str, dict[str, Any]]]) -> None:
    if i == 61:
        msgs[topics.STATE]["theta_a"] = -CFG.limits.theta_a_max * 1.01


def _com(i: int, msgs: dict[str, dict[str, Any]], extra: list[tuple[str, dict[str, Any]]]) -> None:
    if i == 62:
        msgs[topics.COM]["theta_s"] = CFG.limits.com_angle_max + 0.01


def _misses(i: int, msgs: dict[str, dict[str, Any]], extra: list[tuple[str, dict[str, Any]]]) -> None:
    if i in (10, 20):  # 2 > 0.1 % of 400 cycles
        msgs[topics.LOOP_TIMING]["deadline_miss"] = True


def _tpdo(i: int, msgs: dict[str, dict[str, Any]], extra: list[tuple[str, dict[str, Any]]]) -> None:
    if i == 300:
        extra.append((topics.SAFETY_EVENTS, {"kind": "tpdo_timeout", "reason": "no TPDO for 3 cycles", "cycle": i}))
    if i >= 300:
        msgs[topics.COMMAND]["tau_a"] = 0.0


def _fault(i: int, msgs: dict[str, dict[str, Any]], extra: list[tuple[str, dict[str, Any]]]) -> None:
    if i == 77:
        msgs[topics.DRIVE_STATUS]["statusword"] = 0x0218  # CiA-402 Fault state


def _emcy(i: int, msgs: dict[str, dict[str, Any]], extra: list[tuple[str, dict[str, Any]]]) -> None:
    if i == 88:
        frame = dict(msgs[topics.CAN_FRAMES], arbitration_id=0x082, data="1023010000000000")
        extra.append((topics.CAN_FRAMES, frame))


def _late_torque_off(i: int, msgs: dict[str, dict[str, Any]], extra: list[tuple[str, dict[str, Any]]]) -> None:
    if i == 200:
        extra.append((topics.SAFETY_EVENTS, {"kind": "velocity_limit", "reason": "|omega_a| > 30", "cycle": i}))
    if i >= 210:  # 10 cycles later: too late
        msgs[topics.COMMAND]["tau_a"] = 0.0


@pytest.mark.parametrize(
    ("hook", "check"),
    [
        (_torque_spike, "commanded torque |tau_a|"),
        (_fast_joint, "joint velocity |omega_p|,|omega_a|"),
        (_lean, "passive angle |theta_p|"),
        (_elbow, "active angle |theta_a|"),
        (_com, "CoM angle |theta_s|"),
        (_misses, "deadline misses"),
        (_tpdo, "TPDO timeouts"),
        (_fault, "drive faults"),
        (_emcy, "EMCY frames"),
        (_late_torque_off, "torque off after safety events"),
    ],
)
def test_each_violation_fails_its_check_and_exits_1(tmp_path: Path, hook: Hook, check: str) -> None:
    code, _, data = _audit(str(_run_log(tmp_path / "bad.mcap", hook)))
    assert code == 1
    assert _status(data, check) == "fail"
    assert data is not None
    assert [c["name"] for c in data["checks"] if c["status"] == "fail"] == [check]


def test_prompt_torque_off_after_a_trip_passes(tmp_path: Path) -> None:
    def hook(i: int, msgs: dict[str, dict[str, Any]], extra: list[tuple[str, dict[str, Any]]]) -> None:
        if i == 200:
            extra.append((topics.SAFETY_EVENTS, {"kind": "angle_limit", "reason": "|theta_p| > max", "cycle": i}))
        if i >= 201:
            msgs[topics.COMMAND]["tau_a"] = 0.0
        if i == 201:
            extra.append((topics.SAFETY_EVENTS, {"kind": "torque_off", "reason": "trip", "cycle": i}))

    code, _, data = _audit(str(_run_log(tmp_path / "trip.mcap", hook)))
    assert _status(data, "torque off after safety events") == "pass"
    assert code == 0


def test_limits_file_must_match_the_recorded_config(tmp_path: Path) -> None:
    log = _run_log(tmp_path / "clean.mcap")
    same = tmp_path / "same.yaml"
    same.write_text(dump_config(CFG))
    code, _, data = _audit(str(log), "--limits", str(same))
    assert code == 0 and _status(data, "config matches limits file") == "pass"
    other = tmp_path / "other.yaml"
    other.write_text(yaml.safe_dump({"limits": {"torque": 1.0}}))
    code, _, data = _audit(str(log), "--limits", str(other))
    assert code == 1
    assert _status(data, "config matches limits file") == "fail"
    # The file's limits are the ones applied: 2 N·m commanded breaks a 1 N·m limit.
    assert _status(data, "commanded torque |tau_a|") == "fail"


def test_table_output_lists_every_check(tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["audit", str(_run_log(tmp_path / "clean.mcap", _torque_spike))])
    assert res.exit_code == 1
    lines = res.stdout.splitlines()
    assert lines[0].split()[:2] == ["check", "status"]
    assert any(line.startswith("commanded torque") and " FAIL " in line for line in lines)
    assert lines[-1].startswith("audit FAIL (")


def test_missing_topic_and_bad_limits_file_exit_2(tmp_path: Path) -> None:
    path = tmp_path / "nostate.mcap"
    with Recorder.open(path, RunMetadata.collect(command="run"), CFG) as rec:
        rec.log(topics.COMMAND, 0.0, {"tau_a": 0.0, "tau_raw": 0.0})
    code, out, _ = _audit(str(path))
    assert code == 2 and "required topic /acrobot/state is missing" in out
    bad = tmp_path / "bad.yaml"
    bad.write_text("limits: {torque: -1}\n")
    code, out, _ = _audit(str(path), "--limits", str(bad))
    assert code == 2 and out.startswith("error: ") and "limits.torque" in out
