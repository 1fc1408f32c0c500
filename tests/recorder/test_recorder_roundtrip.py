"""The recorder writes MCAP files that our reader and the mcap library both decode from the file alone."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest
from mcap.reader import make_reader

from acrobot_hil.config import AcrobotConfig, dump_config
from acrobot_hil.recorder import Recorder, RunMetadata, topics
from acrobot_hil.recorder.columns import read_columns
from acrobot_hil.recorder.reader import read_log, scan


def _sample(topic: str, i: int) -> dict[str, object]:
    spec = topics.SPECS[topic]
    msg: dict[str, object] = {}
    for k, (name, f) in enumerate(spec.fields.items()):
        kind = f.json_type[0] if isinstance(f.json_type, tuple) else f.json_type
        if kind == "number":
            msg[name] = 0.001 * i + k
        elif kind == "integer":
            msg[name] = i * 7 + k
        elif kind == "boolean":
            msg[name] = i % 2 == 0
        else:
            msg[name] = f"s{i}-{k}"
    return msg


def _write(path: Path, n: int = 300, cfg: AcrobotConfig | None = None) -> RunMetadata:
    meta = RunMetadata.collect(command="test", interface="virtual", channel="t", rate_hz=1000.0)
    with Recorder.open(path, metadata=meta, config=cfg or AcrobotConfig(), queue_size=1 << 16) as rec:
        for i in range(n):
            for topic in topics.ALL_TOPICS:
                if topic != topics.RECORDER_STATS:
                    rec.log(topic, i * 1e-3, _sample(topic, i))
    return meta


def test_every_topic_round_trips_through_read_log(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    meta = _write(path)
    info_out: list = []
    got: dict[str, list[tuple[int, dict[str, object]]]] = {}
    for topic, log_time, msg in read_log(path, info_out=info_out):
        got.setdefault(topic, []).append((log_time, msg))
    info = info_out[0]
    assert info.complete and not info.truncated
    for topic in topics.ALL_TOPICS:
        if topic == topics.RECORDER_STATS:
            continue
        rows = got[topic]
        assert len(rows) == 300
        for i, (log_time, msg) in enumerate(rows):
            assert log_time == meta.start_ns + round(i * 1e-3 * 1e9)
            assert msg == _sample(topic, i)
    final_stats = got[topics.RECORDER_STATS][-1][1]
    assert final_stats["written"] == 300 * (len(topics.ALL_TOPICS) - 1)
    assert final_stats["dropped"] == 0


def test_metadata_config_and_attachment(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    cfg = AcrobotConfig.model_validate({"limits": {"torque": 123.0}, "sim": {"initial": {"theta_p_deg": 10.0}}})
    meta = _write(path, n=5, cfg=cfg)
    info = scan(path)
    assert info.run == meta
    assert info.config() == cfg
    assert info.config_yaml == dump_config(cfg)
    assert info.attachments == ["config.yaml"]
    assert info.recorder is not None and info.recorder["dropped"] == "0"
    # The file alone is enough for the reference mcap reader too.
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        assert {c.topic for c in summary.channels.values()} == set(topics.ALL_TOPICS)
        attachments = list(reader.iter_attachments())
        assert attachments[0].data.decode() == dump_config(cfg)
        meta_records = {m.name: m.metadata for m in reader.iter_metadata()}
        assert meta_records["run"]["git_commit"] == meta.git_commit
        for schema in summary.schemas.values():
            assert schema.encoding == "jsonschema"
            body = json.loads(schema.data)
            for field in body["properties"].values():
                if field["type"] not in ("string", "boolean"):
                    assert re.search(r"\([^()]+\)\.$", field["description"]), field  # "... (unit)."
        n_state = sum(1 for _ in reader.iter_messages(topics=[topics.STATE]))
        assert n_state == 5


def test_columns_match_messages(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    _write(path, n=2000)
    cols, info = read_columns(
        path,
        {topics.STATE: ["theta_p", "omega_a"], topics.DRIVE_STATUS: ["state", "torque_actual"]},
        object_fields=["state"],
    )
    st = cols[topics.STATE]
    assert len(st) == 2000
    assert st["theta_p"][1234] == pytest.approx(_sample(topics.STATE, 1234)["theta_p"])
    assert st.t[1234] == pytest.approx(1.234)
    assert cols[topics.DRIVE_STATUS]["state"][7] == _sample(topics.DRIVE_STATUS, 7)["state"]
    assert info.topics[topics.STATE].count == 2000


def test_strings_with_brace_pairs_survive_bulk_decoding(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    meta = RunMetadata.collect(command="test")
    with Recorder.open(path, meta, None) as rec:
        for i in range(50):
            rec.log(topics.SAFETY_EVENTS, i * 1e-3, {"kind": "exception", "reason": f"x}}{{y{i}", "cycle": i})
    cols, _ = read_columns(path, {topics.SAFETY_EVENTS: ["reason"]}, object_fields=["reason"])
    assert list(cols[topics.SAFETY_EVENTS]["reason"]) == [f"x}}{{y{i}" for i in range(50)]


def test_non_finite_numbers_are_absent_and_read_as_nan(tmp_path: Path) -> None:
    """JSON has no NaN and the schemas have no null: the key is omitted, and columns read it as NaN."""
    path = tmp_path / "nan.mcap"
    with Recorder.open(path, RunMetadata.collect(command="test"), None) as rec:
        rec.log(topics.STATE, 0.0, {"theta_p": math.nan, "theta_a": math.inf, "omega_p": 1.0, "omega_a": 2.0})
        rec.log(topics.STATE, 1e-3, {"theta_p": 0.5, "theta_a": 0.25, "omega_p": 1.0, "omega_a": 2.0})
    msgs = [m for tp, _, m in read_log(path) if tp == topics.STATE]
    assert msgs[0] == {"omega_p": 1.0, "omega_a": 2.0}
    cols, _ = read_columns(path, {topics.STATE: ["theta_p", "theta_a", "omega_a"]})
    st = cols[topics.STATE]
    assert math.isnan(st["theta_p"][0]) and math.isnan(st["theta_a"][0]) and st["omega_a"][0] == 2.0
    assert st["theta_p"][1] == 0.5 and st["theta_a"][1] == 0.25


def test_unknown_topic_is_rejected(tmp_path: Path) -> None:
    rec = Recorder.open(tmp_path / "x.mcap", RunMetadata.collect(command="test"), None)
    try:
        with pytest.raises(ValueError, match="unknown topic"):
            rec.log("/acrobot/nope", 0.0, {})
    finally:
        rec.close()


def test_full_queue_drops_are_counted_never_silent(tmp_path: Path) -> None:
    path = tmp_path / "drops.mcap"
    attempts = 20000
    with Recorder.open(path, RunMetadata.collect(command="test"), None, queue_size=1) as rec:
        for i in range(attempts):
            rec.log(topics.COMMAND, i * 1e-4, {"tau_a": 1.0, "tau_raw": 1.0})
    stats = rec.stats
    rec.log(topics.COMMAND, 9.0, {"tau_a": 1.0, "tau_raw": 1.0})  # after close: counted as dropped too
    after = rec.stats
    assert stats.dropped > 0
    assert stats.queued + stats.dropped == attempts
    assert stats.written == stats.queued
    assert stats.dropped_by_topic == {topics.COMMAND: stats.dropped}
    assert after.dropped == stats.dropped + 1
    info = scan(path)
    assert info.recorder is not None and int(info.recorder["dropped"]) == stats.dropped
    assert info.topics[topics.COMMAND].count == stats.written


def test_unwritable_path_is_a_one_line_error(tmp_path: Path) -> None:
    from acrobot_hil.recorder import RecorderError

    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(RecorderError) as err:
        Recorder.open(blocker / "sub" / "x.mcap", RunMetadata.collect(command="test"), None)
    assert "\n" not in str(err.value)
