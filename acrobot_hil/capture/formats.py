"""The capture formats and the python-can writer and reader of each.

Resolutions are what each format keeps of a timestamp, checked by the round-trip tests in
tests/capture (relative = between frames, start = the absolute time of the first frame):
candump, ASC and TRC write microseconds (a float64 UNIX time near 2026 resolves about
0.24 µs, so that is the floor for every format); ASC's and BLF's headers keep the start
only to the millisecond; CSV writes the float itself but has no direction column.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import can


class _AscWriter(can.ASCWriter):
    """python-can's ASC writer with its header date's milliseconds zero-padded.

    python-can 4.6 writes 17 ms as ".17", which its own ASCReader (and CANoe) read as 170 ms:
    the absolute start moved by up to 0.99 s (tests/capture caught it)."""

    def _format_header_datetime(self, dt: datetime) -> str:
        return dt.strftime(f"%a %b %d %H:%M:%S.{dt.microsecond // 1000:03d} %Y")


class CaptureError(Exception):
    """A capture or a log could not be converted; ``str()`` is one line."""


@dataclass(frozen=True, slots=True)
class CaptureFormat:
    name: str
    suffix: str
    keeps_direction: bool  # the format stores rx/tx
    relative_resolution: float  # s, between frames
    start_resolution: float  # s, of the first frame's absolute time

    def writer(self, path: Path) -> Any:
        """python-can's writer of this format (a ``can.io.generic.MessageWriter``)."""
        if self.name == "candump":
            return can.CanutilsLogWriter(path, channel="can0")
        if self.name == "asc":
            return _AscWriter(path, channel=1)
        if self.name == "blf":
            return can.BLFWriter(path, channel=1)
        if self.name == "trc":
            return can.TRCWriter(path, channel=1)
        return can.CSVWriter(path)

    def reader(self, path: Path) -> Iterable[can.Message]:
        """python-can's reader of this format; absolute timestamps where the format has them."""
        if self.name == "candump":
            return can.CanutilsLogReader(path)
        if self.name == "asc":
            return can.ASCReader(path, relative_timestamp=False)
        if self.name == "blf":
            return can.BLFReader(path)
        if self.name == "trc":
            return can.TRCReader(path)
        return can.CSVReader(path)


FORMATS: dict[str, CaptureFormat] = {
    f.name: f
    for f in (
        CaptureFormat("candump", ".log", True, 1e-6, 1e-6),
        CaptureFormat("asc", ".asc", True, 1e-6, 1e-3),
        CaptureFormat("blf", ".blf", True, 1e-6, 1e-3),
        CaptureFormat("trc", ".trc", True, 1e-6, 1e-6),
        CaptureFormat("csv", ".csv", False, 1e-6, 1e-6),
    )
}
NAMES = "|".join(FORMATS)


def format_for(path: Path, name: str | None = None) -> CaptureFormat:
    """The format named, else the one the file's suffix names; CaptureError for anything else."""
    if name is not None:
        fmt = FORMATS.get(name.lower())
        if fmt is None:
            raise CaptureError(f"--format: unknown format {name!r}; choose one of {', '.join(FORMATS)}")
        return fmt
    for fmt in FORMATS.values():
        if path.suffix.lower() == fmt.suffix:
            return fmt
    known = ", ".join(f"{f.suffix} ({f.name})" for f in FORMATS.values())
    raise CaptureError(f"{path}: cannot tell the format from the suffix {path.suffix!r}; use --format ({known})")
