"""The run's topics, live, over the Foxglove WebSocket protocol (``foxglove-sdk``).

Off the control thread: the loop's record sink (``publish``) only appends a reference to a bounded deque and
counts a drop when it is full, so a slow or absent client can never hold a cycle. A publisher thread drains the
deque, encodes each record exactly as the recorder does (``mcapfile.encode``: the live payload is the logged
payload, byte for byte) and hands it to the SDK, which owns the sockets and its own per-client backlog. A record
on a topic nobody is subscribed to is discarded before it is encoded: serving no one costs no JSON.

Each channel is advertised with the log's own schema (name, ``jsonschema`` encoding, the same bytes), and each
message carries the log time the recorder gives it (run start + t), so a client sees what the MCAP will hold.
"""

from __future__ import annotations

import ipaddress
import threading
import time
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from acrobot_hil.recorder import topics
from acrobot_hil.recorder.mcapfile import encode

DEFAULT_HOST = "127.0.0.1"  # loopback unless an address is given: a live view is not a public service
DEFAULT_PORT = 8765  # the Foxglove WebSocket default
DEFAULT_CAPACITY = 16384  # records; at 1 kHz with CAN frames logged (~13 records a cycle) about 1 s of backlog


class LiveError(Exception):
    """The live view could not start (bad address, port in use): a one-line reason."""


@dataclass(frozen=True, slots=True)
class LiveAddress:
    host: str = DEFAULT_HOST
    port: int = DEFAULT_PORT

    def url(self, port: int | None = None) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port if port is None else port}"


def parse_address(text: str) -> LiveAddress:
    """``HOST:PORT``, ``HOST``, ``PORT`` or ``:PORT`` (``[v6]:PORT`` for IPv6); raises ValueError with the reason.

    Port 0 asks the system for a free port (the server reports the one it got)."""
    text = text.strip()
    if not text:
        return LiveAddress()
    host, port_text, bracketed = DEFAULT_HOST, "", text.startswith("[")
    if bracketed:
        end = text.find("]")
        if end < 0 or (end + 1 < len(text) and text[end + 1] != ":"):
            raise ValueError(f"expected [IPv6]:PORT, got {text!r}")
        host, port_text = text[1:end], text[end + 2 :]
    elif text.isdigit():
        port_text = text
    elif text.count(":") == 1:
        head, port_text = text.split(":")
        host = head or DEFAULT_HOST
    elif ":" in text:
        host = text  # a bare IPv6 address
    else:
        host = text
    if not host or any(c.isspace() for c in host):
        raise ValueError(f"bad host {host!r}")
    if bracketed or ":" in host:
        try:
            ipaddress.IPv6Address(host)
        except ValueError:
            raise ValueError(f"bad IPv6 address {host!r}") from None
    if port_text == "":
        return LiveAddress(host, DEFAULT_PORT)
    if not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        raise ValueError(f"port must be an integer 0..65535, got {port_text!r}")
    return LiveAddress(host, int(port_text))


@dataclass(frozen=True, slots=True)
class LiveStats:
    queued: int  # records the loop handed over
    published: int  # records sent to the SDK (at least one client subscribed to the topic)
    unsubscribed: int  # records discarded because no client was subscribed to their topic
    dropped: int  # records refused because the deque was full (the publisher fell behind)
    encode_errors: int


class LiveServer:
    """A Foxglove WebSocket server for ``channels`` (``topics.channel_table(...)``); ``publish`` never blocks."""

    def __init__(
        self,
        address: LiveAddress,
        channels: topics.ChannelTable,
        start_ns: int,
        capacity: int = DEFAULT_CAPACITY,
        name: str = "acrobot-hil",
    ) -> None:
        try:
            import foxglove  # loaded only with --live: a run without it never pays for the SDK
        except ImportError as err:
            raise LiveError(f"--live needs the foxglove-sdk package ({err})") from None

        self.address = address
        self._start_ns = start_ns
        self._capacity = capacity
        self._ctx = foxglove.Context()
        try:
            self._server = foxglove.start_server(name=name, host=address.host, port=address.port, context=self._ctx)
        except Exception as err:  # the SDK raises its own error types for bind/resolve failures
            raise LiveError(f"--live: cannot serve on {address.url()}: {err}") from None
        self.port: int = self._server.port
        self.url = address.url(self.port)
        self._channels: dict[str, Any] = {}
        for topic, schema_name, schema in channels:
            self._channels[topic] = foxglove.Channel(
                topic,
                schema=foxglove.Schema(name=schema_name, encoding="jsonschema", data=schema),
                message_encoding="json",
                context=self._ctx,
            )
        self._queue: deque[tuple[str, float, Mapping[str, Any]]] = deque()
        # Drops are counted under a lock (the loop and the emulator thread both publish); only the rare full
        # case takes it. What was queued is derived on the publisher side, so the common case counts nothing.
        self._drop_lock = threading.Lock()
        self._dropped = 0
        self._published = 0
        self._unsubscribed = 0
        self._encode_errors = 0
        self._stopping = False
        self._wake = threading.Event()
        self._thread = threading.Thread(target=self._run, name="live-publisher", daemon=True)
        self._thread.start()

    # -- producer side (the control loop, the emulator thread) ------------------------------------------------

    def publish(self, topic: str, t: float, msg: Mapping[str, Any]) -> None:
        """Hand one record over (kept by reference, as the recorder keeps it); never blocks, never raises."""
        if self._stopping or len(self._queue) >= self._capacity:
            with self._drop_lock:
                self._dropped += 1
            return
        self._queue.append((topic, t, msg))

    # -- publisher thread -----------------------------------------------------------------------------------

    def _run(self) -> None:
        while True:
            n = self._drain(256)
            if n == 0:
                if self._stopping:
                    return
                self._wake.wait(0.005)
            else:
                # A real sleep between batches: it lets a control loop that waits for the GIL have it now.
                time.sleep(0.0002)

    def _drain(self, limit: int) -> int:
        q, channels, start = self._queue, self._channels, self._start_ns
        n = 0
        while n < limit and q:
            topic, t, msg = q.popleft()
            n += 1
            channel = channels.get(topic)
            if channel is None or not channel.has_sinks():
                self._unsubscribed += 1
                continue
            try:
                data = encode(msg)
                log_time = start + round(t * 1e9)
            except (TypeError, ValueError, OverflowError):
                self._encode_errors += 1
                continue
            try:
                channel.log(data, log_time=max(0, log_time))
            except Exception:  # a closing server or a client that went away: the view loses a message, no more
                self._encode_errors += 1
                continue
            self._published += 1
        return n

    # -- lifecycle -----------------------------------------------------------------------------------------

    @property
    def stats(self) -> LiveStats:
        done = self._published + self._unsubscribed + self._encode_errors
        return LiveStats(
            queued=done + len(self._queue),
            published=self._published,
            unsubscribed=self._unsubscribed,
            dropped=self._dropped,
            encode_errors=self._encode_errors,
        )

    def close(self, timeout: float = 2.0) -> LiveStats:
        """Stop taking records, send what is queued (bounded by ``timeout``), stop the server."""
        if not self._stopping:
            self._stopping = True
            self._wake.set()
            self._thread.join(timeout)
            for channel in self._channels.values():
                channel.close()
            self._server.stop()
        return self.stats


__all__ = ["DEFAULT_HOST", "DEFAULT_PORT", "LiveAddress", "LiveError", "LiveServer", "LiveStats", "parse_address"]
