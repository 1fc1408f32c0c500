"""`acrobot-hil log import`: a CAN capture (python-can's readers) decoded into the topics `run` writes.

This module reads the capture (one-line ``CaptureError`` for anything python-can's readers raise, non-finite
timestamps refused, backwards timestamps held) and writes the log; what each frame becomes is
``capture.decoder``'s.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import can

from acrobot_hil.capture.decoder import Decoder, ImportResult, host_sent
from acrobot_hil.capture.formats import CaptureError, CaptureFormat
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.recorder import Recorder, RecorderError, RunMetadata

# The loop's own raw-feedback record and object→slot map, and the one ground-truth codec: one copy each.

_QUEUE = 65536
__all__ = ["ImportResult", "host_sent", "import_capture"]

_WAIT_S = 30.0  # longest wait for the recorder to make room before the import gives up


def _messages(path: Path, fmt: CaptureFormat) -> Iterator[can.Message]:
    """The capture's frames; any parse failure of python-can's reader becomes a one-line CaptureError."""
    try:
        reader = fmt.reader(path)
    except FileNotFoundError:
        raise CaptureError(f"{path}: no such file") from None
    except Exception as err:  # python-can's readers raise whatever their parser hits
        raise CaptureError(f"{path}: cannot read as {fmt.name}: {_first_line(err)}") from None
    n = 0
    try:
        for msg in reader:
            n += 1
            if msg.timestamp is None or not math.isfinite(msg.timestamp):
                raise CaptureError(f"{path}: frame {n}: timestamp {msg.timestamp!r} is not finite")
            yield msg
    except CaptureError:
        raise
    except Exception as err:
        raise CaptureError(f"{path}: frame {n + 1}: cannot read as {fmt.name}: {_first_line(err)}") from None
    finally:
        stop = getattr(reader, "stop", None)
        if callable(stop):
            stop()


def _first_line(err: BaseException) -> str:
    text = str(err).splitlines()[0] if str(err) else ""
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


def import_capture(path: Path, fmt: CaptureFormat, cfg: AcrobotConfig, out: Path) -> ImportResult:
    """Decode ``path`` into an MCAP log at ``out``; CaptureError (one line) on any failure."""
    if out.exists() and out.resolve() == path.resolve():
        raise CaptureError(f"{out}: the output would overwrite the capture")
    frames = _messages(path, fmt)
    first = next(frames, None)
    if first is None:
        raise CaptureError(f"{path}: no frames")
    start = float(first.timestamp)
    meta = RunMetadata.collect(
        command="import",
        interface=None,
        channel=str(first.channel) if first.channel is not None else None,
        rate_hz=cfg.bus.cycle_rate,
        extra={"source": str(path), "format": fmt.name},
        start_ns=round(start * 1e9),
    )
    try:
        rec = Recorder.open(out, metadata=meta, config=cfg, queue_size=_QUEUE, backend="thread")
    except RecorderError as err:
        raise CaptureError(str(err)) from None

    def log(topic: str, t: float, msg: dict[str, Any]) -> None:
        if rec.pending >= _QUEUE // 2:  # an offline producer waits for the writer instead of dropping
            deadline = time.monotonic() + _WAIT_S
            while rec.pending >= _QUEUE // 4:
                if rec.stats.error is not None or time.monotonic() > deadline:
                    raise CaptureError(rec.stats.error or f"{out}: the recorder stopped writing")
                time.sleep(0.002)
        rec.log(topic, t, msg)

    try:
        dec = Decoder(cfg, log)
        last = 0.0
        for msg in _chain(first, frames):
            t = float(msg.timestamp) - start
            if t < last:
                dec.result.backwards += 1
                t = last
            last = t
            if msg.is_error_frame:
                dec.result.error_frames += 1
                continue
            dec.frame(msg, t)
        dec.close_cycle()
    finally:
        stats = rec.close()
    if stats.error is not None:
        raise CaptureError(stats.error)
    dec.result.written, dec.result.dropped = stats.written, stats.dropped
    return dec.result


def _chain(first: can.Message, rest: Iterator[can.Message]) -> Iterator[can.Message]:
    yield first
    yield from rest
