"""The emulator's own counters (``Emulator.stats``; the nodes and the fault injector keep theirs)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class EmulatorCounters:
    frames_rx: int = 0
    syncs: int = 0
    malformed: int = 0  # frames whose DLC/contents no node could use (emulator level: NMT, SYNC, RTR, ...)
    unknown_cob_id: int = 0  # not a CANopen function this network uses
    foreign: int = 0  # normal traffic of other nodes (their heartbeats, SDOs, PDOs): ignored
    tx_errors: int = 0
    rx_errors: int = 0  # receives that raised TransportError (the watchdogs ran regardless)
    internal_errors: int = 0
    sync_substeps: int = 0  # wall mode: RK4 sub-steps integrated inside SYNC handlers (not ahead of time)
