"""`log export`: every frame of a real run log, in order, in each format, read back by python-can.

The expected frames come straight from the log's /can/frames records; the expected timestamp of
a sent frame (logged without a bus time) is the previous frame's, as the exporter documents.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import can
import pytest
from mcap.reader import make_reader
from typer.testing import CliRunner

from acrobot_hil.capture import FORMATS, CaptureError, export_log, format_for, frames_from_log
from acrobot_hil.cli.app import app
from acrobot_hil.cli.capture_cmd import FORMAT_NAMES
from acrobot_hil.recorder import Recorder, RunMetadata


def _records(log: Path) -> list[tuple[int, dict[str, Any]]]:
    """(log_time ns, record) of /can/frames, read with the mcap library itself (not the project's reader)."""
    with log.open("rb") as fh:
        return [(m.log_time, json.loads(m.data)) for _, _, m in make_reader(fh).iter_messages(topics=["/can/frames"])]


def _expected_times(records: list[tuple[int, dict[str, Any]]]) -> list[float]:
    out: list[float] = []
    for log_time, rec in records:
        prev = out[-1] if out else log_time / 1e9
        out.append(max(prev, rec["bus_time"]) if rec["bus_time"] else prev)
    return out


@pytest.fixture(scope="module")
def records(run_log: Path) -> list[tuple[int, dict[str, Any]]]:
    recs = _records(run_log)
    directions = {r["direction"] for _, r in recs}
    assert len(recs) > 1000 and directions == {"rx", "tx"}  # boot SDOs, SYNCs, PDOs, NMT: both ways
    return recs


def test_the_cli_names_the_same_formats() -> None:
    assert tuple(FORMATS) == FORMAT_NAMES


@pytest.mark.parametrize("name", list(FORMATS))
def test_every_frame_in_order(
    name: str, run_log: Path, records: list[tuple[int, dict[str, Any]]], tmp_path: Path
) -> None:
    fmt = FORMATS[name]
    out = tmp_path / f"capture{fmt.suffix}"
    res = export_log(run_log, fmt, out)
    assert res.frames == len(records) and res.truncated_at is None
    back: list[can.Message] = list(fmt.reader(out))
    assert len(back) == len(records)
    times = _expected_times(records)
    for i, ((_, rec), msg, ts) in enumerate(zip(records, back, times, strict=True)):
        assert msg.arbitration_id == rec["arbitration_id"], i
        assert msg.is_extended_id == rec["is_extended"], i
        assert msg.dlc == rec["dlc"], i
        assert bytes(msg.data).hex() == rec["data"], i
        if fmt.keeps_direction:
            assert msg.is_rx == (rec["direction"] == "rx"), i
        assert abs((msg.timestamp - back[0].timestamp) - (ts - times[0])) <= fmt.relative_resolution, i
    assert abs(back[0].timestamp - times[0]) <= fmt.start_resolution


def test_candump_round_trip_is_exact(run_log: Path, records: list[tuple[int, dict[str, Any]]], tmp_path: Path) -> None:
    out = tmp_path / "capture.log"
    export_log(run_log, FORMATS["candump"], out)
    lines = out.read_text().splitlines()
    assert len(lines) == len(records)
    for line, (_, rec), ts in zip(lines, records, _expected_times(records), strict=True):
        data = rec["data"].upper()
        direction = "R" if rec["direction"] == "rx" else "T"
        assert line == f"({ts:f}) can0 {rec['arbitration_id']:03X}#{data} {direction}"
    back = list(can.CanutilsLogReader(out))
    assert [m.timestamp for m in back] == [float(f"{ts:f}") for ts in _expected_times(records)]


@pytest.mark.parametrize("name", list(FORMATS))
def test_the_start_time_survives_whatever_its_milliseconds(name: str, tmp_path: Path) -> None:
    # 17 ms past the second: python-can's own ASC writer writes it as ".17" (170 ms).
    fmt = FORMATS[name]
    start = 1_797_000_000.017
    out = tmp_path / f"ms{fmt.suffix}"
    writer = fmt.writer(out)
    for k in range(3):
        writer.on_message_received(can.Message(timestamp=start + k * 1e-3, arbitration_id=0x80, data=b"", is_rx=False))
    writer.stop()
    back = list(fmt.reader(out))
    assert len(back) == 3
    assert abs(back[0].timestamp - start) <= fmt.start_resolution
    assert abs((back[2].timestamp - back[0].timestamp) - 2e-3) <= fmt.relative_resolution


def test_cli_export(run_log: Path, records: list[tuple[int, dict[str, Any]]], tmp_path: Path) -> None:
    out = tmp_path / "x.trc"
    res = CliRunner().invoke(app, ["log", "export", str(run_log), "--format", "trc", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert res.output.strip() == f"{out}: {len(records)} frames (trc)"
    assert len(list(can.TRCReader(out))) == len(records)


def test_truncated_log_exports_the_frames_before_the_damage(
    run_log: Path, records: list[tuple[int, dict[str, Any]]], tmp_path: Path
) -> None:
    data = run_log.read_bytes()
    # Cut into the summary at the end: the data chunk is whole, the file is not.
    tail = tmp_path / "tail.mcap"
    tail.write_bytes(data[:-100])
    out = tmp_path / "tail.log"
    res = CliRunner().invoke(app, ["log", "export", str(tail), "--format", "candump", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "warning: " in res.output and "stops early" in res.output
    back = list(can.CanutilsLogReader(out))
    assert [bytes(m.data).hex() for m in back] == [r["data"] for _, r in records]
    # Cut in the middle: the whole chunks before the cut (how many depends on the run's flush
    # timing), or, when the cut falls in the first chunk, one line saying nothing came before it.
    half = tmp_path / "half.mcap"
    half.write_bytes(data[: len(data) // 2])
    res = CliRunner().invoke(app, ["log", "export", str(half), "--format", "candump", "--out", str(out)])
    lines = res.output.strip().splitlines()
    if res.exit_code == 0:
        assert "stops early" in res.output
        back = list(can.CanutilsLogReader(out))
        assert 0 < len(back) < len(records)
        assert [bytes(m.data).hex() for m in back] == [r["data"] for _, r in records[: len(back)]]
    else:
        assert res.exit_code == 2
        assert len(lines) == 1 and lines[0].startswith(f"error: {half}: no /can/frames records before the damage")


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda d, log: (d / "missing.mcap", "cannot read"), "cannot read"),
        (lambda d, log: (_sim_log(d), "no /can/frames"), "no /can/frames"),
        (lambda d, log: (_not_mcap(d), ""), ""),
    ],
)
def test_bad_logs_are_one_line_errors(make: Any, needle: str, run_log: Path, tmp_path: Path) -> None:
    log, _ = make(tmp_path, run_log)
    res = CliRunner().invoke(app, ["log", "export", str(log), "--format", "blf", "--out", str(tmp_path / "o.blf")])
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {log}") and needle in lines[0], lines


def _sim_log(d: Path) -> Path:
    path = d / "sim.mcap"
    res = CliRunner().invoke(app, ["sim", "--duration", "0.02", "--out", str(path)])
    assert res.exit_code == 0, res.output
    return path


def _not_mcap(d: Path) -> Path:
    path = d / "text.mcap"
    path.write_text("not an mcap file\n")
    return path


def test_bad_format_and_overwrite(run_log: Path, tmp_path: Path) -> None:
    with pytest.raises(CaptureError, match="unknown format 'pcap'"):
        format_for(tmp_path / "x.log", "pcap")
    assert format_for(tmp_path / "X.BLF").name == "blf"
    copy = tmp_path / "run.mcap"
    shutil.copy(run_log, copy)
    with pytest.raises(CaptureError, match="overwrite"):
        export_log(copy, FORMATS["csv"], copy)
    assert copy.read_bytes() == run_log.read_bytes()


def test_timestamp_rule_for_unstamped_and_backwards_frames(tmp_path: Path) -> None:
    start_ns = 1_797_000_000_000_000_000
    path = tmp_path / "old.mcap"
    rec = Recorder.open(path, RunMetadata.collect(command="run", start_ns=start_ns), backend="thread")
    rows = [  # (t since start, direction, bus_time): an unstamped send first, then a late receive
        (0.0, "tx", 0.0),
        (0.001, "rx", 1_797_000_000.0005),
        (0.001, "rx", 1_797_000_000.0003),  # received earlier than the frame before it
        (0.002, "tx", 0.0),
        (0.002, "tx", 1_797_000_000.0031),
    ]
    for t, direction, bus_time in rows:
        frame = {"arbitration_id": 0x80, "is_extended": False, "dlc": 0, "data": ""}
        rec.log("/can/frames", t, {**frame, "direction": direction, "bus_time": bus_time})
    rec.close()
    got = [f.message.timestamp for f in frames_from_log(path)]
    assert got == [1_797_000_000.0, 1_797_000_000.0005, 1_797_000_000.0005, 1_797_000_000.0005, 1_797_000_000.0031]
