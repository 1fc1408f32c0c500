"""`log import`: a capture decoded back into the topics `run` writes, read by `audit` and `analyze`.

The captures are exported from real run logs, so the decoded topics can be held against what
the run itself logged: the state must come out bit-identical (same counts, same conversion),
the command to the bus's per-mille resolution.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import can
import pytest
from capture_helpers import REPO, paper_config
from mcap.reader import make_reader
from typer.testing import CliRunner

from acrobot_hil.capture import FORMATS, CaptureError, export_log, import_capture
from acrobot_hil.capture.importer import host_sent
from acrobot_hil.cia import emcy_message, sync_message
from acrobot_hil.cli.app import app


def _topics(log: Path) -> dict[str, list[dict[str, Any]]]:
    out: dict[str, list[dict[str, Any]]] = {}
    with log.open("rb") as fh:
        for _, ch, m in make_reader(fh).iter_messages():
            out.setdefault(ch.topic, []).append(json.loads(m.data))
    return out


@pytest.fixture(scope="module")
def original(run_log: Path) -> dict[str, list[dict[str, Any]]]:
    return _topics(run_log)


@pytest.fixture(scope="module")
def imported(run_log: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("import")
    export_log(run_log, FORMATS["candump"], d / "c.log")
    res = CliRunner().invoke(app, ["log", "import", str(d / "c.log"), "--out", str(d / "i.mcap")])
    assert res.exit_code == 0, res.output
    return d / "i.mcap"


@pytest.mark.parametrize("name", list(FORMATS))
def test_state_and_command_match_the_run(
    name: str, run_log: Path, original: dict[str, list[dict[str, Any]]], tmp_path: Path
) -> None:
    fmt = FORMATS[name]
    capture = tmp_path / f"c{fmt.suffix}"
    export_log(run_log, fmt, capture)
    cfg = paper_config()
    res = import_capture(capture, fmt, cfg, tmp_path / "i.mcap")
    assert res.dropped == 0 and res.bad_frames == 0 and res.error_frames == 0
    got = _topics(tmp_path / "i.mcap")
    assert res.cycles == len(original["/acrobot/state"]) == len(got["/acrobot/state"])
    assert got["/acrobot/state"] == original["/acrobot/state"]  # exact: same counts, same conversion
    half_step = cfg.bus.rated_torque / 1000.0 / 2
    for a, b in zip(original["/acrobot/command"], got["/acrobot/command"], strict=True):
        assert abs(a["tau_a"] - b["tau_a"]) <= half_step + 1e-12
        assert b.get("tau_raw") is None  # not on the bus (the recorder may leave a null out)
    # The frames come back as they were logged, direction included (from the sender's role).
    keys = ("arbitration_id", "is_extended", "dlc", "data", "direction")
    assert [tuple(f[k] for k in keys) for f in got["/can/frames"]] == [
        tuple(f[k] for k in keys) for f in original["/can/frames"]
    ]
    statuses = [(d["statusword"], d["state"]) for d in got["/drive/status"]]
    assert statuses == [(d["statusword"], d["state"]) for d in original["/drive/status"]]
    cycles = [t["cycle"] for t in got["/loop/timing"]]
    assert cycles == list(range(res.cycles))
    assert not any(t["deadline_miss"] for t in got["/loop/timing"][:-1])  # an RPDO after every SYNC


def test_audit_and_analyze_read_the_import(imported: Path, run_log: Path, tmp_path: Path) -> None:
    audit = CliRunner().invoke(app, ["audit", str(imported), "--json"])
    assert audit.exit_code == 0, audit.output
    original = CliRunner().invoke(app, ["audit", str(run_log), "--json"])
    assert original.exit_code == 0, original.output
    analyze = CliRunner().invoke(app, ["analyze", str(imported), "--no-plots", "--out", str(tmp_path / "a")])
    assert analyze.exit_code == 0, analyze.output


def test_a_tripped_run_imports_as_a_tripped_run(fault_log: Path, tmp_path: Path) -> None:
    capture = tmp_path / "fault.blf"
    export_log(fault_log, FORMATS["blf"], capture)
    import_capture(capture, FORMATS["blf"], paper_config(), tmp_path / "i.mcap")
    got = _topics(tmp_path / "i.mcap")
    events = got["/safety/events"]
    emcy = [e for e in events if e["kind"] == "emcy"]
    assert len(emcy) == 1 and emcy[0]["trip"] is True and "0x2310" in emcy[0]["reason"]
    offs = [e for e in events if e["kind"] == "torque_off"]
    assert len(offs) == 1  # the drive left operation with zero torque, once (its EMCY can come a cycle later)
    after = [
        c["tau_a"]
        for c, t in zip(got["/acrobot/command"], got["/loop/timing"], strict=True)
        if t["cycle"] >= offs[0]["cycle"]
    ]
    assert after and all(tau == 0.0 for tau in after)
    assert any(d.get("emcy_code") == 0x2310 for d in got["/drive/status"])
    # The same verdict as the run's own log: the EMCY check fails on the fault frame in both.
    verdicts = []
    for log in (fault_log, tmp_path / "i.mcap"):
        res = CliRunner().invoke(app, ["audit", str(log), "--json"])
        checks = {c["name"]: c["status"] for c in json.loads(res.stdout)["checks"]}
        verdicts.append((res.exit_code, checks["EMCY frames"]))
    assert verdicts[0] == verdicts[1] == (1, "fail")


def _write(path: Path, frames: list[can.Message]) -> None:
    with can.CanutilsLogWriter(path, channel="can0") as w:
        for m in frames:
            w.on_message_received(m)


def _at(msg: can.Message, t: float) -> can.Message:
    msg.timestamp = t
    return msg


def test_a_hand_made_capture(tmp_path: Path) -> None:
    # Two SYNC cycles, no TPDOs: the state stays unknown (null), the EMCY of the drive (node 2) trips.
    frames = [
        _at(sync_message(), 100.000),
        _at(emcy_message(2, 0x2310, 0x01), 100.0004),
        _at(sync_message(), 100.001),
    ]
    _write(tmp_path / "h.log", frames)
    res = import_capture(tmp_path / "h.log", FORMATS["candump"], paper_config(), tmp_path / "h.mcap")
    assert (res.frames, res.cycles, res.by_function) == (3, 2, {"SYNC": 2, "EMCY": 1})
    got = _topics(tmp_path / "h.mcap")
    first = got["/acrobot/state"][0]
    assert [first.get(k) for k in ("theta_p", "theta_a", "omega_p", "omega_a")] == [None] * 4  # nulls may be left out
    assert [t["deadline_miss"] for t in got["/loop/timing"]] == [True, True]  # no RPDO at all
    assert [(e["kind"], e["cycle"], e["trip"]) for e in got["/safety/events"]] == [("emcy", 0, True)]
    assert [f["direction"] for f in got["/can/frames"]] == ["tx", "rx", "tx"]


def test_malformed_pdos_are_counted_not_used(tmp_path: Path) -> None:
    cfg = paper_config()
    frames = [
        _at(sync_message(), 1.0),
        _at(can.Message(arbitration_id=0x182, is_extended_id=False, data=b"\x01"), 1.0001),  # TPDO1, 1 byte
        _at(can.Message(arbitration_id=0x202, is_extended_id=False, data=b"\x0f\x00"), 1.0002),  # RPDO1, 2 bytes
    ]
    _write(tmp_path / "m.log", frames)
    res = import_capture(tmp_path / "m.log", FORMATS["candump"], cfg, tmp_path / "m.mcap")
    assert res.bad_frames == 2
    got = _topics(tmp_path / "m.mcap")
    assert got["/acrobot/command"][0].get("tau_a") is None
    assert "/drive/status" not in got


def test_host_sent() -> None:
    assert [host_sent(c, 1) for c in (0x000, 0x080, 0x202, 0x302, 0x602, 0x701, 0x081)] == [True] * 7
    assert [host_sent(c, 1) for c in (0x182, 0x283, 0x582, 0x702, 0x082, 0x7A0, 0x123)] == [False] * 7


@pytest.mark.parametrize(
    ("name", "text", "needle"),
    [
        ("garbage.log", "this is not candump\n", "frame 1: cannot read as candump"),
        ("nan.csv", "timestamp,arbitration_id,extended,remote,error,dlc,data\nnan,0x80,0,0,0,0,\n", "not finite"),
        ("empty.log", "", "no frames"),
        ("capture.pcap", "x", "cannot tell the format"),
        ("missing.log", None, "no such file"),
    ],
)
def test_bad_captures_are_one_line_errors(name: str, text: str | None, needle: str, tmp_path: Path) -> None:
    path = tmp_path / name
    if text is not None:
        path.write_text(text)
    res = CliRunner().invoke(
        app,
        [
            "log",
            "import",
            str(path),
            "--config",
            str(REPO / "configs" / "paper.yaml"),
            "--out",
            str(tmp_path / "o.mcap"),
        ],
    )
    assert res.exit_code == 2, res.output
    errors = [ln for ln in res.output.splitlines() if not ln.startswith("config: ")]
    assert len(errors) == 1 and errors[0].startswith("error: ") and needle in errors[0], res.output


def test_a_config_without_the_pdo_layout_is_an_error(tmp_path: Path) -> None:
    _write(tmp_path / "s.log", [_at(sync_message(), 1.0)])
    bad = paper_config(bus={"drive_eds": str(tmp_path / "missing.eds")})
    with pytest.raises(CaptureError, match=r"missing\.eds"):
        import_capture(tmp_path / "s.log", FORMATS["candump"], bad, tmp_path / "s.mcap")
