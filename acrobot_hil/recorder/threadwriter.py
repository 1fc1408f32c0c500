"""The writer-thread backend of ``Recorder`` (``Recorder.open(..., backend="thread")``).

``log()`` runs on the caller's thread and only appends to a deque (no lock, no I/O, no encoding); one writer
thread drains it, encodes and writes, handing the GIL back after every small batch. Drop, flush and
declared-topic policy: see ``recorder.writer``.
"""

from __future__ import annotations

import os
import threading
import time
from collections import deque
from collections.abc import Mapping
from typing import IO, Any

from acrobot_hil.recorder import topics
from acrobot_hil.recorder.mcapfile import add_recorder_metadata, encode, start_mcap
from acrobot_hil.recorder.writer import Opening, Recorder, RecorderError, RecorderStats, topic_error

__all__ = ["ThreadRecorder"]

_BATCH = 16  # records encoded per GIL hold in the writer thread (~0.2 ms)
_YIELD_S = 2e-4  # pause between batches: caps the writer at ~30 k records/s, a 1 kHz run logs ~10 k/s


class _Counters:
    __slots__ = ("dropped", "dropped_by_topic", "queued")

    def __init__(self) -> None:
        self.queued = 0
        self.dropped = 0
        self.dropped_by_topic: dict[str, int] = {}


class ThreadRecorder(Recorder):
    """The writer-thread backend (see the module docstring)."""

    def __init__(self, opening: Opening, batch: int = _BATCH, yield_s: float = _YIELD_S) -> None:
        """``opening``: what ``Recorder.open`` checked and prepared."""
        self.path = opening.path
        self.metadata = metadata = opening.metadata
        file = opening.file
        self._start_ns = metadata.start_ns
        self._queue: deque[tuple[int, float, Mapping[str, Any]]] = deque()
        self._max = opening.queue_size
        self._flush_interval = file.flush_interval
        self._batch = max(1, batch)
        self._yield_s = yield_s
        self._fsync = file.fsync
        self._local = threading.local()
        self._all_counters: list[_Counters] = []
        self._counters_lock = threading.Lock()  # taken once per producing thread, never per record
        self._written = 0
        self._encode_errors = 0
        self._last_log_time = self._start_ns
        self._error: str | None = None
        self._closed = False
        self._stopping = False
        self._wake = threading.Event()
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 - closed by close()
        except OSError as err:
            raise RecorderError(f"{self.path}: cannot open for writing: {err.strerror or err}") from None
        self._writer, self._channel_of = start_mcap(
            self._file,
            metadata.to_mcap(),
            opening.config_yaml,
            self._start_ns,
            file.chunk_size,
            file.compression,
            opening.channels,
        )
        self._flush_to_disk()
        self._thread = threading.Thread(target=self._run, name="mcap-recorder", daemon=True)
        self._thread.start()

    # -- producer side (real-time safe) ------------------------------------------------

    def _counters(self) -> _Counters:
        c: _Counters | None = getattr(self._local, "c", None)
        if c is None:
            c = _Counters()
            self._local.c = c
            with self._counters_lock:
                self._all_counters.append(c)
        return c

    def log(self, topic: str, t: float, msg: Mapping[str, Any]) -> None:
        """Queue one record; never blocks. ``t`` is seconds since run start.

        ``msg`` is kept by reference until written: pass a fresh dict each time.
        Raises ValueError for a topic outside ``topics.SPECS``.
        """
        cid = self._channel_of.get(topic)
        if cid is None:
            raise ValueError(topic_error(topic, self._channel_of))
        c = self._counters()
        if self._closed or len(self._queue) >= self._max:
            c.dropped += 1
            c.dropped_by_topic[topic] = c.dropped_by_topic.get(topic, 0) + 1
            return
        self._queue.append((cid, t, msg))
        c.queued += 1

    @property
    def pending(self) -> int:
        """Records queued but not yet written (for producers that may wait, e.g. offline generators)."""
        return len(self._queue)

    @property
    def stats(self) -> RecorderStats:
        with self._counters_lock:
            counters = list(self._all_counters)
        by_topic: dict[str, int] = {}
        for c in counters:
            for name, n in list(c.dropped_by_topic.items()):
                by_topic[name] = by_topic.get(name, 0) + n
        return RecorderStats(
            queued=sum(c.queued for c in counters),
            written=self._written,
            dropped=sum(c.dropped for c in counters),
            encode_errors=self._encode_errors,
            dropped_by_topic=by_topic,
            error=self._error,
        )

    # -- writer thread ----------------------------------------------------------------

    def _run(self) -> None:
        next_flush = time.monotonic() + self._flush_interval
        try:
            while True:
                n = self._drain(self._batch)
                now = time.monotonic()
                if now >= next_flush:
                    self._write_stats()
                    self._flush_to_disk()
                    next_flush = now + self._flush_interval
                if n == 0:
                    if self._stopping:
                        break
                    self._wake.wait(0.002)
                else:
                    # A real (if short) sleep, not sleep(0): it blocks in the kernel, so a control loop
                    # waiting for the GIL gets it now instead of after the 5 ms switch interval.
                    time.sleep(self._yield_s)
        except Exception as err:  # disk full, I/O error: keep the loop alive, report at close
            self._error = f"{self.path}: write failed: {err}"

    def _drain(self, limit: int) -> int:
        q = self._queue
        add = self._writer.add_message
        start = self._start_ns
        n = 0
        while n < limit and q:
            cid, t, msg = q.popleft()
            n += 1
            try:
                data = encode(msg)
                log_time = start + round(t * 1e9)
            except (TypeError, ValueError, OverflowError):
                self._encode_errors += 1
                continue
            if log_time < 0:
                self._encode_errors += 1
                continue
            add(cid, log_time, data, log_time)
            self._written += 1
            if log_time > self._last_log_time:
                self._last_log_time = log_time
        return n

    def _write_stats(self) -> None:
        s = self.stats
        msg = {"queued": s.queued, "written": s.written, "dropped": s.dropped, "encode_errors": s.encode_errors}
        lt = self._last_log_time
        self._writer.add_message(self._channel_of[topics.RECORDER_STATS], lt, encode(msg), lt)

    def _flush_to_disk(self) -> None:
        self._writer.flush()  # type: ignore[no-untyped-call]
        if self._fsync:
            os.fsync(self._file.fileno())

    # -- closing ------------------------------------------------------------------------

    def close(self, timeout: float = 30.0) -> RecorderStats:
        """Drain the queue, write summary and index, close the file. Idempotent, bounded by ``timeout``."""
        if self._closed:
            return self.stats
        self._closed = True
        self._stopping = True
        self._wake.set()
        self._thread.join(timeout)
        if self._thread.is_alive():
            self._error = self._error or f"{self.path}: writer thread did not finish within {timeout} s"
            return self.stats
        try:
            self._write_stats()
            s = self.stats
            add_recorder_metadata(self._writer, s.queued, s.written, s.dropped, s.encode_errors, s.dropped_by_topic)
            self._writer.finish()  # type: ignore[no-untyped-call]
            self._file.flush()
            if self._fsync:
                os.fsync(self._file.fileno())
        except Exception as err:
            self._error = self._error or f"{self.path}: closing failed: {err}"
        finally:
            self._file.close()
        return self.stats
