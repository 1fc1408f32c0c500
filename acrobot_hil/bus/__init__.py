"""Frame transport: one small interface between CANopen code and any CAN bus.

``Transport`` is modelled on python-can's ``BusABC`` but keeps only what the
controller and the emulator need (send, send a burst, receive with a timeout,
close), so a lab can slot in anything that moves ``can.Message`` objects. ``CanTransport``
wraps a python-can bus and therefore opens every interface python-can knows
(socketcan, virtual, pcan, kvaser, ...).

Taps: every frame that passes through ``send``/``recv`` is offered to each
registered tap as ``tap(msg, direction)`` with direction ``"tx"`` or ``"rx"``.
Taps run inline, so they must be cheap and must never block (the recorder
tap only enqueues). A tap that raises is counted in ``tap_errors`` and
otherwise ignored: logging never breaks the control loop.
"""

from __future__ import annotations

import threading
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Any

import can

FrameTap = Callable[[can.Message, str], None]
WIRE_INTERFACE = "acrobot-wire"  # the wire-timed virtual bus (acrobot_hil.bus.wirebus)

__all__ = ["WIRE_INTERFACE", "CanTransport", "FrameTap", "Transport", "TransportError", "open_transport"]


class TransportError(Exception):
    """The bus could not be opened or failed; ``str()`` is one line."""


class Transport(ABC):
    """Send and receive CAN frames. Subclasses implement ``_send``/``_recv``/``_close``."""

    def __init__(self) -> None:
        self._taps: list[FrameTap] = []
        self.tap_errors = 0
        self._closed = False

    def add_tap(self, tap: FrameTap) -> None:
        """Register ``tap(msg, "tx"|"rx")``, called inline for every frame."""
        self._taps = [*self._taps, tap]

    def _run_taps(self, msg: can.Message, direction: str) -> None:
        for tap in self._taps:
            try:
                tap(msg, direction)
            except Exception:
                self.tap_errors += 1

    def send(self, msg: can.Message) -> None:
        """Transmit one frame; raises ``TransportError`` when the bus refuses it."""
        self._send(msg)
        if self._taps:
            self._run_taps(msg, "tx")

    def send_many(self, msgs: Sequence[can.Message]) -> None:
        """Transmit a burst of frames in order (an emulated node's replies to one SYNC).

        A bus that can write several frames at once does it in one write (``_send_many``);
        the default sends them one by one. On ``TransportError`` the frames before the failed
        one may have left; no frame of the burst is offered to the taps then.
        """
        if not msgs:
            return
        self._send_many(msgs)
        if self._taps:
            for msg in msgs:
                self._run_taps(msg, "tx")

    def recv(self, timeout: float) -> can.Message | None:
        """The next received frame, or ``None`` after ``timeout`` seconds (0 = poll)."""
        msg = self._recv(timeout)
        if msg is not None and self._taps:
            self._run_taps(msg, "rx")
        return msg

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._close()

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> Transport:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @abstractmethod
    def _send(self, msg: can.Message) -> None: ...

    def _send_many(self, msgs: Sequence[can.Message]) -> None:
        for msg in msgs:
            self._send(msg)

    @abstractmethod
    def _recv(self, timeout: float) -> can.Message | None: ...

    @abstractmethod
    def _close(self) -> None: ...


class CanTransport(Transport):
    """A ``Transport`` over an open python-can bus (any interface).

    python-can's ``BusABC`` has no batch send, so a burst is sent frame by frame, unless the
    bus object has its own ``send_many(msgs)`` (the benchmark's loopback bus does: one socket
    write per burst).
    """

    def __init__(self, bus: can.BusABC, *, owns_bus: bool = True) -> None:
        super().__init__()
        self.bus = bus
        self._owns_bus = owns_bus
        # python-can buses are not documented as thread-safe for concurrent send.
        self._send_lock = threading.Lock()
        batch = getattr(bus, "send_many", None)
        self._bus_send_many: Callable[[Sequence[can.Message]], None] | None = batch if callable(batch) else None

    def _send(self, msg: can.Message) -> None:
        try:
            with self._send_lock:
                self.bus.send(msg)
        except (can.CanError, OSError, ValueError) as err:
            raise TransportError(f"send failed: {err}") from None

    def _send_many(self, msgs: Sequence[can.Message]) -> None:
        if self._bus_send_many is None:
            super()._send_many(msgs)  # frame by frame through _send
            return
        try:
            with self._send_lock:
                self._bus_send_many(msgs)
        except (can.CanError, OSError, ValueError) as err:
            raise TransportError(f"send failed: {err}") from None

    def _recv(self, timeout: float) -> can.Message | None:
        try:
            msg: can.Message | None = self.bus.recv(timeout=timeout)
        except (can.CanError, OSError, ValueError) as err:
            raise TransportError(f"receive failed: {err}") from None
        return msg

    def _close(self) -> None:
        if self._owns_bus:
            self.bus.shutdown()


def open_transport(interface: str, channel: str, bitrate: int | None = None, **kwargs: Any) -> CanTransport:
    """Open any python-can interface as a ``Transport``.

    ``bitrate`` is passed on only where it means something (not for ``virtual``); ``acrobot-wire`` (the
    wire-timed virtual bus of ``acrobot_hil.bus.wirebus``) times every frame at it.
    ``udp_multicast`` is refused: this project keeps CAN traffic off the network.
    """
    if interface == "udp_multicast":
        raise TransportError("interface udp_multicast is not allowed (traffic must stay on the local machine)")
    args: dict[str, Any] = dict(kwargs)
    if bitrate is not None and interface not in ("virtual", "socketcan"):
        args["bitrate"] = bitrate
    try:
        if interface == WIRE_INTERFACE:
            # Opened directly, so it works whether or not the package's can.interface entry point is installed.
            from acrobot_hil.bus.wirebus import WireBus

            bus: can.BusABC = WireBus(channel, **args)
        else:
            bus = can.Bus(interface=interface, channel=channel, **args)
    except (can.CanError, OSError, ValueError, ImportError, TypeError) as err:
        first = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise TransportError(f"cannot open {interface} channel {channel!r}: {first}") from None
    return CanTransport(bus)
