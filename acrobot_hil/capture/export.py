"""`acrobot-hil log export`: a log's CAN frames through python-can's writer of the chosen format."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from acrobot_hil.capture.formats import CaptureError, CaptureFormat
from acrobot_hil.capture.frames import frames_from_log
from acrobot_hil.recorder import topics
from acrobot_hil.recorder.reader import LogInfo


@dataclass(frozen=True, slots=True)
class ExportResult:
    frames: int
    truncated_at: int | None  # byte where the log stopped early, None if it was read to the end
    problem: str | None


def export_log(log: Path, fmt: CaptureFormat, out: Path) -> ExportResult:
    """Write every /can/frames record of ``log``, in order, to ``out``; CaptureError on any failure."""
    if out.resolve() == log.resolve():
        raise CaptureError(f"{out}: the output would overwrite the log")
    infos: list[LogInfo] = []
    frames = frames_from_log(log, infos)
    n = 0
    try:
        first = next(frames, None)
        if first is None:
            info = infos[0] if infos else None
            if info is not None and info.truncated_at is not None:
                raise CaptureError(f"{log}: no {topics.CAN_FRAMES} records before the damage: {info.problem}")
            raise CaptureError(
                f"{log}: no {topics.CAN_FRAMES} records (a `sim` log, or a run with runtime.log_frames off)"
            )
        try:
            writer = fmt.writer(out)
        except OSError as err:
            raise CaptureError(f"{out}: cannot open for writing: {err.strerror or err}") from None
        try:
            writer.on_message_received(first.message)
            n = 1
            for frame in frames:
                writer.on_message_received(frame.message)
                n += 1
        finally:
            writer.stop()
    except OSError as err:
        raise CaptureError(f"{out}: write failed: {err.strerror or err}") from None
    info = infos[0]
    return ExportResult(n, info.truncated_at, info.problem)
