"""MCAP run recorder (non-blocking; writer thread or writer process) and a tolerant streaming reader.

``Recorder`` and friends are imported on first use: the writer process imports
this package too and should not pay for the config models it does not need.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from acrobot_hil.recorder import topics
from acrobot_hil.recorder.metadata import RunMetadata

if TYPE_CHECKING:
    from acrobot_hil.recorder.writer import Recorder, RecorderError, RecorderStats

__all__ = ["Recorder", "RecorderError", "RecorderStats", "RunMetadata", "topics"]


def __getattr__(name: str) -> Any:
    if name in ("Recorder", "RecorderError", "RecorderStats"):
        from acrobot_hil.recorder import writer

        return getattr(writer, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
