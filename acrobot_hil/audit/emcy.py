"""EMCY findings of a run: which emergency messages signalled a fault, and whether the run reacted.

A CiA-301 EMCY frame has COB-ID 0x080 + node (0x081–0x0FF) and 8 bytes: the error code (u16,
little-endian), the error register and 5 manufacturer bytes. Code 0x0000 ("error reset / no
error") is what a node sends when its error condition has cleared (the emulated drive sends it on
a CiA-402 fault reset): information, never a fault (the runtime does not trip on it either). Any
other code is a fault signal, and so is an EMCY frame whose code is unknown: not 8 bytes,
undecodable, or logged without its ``data``. The drive-status stream carries the last non-zero
code the runtime saw (``emcy_code``, sticky); a change to a new non-zero code is a fault signal
unless a logged frame with that code already accounts for it.

A fault signal counts as reacted to when the run's own safety stream holds a tripping event
that covers it: an ``emcy`` or ``drive_fault`` trip from the signal's time up to ``window_s``
after it, or any trip logged before it (the torque was already due off). Whether the torque
really went off in time after that trip is the job of the audit's "torque off after safety
events" check, which judges every trip.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from acrobot_hil.recorder.columns import Columns
from acrobot_hil.safety.events import EventKind

EMCY_FIRST, EMCY_LAST = 0x081, 0x0FF
NO_ERROR = 0x0000
# Kinds of the runtime's one list (acrobot_hil.safety.events) that answer an EMCY; typed, so a rename fails mypy.
REACTION_KINDS: frozenset[EventKind] = frozenset({"emcy", "drive_fault"})
_EPS = 1e-9  # s: frames and events of one cycle share its log time


@dataclass(frozen=True)
class Signal:
    """One EMCY seen in the log: a frame (``node`` set) or a new code in /drive/status."""

    t: float  # s since the start of the run (log time)
    code: int | None  # None: a frame whose code cannot be read (``problem`` says why)
    node: int | None = None
    problem: str = ""

    def describe(self) -> str:
        where = f"node {self.node}" if self.node is not None else "/drive/status"
        return f"{self.what()} from {where} at {self.t:.4g} s"

    def what(self) -> str:
        if self.code is None:
            return f"EMCY of unknown code ({self.problem})"
        # Imported here: the CANopen package pulls in python-can, which an audit without EMCY never needs.
        from acrobot_hil.cia.emcy import emcy_name

        return f"EMCY {emcy_name(self.code)} (0x{self.code:04X})"


@dataclass(frozen=True)
class Trip:
    """A tripping safety event: when it was logged and what kind it was."""

    t: float
    kind: str


@dataclass
class EmcyFindings:
    resets: list[Signal] = field(default_factory=list)  # code 0x0000: informational
    faults: list[Signal] = field(default_factory=list)  # every fault signal, in time order
    unhandled: list[Signal] = field(default_factory=list)  # faults no trip covers


def _decode(data: object) -> tuple[int | None, str]:
    """(code, "") or (None, why not) for one logged ``data`` value (hex string)."""
    from acrobot_hil.cia.emcy import decode_emcy  # see Signal.what

    if data is None:
        return None, "no frame data in the log"
    if not isinstance(data, str):
        return None, "undecodable frame data"
    try:
        raw = bytes.fromhex(data)
    except ValueError:
        return None, "undecodable frame data"
    emcy = decode_emcy(raw)
    if emcy is None:
        return None, f"malformed: {len(raw)} bytes, not 8"
    return emcy.code, ""


def frame_signals(can: Columns) -> list[Signal]:
    """Every EMCY frame with its code; without a ``data`` column every code is unknown (a fault)."""
    aid = can["arbitration_id"]
    ext = np.nan_to_num(can["is_extended"], nan=0.0)
    data = can.fields.get("data")
    out = []
    for i in np.flatnonzero((aid >= EMCY_FIRST) & (aid <= EMCY_LAST) & (ext == 0)).tolist():
        code, problem = _decode(data[i] if data is not None else None)
        out.append(Signal(float(can.t[i]), code, int(aid[i]) - 0x080, problem))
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


def findings(can: Columns | None, drive: Columns | None, trips: list[Trip], window_s: float) -> EmcyFindings:
    """Sort the log's EMCY signals into error resets and faults, and find the faults no trip covers."""
    out = EmcyFindings()
    frames = frame_signals(can) if can is not None else []
    signals = list(frames)
    if drive is not None:
        # The runtime sets emcy_code from the frames it receives: a logged frame already counts it.
        signals += [s for s in status_signals(drive) if not any(f.code == s.code and f.t <= s.t + _EPS for f in frames)]
    for s in sorted(signals, key=lambda s: s.t):
        if s.code == NO_ERROR:
            out.resets.append(s)
            continue
        out.faults.append(s)
        if not covered(s, trips, window_s):
            out.unhandled.append(s)
    return out
