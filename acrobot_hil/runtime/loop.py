"""The cyclic loop: SYNC → TPDOs → counts to rad → controller → safety → RPDO, on absolute deadlines.

Timing (wall clock): cycle k's deadline is ``t0 + k·T`` on the monotonic clock.
The loop sleeps to it, sends SYNC, waits at most ``tpdo_wait·T`` for the TPDOs
of this SYNC, computes and sends the RPDO (which the drive applies at the next
SYNC: one cycle of delay, as CiA-402 synchronous PDOs define it). A cycle whose
RPDO leaves after the next deadline is a miss; a loop that wakes more than a
whole period late skips the lost slots (each counted as a miss) instead of
bursting SYNCs. In lockstep the loop does not sleep: it starts the next cycle as
soon as the previous one is done, which with the emulator in lockstep gives a
deterministic trajectory.

Everything that is only for the record (recorder, live status) happens after
the RPDO is out, so it adds nothing to SYNC→RPDO latency.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import can

from acrobot_hil.bus import Transport
from acrobot_hil.canopen import NmtState, State, decode_statusword, heartbeat_message, sync_message
from acrobot_hil.canopen.sync import SyncCounter
from acrobot_hil.command import RpdoEncoder, TorqueScale
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control.base import Controller
from acrobot_hil.dynamics import AcrobotModel, JointState
from acrobot_hil.joint import JointConverter, JointScale
from acrobot_hil.recorder import topics
from acrobot_hil.runtime.feedback import FrameRouter, Truth
from acrobot_hil.runtime.layout import BusLayout
from acrobot_hil.runtime.scheduling import sleep_until
from acrobot_hil.runtime.signals import StopRequest
from acrobot_hil.runtime.stats import CycleStats
from acrobot_hil.runtime.status import StatusLine, format_status
from acrobot_hil.runtime.stop import CW_ENABLE, Phase, StopSequence
from acrobot_hil.safety import Envelope, HeartbeatWatch, SafetyEvent, SafetyLog, TorqueGuard, TpdoWatch

LogFn = Callable[[str, float, dict[str, Any]], None]


@dataclass
class LoopResult:
    cycles: int
    run_cycles: int  # cycles in the RUN phase
    stop_reason: str  # "end", "signal", or the tripping event's kind
    trip: SafetyEvent | None
    stats: CycleStats
    missing_tpdos: dict[str, int]
    late_tpdos: dict[str, int]
    bad_frames: int
    clamped_cycles: int
    peak_torque: float
    final_drive_state: str
    phases: list[tuple[str, int]]
    events: list[SafetyEvent] = field(default_factory=list)


def joint_converter(cfg: AcrobotConfig) -> JointConverter:
    bus, rt = cfg.bus, cfg.runtime
    return JointConverter(
        JointScale.from_config(bus.encoder_counts_per_rev, rt.proximal),
        JointScale.from_config(bus.drive_counts_per_rev, rt.active),
    )


def _state_name(s: State | None) -> str:
    return s.value if s is not None else "unknown"


class CyclicLoop:
    def __init__(
        self,
        cfg: AcrobotConfig,
        layout: BusLayout,
        transport: Transport,
        controller: Controller,
        *,
        lockstep: bool,
        stop: StopRequest,
        dry_run: bool = False,
        log: LogFn | None = None,
        status: StatusLine | None = None,
    ) -> None:
        self.cfg, self.layout, self.transport, self.controller = cfg, layout, transport, controller
        self.rt = cfg.runtime
        self.lockstep, self.stop, self.dry_run = lockstep, stop, dry_run
        self._log = log
        self.status = status
        bus = cfg.bus
        self.period = bus.cycle_period
        self.period_ns = round(self.period * 1e9)
        self.duration_cycles = round(self.rt.duration / self.period)
        self.safety = SafetyLog()
        self.guard = TorqueGuard(cfg.limits.torque)
        self.envelope = Envelope(cfg.limits, AcrobotModel.from_params(cfg.controller_model))
        tpdo_names = {p.cob_id: p.name for p in layout.tpdos}
        self.tpdo = TpdoWatch(tpdo_names, self.rt.tpdo_timeout_cycles)
        consumer = bus.heartbeat_consumer_ms / 1000.0
        self.heartbeat = HeartbeatWatch({n: consumer for n in layout.nodes}, layout.nodes)
        self.router = FrameRouter(layout, self.tpdo, self.heartbeat, self.safety, on_truth=self._on_truth)
        self.converter = joint_converter(cfg)
        self.rpdo = RpdoEncoder(layout.drive_rpdo1.cob_id, layout.drive_rpdo1.map, TorqueScale(bus.rated_torque))
        self.torque_scale = self.rpdo.scale
        self.sync_counter = SyncCounter(bus.sync_counter_overflow)
        stop_cycles = StopSequence.cycles_for(self.rt.stop_timeout, self.period)
        self.sequence = StopSequence(self.rt.torque_off_cycles, stop_cycles)
        capacity = self.duration_cycles + self.rt.torque_off_cycles + 2 * stop_cycles + 16
        self.stats = CycleStats(capacity)
        self.hb_period = bus.heartbeat_producer_ms / 1000.0
        self._hb_msg = heartbeat_message(bus.controller_node_id, NmtState.OPERATIONAL)
        self._frames: list[tuple[can.Message, str]] = []
        self._t_tpdos_in = -1  # monotonic ns when the last TPDO of this cycle came in; -1 = not all came
        self._t = 0.0
        self.state = JointState(math.nan, math.nan, math.nan, math.nan)
        self.drive_state: State | None = None
        self.tau = 0.0
        self.tau_raw = 0.0
        self.stop_reason = "end"
        self.cycle = 0
        self._comms_lost = False
        self._prev: JointState | None = None
        self._prev_cycle = 0
        self._glitch_run = 0
        self.glitches = 0
        self._dry_kinds: set[str] = set()
        self.max_step = self.rt.max_angle_step
        self._poll_tpdos = self.rt.scheduling.poll_tpdos and not lockstep  # lockstep waits are not deadlines

    # --- taps and logging --------------------------------------------------------------------------------

    def frame_tap(self, msg: can.Message, direction: str) -> None:
        """Transport tap: keep a reference only; the loop turns it into a record after the RPDO."""
        self._frames.append((msg, direction))

    def _on_truth(self, t: Truth) -> None:
        if self._log is not None:
            self._log(
                topics.EMULATOR_TRUTH,
                self._t,
                {
                    "theta_p": t.theta_p,
                    "theta_a": t.theta_a,
                    "omega_p": t.omega_p,
                    "omega_a": t.omega_a,
                    "tau_applied": t.tau,
                },
            )

    def _flush_records(self, t: float, jitter: float, latency: float, miss: bool) -> None:
        log = self._log
        frames, self._frames = self._frames, []
        for event in self.safety.drain():
            if log is not None:
                log(
                    topics.SAFETY_EVENTS,
                    t,
                    {"kind": event.kind, "reason": event.reason, "cycle": event.cycle, "trip": event.trip},
                )
        if log is None:
            return
        s = self.state
        log(topics.STATE, t, {"theta_p": s.theta_p, "theta_a": s.theta_a, "omega_p": s.omega_p, "omega_a": s.omega_a})
        log(topics.COMMAND, t, {"tau_a": self.tau, "tau_raw": self.tau_raw})
        log(
            topics.LOOP_TIMING,
            t,
            {"cycle": self.cycle, "wakeup_jitter": jitter, "sync_to_rpdo": latency, "deadline_miss": miss},
        )
        fb = self.router.fb
        log(
            topics.DRIVE_STATUS,
            t,
            {
                "statusword": fb.statusword,
                "state": _state_name(self.drive_state),
                "mode_display": fb.mode_display,
                "torque_actual": self.torque_scale.to_newton_metre(fb.torque_actual),
                "emcy_code": fb.last_emcy,
            },
        )
        virtual = getattr(self.controller, "last_virtual", None)
        if virtual is not None:
            log(
                topics.COM,
                t,
                {
                    "theta_s": virtual.theta_s,
                    "r_s": virtual.r_s,
                    "omega_s": virtual.omega_s,
                    "r_dot": virtual.r_dot,
                    "T_s": virtual.T_s,
                    "R_s": virtual.R_s,
                },
            )
        self._log_frames(t, frames)

    def flush_frames(self, t: float) -> None:
        """Log the frames the tap has collected so far (used when boot fails before any cycle)."""
        frames, self._frames = self._frames, []
        self._log_frames(t, frames)

    def _log_frames(self, t: float, frames: list[tuple[can.Message, str]]) -> None:
        log = self._log
        if log is not None and self.rt.log_frames:
            for msg, direction in frames:
                log(
                    topics.CAN_FRAMES,
                    t,
                    {
                        "arbitration_id": msg.arbitration_id,
                        "is_extended": msg.is_extended_id,
                        "dlc": msg.dlc,
                        "data": bytes(msg.data).hex(),
                        "direction": direction,
                        "bus_time": msg.timestamp,
                    },
                )

    # --- the cycle ---------------------------------------------------------------------------------------

    @staticmethod
    def _now_s(wall_ns: int) -> float:
        """Time for heartbeats (produced and consumed): the wall clock in both pacings, because the
        nodes' heartbeat producers and consumers run on the wall clock even in lockstep."""
        return wall_ns / 1e9

    def _receive_tpdos(self, t_sync: int) -> None:
        transport, router, tpdo = self.transport, self.router, self.tpdo
        gap_ns = 0
        if self.lockstep:
            gap_ns = round(self.rt.lockstep_tpdo_gap * 1e9)
            # Once the feedback is known to be gone, a stopping loop must not wait a second per cycle.
            first = gap_ns if self._comms_lost else round(self.rt.lockstep_tpdo_wait * 1e9)
            deadline = time.monotonic_ns() + first
        else:
            deadline = t_sync + round(self.rt.tpdo_wait * self.period_ns)
        now_s = self._now_s(t_sync)
        last_in = -1
        poll = self._poll_tpdos
        while not tpdo.all_fresh():
            left = deadline - time.monotonic_ns()
            if left <= 0:
                break
            msg = transport.recv(0.0 if poll else left / 1e9)
            if msg is None:
                if poll:
                    continue
                break
            t_in = time.monotonic_ns()
            if router.handle(msg, self.cycle, now_s):
                last_in = t_in
                if gap_ns:
                    deadline = min(deadline, t_in + gap_ns)
        self._t_tpdos_in = last_in if tpdo.all_fresh() else -1

    def _drain(self, now_s: float) -> None:
        """Frames that arrived since the last cycle closed: heartbeats, EMCY, and late TPDOs (counted, unused)."""
        while True:
            msg = self.transport.recv(0.0)
            if msg is None:
                return
            self.router.handle(msg, self.cycle, now_s, stale=True)

    def _plausible(self, new: JointState, cycle: int) -> bool:
        """Reject a sample whose angle jumped further than its rate explains (an encoder glitch)."""
        prev = self._prev
        if prev is None:
            return True
        # Judge against the last *accepted* sample over the time since it, not one period: after a
        # missed TPDO or a rejected sample, a fast-moving link is legitimately further away, and a
        # one-period test would reject every later sample while the last torque is held unchecked.
        gap = max(1, cycle - self._prev_cycle)
        T = gap * self.period
        limit = self.max_step * gap
        jump_p = abs(new.theta_p - prev.theta_p - 0.5 * (new.omega_p + prev.omega_p) * T)
        jump_a = abs(new.theta_a - prev.theta_a - 0.5 * (new.omega_a + prev.omega_a) * T)
        if jump_p <= limit and jump_a <= limit:
            self._glitch_run = 0
            return True
        self.glitches += 1
        self._glitch_run += 1
        joint = "θ_p" if jump_p > limit else "θ_a"
        span = "one cycle" if gap == 1 else f"{gap} cycles"
        reason = f"{joint} jumped {max(jump_p, jump_a):.3f} rad in {span}; sample not used"
        trip = self._glitch_run >= self.rt.tpdo_timeout_cycles
        self.safety.add(SafetyEvent("encoder_glitch", reason, cycle, trip=trip))
        return False

    def _update_state(self, fresh: bool, cycle: int) -> bool:
        """Decode this cycle's feedback; False when the controller must not use it (missing or implausible)."""
        fb = self.router.fb
        pos_p = fb.pos_p - 0x100000000 if fb.pos_p & 0x80000000 else fb.pos_p  # 0x6004 is u32 on the bus
        measured = self.converter.state(pos_p, fb.vel_p, fb.pos_a, fb.vel_a)
        if fresh:
            if self._plausible(measured, cycle):
                self.state = self._prev = measured
                self._prev_cycle = cycle
            else:
                fresh = False
        if fb.statusword is None:
            self.drive_state = None
            return False
        try:
            self.drive_state = decode_statusword(fb.statusword)
        except ValueError:
            self.drive_state = None
        return fresh

    def _run_phase(self, cycle: int, fresh: bool) -> float:
        """The RUN phase's torque for this cycle; may trip the stop."""
        log = self.safety
        if self.drive_state is not State.OPERATION_ENABLED and self.router.fb.statusword is not None and fresh:
            sw = self.router.fb.statusword
            reason = f"drive left operation_enabled: {_state_name(self.drive_state)} (statusword 0x{sw:04X})"
            log.add(SafetyEvent("drive_fault", reason, cycle, trip=True))
            return 0.0
        if not fresh:
            # Missing feedback this cycle: hold the last command (a dropped sample), until TpdoWatch trips.
            return self.tau
        if self.dry_run:
            # Commissioning moves the links by hand: report each kind of violation once, never stop.
            scratch = SafetyLog()
            self.envelope.check(self.state, cycle, scratch, trip=False)
            for event in scratch.events:
                if event.kind not in self._dry_kinds:
                    self._dry_kinds.add(event.kind)
                    log.add(event)
        elif not self.envelope.check(self.state, cycle, log):
            return 0.0
        t = (cycle - self._run_start) * self.period
        self.tau_raw = self.controller.torque(self.state, t)
        tau = self.guard.apply(self.tau_raw, cycle, log)
        return 0.0 if self.dry_run else tau

    def run(self) -> LoopResult:
        transport, period_ns = self.transport, self.period_ns
        stats, seq, stop = self.stats, self.sequence, self.stop
        spin_ns = round(self.rt.scheduling.spin * 1e9)
        self.controller.reset()
        self._run_start = 0
        t0 = time.monotonic_ns() + period_ns
        self.heartbeat.start(self._now_s(t0))
        next_hb = 0.0
        k = 0  # slot index on the deadline grid (wall clock); can run ahead of self.cycle after overruns
        peak = 0.0
        while seq.phase is not Phase.DONE:
            cycle = self.cycle
            if self.lockstep:
                wake = deadline = time.monotonic_ns()
            else:
                deadline = t0 + k * period_ns
                sleep_until(deadline, spin_ns)
                wake = time.monotonic_ns()
                late_slots = (wake - deadline) // period_ns
                if late_slots > 0:
                    # Overran whole periods: resynchronise on the grid, each lost slot is a miss.
                    for _ in range(late_slots):
                        stats.record(period_ns, 0, True)
                    k += late_slots
                    deadline += late_slots * period_ns
            jitter_ns = wake - deadline
            now_s = self._now_s(wake)
            self._drain(now_s)
            sync = sync_message(self.sync_counter.next())
            # Timed from the call, not its return: the frame leaves inside the call, and the return
            # can come late (another thread may take the GIL meanwhile), which would flatter the latency.
            t_sync = time.monotonic_ns()
            transport.send(sync)
            self._receive_tpdos(t_sync)
            fresh = self.tpdo.end_cycle(cycle, self.safety)
            # Without feedback nothing can be confirmed: stop waiting for it, and stop at the shortest.
            self._comms_lost = self.tpdo.lost()
            self.heartbeat.check(now_s, cycle, self.safety)
            usable = self._update_state(fresh, cycle)

            if seq.phase is Phase.RUN:
                tau = self._run_phase(cycle, usable)
                reason = self._stop_reason(cycle)
                if reason is not None:
                    self.stop_reason = reason
                    seq.begin(cycle, self.drive_state, stop.urgent or self._comms_lost)
                    self.safety.add(SafetyEvent("torque_off", f"stopping ({reason}): torque to 0", cycle))
                    cw, tau = seq.step(cycle, self.drive_state, stop.urgent or self._comms_lost)
                else:
                    cw = CW_ENABLE
            else:
                previous = seq.phase
                cw, tau = seq.step(cycle, self.drive_state, stop.urgent or self._comms_lost)
                if seq.phase is Phase.DISABLE and previous is not Phase.DISABLE:
                    self.safety.add(SafetyEvent("quick_stop", f"drive {_state_name(self.drive_state)}", cycle))
            self.tau = tau
            msg, _ = self.rpdo.message(cw, tau)
            transport.send(msg)
            t_rpdo = time.monotonic_ns()

            latency_ns = t_rpdo - t_sync
            miss = (not self.lockstep) and t_rpdo > deadline + period_ns
            host_ns = t_rpdo - self._t_tpdos_in if self._t_tpdos_in >= 0 else -1
            stats.record(jitter_ns, latency_ns, miss, host_ns)
            if miss and stats.consecutive_misses == self.rt.max_consecutive_misses:
                self.safety.add(
                    SafetyEvent(
                        "deadline_miss", f"{stats.consecutive_misses} consecutive deadline misses", cycle, trip=True
                    )
                )
            peak = max(peak, abs(tau))
            if self.hb_period > 0 and now_s >= next_hb:
                transport.send(self._hb_msg)
                next_hb = now_s + self.hb_period
            self._t = cycle * self.period
            self._flush_records(self._t, jitter_ns / 1e9, latency_ns / 1e9, miss)
            if self.status is not None and self.status.due():
                self.status.show(
                    format_status(
                        self._t,
                        seq.phase.value if not self.dry_run else "dry-run",
                        _state_name(self.drive_state),
                        self.state.theta_p,
                        self.state.theta_a,
                        self.tau if not self.dry_run else self.tau_raw,
                        jitter_ns / 1e9,
                        stats.misses,
                        sum(self.tpdo.missing.values()),
                    )
                )
            self.cycle += 1
            k += 1
        if self.status is not None:
            self.status.finish()
        names = self.tpdo.nodes
        return LoopResult(
            cycles=self.cycle,
            run_cycles=seq.history[0][1] if seq.history else self.cycle,
            stop_reason=self.stop_reason,
            trip=self.safety.trip,
            stats=stats,
            missing_tpdos={names[c]: n for c, n in self.tpdo.missing.items()},
            late_tpdos={names[c]: n for c, n in self.tpdo.late.items()},
            bad_frames=self.router.bad_frames,
            clamped_cycles=self.guard.clamped_cycles,
            peak_torque=peak,
            final_drive_state=_state_name(self.drive_state),
            phases=[(p.value, c) for p, c in seq.history],
            events=list(self.safety.events),
        )

    def _stop_reason(self, cycle: int) -> str | None:
        trip = self.safety.trip
        if trip is not None:
            return trip.kind
        if self.stop.requested:
            self.safety.add(SafetyEvent("signal", self.stop.reason or "stop requested", cycle))
            return "signal"
        if cycle >= self.duration_cycles:
            return "end"
        return None
