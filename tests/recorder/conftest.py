"""Every recorder test runs against both writer backends (thread and process)."""

from __future__ import annotations

import json
import subprocess
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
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


def exited(pid: int) -> bool:
    """The process is gone or a zombie (a zombie has finished its work)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] in ("Z", "X")
    except FileNotFoundError:
        return True


def wait_exited(pid: int, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if exited(pid):
            return True
        time.sleep(0.05)
    return False


@contextmanager
def child(cmd: Sequence[str]) -> Iterator[subprocess.Popen[str]]:
    """A child process with its stdout piped as text, killed and reaped however the test leaves it."""
    proc = subprocess.Popen(list(cmd), stdout=subprocess.PIPE, text=True)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
