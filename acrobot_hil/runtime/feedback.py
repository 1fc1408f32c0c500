"""Received frames → the latest feedback values, the comm monitors and the safety log.

One dictionary lookup per frame on its COB-ID; malformed frames (wrong DLC)
are counted and never used. SDO requests to the nodes' servers go to the
foreign-write guard. The controller never sees the emulator's truth frames:
they go to the log only.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import can

from acrobot_hil.cia import TRUTH_COB_ID_BASE, decode_emcy, decode_heartbeat, emcy_name
from acrobot_hil.cia.cia402 import Obj
from acrobot_hil.cia.truth import TRUTH_PAIR, TRUTH_TAU  # the one codec, shared with the emulator
from acrobot_hil.cia.truth import Truth as Truth  # the one ground-truth type; the loop's modules import it here
from acrobot_hil.runtime.layout import BusLayout
from acrobot_hil.safety import HeartbeatWatch, SafetyEvent, SafetyLog, SdoGuard, TpdoWatch

# Feedback slot per mapped object: the loop reads these names.
FEEDBACK_SLOTS = {
    (Obj.STATUSWORD, 0): "statusword",
    (Obj.POSITION_ACTUAL, 0): "pos_a",
    (Obj.VELOCITY_ACTUAL, 0): "vel_a",
    (Obj.TORQUE_ACTUAL, 0): "torque_actual",
    (Obj.MODES_DISPLAY, 0): "mode_display",
    (Obj.ENC_POSITION, 0): "pos_p",
    (Obj.ENC_SPEED, 1): "vel_p",
}


@dataclass(slots=True)
class Feedback:
    statusword: int | None = None
    pos_a: int = 0
    vel_a: int = 0
    torque_actual: int = 0
    mode_display: int = 0
    pos_p: int = 0
    vel_p: int = 0
    last_emcy: int | None = None


@dataclass
class FrameRouter:
    layout: BusLayout
    tpdo: TpdoWatch
    heartbeat: HeartbeatWatch
    log: SafetyLog
    on_truth: Callable[[Truth], None] | None = None
    sdo_guard: SdoGuard | None = None  # foreign SDO requests to the nodes (None: not watched)
    fb: Feedback = field(default_factory=Feedback)
    truth: Truth = field(default_factory=Truth)
    bad_frames: int = 0
    emcy_frames: int = 0

    def __post_init__(self) -> None:
        self._pdo: dict[
            int, tuple[int, Callable[[bytes | bytearray], tuple[int | float | bool, ...]], int, list[tuple[str, int]]]
        ] = {}
        for p in self.layout.tpdos:
            slots = [
                (FEEDBACK_SLOTS[(e.index, e.subindex)], i)
                for i, e in enumerate(p.map.entries)
                if (e.index, e.subindex) in FEEDBACK_SLOTS
            ]
            self._pdo[p.cob_id] = (p.cob_id, p.map.unpack, p.map.size, slots)
        self._emcy = self.layout.emcy_ids
        self._hb = self.layout.heartbeat_ids

    def handle(self, msg: can.Message, cycle: int, now: float, stale: bool = False) -> bool:
        """Route one frame; True when it was a fresh, well-formed TPDO of this cycle."""
        if msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame:
            return False
        cid = msg.arbitration_id
        pdo = self._pdo.get(cid)
        if pdo is not None:
            if stale:
                self.tpdo.stale(cid, cycle, self.log)
                return False
            _, unpack, size, slots = pdo
            if len(msg.data) != size:
                self.bad_frames += 1
                return False
            values = unpack(msg.data)
            fb = self.fb
            for name, pos in slots:
                setattr(fb, name, values[pos])
            self.tpdo.fresh(cid)
            return True
        node = self._hb.get(cid)
        if node is not None:
            state = decode_heartbeat(msg.data)
            if state is None:
                self.bad_frames += 1
                return False
            self.heartbeat.beat(node, int(state), now, cycle, self.log)
            return False
        node = self._emcy.get(cid)
        if node is not None:
            emcy = decode_emcy(msg.data)
            if emcy is None:
                self.bad_frames += 1
                return False
            self.emcy_frames += 1
            if emcy.code != 0:  # 0x0000 = error reset: information, not a fault
                self.fb.last_emcy = emcy.code
                name = self.layout.nodes.get(node, str(node))
                reason = f"EMCY {emcy_name(emcy.code)} (0x{emcy.code:04X}) from {name} (node {node})"
                self.log.add(SafetyEvent("emcy", reason, cycle, trip=True))
            return False
        guard = self.sdo_guard
        if guard is not None and cid in guard.servers:
            # An echo of a frame this host sent (is_rx False) is not foreign.
            if msg.is_rx:
                guard.check(cid, msg.data, cycle, self.log)
            return False
        if TRUTH_COB_ID_BASE <= cid <= TRUTH_COB_ID_BASE + 2 and len(msg.data) == 8:
            t = self.truth
            if cid == TRUTH_COB_ID_BASE:
                t.theta_p, t.theta_a = TRUTH_PAIR.unpack(msg.data)
            elif cid == TRUTH_COB_ID_BASE + 1:
                t.omega_p, t.omega_a = TRUTH_PAIR.unpack(msg.data)
            else:
                t.tau, t.sync_count = TRUTH_TAU.unpack(msg.data)
                if self.on_truth is not None:
                    self.on_truth(t)
        return False
