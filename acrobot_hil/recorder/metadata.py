"""Run metadata: what produced a log, when, and on which bus."""

from __future__ import annotations

import datetime as _dt
import subprocess
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from acrobot_hil import __version__

RUN_METADATA_NAME = "run"
CONFIG_METADATA_NAME = "config"
RECORDER_METADATA_NAME = "recorder"
CONFIG_ATTACHMENT_NAME = "config.yaml"


def _git_commit() -> str:
    """The checkout's commit (``-dirty`` if modified), or ``unknown``; bounded to 2 s."""
    try:
        out = subprocess.run(
            ["git", "describe", "--always", "--dirty", "--abbrev=40"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=2.0,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    commit = out.stdout.strip()
    return commit if out.returncode == 0 and commit else "unknown"


@dataclass(frozen=True, slots=True)
class RunMetadata:
    """Who wrote the log. ``start_ns`` (UNIX ns) is the log_time of t = 0."""

    command: str
    interface: str | None
    channel: str | None
    rate_hz: float
    version: str
    git_commit: str
    start_time_utc: str
    start_ns: int
    extra: Mapping[str, str] = field(default_factory=dict)

    @classmethod
    def collect(
        cls,
        command: str,
        interface: str | None = None,
        channel: str | None = None,
        rate_hz: float = 1000.0,
        extra: Mapping[str, str] | None = None,
        start_ns: int | None = None,
    ) -> RunMetadata:
        start = time.time_ns() if start_ns is None else start_ns
        utc = _dt.datetime.fromtimestamp(start / 1e9, tz=_dt.UTC).isoformat(timespec="microseconds")
        return cls(
            command=command,
            interface=interface,
            channel=channel,
            rate_hz=float(rate_hz),
            version=__version__,
            git_commit=_git_commit(),
            start_time_utc=utc,
            start_ns=start,
            extra=dict(extra or {}),
        )

    def to_mcap(self) -> dict[str, str]:
        data = {
            "command": self.command,
            "interface": self.interface or "",
            "channel": self.channel or "",
            "rate_hz": repr(self.rate_hz),
            "version": self.version,
            "git_commit": self.git_commit,
            "start_time_utc": self.start_time_utc,
            "start_ns": str(self.start_ns),
        }
        for key, value in self.extra.items():
            data.setdefault(key, value)
        return data

    @classmethod
    def from_mcap(cls, data: Mapping[str, str]) -> RunMetadata:
        """Parse the "run" metadata record; raises ValueError with a one-line reason."""
        try:
            rate = float(data.get("rate_hz", "nan"))
            start_ns = int(data["start_ns"])
        except (KeyError, ValueError) as err:
            raise ValueError(f"run metadata lacks a valid start_ns/rate_hz ({err})") from None
        known = {"command", "interface", "channel", "rate_hz", "version", "git_commit", "start_time_utc", "start_ns"}
        return cls(
            command=data.get("command", ""),
            interface=data.get("interface") or None,
            channel=data.get("channel") or None,
            rate_hz=rate,
            version=data.get("version", ""),
            git_commit=data.get("git_commit", ""),
            start_time_utc=data.get("start_time_utc", ""),
            start_ns=start_ns,
            extra={k: v for k, v in data.items() if k not in known},
        )
