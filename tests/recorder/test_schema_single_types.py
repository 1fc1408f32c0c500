"""Schemas every MCAP tool decodes: one string type per field, absent values omitted, declared = written.

Payloads are checked as written (the reference mcap reader and ``json.loads``), not through our reader,
which may fill absent keys in for its callers.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import raw_messages
from mcap.reader import make_reader

from acrobot_hil.config import AcrobotConfig
from acrobot_hil.control import make_controller
from acrobot_hil.recorder import Recorder, RunMetadata, columns, payloads, topics
from acrobot_hil.safety.events import EVENT_KINDS
from acrobot_hil.sim.record import SimRecorderTap
from acrobot_hil.sim.run import run_logged_sim

TYPES = {"number", "integer", "string", "boolean", "array", "object"}


def _schemas(path: Path) -> dict[str, dict[str, Any]]:
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return {ch.topic: json.loads(summary.schemas[ch.schema_id].data) for ch in summary.channels.values()}


def _conforms(msg: dict[str, Any], schema: dict[str, Any]) -> list[str]:
    """What in ``msg`` breaks ``schema`` (the subset of JSON Schema our schemas use)."""
    problems = [f"missing required {k!r}" for k in schema["required"] if k not in msg]
    for key, value in msg.items():
        prop = schema["properties"].get(key)
        if prop is None:
            problems.append(f"undeclared {key!r}")
            continue
        kind = prop["type"]
        ok = {
            "number": isinstance(value, int | float) and not isinstance(value, bool),
            "integer": isinstance(value, int) and not isinstance(value, bool),
            "string": isinstance(value, str),
            "boolean": isinstance(value, bool),
        }.get(kind, False)
        if not ok:
            problems.append(f"{key!r}={value!r} is not {kind}")
        if "enum" in prop and value not in prop["enum"]:
            problems.append(f"{key!r}={value!r} not in its enum")
    return problems


def test_every_field_has_one_string_type_and_a_unit() -> None:
    for spec in topics.SPECS.values():
        schema = json.loads(spec.schema_bytes())
        assert "null" not in spec.schema_bytes().decode(), spec.name
        assert set(schema["required"]) <= set(schema["properties"])
        for name, prop in schema["properties"].items():
            assert isinstance(prop["type"], str) and prop["type"] in TYPES, (spec.name, name, prop)
            if prop["type"] in ("number", "integer"):
                assert re.search(r"\([^()]+\)\.$", prop["description"]), (spec.name, name)  # "... (unit)."
        # A number may be non-finite, so its key may be absent: it cannot be required.
        numbers = {n for n, p in schema["properties"].items() if p["type"] == "number"}
        assert not numbers & set(schema["required"]), spec.name


def test_safety_event_kinds_come_from_the_safety_package() -> None:
    kind = json.loads(topics.SPECS[topics.SAFETY_EVENTS].schema_bytes())["properties"]["kind"]
    assert kind["enum"] == list(EVENT_KINDS)
    assert {"encoder_glitch", "tpdo_late", "deadline_miss", "end"} <= set(kind["enum"])
    assert topics.SAFETY_EVENT_KINDS == EVENT_KINDS


def test_absent_values_are_omitted_and_every_payload_fits_its_schema(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    sent: list[tuple[str, dict[str, Any]]] = [
        (topics.STATE, {"theta_p": math.nan, "theta_a": math.inf, "omega_p": -math.inf, "omega_a": 2.0}),
        (topics.STATE, {"theta_p": np.float64("nan"), "theta_a": 0.5, "omega_p": 1.0, "omega_a": None}),
        (topics.COM, {"theta_s": 0.1, "r_s": 0.8, "omega_s": 0.0, "r_dot": 0.0, "T_s": None, "R_s": None}),
        (
            topics.DRIVE_STATUS,
            {
                "statusword": 0x237,
                "state": "OPERATION_ENABLED",
                "mode_display": 10,
                "torque_actual": 1.0,
                "emcy_code": None,
            },
        ),
        (topics.SAFETY_EVENTS, {"kind": "tpdo_late", "reason": "late", "cycle": 3, "trip": None}),
        (topics.SAFETY_EVENTS, {"kind": "end", "reason": "x:null", "cycle": 4, "trip": True}),
    ]
    with Recorder.open(path, RunMetadata.collect(command="test"), None) as rec:
        for i, (topic, msg) in enumerate(sent):
            rec.log(topic, i * 1e-3, msg)
    with path.open("rb") as f:
        payloads = [msg.data for _s, _c, msg in make_reader(f).iter_messages()]
    assert not [p for p in payloads if b"null" in p.replace(b"x:null", b"")]  # no null, no NaN, anywhere
    got = [(tp, m) for tp, _, m in raw_messages(path) if tp != topics.RECORDER_STATS]
    want = [
        (tp, {k: v for k, v in m.items() if v is not None and not (isinstance(v, float) and not math.isfinite(v))})
        for tp, m in sent
    ]
    assert got == want
    assert got[0][1] == {"omega_a": 2.0}
    schemas = _schemas(path)
    for topic, _, msg in raw_messages(path):
        assert _conforms(msg, schemas[topic]) == [], (topic, msg)


def test_columns_read_omitted_fields_as_nan_on_the_fast_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "com.mcap"
    with Recorder.open(path, RunMetadata.collect(command="test"), None) as rec:
        for i in range(500):  # outside the kapitza law: no T_s, R_s in any message
            msg = {"theta_s": 1e-3 * i, "r_s": 0.8, "omega_s": 0.0, "r_dot": -1.0, "T_s": None, "R_s": None}
            rec.log(topics.COM, i * 1e-3, msg)

    def general_path(*_args: Any) -> None:
        raise AssertionError("took the general JSON path")

    monkeypatch.setattr(payloads, "_bulk_json", general_path)  # the bulk regex path must cover these payloads
    cols, info = columns.read_columns(path, {topics.COM: ["theta_s", "r_dot", "T_s"]}, workers=1)
    com = cols[topics.COM]
    assert com["theta_s"].tolist() == [1e-3 * i for i in range(500)]
    assert (com["r_dot"] == -1.0).all()
    assert np.isnan(com["T_s"]).all()
    assert info.complete


def test_declared_topics_only_and_an_undeclared_log_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "few.mcap"
    with Recorder.open(path, RunMetadata.collect(command="test"), None, declare=[topics.STATE]) as rec:
        rec.log(topics.STATE, 0.0, {"theta_p": 0.0, "theta_a": 0.0, "omega_p": 0.0, "omega_a": 0.0})
        with pytest.raises(ValueError, match="not declared"):
            rec.log(topics.COMMAND, 0.0, {"tau_a": 0.0, "tau_raw": 0.0})
        with pytest.raises(ValueError, match="unknown topic"):
            rec.log("/acrobot/nope", 0.0, {})
    assert set(_schemas(path)) == {topics.STATE, topics.RECORDER_STATS}
    with pytest.raises(ValueError, match="unknown topic"):
        Recorder.open(tmp_path / "x.mcap", RunMetadata.collect(command="test"), None, declare=["/nope"])
    assert not (tmp_path / "x.mcap").exists()


@pytest.mark.parametrize("kind", ["lqr", "kapitza"])
def test_sim_declares_what_it_writes_and_writes_what_it_declares(tmp_path: Path, kind: str) -> None:
    cfg = AcrobotConfig.model_validate({"controller": {"kind": kind}, "sim": {"duration": 0.2}})
    path = tmp_path / "sim.mcap"
    run_logged_sim(cfg, make_controller(kind, cfg), path)
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    counts = {ch.topic: summary.statistics.channel_message_counts.get(cid, 0) for cid, ch in summary.channels.items()}
    assert set(counts) == {*SimRecorderTap.TOPICS, topics.RECORDER_STATS}
    assert all(n > 0 for n in counts.values()), counts
    com = [m for _, _, m in raw_messages(path, [topics.COM])]
    has_virtual = {"T_s" in m and "R_s" in m for m in com}
    assert has_virtual == {kind == "kapitza"}  # the virtual inputs exist only for the kapitza law
