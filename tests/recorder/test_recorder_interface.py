"""Recorder is an abstract base: a backend that leaves out part of the interface cannot be built."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import pytest

from acrobot_hil.recorder import Recorder, RecorderStats
from acrobot_hil.recorder.procwriter import ProcessRecorder
from acrobot_hil.recorder.threadwriter import ThreadRecorder


def test_both_backends_implement_the_whole_interface() -> None:
    for backend in (ThreadRecorder, ProcessRecorder):
        assert issubclass(backend, Recorder)
        assert not getattr(backend, "__abstractmethods__", frozenset()), backend


def test_a_backend_missing_close_cannot_be_instantiated() -> None:
    class NoClose(Recorder):
        def log(self, topic: str, t: float, msg: Mapping[str, Any]) -> None:
            pass

        @property
        def pending(self) -> int:
            return 0

        @property
        def stats(self) -> RecorderStats:
            return RecorderStats(0, 0, 0)

    assert Recorder.__abstractmethods__ == {"log", "pending", "stats", "close"}
    with pytest.raises(TypeError, match="close"):
        NoClose()  # type: ignore[abstract]
