"""CiA 301 SYNC object, with the optional one-byte counter (0x1019 > 1)."""

from __future__ import annotations

import can

from acrobot_hil.cia.cob import SYNC_COB_ID


def sync_message(counter: int | None = None) -> can.Message:
    """A SYNC frame: DLC 0, or DLC 1 carrying ``counter`` (1..240)."""
    data = b"" if counter is None else bytes([counter & 0xFF])
    return can.Message(arbitration_id=SYNC_COB_ID, is_extended_id=False, data=data)


def decode_sync(data: bytes | bytearray) -> tuple[bool, int | None]:
    """(well-formed, counter). Well-formed means DLC 0 (no counter) or DLC 1 (counter)."""
    if len(data) == 0:
        return True, None
    if len(data) == 1:
        return True, data[0]
    return False, None


class SyncCounter:
    """Producer-side counter: 1, 2, ..., overflow, 1, ... (CiA 301, 0x1019 = overflow value)."""

    def __init__(self, overflow: int) -> None:
        if overflow != 0 and not 2 <= overflow <= 240:
            raise ValueError(f"SYNC counter overflow {overflow} must be 0 (no counter) or 2..240")
        self.overflow = overflow
        self._value = 0

    def next(self) -> int | None:
        """The counter for the next SYNC, or ``None`` when the counter is disabled."""
        if self.overflow == 0:
            return None
        self._value = self._value % self.overflow + 1
        return self._value
