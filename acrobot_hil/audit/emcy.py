"""EMCY findings of a run: which emergency messages signalled a fault, and whether the run reacted.

A CiA-301 EMCY frame has COB-ID 0x080 + node (0x081–0x0FF) and 8 bytes: the error code (u16,
little-endian), the error register and 5 manufacturer bytes. Code 0x0000 ("error reset / no
error") is what a node sends when its error condition has cleared: information, never a fault
(the runtime does not trip on it either). Any other code, and an EMCY frame that cannot be
decoded, is a fault signal. The drive-status stream carries the same information as the last
non-zero code the runtime saw (``emcy_code``, sticky); each change to a new non-zero code is
one more fault signal.

A fault signal counts as reacted to when the run's own safety stream holds a tripping event
that covers it: an ``emcy`` or ``drive_fault`` trip from the signal's cycle up to
``within`` cycles after it, or any trip logged before it (the torque was already due off).
Whether the torque really went off in time after that trip is the job of the audit's
"torque off after safety events" check, which keeps judging every trip as before.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from acrobot_hil.recorder.columns import Columns

EMCY_FIRST, EMCY_LAST = 0x081, 0x0FF
NO_ERROR = 0x0000
REACTION_KINDS = frozenset({"emcy", "drive_fault"})
_EPS = 1e-9


@dataclass(frozen=True)
class Signal:
    """One EMCY seen in the log: a frame (``node`` set) or a new code in /drive/status."""

    t: float  # s since the start of the run (log time)
    code: int | None  # None: an EMCY frame whose payload is not 8 bytes of data
    node: int | None = None

    def describe(self) -> str:
        from acrobot_hil.canopen.emcy import emcy_name

        what = "malformed EMCY" if self.code is None else f"EMCY {emcy_name(self.code)} (0x{self.code:04X})"
        where = f"node {self.node}" if self.node is not None else "/drive/status"
        return f"{what} from {where} at {self.t:.4g} s"


@dataclass(frozen=True)
class Trip:
    """A tripping safety event: when it was logged and what kind it was."""

    t: float
    kind: str


@dataclass
class EmcyFindings:
    frames: int = 0  # EMCY frames in /can/frames
    resets: list[Signal] = field(default_factory=list)  # code 0x0000: informational
    faults: list[Signal] = field(default_factory=list)  # frames and status changes with a fault code
    unhandled: list[Signal] = field(default_factory=list)  # faults no trip covers
    events: int = 0  # ``emcy`` safety events

    @property
    def ok(self) -> bool:
        return not self.unhandled


def is_emcy_id(arbitration_id: np.ndarray, is_extended: np.ndarray) -> np.ndarray:
    ext = np.nan_to_num(is_extended, nan=0.0)
    return np.asarray((arbitration_id >= EMCY_FIRST) & (arbitration_id <= EMCY_LAST) & (ext == 0))


def _code(data: object) -> int | None:
    from acrobot_hil.canopen.emcy import decode_emcy

    if not isinstance(data, str):
        return None
    try:
        emcy = decode_emcy(bytes.fromhex(data))
    except ValueError:
        return None
    return None if emcy is None else emcy.code


def frame_signals(can: Columns) -> list[Signal]:
    """Every EMCY frame with its code; without a ``data`` column every code is unknown (a fault)."""
    mask = is_emcy_id(can["arbitration_id"], can["is_extended"])
    data = can.fields.get("data")
    out = []
    for i in np.flatnonzero(mask).tolist():
        code = _code(data[i]) if data is not None else None
        out.append(Signal(float(can.t[i]), code, int(can["arbitration_id"][i]) - 0x080))
    return out


def status_signals(drive: Columns) -> list[Signal]:
    """Each sample where /drive/status ``emcy_code`` changes to a new non-zero code."""
    ec = np.asarray(drive["emcy_code"], dtype=float)
    known = np.isfinite(ec) & (ec != 0)
    prev = np.concatenate([[np.nan], ec[:-1]])
    onset = known & ~(np.isfinite(prev) & (prev == ec))
    return [Signal(float(drive.t[i]), int(ec[i])) for i in np.flatnonzero(onset).tolist()]


def covered(signal: Signal, trips: list[Trip], window_s: float) -> bool:
    """True when a trip covers the fault: an emcy/drive_fault trip within the window, or any earlier trip."""
    for trip in trips:
        if trip.t < signal.t - _EPS:
            return True
        if trip.kind in REACTION_KINDS and trip.t <= signal.t + window_s + _EPS:
            return True
    return False


def findings(
    can: Columns | None, drive: Columns | None, trips: list[Trip], emcy_events: int, window_s: float
) -> EmcyFindings:
    """Sort the log's EMCY signals into error resets and faults, and find the faults no trip covers."""
    out = EmcyFindings(events=emcy_events)
    signals = frame_signals(can) if can is not None else []
    out.frames = len(signals)
    if drive is not None:
        signals += status_signals(drive)
    for s in sorted(signals, key=lambda s: s.t):
        if s.code == NO_ERROR:
            out.resets.append(s)
            continue
        out.faults.append(s)
        if not covered(s, trips, window_s):
            out.unhandled.append(s)
    return out
