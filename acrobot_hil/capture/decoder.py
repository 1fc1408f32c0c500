"""The decoding half of `acrobot-hil log import`: CAN frames in, the topics `run` writes out.

Every frame goes to /can/frames. The CANopen traffic is decoded with the project's codec
(acrobot_hil.cia) and the PDO layout of the config and its EDS files (runtime.layout):

* a SYNC opens a control cycle; the cycle closes at the next SYNC (or the end of the capture);
* the cycle's TPDOs (drive statusword, positions, velocities, torque; encoder position and
  speed) give /acrobot/state (the loop's own counts-to-rad conversion), /drive/status and
  /acrobot/com (from the state, with the controller model; T_s and R_s are not on the bus);
* the drive's RPDO1 gives /acrobot/command ``tau_a`` (the per-mille target torque in N·m;
  ``tau_raw``, the controller's output before its safety layer, is not on the bus: null) and
  /loop/timing ``sync_to_rpdo`` (RPDO time minus SYNC time; a cycle without an RPDO is a
  deadline miss; wake-up jitter is not on the bus: null);
* EMCY frames (code ≠ 0) give /safety/events ``emcy`` with ``trip``, as the run's router logs
  them; an RPDO that takes the drive out of operation (controlword quick stop, disable
  voltage, shutdown or disable operation after enable operation) with zero target torque
  gives ``torque_off``: the bus's evidence of a stop, which the run's own event would
  announce a few cycles earlier; NMT and heartbeats are decoded (counted, malformed ones
  rejected) and stay frames;
* the emulator's ground-truth frames (0x7A0..0x7A2), when present, give /emulator/truth.

A cycle without fresh TPDOs holds the last state, and one without an RPDO the last command,
as the loop and the drive do. Frame direction is the controller's view, from the COB-ID's
sender (NMT, SYNC, RPDOs, SDO requests and the controller's own heartbeat are "tx"), because
a capture's own rx/tx is that of whatever tool recorded it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import can

from acrobot_hil.capture.formats import CaptureError
from acrobot_hil.cia import (
    NMT_COB_ID,
    SYNC_COB_ID,
    TRUTH_COB_ID_BASE,
    classify,
    decode_emcy,
    decode_heartbeat,
    decode_nmt,
    decode_statusword,
    decode_sync,
    emcy_name,
)
from acrobot_hil.cia.cia402 import Command, Obj, decode_controlword
from acrobot_hil.cia.truth import TRUTH_PAIR, TRUTH_TAU
from acrobot_hil.command import TorqueScale
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.dynamics import AcrobotModel
from acrobot_hil.dynamics.com import com_state
from acrobot_hil.joint import JointConverter, JointScale
from acrobot_hil.recorder import topics

# The loop's own raw-feedback record and object→slot map, and the one ground-truth codec: one copy each.
from acrobot_hil.runtime.feedback import FEEDBACK_SLOTS, Feedback
from acrobot_hil.runtime.layout import BusLayout, LayoutError

# Commands that take the drive out of operation enabled ("disable operation" shares switch on's bits).
_STOPS = frozenset({Command.QUICK_STOP, Command.DISABLE_VOLTAGE, Command.SHUTDOWN, Command.SWITCH_ON})
_HOST_FUNCTIONS = frozenset({"RPDO1", "RPDO2", "RPDO3", "RPDO4", "SDO_RX"})


@dataclass
class ImportResult:
    frames: int = 0
    cycles: int = 0
    by_function: dict[str, int] = field(default_factory=dict)
    bad_frames: int = 0  # CANopen frames of the wrong length: counted, not decoded
    error_frames: int = 0  # CAN error frames: not CANopen, not logged
    backwards: int = 0  # frames whose timestamp was before the previous one (logged at the previous time)
    written: int = 0
    dropped: int = 0


def host_sent(cid: int, controller_node: int) -> bool:
    """True for what the controller sends: NMT, SYNC, RPDOs, SDO requests, its own heartbeat and EMCY."""
    if cid in (NMT_COB_ID, SYNC_COB_ID):
        return True
    fn, node = classify(cid)
    return fn in _HOST_FUNCTIONS or (fn in ("HEARTBEAT", "EMCY") and node == controller_node)


class Decoder:
    """Frames in, topic records out (through ``log``), cycle by cycle; ``result`` counts what it saw."""

    def __init__(self, cfg: AcrobotConfig, log: Callable[[str, float, dict[str, Any]], None]) -> None:
        try:
            self.layout = layout = BusLayout.from_config(cfg.bus)
        except LayoutError as err:
            raise CaptureError(str(err)) from None
        self.cfg, self.log = cfg, log
        bus, runtime = cfg.bus, cfg.runtime
        self.converter = JointConverter(
            JointScale.from_config(bus.encoder_counts_per_rev, runtime.proximal),
            JointScale.from_config(bus.drive_counts_per_rev, runtime.active),
        )
        self.scale = TorqueScale(bus.rated_torque)
        self.model = AcrobotModel.from_params(cfg.controller_model)
        self.tpdos = {
            p.cob_id: (
                p,
                [
                    (FEEDBACK_SLOTS[(e.index, e.subindex)], i)
                    for i, e in enumerate(p.map.entries)
                    if (e.index, e.subindex) in FEEDBACK_SLOTS
                ],
            )
            for p in layout.tpdos
        }
        rpdo = layout.drive_rpdo1
        self.rpdo = rpdo
        self.rpdo_torque = rpdo.position(Obj.TARGET_TORQUE)
        self.rpdo_cw = rpdo.position(Obj.CONTROLWORD)
        self.command: Command | None = None
        self.emcy = layout.emcy_ids
        self.heartbeats = set(layout.heartbeat_ids) | {0x700 + bus.controller_node_id}
        self.controller_node = bus.controller_node_id
        self.fb = Feedback()
        self.state = (math.nan, math.nan, math.nan, math.nan)
        self.tau: float | None = None
        self.cycle = -1
        self.sync_t = 0.0
        self.rpdo_t: float | None = None
        self.fresh: set[int] = set()
        self.truth = [0.0] * 5
        self.result = ImportResult()

    def frame(self, msg: can.Message, t: float) -> None:
        """Log one frame at ``t`` (s since the first frame) and decode it."""
        res = self.result
        cid, data = msg.arbitration_id, bytes(msg.data)
        self.log(
            topics.CAN_FRAMES,
            t,
            {
                "arbitration_id": cid,
                "is_extended": bool(msg.is_extended_id),
                "dlc": int(msg.dlc),
                "data": data.hex(),
                "direction": "tx" if not msg.is_extended_id and host_sent(cid, self.controller_node) else "rx",
                "bus_time": msg.timestamp,
            },
        )
        res.frames += 1
        if msg.is_extended_id or msg.is_remote_frame:
            res.by_function["other"] = res.by_function.get("other", 0) + 1
            return
        kind = self._decode(cid, data, t)
        res.by_function[kind] = res.by_function.get(kind, 0) + 1

    def _bad(self, kind: str) -> str:
        self.result.bad_frames += 1
        return kind

    def _decode(self, cid: int, data: bytes, t: float) -> str:
        if cid == SYNC_COB_ID:
            if not decode_sync(data)[0]:
                return self._bad("SYNC")
            self.close_cycle()
            self.cycle += 1
            self.sync_t, self.rpdo_t = t, None
            self.fresh.clear()
            return "SYNC"
        tpdo = self.tpdos.get(cid)
        if tpdo is not None:
            pdo, slots = tpdo
            if len(data) != pdo.map.size:
                return self._bad("TPDO")
            values = pdo.map.unpack(data)
            for name, pos in slots:
                setattr(self.fb, name, values[pos])
            self.fresh.add(cid)
            return "TPDO"
        if cid == self.rpdo.cob_id:
            if len(data) != self.rpdo.map.size or self.rpdo_torque is None or self.rpdo_cw is None:
                return self._bad("RPDO")
            values = self.rpdo.map.unpack(data)
            raw = int(values[self.rpdo_torque])
            self.tau = self.scale.to_newton_metre(raw)
            if self.rpdo_t is None:
                self.rpdo_t = t
            self._controlword(int(values[self.rpdo_cw]), raw, t)
            return "RPDO"
        node = self.emcy.get(cid)
        if node is not None:
            emcy = decode_emcy(data)
            if emcy is None:
                return self._bad("EMCY")
            if emcy.code != 0:  # 0x0000 = error reset: information, not a fault (as the run's router)
                self.fb.last_emcy = emcy.code
                name = self.layout.nodes.get(node, str(node))
                reason = f"EMCY {emcy_name(emcy.code)} (0x{emcy.code:04X}) from {name} (node {node})"
                self.log(
                    topics.SAFETY_EVENTS,
                    t,
                    {"kind": "emcy", "reason": reason, "cycle": max(self.cycle, 0), "trip": True},
                )
            return "EMCY"
        if cid == NMT_COB_ID:
            return "NMT" if decode_nmt(data) is not None else self._bad("NMT")
        if cid in self.heartbeats:
            return "heartbeat" if decode_heartbeat(data) is not None else self._bad("heartbeat")
        if TRUTH_COB_ID_BASE <= cid <= TRUTH_COB_ID_BASE + 2:
            return self._truth(cid, data, t)
        fn = classify(cid).function
        return "SDO" if fn.startswith("SDO") else "other"

    def _controlword(self, cw: int, raw_torque: int, t: float) -> None:
        command, previous = decode_controlword(cw), self.command
        self.command = command
        if previous is Command.ENABLE_OPERATION and command in _STOPS and raw_torque == 0:
            reason = f"bus: controlword 0x{cw:04X} ({command.value}) with target torque 0"
            self.log(topics.SAFETY_EVENTS, t, {"kind": "torque_off", "reason": reason, "cycle": max(self.cycle, 0)})

    def _truth(self, cid: int, data: bytes, t: float) -> str:
        if len(data) != 8:
            return self._bad("truth")
        if cid == TRUTH_COB_ID_BASE:
            self.truth[0], self.truth[1] = TRUTH_PAIR.unpack(data)
        elif cid == TRUTH_COB_ID_BASE + 1:
            self.truth[2], self.truth[3] = TRUTH_PAIR.unpack(data)
        else:
            self.truth[4] = TRUTH_TAU.unpack(data)[0]
            tp, ta, wp, wa, tau = self.truth
            self.log(
                topics.EMULATOR_TRUTH,
                t,
                {"theta_p": tp, "theta_a": ta, "omega_p": wp, "omega_a": wa, "tau_applied": tau},
            )
        return "truth"

    def close_cycle(self) -> None:
        """Log the open cycle's records at its SYNC time."""
        if self.cycle < 0:
            return
        self.result.cycles += 1
        fb, t = self.fb, self.sync_t
        if len(self.fresh) == len(self.tpdos):
            pos_p = fb.pos_p - 0x100000000 if fb.pos_p & 0x80000000 else fb.pos_p  # 0x6004 is u32 on the bus
            s = self.converter.state(pos_p, fb.vel_p, fb.pos_a, fb.vel_a)
            self.state = (s.theta_p, s.theta_a, s.omega_p, s.omega_a)
        tp, ta, wp, wa = self.state
        self.log(topics.STATE, t, {"theta_p": tp, "theta_a": ta, "omega_p": wp, "omega_a": wa})
        self.log(topics.COMMAND, t, {"tau_a": self.tau, "tau_raw": None})
        latency = None if self.rpdo_t is None else self.rpdo_t - self.sync_t
        self.log(
            topics.LOOP_TIMING,
            t,
            {"cycle": self.cycle, "wakeup_jitter": None, "sync_to_rpdo": latency, "deadline_miss": latency is None},
        )
        if fb.statusword is not None:
            try:
                state = decode_statusword(fb.statusword).value
            except ValueError:
                state = "unknown"
            self.log(
                topics.DRIVE_STATUS,
                t,
                {
                    "statusword": fb.statusword,
                    "state": state,
                    "mode_display": fb.mode_display,
                    "torque_actual": self.scale.to_newton_metre(fb.torque_actual),
                    "emcy_code": fb.last_emcy,
                },
            )
        if all(math.isfinite(v) for v in self.state):
            c = com_state(self.model, tp, ta, wp, wa)
            self.log(
                topics.COM,
                t,
                {"theta_s": c.theta_s, "r_s": c.r_s, "omega_s": c.omega_s, "r_dot": c.r_dot, "T_s": None, "R_s": None},
            )
