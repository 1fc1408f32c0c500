"""Every recorder test runs against both writer backends (thread and process)."""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from acrobot_hil.recorder import writer


@pytest.fixture(autouse=True, params=["thread", "process"])
def recorder_backend(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> Iterator[str]:
    backend: str = request.param
    monkeypatch.setattr(writer, "DEFAULT_BACKEND", backend)
    yield backend


def raw_messages(path: Path, topics: Sequence[str] | None = None) -> list[tuple[str, int, dict[str, Any]]]:
    """(topic, log_time, message) exactly as written, decoded by the reference mcap reader, not by ours.

    Our reader may fill absent keys in for its callers; the write side's tests look at the bytes.
    """
    with path.open("rb") as f:
        return [
            (channel.topic, msg.log_time, json.loads(msg.data))
            for _schema, channel, msg in make_reader(f).iter_messages(topics=topics, log_time_order=False)
        ]
