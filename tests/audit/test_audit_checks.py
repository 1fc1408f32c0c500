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


STOP_AT = N - 8  # the run's own end: torque_off, zero torque, then the drive disabled (as runtime/loop.py does)


def _stop_sequence(i: int, msgs: dict[str, dict[str, Any]], extra: list[tuple[str, dict[str, Any]]]) -> None:
    if i == STOP_AT:
        extra.append((topics.SAFETY_EVENTS, {"kind": "torque_off", "reason": "stopping (end)", "cycle": i}))
    if i >= STOP_AT:
        msgs[topics.COMMAND]["tau_a"] = 0.0
        if topics.DRIVE_STATUS in msgs:
            msgs[topics.DRIVE_STATUS]["torque_actual"] = 0.0
    if i >= N - 3 and topics.DRIVE_STATUS in msgs:
        msgs[topics.DRIVE_STATUS].update(statusword=0x0240, state="SWITCH_ON_DISABLED")


def _run_log(
    path: Path,
    hook: Hook | None = None,
    run_topics: bool = True,
    cfg: AcrobotConfig = CFG,
    pacing: str | None = "wall",
    stop: bool = True,
    **options: Any,
) -> Path:
    """A short, clean 1 kHz run; ``hook(cycle, msgs, extra)`` may alter this cycle's messages or add some.

    Run logs (``run_topics``) end with the stop sequence unless ``stop`` is False; the hook runs after it.
    """
    extra_meta = {} if pacing is None else {"pacing": pacing}
    meta = RunMetadata.collect(command="run", interface="virtual", channel="x", extra=extra_meta)
    with Recorder.open(path, meta, cfg, **options) as rec:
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
            if run_topics and stop:
                _stop_sequence(i, msgs, extra)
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


def _measured_spike(i: int, msgs: dict[str, dict[str, Any]], extra: list[tuple[str, dict[str, Any]]]) -> None:
    if i == 140:  # the drive overshoots the command: only the measured torque breaks the limit
        msgs[topics.DRIVE_STATUS]["torque_actual"] = -(CFG.limits.torque + 0.5)


def _torque_after_stop(i: int, msgs: dict[str, dict[str, Any]], extra: list[tuple[str, dict[str, Any]]]) -> None:
    if i == N - 5:  # after the torque_off of the stop sequence (later than the 2-cycle trip window)
        msgs[topics.COMMAND]["tau_a"] = 0.5


def _drive_left_enabled(i: int, msgs: dict[str, dict[str, Any]], extra: list[tuple[str, dict[str, Any]]]) -> None:
    if i == N - 1:  # torque commanded off, yet the drive still reports enabled and producing torque
        msgs[topics.DRIVE_STATUS].update(statusword=0x0237, state="OPERATION_ENABLED", torque_actual=1.6)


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
        (_measured_spike, "measured torque |torque_actual|"),
        (_torque_after_stop, "proven end (stop with torque off)"),
        (_drive_left_enabled, "proven end (stop with torque off)"),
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


PROVEN_END = "proven end (stop with torque off)"


def test_run_without_a_visible_stop_fails_the_proven_end(tmp_path: Path) -> None:
    """A run log that just stops (last tau 2 N·m, drive enabled, no torque_off) is not a pass."""
    code, _, data = _audit(str(_run_log(tmp_path / "nostop.mcap", stop=False)))
    assert code == 1
    assert data is not None
    assert [c["name"] for c in data["checks"] if c["status"] == "fail"] == [PROVEN_END]
    check = next(c for c in data["checks"] if c["name"] == PROVEN_END)
    assert "no torque_off event" in check["detail"] and "drive still enabled" in check["detail"]


def test_recovered_log_of_a_killed_run_fails_the_proven_end(tmp_path: Path) -> None:
    """The log of a run killed mid-way (cut where the recorder's closing records would begin), recovered."""
    import struct

    # Killed: the loop never reached its stop; small chunks so that the file holds several.
    src = _run_log(tmp_path / "full.mcap", stop=False, chunk_size=4096)
    data = src.read_bytes()
    # Frame the file and cut it at a chunk in its middle: what the disk holds after a SIGKILL.
    pos, chunks = 8, []
    while pos + 9 <= len(data):
        op, ln = struct.unpack_from("<BQ", data, pos)
        if op == 0x06:
            chunks.append(pos)
        pos += 9 + ln
    assert len(chunks) >= 4
    cut = chunks[len(chunks) // 2]
    assert b"written" not in data[:cut]  # the recorder's closing metadata is not there
    killed = tmp_path / "killed.mcap"
    killed.write_bytes(data[:cut])
    fixed = tmp_path / "fixed.mcap"
    res = CliRunner().invoke(app, ["log", "recover", str(killed), str(fixed)])
    assert res.exit_code == 0, res.output
    code, out, report = _audit(str(fixed))
    assert report is not None, out
    assert code == 1
    assert [c["name"] for c in report["checks"] if c["status"] == "fail"] == [PROVEN_END]
    check = next(c for c in report["checks"] if c["name"] == PROVEN_END)
    assert "no torque_off event" in check["detail"] and "last tau_a = 2" in check["detail"]


def test_lockstep_deadline_check_is_not_applicable(tmp_path: Path) -> None:
    """Lockstep never counts a miss: "0 of N" there would be a check that cannot fail."""
    code, _, data = _audit(str(_run_log(tmp_path / "lockstep.mcap", _misses, pacing="lockstep")))
    assert code == 0
    check = next(c for c in (data or {})["checks"] if c["name"] == "deadline misses")
    assert check["status"] == "n/a" and "lockstep" in check["detail"]
    code, _, data = _audit(str(_run_log(tmp_path / "unknown.mcap", _misses, pacing=None)))
    assert _status(data, "deadline misses") == "n/a"


def test_dropped_records_fail_the_completeness_check(tmp_path: Path) -> None:
    """A burst on a topic the audit does not judge overflows a small queue: the drops alone fail the audit."""
    truth = {"theta_p": 0.0, "theta_a": 0.0, "omega_p": 0.0, "omega_a": 0.0, "tau_applied": 0.0}

    def burst(i: int, msgs: dict[str, dict[str, Any]], extra: list[tuple[str, dict[str, Any]]]) -> None:
        if i == N - 1:  # 20000 records in one go against a 4096-record queue
            extra.extend((topics.EMULATOR_TRUTH, dict(truth)) for _ in range(20000))

    code, _, data = _audit(str(_run_log(tmp_path / "drops.mcap", burst, queue_size=4096)))
    assert data is not None
    check = next(c for c in data["checks"] if c["name"] == "log complete (no dropped records)")
    assert check["status"] == "fail" and int(check["value"]) > 0
    assert [c["name"] for c in data["checks"] if c["status"] == "fail"] == ["log complete (no dropped records)"]
    assert code == 1


def test_trip_kinds_come_from_the_runtime_list(tmp_path: Path) -> None:
    """A kind the runtime lists as tripping (acrobot_hil.safety.events), logged without its trip flag,
    is judged as a trip: the audit keeps no copy of the list that could miss it."""
    from acrobot_hil.safety.events import EVENT_KINDS, EVENT_ROLES

    kind = next(k for k in reversed(EVENT_KINDS) if EVENT_ROLES[k] == "trip")

    def hook(i: int, msgs: dict[str, dict[str, Any]], extra: list[tuple[str, dict[str, Any]]]) -> None:
        if i == 200:  # no "trip" key: an older writer; the torque stays on afterwards
            extra.append((topics.SAFETY_EVENTS, {"kind": kind, "reason": "test", "cycle": i}))

    code, _, data = _audit(str(_run_log(tmp_path / "kind.mcap", hook)))
    assert _status(data, "torque off after safety events") == "fail"
    assert code == 1
