"""Recorder backend that encodes, compresses and writes in a separate process.

Why a process: a writer thread shares the GIL with the 1 kHz control loop, so its
JSON encoding and zstd compression delay the loop's wake-ups. Here ``log()`` only
serialises the message cheaply (``ring.serialise``: struct-packing for all-numeric
topics, a pickle otherwise) and copies it into a shared-memory ring under a
``threading.Lock`` (several producing threads); the writer process
(``writerproc``) does everything else on its own interpreter. No
``multiprocessing.Queue``: its feeder thread pickles under the control process's
GIL, which is what we are avoiding.

The ring lives in an anonymous memory file (``memfd_create``; an unlinked temporary
file elsewhere) handed to the child as a descriptor: nothing named in /dev/shm that
a SIGKILL could leak, and no resource-tracker process. The child is a fresh
interpreter started with ``subprocess`` (see ``writerproc`` for why not
multiprocessing's start methods). Start-up costs a few hundred milliseconds,
paid in ``open()``, never in the loop.

The child runs isolated (``python -I``): the current directory, PYTHON* variables
and the user site are not on its import path, so a ``./mcap/`` or ``./json.py``
planted where ``sim`` or ``run`` is started never runs in it. It imports
acrobot_hil from this very checkout by file location (only the package, not the
folder around it), whatever ``sys.path`` tricks the parent used; everything else
comes from the interpreter's own site-packages.
"""

from __future__ import annotations

import contextlib
import math
import mmap
import os
import struct
import subprocess
import sys
import tempfile
import threading
from collections.abc import Mapping
from multiprocessing import Pipe
from pathlib import Path
from typing import Any

import acrobot_hil
from acrobot_hil.recorder import ring, topics, writerproc
from acrobot_hil.recorder.writer import Opening, Recorder, RecorderError, RecorderStats, topic_error

_MAX_RING = 1 << 26  # bytes; the record-count limit (queue_size) usually binds first
_BYTES_PER_RECORD = 160  # ring bytes reserved per queue_size slot (a pickled CAN frame is ~150 B)


def _prefault(buf: memoryview) -> None:
    # Touch every page now, in open(): otherwise the loop's log() takes a page fault (a page allocated and
    # zeroed by the kernel) each time the ring's head first reaches a new page.
    for offset in range(0, len(buf), mmap.PAGESIZE):
        buf[offset] = 0


def _memory_file(size: int) -> int:
    """A descriptor of ``size`` zeroed bytes of shareable memory, not visible under any name."""
    if hasattr(os, "memfd_create"):
        fd = os.memfd_create("acrobot-recorder-ring", 0)
    else:  # pragma: no cover - non-Linux POSIX
        with tempfile.TemporaryFile() as f:
            fd = os.dup(f.fileno())
    os.ftruncate(fd, size)
    return fd


# Run by ``python -I -c``: sys.argv is ["-c", PACKAGE_DIR, CONN_FD, MEM_FD]. The package is registered from
# its own folder, so nothing else in the folder above it (a checkout may hold anything) becomes importable.
_BOOTSTRAP = """\
import importlib.util, sys
pkg = sys.argv.pop(1)
spec = importlib.util.spec_from_file_location("acrobot_hil", pkg + "/__init__.py", submodule_search_locations=[pkg])
mod = importlib.util.module_from_spec(spec)
sys.modules["acrobot_hil"] = mod
spec.loader.exec_module(mod)
from acrobot_hil.recorder.writerproc import main
sys.exit(main(sys.argv[1:]))
"""


def writer_command(conn_fd: int, mem_fd: int) -> list[str]:
    """The writer process's command line: isolated mode, this checkout's package by path."""
    pkg = str(Path(acrobot_hil.__file__).resolve().parent)
    return [sys.executable, "-I", "-c", _BOOTSTRAP, pkg, str(conn_fd), str(mem_fd)]


class ProcessRecorder(Recorder):
    """``Recorder`` whose writer is a separate process fed through a shared-memory ring."""

    def __init__(
        self,
        opening: Opening,
        start_timeout: float = 60.0,
        batch: int | None = None,  # accepted so callers can switch backends; tunes the thread backend only
        yield_s: float | None = None,  # likewise
        writer_idle: bool = True,
        writer_poll_s: float = writerproc.POLL_S,
        live: tuple[str, int, str] | None = None,
    ) -> None:
        """``opening``: what ``Recorder.open`` checked and prepared; its channel table was built in this
        process, as the child must not import the safety package. ``live``: (host, port, server name) to serve
        the records live from the writer process (``--live``)."""
        self.path = opening.path
        self.metadata = metadata = opening.metadata
        file, channels = opening.file, opening.channels
        self._max = opening.queue_size
        self._declared = tuple(name for name, _, _ in channels)
        self._topic_table = {
            name: (i, ring.CODECS[i]) for i, name in enumerate(topics.ALL_TOPICS) if name in self._declared
        }
        self._lock = threading.Lock()  # producers among themselves; stats vs close
        self._closed = False
        self._dropped = 0
        self._dropped_by_topic: dict[str, int] = {}
        self._local_errors = 0  # messages that could not even be serialised
        self._consumed_seen = 0  # the writer's CONSUMED word, re-read only when the count limit seems reached
        self._final: tuple[int, int] | None = None  # (written, encode_errors) once closed
        self._error: str | None = None
        capacity = ring.align8(min(max(opening.queue_size * _BYTES_PER_RECORD, 1 << 16), _MAX_RING))
        memfd = _memory_file(ring.HEADER + capacity)
        try:
            self._mem = mmap.mmap(memfd, ring.HEADER + capacity)
        except OSError:
            os.close(memfd)
            raise
        self._buf = memoryview(self._mem)
        _prefault(self._buf)
        self._ring = ring.RingProducer(self._buf, capacity)
        self._conn, child = Pipe(duplex=True)
        setup: tuple[Any, ...] = (capacity, str(self.path), metadata.to_mcap(), opening.config_yaml, metadata.start_ns)
        setup += (file.flush_interval, file.fsync, file.chunk_size, file.compression, channels)
        setup += (writer_idle, writer_poll_s, live)
        cmd = writer_command(child.fileno(), memfd)
        self._proc: subprocess.Popen[bytes] | None = None
        reply: Any
        fds = (child.fileno(), memfd)
        try:
            # New session: Ctrl-C and job-control signals meant for the terminal's process group do not reach it.
            self._proc = subprocess.Popen(cmd, pass_fds=fds, stdin=subprocess.DEVNULL, start_new_session=True)
        except OSError as err:
            reply = ("error", f"writer process failed to start: {err}")
        finally:
            child.close()  # the parent keeps no copy: the child's end must see EOF when we die
            os.close(memfd)
        if self._proc is not None:
            try:
                self._conn.send(setup)
                reply = self._conn.recv() if self._conn.poll(start_timeout) else ("error", "did not start in time")
            except (OSError, EOFError):
                reply = ("error", f"writer process exited during start-up (exit code {self._proc.poll()})")
        if reply[0] == "live-error":  # the live view could not bind: its own one-line reason, no file written
            self._abandon()
            raise RecorderError(str(reply[1]))
        if reply[0] != "ready":
            self._abandon()
            message = str(reply[1])
            raise RecorderError(message if message.startswith(str(self.path)) else f"{self.path}: {message}")
        self.writer_pid: int = int(reply[1])
        # With ``live``: the port the view got (port 0 asks for any free one), then its counts once closed.
        self.live_port: int | None = reply[2] if len(reply) > 2 else None
        self.live_counts: dict[str, int] | None = None

    def _abandon(self) -> None:
        if self._proc is not None:
            with contextlib.suppress(Exception):
                self._proc.kill()
                self._proc.wait(5.0)
        self._release()

    def _release(self) -> None:
        with contextlib.suppress(Exception):
            self._conn.close()
        self._buf.release()
        with contextlib.suppress(Exception):
            self._mem.close()

    # -- producer side (real-time safe) ------------------------------------------------

    def log(self, topic: str, t: float, msg: Mapping[str, Any]) -> None:
        """Copy one record into the ring; never waits for the writer. ``t`` is seconds since run start."""
        entry = self._topic_table.get(topic)
        if entry is None:
            raise ValueError(topic_error(topic, self._declared))
        index, codec = entry
        values = None if codec is None else ring.fixed_values(codec, msg)
        with self._lock:
            if not self._closed:
                r = self._ring
                if r.queued - self._consumed_seen >= self._max:
                    self._consumed_seen = ring.read_u64(self._buf, ring.CONSUMED)
                if r.queued - self._consumed_seen < self._max:
                    stored: bool | None = None
                    if values is not None:
                        try:
                            if None in values:  # a None number travels as NaN (the writer omits the key for both)
                                values = tuple(math.nan if v is None else v for v in values)
                            stored = r.put_fixed(index, t, codec, values)  # type: ignore[arg-type]
                        except (struct.error, TypeError, ValueError, OverflowError):
                            stored = None  # not the fixed layout's types (e.g. an array): pickle it
                    if stored is None:
                        try:
                            stored = r.put_bytes(index, t, ring.pickled(msg))
                        except Exception:  # cannot be serialised: counted like the thread backend's encode errors
                            self._local_errors += 1
                            return
                    if stored:
                        return
            self._dropped += 1
            self._dropped_by_topic[topic] = self._dropped_by_topic.get(topic, 0) + 1
            if not self._closed:
                self._ring.publish_dropped(self._dropped)

    @property
    def pending(self) -> int:
        """Records in the ring not yet taken by the writer."""
        with self._lock:
            if self._closed:
                return 0
            return self._ring.queued - ring.read_u64(self._buf, ring.CONSUMED)

    @property
    def stats(self) -> RecorderStats:
        with self._lock:
            return self._stats_locked()

    def _stats_locked(self) -> RecorderStats:
        if self._final is not None:
            written, errors = self._final
        else:
            written = ring.read_u64(self._buf, ring.WRITTEN)
            errors = ring.read_u64(self._buf, ring.ENCODE_ERRORS)
        return RecorderStats(
            queued=self._ring.queued,
            written=written,
            dropped=self._dropped,
            encode_errors=errors + self._local_errors,
            dropped_by_topic=dict(self._dropped_by_topic),
            error=self._error,
        )

    # -- closing ------------------------------------------------------------------------

    def close(self, timeout: float = 30.0) -> RecorderStats:
        """Let the writer drain the ring and finish the file; idempotent, bounded by ``timeout``."""
        with self._lock:
            if self._closed:
                return self._stats_locked()
            self._closed = True
            final = ("close", self._ring.queued, self._dropped, dict(self._dropped_by_topic), self._local_errors)
            written, errors = ring.read_u64(self._buf, ring.WRITTEN), ring.read_u64(self._buf, ring.ENCODE_ERRORS)
            self._final = (written, errors)  # what stats shows until the writer's own final count arrives
        proc = self._proc
        assert proc is not None
        reply: Any = None
        try:
            self._conn.send(final)
            if self._conn.poll(timeout):
                reply = self._conn.recv()
        except (OSError, EOFError):
            reply = None
        if reply is not None and reply[0] == "done":
            written, errors, error = int(reply[1]), int(reply[2]), reply[3]
            self.live_counts = reply[4] if len(reply) > 4 else None
        elif reply is None and proc.poll() is None:
            error = f"{self.path}: writer process did not finish within {timeout} s"
        else:
            error = f"{self.path}: writer process ended without closing the file (exit code {proc.poll()})"
        try:
            proc.wait(5.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5.0)
        with self._lock:
            self._final = (written, errors)
            self._error = self._error or error
            self._release()
        return self.stats
