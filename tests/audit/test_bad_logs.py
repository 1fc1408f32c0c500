"""Bad logs: one line, exit 2, no traceback, bounded work; plus a seeded fuzz over truncations and byte flips."""

from __future__ import annotations

import json
import math
import random
import struct
from pathlib import Path

import pytest
from typer.testing import CliRunner

from acrobot_hil.cli.app import app
from acrobot_hil.config import AcrobotConfig
from acrobot_hil.recorder import Recorder, RunMetadata, topics

CFG = AcrobotConfig()


def _valid_log(path: Path, cycles: int = 600, chunk_size: int = 1 << 20) -> Path:
    with Recorder.open(
        path, RunMetadata.collect(command="run"), CFG, flush_interval=0.02, chunk_size=chunk_size
    ) as rec:
        for i in range(cycles):
            t = i * 1e-3
            rec.log(
                topics.STATE, t, {"theta_p": 0.01 * math.sin(7 * t), "theta_a": 0.0, "omega_p": 0.0, "omega_a": 0.0}
            )
            rec.log(topics.COMMAND, t, {"tau_a": math.sin(120 * t), "tau_raw": 0.0})
            rec.log(
                topics.LOOP_TIMING, t, {"cycle": i, "wakeup_jitter": 0.0, "sync_to_rpdo": 0.0, "deadline_miss": False}
            )
            if i % 150 == 0:
                rec.log(topics.SAFETY_EVENTS, t, {"kind": "torque_clamp", "reason": "clamped", "cycle": i})
    return path


def _invoke(*args: str) -> tuple[int, str]:
    res = CliRunner().invoke(app, list(args))
    # A traceback would surface as an exception other than SystemExit.
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
    assert "Traceback" not in res.output
    return res.exit_code, res.output


def _assert_clean_failure(code: int, output: str) -> None:
    assert code == 2
    lines = [line for line in output.splitlines() if line.strip()]
    assert len(lines) == 1, output
    assert lines[0].startswith("error: ")


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        (b"", "empty file"),
        (b"PK\x03\x04 definitely a zip file" * 20, "not an MCAP file"),
        (b"\x89MCAP0\r\n", "not a valid MCAP file"),
    ],
)
@pytest.mark.parametrize("command", ["audit", "analyze", "log info"])
def test_unreadable_files_fail_in_one_line(tmp_path: Path, content: bytes, needle: str, command: str) -> None:
    path = tmp_path / "bad.mcap"
    path.write_bytes(content)
    code, out = _invoke(*command.split(), str(path))
    _assert_clean_failure(code, out)
    assert needle in out


@pytest.mark.parametrize("command", ["audit", "analyze"])
def test_missing_file_and_truncated_file(tmp_path: Path, command: str) -> None:
    code, out = _invoke(command, str(tmp_path / "nope.mcap"))
    _assert_clean_failure(code, out)
    src = _valid_log(tmp_path / "good.mcap")
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(src.read_bytes()[: src.stat().st_size * 2 // 3])
    code, out = _invoke(command, str(cut))
    _assert_clean_failure(code, out)
    assert "truncated at byte" in out and "log recover" in out


def test_renamed_topic_is_named_in_the_error(tmp_path: Path) -> None:
    """A log from another writer version whose state topic has a different name."""
    import json

    from mcap.writer import Writer

    from acrobot_hil.config import dump_config

    path = tmp_path / "renamed.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        meta = RunMetadata.collect(command="run")
        w.add_metadata("run", meta.to_mcap())
        w.add_metadata("config", {"format": "yaml", "yaml": dump_config(CFG)})
        for name in ("/acrobot/joint_state", topics.COMMAND):
            sid = w.register_schema(name, "jsonschema", b"{}")
            cid = w.register_channel(name, "json", sid)
            for i in range(100):
                body = {"theta_p": 0.0} if name != topics.COMMAND else {"tau_a": 0.0, "tau_raw": 0.0}
                w.add_message(cid, meta.start_ns + i * 1_000_000, json.dumps(body).encode(), meta.start_ns)
        w.finish()
    for command in ("audit", "analyze"):
        code, out = _invoke(command, str(path))
        _assert_clean_failure(code, out)
        assert "/acrobot/state is missing" in out


def test_recover_makes_a_truncated_log_auditable(tmp_path: Path) -> None:
    src = _valid_log(tmp_path / "good.mcap", chunk_size=4096)
    data = src.read_bytes()
    # Cut inside a chunk in the file's middle, before the recorder's closing records: a killed run.
    chunks, pos = [], 8
    while pos + 9 <= len(data):
        op, ln = struct.unpack_from("<BQ", data, pos)
        if op == 0x06:
            chunks.append(pos)
        pos += 9 + ln
    at = chunks[len(chunks) // 2] + 100
    assert b"written" not in data[:at]  # the "recorder" metadata record is written at close
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:at])
    fixed = tmp_path / "fixed.mcap"
    code, out = _invoke("log", "recover", str(cut), str(fixed))
    assert code == 0 and "messages recovered" in out and "stopped at byte" in out
    code, out = _invoke("log", "info", str(fixed))
    assert code == 0 and out.splitlines()[0].endswith(", complete")
    # The readable part is audited, but a run cut short has no visible stop: that alone fails it.
    res = CliRunner().invoke(app, ["audit", "--json", str(fixed)])
    assert res.exit_code == 1, res.output
    failed = [c["name"] for c in json.loads(res.stdout)["checks"] if c["status"] == "fail"]
    assert failed == ["proven end (stop with torque off)"]


@pytest.mark.slow
def test_fuzzed_logs_never_crash_or_hang(tmp_path: Path) -> None:
    """Hundreds of seeded truncations and byte flips; every outcome is 0/1 (readable) or 2 with one line."""
    data = _valid_log(tmp_path / "good.mcap", cycles=150).read_bytes()
    rng = random.Random(20261213)
    path = tmp_path / "fuzz.mcap"
    outcomes = {0: 0, 1: 0, 2: 0}
    for trial in range(200):
        buf = bytearray(data)
        if trial % 3 == 0:
            buf = buf[: rng.randrange(0, len(buf))]
        else:
            for _ in range(rng.choice((1, 1, 2, 8))):
                pos = rng.randrange(len(buf))
                buf[pos] ^= 1 << rng.randrange(8)
        path.write_bytes(bytes(buf))
        command = ("audit",) if trial % 20 else ("analyze", "--no-plots", "--out", str(tmp_path / "out"))
        code, out = _invoke(*command, str(path))
        assert code in (0, 1, 2), (trial, code, out)
        if code == 2:
            _assert_clean_failure(code, out)
        outcomes[code] += 1
    assert outcomes[2] > 40  # most damage is detected
    assert outcomes[0] + outcomes[1] > 10  # flips in padding/summary still leave a readable log


def test_undecodable_content_exits_2_not_1(tmp_path: Path) -> None:
    """A message body that breaks the JSON decoder (nesting past the recursion limit) is unreadable input:
    exit 2 with one line, never the catch-all's exit 1 that reads like a violation."""
    import json

    from mcap.writer import Writer

    from acrobot_hil.config import dump_config

    path = tmp_path / "nested.mcap"
    meta = RunMetadata.collect(command="run")
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        w.add_metadata("run", meta.to_mcap())
        w.add_metadata("config", {"format": "yaml", "yaml": dump_config(CFG)})
        ids = {
            t: w.register_channel(t, "json", w.register_schema(t, "jsonschema", b"{}"))
            for t in (topics.STATE, topics.COMMAND)
        }
        deep = b'{"theta_p":' + b"[" * 200_000 + b"]" * 200_000 + b"}"
        for i in range(10):
            t = meta.start_ns + i * 1_000_000
            state = {"theta_p": 0.0, "theta_a": 0.0, "omega_p": 0.0, "omega_a": 0.0}
            w.add_message(ids[topics.STATE], t, deep if i == 5 else json.dumps(state).encode(), t)
            w.add_message(ids[topics.COMMAND], t, b'{"tau_a":0.0,"tau_raw":0.0}', t)
        w.finish()
    for command in (["audit"], ["analyze", "--no-plots", "--out", str(tmp_path / "an")]):
        code, out = _invoke(*command, str(path))
        _assert_clean_failure(code, out)
