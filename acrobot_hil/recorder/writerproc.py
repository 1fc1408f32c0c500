"""The recorder's writer process: takes records out of the shared ring, encodes JSON, writes MCAP.

Started by ``procwriter.ProcessRecorder`` as ``python -I -c BOOTSTRAP PACKAGE_DIR CONN_FD
MEM_FD`` (``procwriter.writer_command``; isolated, so nothing in the current directory
is importable), which calls ``main``: a fresh interpreter (no fork of a threaded, possibly real-time
parent; no re-import of the parent's main module as multiprocessing's "spawn" does),
importing only the light modules (no config models, no safety package: the parent
sends the schemas). It inherits two descriptors:
a ``multiprocessing.connection`` socket for setup, close and the final counters, and
the memory file holding the ring. End of file on the socket means the control
process is gone: then the writer still writes out what is in the ring, flushes the
chunk and fsyncs, but writes no summary, so readers see a cut-short run.
"""

from __future__ import annotations

import contextlib
import mmap
import os
import signal
import sys
import time
from multiprocessing.connection import Connection
from pathlib import Path
from typing import IO, Any

from mcap.writer import CompressionType

from acrobot_hil.recorder import ring, topics
from acrobot_hil.recorder.mcapfile import add_recorder_metadata, encode, start_mcap

# Idle wait for new records (a control message or the parent's death ends it at once): at 1 kHz ~180
# records per pass, 50 wake-ups a second instead of 200, each one a chance to land on the loop's CPU.
POLL_S = 0.02
_DRAIN = 512  # records taken out of the ring per pass
_STATS_INDEX = topics.ALL_TOPICS.index(topics.RECORDER_STATS)  # its ring channel index, as the view keys it


class _Stop:
    requested = False


def _writer_main(conn: Connection, memfd: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def _term(signum: int, frame: Any) -> None:
        _Stop.requested = True

    signal.signal(signal.SIGTERM, _term)
    try:
        setup = conn.recv()
    except (EOFError, OSError):
        return
    capacity, path_str, run_metadata, config_yaml, start_ns, flush_interval, fsync, chunk_size, compression = setup[:9]
    channels, idle, poll_s = setup[9:12]
    live_spec = setup[12] if len(setup) > 12 else None  # (host, port, server name) with --live, else None
    lower_priority(idle)  # first: the live view's SDK threads, started below, inherit the low priority
    path = Path(path_str)
    try:
        mem = mmap.mmap(memfd, ring.HEADER + capacity)
    except OSError as err:
        conn.send(("error", f"{path}: cannot map the recorder ring: {err}"))
        return
    os.close(memfd)
    buf = memoryview(mem)
    live = None
    if live_spec is not None:
        # Bound before the log file exists: a bad address or a port in use leaves nothing behind.
        from acrobot_hil.live.server import LiveAddress, LiveError, LiveServer

        try:
            live = LiveServer(LiveAddress(live_spec[0], live_spec[1]), channels, name=live_spec[2])
        except LiveError as err:
            conn.send(("live-error", str(err)))
            return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        file: IO[bytes] = open(path, "wb")  # noqa: SIM115 - closed below
    except OSError as err:
        conn.send(("error", f"{path}: cannot open for writing: {err.strerror or err}"))
        if live is not None:
            live.close()
        return
    try:
        w = _Writer(conn, buf, capacity, file, path, run_metadata, config_yaml, start_ns, flush_interval, fsync)
        w.poll_s = poll_s
        w.live = live
        w.run(chunk_size, CompressionType(compression), channels)
    finally:
        if live is not None:
            with contextlib.suppress(Exception):
                live.close()
        with contextlib.suppress(Exception):
            file.close()
        buf.release()
        with contextlib.suppress(Exception):
            mem.close()


def lower_priority(idle: bool) -> None:
    """Make way for the control loop (its wake-up jitter is what we protect).

    nice 19 first, then SCHED_IDLE where allowed (``idle``): a CPU running only SCHED_IDLE tasks counts
    as idle when the kernel places a waking task, so the loop's timer wake-up may land on our CPU and
    preempts us at once, where a nice-19 task still makes that CPU look busy. An unprivileged process may
    always lower its own priority like this; where it fails the writer simply keeps nice 19.
    """
    with contextlib.suppress(OSError):
        os.nice(19)
    if idle:
        with contextlib.suppress(AttributeError, OSError):
            os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))


def main(argv: list[str]) -> int:
    """Entry point: ``argv`` is ``[CONN_FD, MEM_FD]``."""
    conn = Connection(int(argv[0]))
    try:
        _writer_main(conn, int(argv[1]))
    finally:
        conn.close()
    return 0


class _Writer:
    def __init__(
        self,
        conn: Connection,
        buf: memoryview,
        capacity: int,
        file: IO[bytes],
        path: Path,
        run_metadata: dict[str, str],
        config_yaml: str | None,
        start_ns: int,
        flush_interval: float,
        fsync: bool,
    ) -> None:
        self.conn, self.buf, self.cap, self.file, self.path = conn, buf, capacity, file, path
        self.run_metadata, self.config_yaml, self.start_ns = run_metadata, config_yaml, start_ns
        self.flush_interval, self.fsync = flush_interval, fsync
        self.tail = 0
        self.consumed = 0
        self.written = 0
        self.errors = 0
        self.last_log_time = start_ns
        self.error: str | None = None
        self.parent_pid = os.getppid()
        self.poll_s = POLL_S
        self.live: Any = None  # a live.server.LiveServer with --live: fed the records' JSON as it is written

    def run(self, chunk_size: int, compression: CompressionType, channels: topics.ChannelTable) -> None:
        try:
            self.mcap, channel_of = start_mcap(
                self.file, self.run_metadata, self.config_yaml, self.start_ns, chunk_size, compression, channels
            )
            # Ring channel index -> MCAP channel id; None for a topic this log does not declare.
            self.cids: list[int | None] = [channel_of.get(name) for name in topics.ALL_TOPICS]
            self.stats_cid = channel_of[topics.RECORDER_STATS]
            self._flush_to_disk()
        except Exception as err:
            self.conn.send(("error", f"{self.path}: cannot write: {err}"))
            return
        self.conn.send(("ready", os.getpid(), None if self.live is None else self.live.port))
        final: Any = None
        try:
            final = self._loop()
        except Exception as err:  # disk full, I/O error: report at close, stop consuming (the ring then drops)
            self.error = f"{self.path}: write failed: {err}"
            final = self._wait_for_close()
        if final is None:  # the control process died or we were terminated: keep what we have
            with contextlib.suppress(Exception):
                self._flush_to_disk()
            return
        self._finish(final)

    def _loop(self) -> Any:
        next_flush = time.monotonic() + self.flush_interval
        final: Any = None
        gone = False
        while True:
            n = self._drain()
            now = time.monotonic()
            if now >= next_flush:
                self._write_stats(ring.read_u64(self.buf, ring.QUEUED), ring.read_u64(self.buf, ring.DROPPED))
                self._flush_to_disk()
                next_flush = now + self.flush_interval
            if n:
                continue
            if final is not None or gone or _Stop.requested:
                return final
            try:
                if self.conn.poll(self.poll_s):
                    final = self.conn.recv()
            except (EOFError, OSError):
                gone = True
            # Also by parentage: a process the parent forked may still hold the parent's end of the socket.
            gone = gone or os.getppid() != self.parent_pid

    def _wait_for_close(self) -> Any:
        while not _Stop.requested:
            try:
                if self.conn.poll(0.1):
                    return self.conn.recv()
            except (EOFError, OSError):
                return None
        return None

    def _drain(self) -> int:
        buf = self.buf
        head = ring.read_u64(buf, ring.HEAD)
        if head == self.tail:
            return 0
        records, tail = ring.ring_records(buf, self.cap, self.tail, head, _DRAIN)
        add = self.mcap.add_message
        start, cids = self.start_ns, self.cids
        live = None if self.live is None else self.live.log_index
        for index, kind, t, payload in records:
            try:
                fixed = ring.FIXED_JSON[index] if kind == ring.KIND_STRUCT else None
                data = fixed(payload) if fixed is not None else encode(ring.deserialise(index, kind, payload))
                log_time = start + round(t * 1e9)
                cid = cids[index]
            except Exception:
                self.errors += 1
                continue
            if log_time < 0 or cid is None:  # the parent refuses undeclared topics; count rather than trust
                self.errors += 1
                continue
            add(cid, log_time, data, log_time)
            self.written += 1
            if live is not None:
                live(index, log_time, data)  # the logged bytes, as logged: the view costs no second encoding
            if log_time > self.last_log_time:
                self.last_log_time = log_time
        self.tail = tail
        self.consumed += len(records)
        ring.write_u64(buf, ring.WRITTEN, self.written)
        ring.write_u64(buf, ring.ENCODE_ERRORS, self.errors)
        ring.write_u64(buf, ring.CONSUMED, self.consumed)
        ring.write_u64(buf, ring.TAIL, tail)  # last: frees the space only after the copies are taken
        return len(records)

    def _write_stats(self, queued: int, dropped: int, local_errors: int = 0) -> None:
        errors = self.errors + local_errors
        msg = {"queued": queued, "written": self.written, "dropped": dropped, "encode_errors": errors}
        lt = self.last_log_time
        data = encode(msg)
        self.mcap.add_message(self.stats_cid, lt, data, lt)
        if self.live is not None:
            # The view's channel list advertises /recorder/stats (declared in every log): serve it too.
            self.live.log_index(_STATS_INDEX, lt, data)

    def _flush_to_disk(self) -> None:
        self.mcap.flush()  # type: ignore[no-untyped-call]
        self.file.flush()
        if self.fsync:
            os.fsync(self.file.fileno())

    def _finish(self, final: Any) -> None:
        _, queued, dropped, by_topic, local_errors = final
        error = self.error
        if error is None:
            try:
                self._write_stats(queued, dropped, local_errors)
                add_recorder_metadata(self.mcap, queued, self.written, dropped, self.errors + local_errors, by_topic)
                self.mcap.finish()  # type: ignore[no-untyped-call]
                self.file.flush()
                if self.fsync:
                    os.fsync(self.file.fileno())
            except Exception as err:
                error = f"{self.path}: closing failed: {err}"
        with contextlib.suppress(Exception):
            self.file.close()
        # After the last record: the view saw it all. The server is stopped after this reply (_writer_main),
        # so a client that stopped reading can never delay the end of the run.
        live = None if self.live is None else self.live.counts()
        self.conn.send(("done", self.written, self.errors, error, live))


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
