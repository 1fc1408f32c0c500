"""What a read of a log found out (``LogInfo``), what its Metadata records say, and the integrity
cross-checks run on it after a complete read: message counts against the summary's Statistics and the
recorder's own ``written`` count, the config attachment against the config metadata.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.records import Metadata, Statistics

from acrobot_hil.config.loader import ConfigError, parse_config
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.recorder.metadata import (
    CONFIG_METADATA_NAME,
    RECORDER_METADATA_NAME,
    RUN_METADATA_NAME,
    RunMetadata,
)
from acrobot_hil.recorder.topics import RECORDER_STATS


class LogError(Exception):
    """The log cannot be read; ``str()`` is one line naming the file and the problem."""


@dataclass
class TopicInfo:
    count: int = 0
    first_ns: int | None = None
    last_ns: int | None = None


@dataclass
class LogInfo:
    """What a read found out about the file; filled in while reading."""

    path: Path
    size: int
    complete: bool = False  # footer and closing magic seen
    truncated_at: int | None = None  # byte offset where reading stopped early
    problem: str | None = None  # why reading stopped early
    run: RunMetadata | None = None
    run_raw: dict[str, str] = field(default_factory=dict)
    config_yaml: str | None = None
    config_problem: str | None = None
    recorder: dict[str, str] | None = None
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: list[str] = field(default_factory=list)
    channels: dict[int, str] = field(default_factory=dict)
    topics: dict[str, TopicInfo] = field(default_factory=dict)
    skipped_encodings: set[str] = field(default_factory=set)
    # Integrity findings of a read that went on (CRC mismatches, counts that disagree with the
    # summary or the recorder, messages on undefined channels): each one line.
    problems: list[str] = field(default_factory=list)
    statistics: Statistics | None = None  # the summary's Statistics record, if the summary was readable
    channel_counts: dict[int, int] = field(default_factory=dict)  # messages seen per channel id, all chunks
    unknown_channels: dict[int, int] = field(default_factory=dict)  # messages per undefined channel id
    chunks: int = 0
    metadata_count: int = 0
    attachment_count: int = 0
    checked: list[str] = field(default_factory=list)  # which cross-checks and CRCs could be applied

    @property
    def truncated(self) -> bool:
        return self.truncated_at is not None

    @property
    def verified(self) -> bool:
        """Complete, read to the end, and every applicable cross-check and CRC agreed."""
        return self.complete and not self.truncated and not self.problems

    @property
    def start_ns(self) -> int:
        return self.run.start_ns if self.run is not None else 0

    def config(self) -> AcrobotConfig:
        """The resolved config recorded in the log; LogError (one line) if absent or invalid."""
        if self.config_problem is not None:
            raise LogError(f"{self.path}: recorded config: {self.config_problem}")
        if self.config_yaml is None:
            raise LogError(f"{self.path}: the log holds no recorded config (metadata 'config')")
        try:
            return parse_config(yaml.safe_load(self.config_yaml), f"{self.path}:config")
        except (ConfigError, yaml.YAMLError) as err:
            first = str(err).splitlines()[0] if str(err) else type(err).__name__
            raise LogError(f"{self.path}: recorded config is invalid: {first}") from None

    def describe_truncation(self) -> str:
        return f"truncated at byte {self.truncated_at} of {self.size}: {self.problem}"

    def describe_problems(self) -> str:
        """The integrity problems in one line (first three, then a count)."""
        shown = "; ".join(self.problems[:3])
        more = len(self.problems) - 3
        return shown + (f" (and {more} more)" if more > 0 else "")


def record_metadata(info: LogInfo, rec: Metadata) -> None:
    """What one Metadata record says: the run's metadata, the recorded config (its CRC checked), the recorder's
    counts; every record also under its name in ``info.metadata``."""
    info.metadata_count += 1
    info.metadata[rec.name] = dict(rec.metadata)
    if rec.name == RUN_METADATA_NAME:
        info.run_raw = dict(rec.metadata)
        try:
            info.run = RunMetadata.from_mcap(rec.metadata)
        except ValueError as err:
            info.run = None
            info.problems.append(f"run metadata: {err}")
    elif rec.name == CONFIG_METADATA_NAME:
        text = rec.metadata.get("yaml")
        crc = rec.metadata.get("crc32")
        if text is None:
            info.config_problem = "metadata 'config' has no 'yaml' entry"
        elif crc is not None and f"{zlib.crc32(text.encode()):08x}" != crc:
            info.config_problem = "CRC mismatch: the recorded config text is corrupted"
        else:
            if crc is not None:
                info.checked.append("config metadata CRC")
            info.config_yaml = text
    elif rec.name == RECORDER_METADATA_NAME:
        info.recorder = dict(rec.metadata)


def cross_check(info: LogInfo, attachment_text: str | None) -> None:
    """After a complete read: compare what was read with what the file and the recorder say it holds."""
    for cid, n in sorted(info.unknown_channels.items()):
        info.problems.append(f"{n} messages on channel id {cid}, which no Channel record defines")
    stats = info.statistics
    if stats is not None and info.complete:
        info.checked.append("summary statistics")
        read_total = sum(info.channel_counts.values())
        if stats.message_count != read_total:
            info.problems.append(
                f"read {read_total} of the {stats.message_count} messages the summary statistics count"
                " (a chunk is zeroed, damaged or missing)"
            )
        for cid in sorted(set(stats.channel_message_counts) | set(info.channel_counts)):
            want, got = stats.channel_message_counts.get(cid, 0), info.channel_counts.get(cid, 0)
            if want != got:
                topic = info.channels.get(cid, f"channel {cid}")
                info.problems.append(f"{topic}: read {got} of {want} messages (summary statistics)")
        for what, want, got in (
            ("chunks", stats.chunk_count, info.chunks),
            ("metadata records", stats.metadata_count, info.metadata_count),
            ("attachments", stats.attachment_count, info.attachment_count),
        ):
            if want != got:
                info.problems.append(f"read {got} of the {want} {what} the summary statistics count")
    rec = info.recorder
    if rec is not None and "written" in rec:
        try:
            written = int(rec["written"])
        except ValueError:
            info.problems.append(f"recorder metadata: 'written' is not a count ({rec['written']!r})")
        else:
            info.checked.append("recorder written count")
            # The recorder's own /recorder/stats messages are not in its `written` count.
            stats_ids = {cid for cid, topic in info.channels.items() if topic == RECORDER_STATS}
            got = sum(n for cid, n in info.channel_counts.items() if cid not in stats_ids)
            if got != written:
                info.problems.append(
                    f"read {got} of the {written} messages the recorder wrote (a chunk is zeroed or missing)"
                )
    if attachment_text is not None and info.config_yaml is not None:
        info.checked.append("config attachment = config metadata")
        if attachment_text != info.config_yaml:
            info.problems.append("config attachment and config metadata differ")
