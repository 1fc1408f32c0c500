"""MCAP run recorder (non-blocking writer thread) and a tolerant streaming reader."""

from acrobot_hil.recorder import topics
from acrobot_hil.recorder.metadata import RunMetadata
from acrobot_hil.recorder.writer import Recorder, RecorderError, RecorderStats

__all__ = ["Recorder", "RecorderError", "RecorderStats", "RunMetadata", "topics"]
