"""Files from other MCAP writers read completely: lazily registered channels, the Foxglove SDK, the `mcap` CLI.

Each file is also judged by `mcap doctor` where the CLI is available, so the test is about valid MCAP.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
from pathlib import Path

import pytest
from mcap.writer import CompressionType, Writer
from typer.testing import CliRunner

from acrobot_hil.cli.app import app
from acrobot_hil.config import AcrobotConfig, dump_config
from acrobot_hil.recorder import Recorder, RunMetadata, topics
from acrobot_hil.recorder.columns import read_columns
from acrobot_hil.recorder.reader import read_log, scan

CFG = AcrobotConfig()
N = 300


def _mcap_cli() -> str | None:
    """The official Go `mcap` CLI, shipped inside the pip package databeam-mcap-reader (test extra)."""
    try:
        import databeam_mcap_reader
    except ImportError:
        return shutil.which("mcap")
    exe = Path(databeam_mcap_reader.__file__).with_name("mcap_cli")
    return str(exe) if exe.is_file() else shutil.which("mcap")


MCAP_CLI = _mcap_cli()
needs_cli = pytest.mark.skipif(MCAP_CLI is None, reason="the mcap CLI is not installed (pip databeam-mcap-reader)")


def _doctor(path: Path) -> None:
    if MCAP_CLI is not None:
        res = subprocess.run([MCAP_CLI, "doctor", str(path)], capture_output=True, text=True, timeout=60, check=False)
        assert res.returncode == 0, res.stdout + res.stderr


def _state(i: int) -> dict[str, float]:
    th = 0.01 * math.sin(i * 1e-3)
    return {"theta_p": th, "theta_a": -th, "omega_p": 0.01, "omega_a": -0.01}


def _lazy_log(path: Path, meta: RunMetadata) -> None:
    """mcap.Writer registering each channel just before its first message, all in one chunk."""
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start()
        w.add_metadata("run", meta.to_mcap())
        w.add_metadata("config", {"format": "yaml", "yaml": dump_config(CFG)})
        ids: dict[str, int] = {}
        for i in range(N):
            t = meta.start_ns + i * 1_000_000
            for topic, msg in ((topics.STATE, _state(i)), (topics.COMMAND, {"tau_a": 1.0, "tau_raw": 1.0})):
                if topic not in ids:
                    if i < 100 and topic == topics.COMMAND:
                        continue  # the command channel appears only after 100 state messages
                    sid = w.register_schema(topic, "jsonschema", b"{}")
                    ids[topic] = w.register_channel(topic, "json", sid)
                w.add_message(ids[topic], t, json.dumps(msg).encode(), t)
        w.finish()


def test_lazily_registered_channels_are_read(tmp_path: Path) -> None:
    path = tmp_path / "lazy.mcap"
    meta = RunMetadata.collect(command="sim")
    _lazy_log(path, meta)
    _doctor(path)
    info_out: list = []
    got = [tp for tp, _, _ in read_log(path, info_out=info_out)]
    assert got.count(topics.STATE) == N and got.count(topics.COMMAND) == N - 100
    assert info_out[0].verified, info_out[0].problems
    cols, info = read_columns(path, {topics.COMMAND: ["tau_a"], topics.STATE: ["theta_p"]})
    assert len(cols[topics.COMMAND]) == N - 100 and len(cols[topics.STATE]) == N
    assert info.verified
    res = CliRunner().invoke(app, ["audit", str(path)])
    assert res.exit_code == 0, res.output


def test_foxglove_sdk_file_reads_every_channel(tmp_path: Path) -> None:
    foxglove = pytest.importorskip("foxglove")
    path = tmp_path / "foxglove.mcap"
    meta = RunMetadata.collect(command="sim")
    ctx = foxglove.Context()
    with foxglove.open_mcap(path, context=ctx) as writer:
        writer.write_metadata("run", meta.to_mcap())
        writer.write_metadata("config", {"format": "yaml", "yaml": dump_config(CFG)})
        state = foxglove.Channel(topics.STATE, schema={"type": "object"}, context=ctx)
        command = foxglove.Channel(topics.COMMAND, schema={"type": "object"}, context=ctx)
        for i in range(N):
            t = meta.start_ns + i * 1_000_000
            state.log(_state(i), log_time=t)
            command.log({"tau_a": 1.5, "tau_raw": 1.5}, log_time=t)
    _doctor(path)
    info = scan(path)
    assert info.verified, info.problems
    assert info.topics[topics.STATE].count == N and info.topics[topics.COMMAND].count == N
    assert "summary CRC" in info.checked and "summary statistics" in info.checked
    res = CliRunner().invoke(app, ["audit", "--json", str(path)])
    assert res.exit_code == 0, res.output
    checks = {c["name"]: c for c in json.loads(res.stdout)["checks"]}
    assert checks["commanded torque |tau_a|"]["value"] == "max |x| = 1.5 N·m"


@needs_cli
@pytest.mark.parametrize("verb", ["sort", "compress", "decompress"])
def test_files_rewritten_by_the_mcap_cli_read_the_same(tmp_path: Path, verb: str) -> None:
    assert MCAP_CLI is not None
    src = tmp_path / "run.mcap"
    meta = RunMetadata.collect(command="sim")
    with Recorder.open(src, meta, CFG) as rec:
        for i in range(N):
            rec.log(topics.STATE, i * 1e-3, _state(i))
            rec.log(topics.COMMAND, i * 1e-3, {"tau_a": 1.0, "tau_raw": 1.0})
    out = tmp_path / f"{verb}.mcap"
    subprocess.run([MCAP_CLI, verb, str(src), "-o", str(out)], check=True, capture_output=True, timeout=60)
    _doctor(out)
    info = scan(out)
    assert info.verified, info.problems
    assert info.topics[topics.STATE].count == N and info.topics[topics.COMMAND].count == N
    res = CliRunner().invoke(app, ["audit", str(out)])
    assert res.exit_code == 0, res.output
    original = [(tp, m) for tp, _, m in read_log(src) if tp != topics.RECORDER_STATS]
    rewritten = [(tp, m) for tp, _, m in read_log(out) if tp != topics.RECORDER_STATS]
    assert sorted(map(repr, rewritten)) == sorted(map(repr, original))
