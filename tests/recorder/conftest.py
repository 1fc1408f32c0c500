"""Every recorder test runs against both writer backends (thread and process)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from acrobot_hil.recorder import writer


@pytest.fixture(autouse=True, params=["thread", "process"])
def recorder_backend(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> Iterator[str]:
    backend: str = request.param
    monkeypatch.setattr(writer, "DEFAULT_BACKEND", backend)
    yield backend
