"""The run's topics, live, over the Foxglove WebSocket protocol (``foxglove-sdk``), served from the recorder's
writer process.

The control process pays nothing for the view: with ``--live`` the loop's record sink is the recorder's own
``log`` (copy into the shared-memory ring, O(1), never waits, counts a drop when full), exactly as without it.
The writer process (``recorder.writerproc``) already takes every record out of the ring and encodes it as JSON
for the MCAP file; with ``--live`` it hands those very bytes to a ``LiveServer`` it runs itself, so the live
payload is the logged payload, byte for byte, with the same log time. The SDK (its sockets, its Rust threads,
its per-client backlog that drops for a slow client) lives in that process, at the writer's low priority: a
slow, stalled or absent client can cost the log's writer a little CPU, never a cycle of the loop, and neither
the SDK nor the JSON encoding ever takes the control process's GIL.

Each channel is advertised with the log's own schema (name, ``jsonschema`` encoding, the same bytes). A record
on a topic nobody is subscribed to is counted and not handed to the SDK.
"""

from __future__ import annotations

import ipaddress
import threading
from dataclasses import dataclass
from typing import Any

from acrobot_hil.recorder import topics

DEFAULT_HOST = "127.0.0.1"  # loopback unless an address is given: a live view is not a public service
DEFAULT_PORT = 8765  # the Foxglove WebSocket default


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
    queued: int  # records the writer process offered to the view (each one from the ring, and its /recorder/stats)
    published: int  # records handed to the SDK (at least one client subscribed to the topic)
    unsubscribed: int  # records not handed over because no client was subscribed to their topic
    dropped: int  # records the loop's sink refused (the recorder's ring was full): lost to the log and the view
    encode_errors: int  # records the SDK refused (a closing server); the log has them


class LiveServer:
    """A Foxglove WebSocket server for ``channels`` (``topics.channel_table(...)``), fed already-encoded records.

    Runs in whichever process makes it: the recorder's writer process in a run, any process in a test. The
    constructor binds (raises ``LiveError`` with a one-line reason); ``log`` hands over one record's JSON bytes.
    """

    def __init__(self, address: LiveAddress, channels: topics.ChannelTable, name: str = "acrobot-hil") -> None:
        try:
            import foxglove  # loaded only with --live, and only where the server runs (never the control process)
        except ImportError as err:
            raise LiveError(f"--live needs the foxglove-sdk package ({err})") from None

        self.address = address
        self._ctx = foxglove.Context()
        try:
            self._server = foxglove.start_server(name=name, host=address.host, port=address.port, context=self._ctx)
        except Exception as err:  # the SDK raises its own error types for bind/resolve failures
            raise LiveError(f"--live: cannot serve on {address.url()}: {err}") from None
        self.port: int = self._server.port
        self.url = address.url(self.port)
        by_topic: dict[str, Any] = {}
        for topic, schema_name, schema in channels:
            by_topic[topic] = foxglove.Channel(
                topic,
                schema=foxglove.Schema(name=schema_name, encoding="jsonschema", data=schema),
                message_encoding="json",
                context=self._ctx,
            )
        self._channels = by_topic
        # By the ring's channel index (position in topics.ALL_TOPICS), the writer's own key: no lookup by name.
        self._by_index: list[Any] = [by_topic.get(t) for t in topics.ALL_TOPICS]
        self.queued = 0
        self.published = 0
        self.unsubscribed = 0
        self.errors = 0
        self._closed = False

    def log_index(self, index: int, log_time: int, data: bytes) -> None:
        """One record (ring channel ``index``, log time in ns, JSON bytes); never raises, never waits on a client."""
        self.queued += 1
        channel = self._by_index[index] if 0 <= index < len(self._by_index) else None
        if channel is None or not channel.has_sinks():
            self.unsubscribed += 1
            return
        try:
            channel.log(data, log_time=log_time)
        except Exception:  # a closing server: the view loses the message, the log does not
            self.errors += 1
            return
        self.published += 1

    def log(self, topic: str, log_time: int, data: bytes) -> None:
        """``log_index`` by topic name (tests, tools); an undeclared topic counts as not subscribed."""
        try:
            index = topics.ALL_TOPICS.index(topic)
        except ValueError:
            index = -1
        self.log_index(index, log_time, data)

    def counts(self) -> dict[str, int]:
        """What the view did, as plain numbers (they cross the process boundary to the parent)."""
        return {
            "queued": self.queued,
            "published": self.published,
            "unsubscribed": self.unsubscribed,
            "encode_errors": self.errors,
        }

    def close(self, timeout: float = 1.0) -> dict[str, int]:
        """Close the channels and stop the server, waiting at most ``timeout`` s (idempotent); the counts.

        The SDK's ``stop`` closes each connection gracefully and waits for it: for a client that stopped
        reading, until that client goes away (49 s in our test: the client's own keepalive timeout; never,
        without one). So it runs on a daemon thread and we wait for it only so long; the writer process then
        exits and takes the sockets down with it."""
        if not self._closed:
            self._closed = True
            for channel in self._channels.values():
                channel.close()
            stopper = threading.Thread(target=self._server.stop, name="live-stop", daemon=True)
            stopper.start()
            stopper.join(timeout)
        return self.counts()


__all__ = ["DEFAULT_HOST", "DEFAULT_PORT", "LiveAddress", "LiveError", "LiveServer", "LiveStats", "parse_address"]
