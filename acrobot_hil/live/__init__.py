"""Live view of a run over the Foxglove WebSocket protocol (``acrobot-hil run --live``)."""

from acrobot_hil.live.server import (
    DEFAULT_HOST,
    DEFAULT_PORT,
    LiveAddress,
    LiveError,
    LiveServer,
    LiveStats,
    parse_address,
)

__all__ = ["DEFAULT_HOST", "DEFAULT_PORT", "LiveAddress", "LiveError", "LiveServer", "LiveStats", "parse_address"]
