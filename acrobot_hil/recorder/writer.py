"""Non-blocking MCAP recorder: the public ``Recorder`` (its interface and ``open``), its stats and errors.

Two backends, chosen with ``Recorder.open(..., backend=...)`` (default
``DEFAULT_BACKEND``): "process" (``procwriter``: encoding, compression and file
I/O in a separate process fed through a shared-memory ring, so none of it takes
the control loop's GIL) and "thread" (``threadwriter``). Same API, file format, drop
policy, flush policy and errors.

Thread backend, threading and drop policy: ``log()`` runs on the caller's (real-time) thread and
does only a dict lookup, a length check and a ``deque.append`` — no lock, no
I/O, no encoding. A single writer thread drains the deque, encodes JSON and
feeds ``mcap.writer.Writer``. When the deque holds ``queue_size`` records the
new record is dropped and counted per topic (never silently): the counts are
in ``stats``, in a ``/recorder/stats`` message about once a second, and in the
"recorder" metadata record written at close.

Declared topics: ``Recorder.open(..., declare=[...])`` registers a channel only for
those topics (plus /recorder/stats), so a log declares what it writes; ``log()``
to an undeclared topic raises ValueError. Without ``declare`` every topic is declared.

Counters are per producing thread (``threading.local``) so that several
producers (control loop, CAN tap) never race on a shared ``+=``.

Flush policy: every ``flush_interval`` seconds (default 0.5 s) the writer
closes the open chunk, writes it and ``os.fsync``s the file, so a SIGKILL or
power cut loses at most about that much data. The writer hands the GIL back
after every small batch so the control loop's wake-up is not delayed by
encoding work.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

from mcap.writer import CompressionType

from acrobot_hil.config.loader import dump_config
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.recorder import topics
from acrobot_hil.recorder.mcapfile import PROFILE, encode
from acrobot_hil.recorder.metadata import RunMetadata

__all__ = ["PROFILE", "FileOptions", "Opening", "Recorder", "RecorderError", "RecorderStats", "encode", "topic_error"]


class RecorderError(Exception):
    """The recorder could not open or write its file; ``str()`` is one line."""


@dataclass(frozen=True, slots=True)
class RecorderStats:
    queued: int
    written: int
    dropped: int
    encode_errors: int = 0
    dropped_by_topic: Mapping[str, int] = field(default_factory=dict)
    error: str | None = None


@dataclass(frozen=True, slots=True)
class FileOptions:
    """How a backend writes its file, the same for both: ``Recorder.open`` takes these as keywords."""

    flush_interval: float = 0.5  # s between chunk flushes (each followed by an fsync): what a SIGKILL may lose
    fsync: bool = True
    chunk_size: int = 1 << 20  # bytes of records per chunk
    compression: CompressionType = CompressionType.ZSTD


DEFAULT_FILE = FileOptions()


@dataclass(frozen=True, slots=True)
class Opening:
    """What ``Recorder.open`` hands either backend, checked and prepared before any file or process is made."""

    path: Path
    metadata: RunMetadata
    config_yaml: str | None  # the run's config as the log's attachment holds it (None: no config given)
    queue_size: int  # records that may wait for the writer; the next one is dropped and counted
    channels: topics.ChannelTable  # the declared topics' channels, built in the control process (see procwriter)
    file: FileOptions


def topic_error(topic: str, declared: Collection[str]) -> str:
    """Why ``log(topic, ...)`` is refused: a topic outside the contract, or one this log did not declare."""
    if topic in topics.SPECS:
        return f"topic {topic!r} was not declared when the recorder was opened; declared: {', '.join(declared)}"
    return f"unknown topic {topic!r}; known topics: {', '.join(topics.ALL_TOPICS)}"


Backend = Literal["thread", "process"]
DEFAULT_BACKEND: Backend = "process"  # bench/bench_logging.py: less loop jitter than the thread


class Recorder(ABC):
    """Use ``Recorder.open(...)`` as a context manager; see the module docstring.

    ``open(..., backend="thread")`` gives the writer-thread recorder below;
    ``backend="process"`` the one in ``procwriter`` that encodes and writes in a
    separate process. Both have the same methods and guarantees.
    """

    path: Path
    metadata: RunMetadata

    @classmethod
    def open(
        cls,
        path: Path,
        metadata: RunMetadata,
        config: AcrobotConfig | None = None,
        queue_size: int = 65536,
        backend: Backend | None = None,
        declare: Collection[str] | None = None,
        *,
        flush_interval: float = DEFAULT_FILE.flush_interval,
        fsync: bool = DEFAULT_FILE.fsync,
        chunk_size: int = DEFAULT_FILE.chunk_size,
        compression: CompressionType = DEFAULT_FILE.compression,
        **options: Any,
    ) -> Recorder:
        """``flush_interval`` … ``compression``: the file's ``FileOptions``; ``options``: the backend's own."""
        kind = backend or DEFAULT_BACKEND
        if kind not in ("thread", "process"):
            raise ValueError(f"unknown recorder backend {backend!r}; known: thread, process")
        file = FileOptions(flush_interval=flush_interval, fsync=fsync, chunk_size=chunk_size, compression=compression)
        if queue_size < 1:
            raise ValueError("queue_size must be at least 1")
        channels = topics.channel_table(declare)  # ValueError for an unknown name, before any file is made
        config_yaml = dump_config(config) if config is not None else None
        opening = Opening(Path(path), metadata, config_yaml, queue_size, channels, file)
        if kind == "thread":
            from acrobot_hil.recorder.threadwriter import ThreadRecorder

            return ThreadRecorder(opening, **options)
        from acrobot_hil.recorder.procwriter import ProcessRecorder

        return ProcessRecorder(opening, **options)

    @abstractmethod
    def log(self, topic: str, t: float, msg: Mapping[str, Any]) -> None:
        """Queue one message; never blocks the caller (a full queue drops and counts)."""

    @property
    @abstractmethod
    def pending(self) -> int:
        """Records queued but not yet written."""

    @property
    @abstractmethod
    def stats(self) -> RecorderStats:
        """Counters so far (queued, written, dropped, …)."""

    @abstractmethod
    def close(self, timeout: float = 30.0) -> RecorderStats:
        """Write out what is queued, finish the file (summary, footer) and return the final counters."""

    def __enter__(self) -> Recorder:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        stats = self.close()
        if stats.error is not None and exc_type is None:
            raise RecorderError(stats.error)
