"""The /can/frames records of a log as python-can messages, in log order, with one timestamp each.

A record's ``bus_time`` is the bus's receive timestamp (rx) or the host's send time (tx). The
log holds frames in the order the host handled them, so a received frame that waited in the
receive queue can carry an earlier time than a frame sent before it; such a frame takes the
previous frame's time, the rule python-can's own candump, ASC and TRC writers apply to a
backwards timestamp, made explicit here so that every format gets the same times (and
timestamps never go backwards). A sent frame from a log written before the runtime stamped
them (``bus_time`` 0) takes the previous frame's time too (the first, the log's start).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can

from acrobot_hil.capture.formats import CaptureError
from acrobot_hil.recorder import topics
from acrobot_hil.recorder.reader import LogError, LogInfo, read_log


@dataclass(frozen=True, slots=True)
class LogFrame:
    message: can.Message  # timestamp (s, UNIX), id, data, dlc, is_rx
    log_time_ns: int


def _frame(index: int, rec: dict[str, Any], log: Path) -> can.Message:
    where = f"{log}: {topics.CAN_FRAMES} record {index}"
    try:
        cid, ext, dlc, hexdata, direction = (
            rec["arbitration_id"],
            rec["is_extended"],
            rec["dlc"],
            rec["data"],
            rec["direction"],
        )
    except KeyError as err:
        raise CaptureError(f"{where}: missing field {err}") from None
    if not isinstance(ext, bool) or not isinstance(cid, int) or isinstance(cid, bool):
        raise CaptureError(f"{where}: arbitration_id/is_extended of the wrong type")
    if not 0 <= cid < (1 << (29 if ext else 11)):
        raise CaptureError(f"{where}: arbitration_id {cid} out of range")
    try:
        data = bytes.fromhex(hexdata) if isinstance(hexdata, str) else None
    except ValueError:
        data = None
    if data is None or len(data) > 8:
        raise CaptureError(f"{where}: data is not 0..8 bytes of hex")
    if not isinstance(dlc, int) or dlc != len(data):
        raise CaptureError(f"{where}: dlc {dlc!r} does not match {len(data)} data bytes")
    if direction not in ("rx", "tx"):
        raise CaptureError(f"{where}: direction {direction!r} is neither 'rx' nor 'tx'")
    return can.Message(arbitration_id=cid, is_extended_id=ext, dlc=dlc, data=data, is_rx=direction == "rx", check=False)


def frames_from_log(log: Path, info_out: list[LogInfo] | None = None) -> Iterator[LogFrame]:
    """Every /can/frames record of ``log`` in file order (streamed: memory stays bounded).

    Raises ``CaptureError`` for a log that cannot be read or a malformed record; a truncated
    log yields the frames before the damage (``info_out[0].truncated`` tells)."""
    infos: list[LogInfo] = [] if info_out is None else info_out
    prev: float | None = None
    try:
        for index, (_, log_time, rec) in enumerate(read_log(log, topics=[topics.CAN_FRAMES], info_out=infos)):
            msg = _frame(index, rec, log)
            bus_time = rec.get("bus_time")
            if bus_time is not None and (not isinstance(bus_time, int | float) or not math.isfinite(bus_time)):
                raise CaptureError(f"{log}: {topics.CAN_FRAMES} record {index}: bus_time {bus_time!r} is not finite")
            # A sent frame has no bus timestamp (see the module docstring): the previous frame's time.
            fallback = prev if prev is not None else log_time / 1e9
            ts = float(bus_time) if bus_time else fallback
            if prev is not None and ts < prev:
                ts = prev
            msg.timestamp = prev = ts
            yield LogFrame(msg, log_time)
    except LogError as err:
        raise CaptureError(str(err)) from None
