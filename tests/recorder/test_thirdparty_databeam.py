"""A third-party MCAP reader decodes every channel of our logs: databeam-mcap-reader (C++ core, PyPI).

It maps each schema field's ``type`` to a numpy dtype and drops a topic whose schema has a type
union such as ``["number", "null"]`` (it cannot look the list up: "Failed to create MCAP topic"),
the way Foxglove's JSON-Schema parser rejects it. So every topic we write must come back from it,
with the values we logged; an omitted value reads as NaN there.

The package is in the ``test`` extra (pyproject.toml), which ``./dev`` installs. Where it is missing
the test is skipped on a developer's machine and FAILS under CI=true: CI must prove the logs decode.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from acrobot_hil.recorder import Recorder, RunMetadata, topics


def _databeam() -> Any:
    try:
        import databeam_mcap_reader  # type: ignore[import-untyped]
    except ImportError as err:
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(f"databeam-mcap-reader is not installed under CI ({err}); it is in the test extra")
        pytest.skip(f"databeam-mcap-reader not installed ({err}); pip install -e '.[test]'")
    return databeam_mcap_reader


def _messages(i: int) -> dict[str, dict[str, Any]]:
    """One message per topic, with the absent values a real run has (None, NaN) in some of them."""
    t = i * 1e-3
    return {
        topics.STATE: {"theta_p": t, "theta_a": -t, "omega_p": 0.5, "omega_a": math.nan if i == 3 else 0.25},
        topics.COMMAND: {"tau_a": 1.5 * i, "tau_raw": 2.0 * i},
        topics.COM: {"theta_s": t, "r_s": 0.8, "omega_s": 0.1, "r_dot": 0.0, "T_s": None, "R_s": None},
        topics.DISTURBANCE: {"fx": 0.0, "fy": -1.0},
        topics.CAN_FRAMES: {
            "arbitration_id": 0x181,
            "is_extended": False,
            "dlc": 8,
            "data": "0011223344556677",
            "direction": "rx" if i % 2 else "tx",
            "bus_time": 1.7e9 + t,
        },
        topics.DRIVE_STATUS: {
            "statusword": 0x0237,
            "state": "OPERATION_ENABLED",
            "mode_display": 10,
            "torque_actual": 0.5 * i,
            "emcy_code": None if i % 2 else 0x2310,
        },
        topics.LOOP_TIMING: {"cycle": i, "wakeup_jitter": 1e-5 * i, "sync_to_rpdo": 2e-4, "deadline_miss": i == 4},
        topics.SAFETY_EVENTS: {"kind": "end", "reason": f"r{i}", "cycle": i, "trip": None if i % 2 else False},
        topics.EMULATOR_TRUTH: {"theta_p": t, "theta_a": -t, "omega_p": 0.5, "omega_a": 0.25, "tau_applied": 1.0},
    }


N = 6


def test_databeam_reads_every_channel_with_its_values(tmp_path: Path) -> None:
    mr = _databeam()
    path = tmp_path / "run.mcap"
    with Recorder.open(path, RunMetadata.collect(command="test"), None) as rec:
        for i in range(N):
            for topic, msg in _messages(i).items():
                rec.log(topic, i * 1e-3, msg)
    reader = mr.McapReader()
    reader.open(str(path))
    assert sorted(reader.get_topic_names()) == sorted(topics.ALL_TOPICS)  # no channel rejected
    structure = reader.get_structure()
    for topic in topics.ALL_TOPICS:
        assert structure[topic]["fields"] == ["ts", *topics.SPECS[topic].fields], topic  # every field kept
    sent = [_messages(i) for i in range(N)]

    state = reader.get_data(topics.STATE)
    assert len(state) == N
    np.testing.assert_array_equal(state["theta_p"], [m[topics.STATE]["theta_p"] for m in sent])
    assert math.isnan(state["omega_a"][3]) and state["omega_a"][2] == 0.25  # omitted NaN reads as NaN

    com = reader.get_data(topics.COM)
    assert np.isnan(com["T_s"]).all() and np.isnan(com["R_s"]).all()
    np.testing.assert_array_equal(com["theta_s"], [m[topics.COM]["theta_s"] for m in sent])

    frames = reader.get_data(topics.CAN_FRAMES)
    assert frames["arbitration_id"].tolist() == [0x181] * N
    assert [d.decode() for d in frames["direction"]] == [m[topics.CAN_FRAMES]["direction"] for m in sent]
    np.testing.assert_array_equal(frames["bus_time"], [m[topics.CAN_FRAMES]["bus_time"] for m in sent])

    drive = reader.get_data(topics.DRIVE_STATUS)
    assert [s.decode() for s in drive["state"]] == ["OPERATION_ENABLED"] * N
    assert drive["emcy_code"][0] == 0x2310

    timing = reader.get_data(topics.LOOP_TIMING)
    assert timing["cycle"].tolist() == list(range(N))
    assert timing["deadline_miss"].tolist() == [i == 4 for i in range(N)]

    events = reader.get_data(topics.SAFETY_EVENTS)
    assert [r.decode() for r in events["reason"]] == [f"r{i}" for i in range(N)]

    truth = reader.get_data(topics.EMULATOR_TRUTH)
    np.testing.assert_array_equal(truth["tau_applied"], [1.0] * N)
    stats = reader.get_data(topics.RECORDER_STATS)
    assert stats["written"][-1] == N * len(sent[0])
