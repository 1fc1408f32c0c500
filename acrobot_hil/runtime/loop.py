"""The cyclic loop: SYNC → TPDOs → counts to rad → controller → safety → RPDO, on absolute deadlines.

Timing (wall clock): cycle k's deadline is ``t0 + k·T`` on the monotonic clock.
The loop sleeps to it, sends SYNC, waits at most ``tpdo_wait·T`` for the TPDOs
of this SYNC, computes and sends the RPDO (which the drive applies at the next
SYNC: one cycle of delay, as CiA-402 synchronous PDOs define it). A cycle whose
RPDO leaves after the next deadline is a miss; a loop that wakes more than a
whole period late skips the lost slots (each counted as a miss, with its true
lateness and no latency sample) instead of bursting SYNCs, and a stall of
``max_consecutive_misses`` slots or more stops the run like as many single
misses. In lockstep the loop does not sleep: it starts the next cycle as soon
as the previous one is done, which with the emulator in lockstep gives a
deterministic trajectory.

Run-time checks beside the envelope: the drive's measured torque against the
commanded one (``TorqueTracking``), and SDO writes by any other client to an
object the boot configured (``SdoGuard``; the loop itself sends no SDO).

Everything that is only for the record (recorder, ``--live`` view, status line) happens
after the RPDO is out, so it adds nothing to SYNC→RPDO latency.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import can

from acrobot_hil.bus import Transport
from acrobot_hil.canopen import NmtState, Obj, State, decode_statusword, heartbeat_message, sync_message
from acrobot_hil.canopen.cob import Function, cob_id
from acrobot_hil.canopen.sync import SyncCounter
from acrobot_hil.command import RpdoEncoder, TorqueScale
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control.base import Controller
from acrobot_hil.dynamics import AcrobotModel, JointState, com_state
from acrobot_hil.estimation.report import estimate_messages, estimate_sources, has_estimates
from acrobot_hil.joint import JointConverter, JointScale
from acrobot_hil.recorder import topics
from acrobot_hil.runtime.boot import configuration
from acrobot_hil.runtime.feedback import FrameRouter, Truth
from acrobot_hil.runtime.layout import BusLayout
from acrobot_hil.runtime.scheduling import sleep_until
from acrobot_hil.runtime.signals import StopRequest
from acrobot_hil.runtime.stats import CycleStats
from acrobot_hil.runtime.status import StatusLine, format_status
from acrobot_hil.runtime.stop import CW_ENABLE, Phase, StopSequence
from acrobot_hil.safety import (
    Envelope,
    HeartbeatWatch,
    SafetyEvent,
    SafetyLog,
    SdoGuard,
    TorqueGuard,
    TorqueTracking,
    TpdoWatch,
)

LogFn = Callable[[str, float, dict[str, Any]], None]


class LoopClock(Protocol):
    """Where the loop takes its time from: the monotonic clock, or a test's clock that injects a stall."""

    def now_ns(self) -> int: ...
    def sleep_until(self, deadline_ns: int, spin_ns: int) -> None: ...


class MonotonicClock:
    def now_ns(self) -> int:
        return time.monotonic_ns()

    def sleep_until(self, deadline_ns: int, spin_ns: int) -> None:
        sleep_until(deadline_ns, spin_ns)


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


def sdo_guard(layout: BusLayout) -> SdoGuard:
    """The foreign-write guard: each node's SDO server and the objects the boot wrote on it (the
    configuration pass and the CiA-402 walk's controlword)."""
    guarded: dict[int, set[int]] = {n: set() for n in layout.nodes}
    for w in configuration(layout):
        guarded.setdefault(w.node_id, set()).add(w.index)
    guarded.setdefault(layout.bus.drive_node_id, set()).add(Obj.CONTROLWORD)
    return SdoGuard(
        servers={cob_id(Function.SDO_RX, n): n for n in layout.nodes},
        guarded={n: frozenset(ix) for n, ix in guarded.items()},
        names=dict(layout.nodes),
    )


def run_topics(cfg: AcrobotConfig, controller: Controller, builtin: bool) -> tuple[str, ...]:
    """What ``CyclicLoop`` (and the service around it) writes in a run that boots: declare exactly these.

    /acrobot/disturbance is not among them: its schema is the Cartesian tip force (N) that ``sim`` applies,
    and no stage of a run estimates that; the joint-torque disturbance estimates (N·m) of the Kalman stage
    and of the MPC's observer are on /acrobot/estimate. /emulator/truth: the built-in emulator hands it
    over in process; on a named bus only an emulator that sends truth frames (``emulator.truth_frames``,
    which a real rig's config sets false) provides it."""
    names = [
        topics.STATE,
        topics.COMMAND,
        topics.COM,
        topics.LOOP_TIMING,
        topics.DRIVE_STATUS,
        topics.SAFETY_EVENTS,
    ]
    if cfg.runtime.log_frames:
        names.append(topics.CAN_FRAMES)
    if builtin or cfg.emulator.truth_frames:
        names.append(topics.EMULATOR_TRUTH)
    if has_estimates(controller):
        names.append(topics.ESTIMATE)
    return topics.declared(names)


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
        clock: LoopClock | None = None,
        declared: tuple[str, ...] | None = None,
    ) -> None:
        self.cfg, self.layout, self.transport, self.controller = cfg, layout, transport, controller
        self.clock = clock or MonotonicClock()
        self._mono_ns = self.clock.now_ns
        self.rt = cfg.runtime
        self.lockstep, self.stop, self.dry_run = lockstep, stop, dry_run
        self._log = log
        # The CoM is the host's view: the controller's model on the measured state (the law's own, if it has one).
        self._com_model = AcrobotModel.from_params(cfg.controller_model)
        self._kalman, self._observer = estimate_sources(controller)
        self._law: Any = self._kalman.inner if self._kalman is not None else controller
        # A truth frame from an emulator the log did not declare is not logged (it must not raise in the loop).
        self._log_truth = declared is None or topics.EMULATOR_TRUTH in declared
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
        self.sdo_guard = sdo_guard(layout)
        self.router = FrameRouter(
            layout, self.tpdo, self.heartbeat, self.safety, on_truth=self._on_truth, sdo_guard=self.sdo_guard
        )
        self.converter = joint_converter(cfg)
        self.rpdo = RpdoEncoder(layout.drive_rpdo1.cob_id, layout.drive_rpdo1.map, TorqueScale(bus.rated_torque))
        self.torque_scale = self.rpdo.scale
        self.tracking, self._torque_sentinels = self._torque_tracking()
        self._misses_tripped = False
        self.sync_counter = SyncCounter(bus.sync_counter_overflow)
        stop_cycles = StopSequence.cycles_for(self.rt.stop_timeout, self.period)
        self.sequence = StopSequence(self.rt.torque_off_cycles, stop_cycles)
        capacity = self.duration_cycles + self.rt.torque_off_cycles + 2 * stop_cycles + 16
        self.stats = CycleStats(capacity)
        self.hb_period = bus.heartbeat_producer_ms / 1000.0
        self._hb_msg = heartbeat_message(bus.controller_node_id, NmtState.OPERATIONAL)
        self._frames: list[tuple[can.Message, str, float]] = []  # frame, direction, bus time (s)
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
        """Transport tap: keep a reference only; the loop turns it into a record after the RPDO.

        One bus clock for both directions: a received frame has the bus's receive timestamp (UNIX time on
        SocketCAN and the virtual bus); a sent one is stamped here, right after the send, on the same clock
        (its own ``timestamp`` is 0, and a reused message object must not carry a later send's time)."""
        self._frames.append((msg, direction, time.time() if direction == "tx" else msg.timestamp))

    def _on_truth(self, t: Truth) -> None:
        if self._log is not None and self._log_truth:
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
        # Every law: the CoM of the measured state; T_s, R_s only where the law has virtual inputs (Kapitza).
        c = com_state(self._com_model, s.theta_p, s.theta_a, s.omega_p, s.omega_a)
        virtual = getattr(self._law, "last_virtual", None)
        t_s, r_s = (virtual.T_s, virtual.R_s) if virtual is not None else (None, None)
        log(
            topics.COM,
            t,
            {"theta_s": c.theta_s, "r_s": c.r_s, "omega_s": c.omega_s, "r_dot": c.r_dot, "T_s": t_s, "R_s": r_s},
        )
        for msg in estimate_messages(self._kalman, self._observer):
            log(topics.ESTIMATE, t, msg)
        self._log_frames(t, frames)

    def flush_frames(self, t: float) -> None:
        """Log the frames the tap has collected so far (used when boot fails before any cycle)."""
        frames, self._frames = self._frames, []
        self._log_frames(t, frames)

    def _log_frames(self, t: float, frames: list[tuple[can.Message, str, float]]) -> None:
        log = self._log
        if log is not None and self.rt.log_frames:
            for msg, direction, bus_time in frames:
                log(
                    topics.CAN_FRAMES,
                    t,
                    {
                        "arbitration_id": msg.arbitration_id,
                        "is_extended": msg.is_extended_id,
                        "dlc": msg.dlc,
                        "data": bytes(msg.data).hex(),
                        "direction": direction,
                        "bus_time": bus_time,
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
            deadline = self._mono_ns() + first
        else:
            deadline = t_sync + round(self.rt.tpdo_wait * self.period_ns)
        now_s = self._now_s(t_sync)
        last_in = -1
        poll = self._poll_tpdos
        while not tpdo.all_fresh():
            left = deadline - self._mono_ns()
            if left <= 0:
                break
            msg = transport.recv(0.0 if poll else left / 1e9)
            if msg is None:
                if poll:
                    continue
                break
            t_in = self._mono_ns()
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
        clock, mono_ns = self.clock, self._mono_ns
        t0 = mono_ns() + period_ns
        self.heartbeat.start(self._now_s(t0))
        next_hb = 0.0
        k = 0  # slot index on the deadline grid (wall clock); can run ahead of self.cycle after overruns
        peak = 0.0
        while seq.phase is not Phase.DONE:
            cycle = self.cycle
            if self.lockstep:
                wake = deadline = mono_ns()
            else:
                deadline = t0 + k * period_ns
                clock.sleep_until(deadline, spin_ns)
                wake = mono_ns()
                late_slots = (wake - deadline) // period_ns
                if late_slots > 0:
                    # Overran whole periods: resynchronise on the grid. Each lost slot is a miss with
                    # its own lateness (slot j's deadline was j periods after the first one's).
                    stats.record_lost(wake - deadline, late_slots, period_ns)
                    k += late_slots
                    deadline += late_slots * period_ns
                    # A stall counts as many misses as slots it lost: it may reach the limit by itself.
                    self._check_misses(cycle)
            jitter_ns = wake - deadline
            now_s = self._now_s(wake)
            self._drain(now_s)
            sync = sync_message(self.sync_counter.next())
            # Timed from the call, not its return: the frame leaves inside the call, and the return
            # can come late (another thread may take the GIL meanwhile), which would flatter the latency.
            t_sync = mono_ns()
            transport.send(sync)
            self._receive_tpdos(t_sync)
            fresh = self.tpdo.end_cycle(cycle, self.safety)
            # Without feedback nothing can be confirmed: stop waiting for it, and stop at the shortest.
            self._comms_lost = self.tpdo.lost()
            self.heartbeat.check(now_s, cycle, self.safety)
            usable = self._update_state(fresh, cycle)
            # Only a drive in Operation enabled is expected to deliver the command (else drive_fault trips).
            if (
                self.tracking is not None
                and fresh
                and seq.phase is Phase.RUN
                and self.drive_state is State.OPERATION_ENABLED
            ):
                raw = self.router.fb.torque_actual
                measured = self.torque_scale.to_newton_metre(raw)
                saturated = raw in self._torque_sentinels
                self.tracking.check(measured, k * self.period, cycle, self.safety, saturated=saturated)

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
            t_rpdo = mono_ns()
            if self.tracking is not None:
                self.tracking.commanded(tau)

            latency_ns = t_rpdo - t_sync
            miss = (not self.lockstep) and t_rpdo > deadline + period_ns
            host_ns = t_rpdo - self._t_tpdos_in if self._t_tpdos_in >= 0 else -1
            stats.record(jitter_ns, latency_ns, miss, host_ns)
            if miss:
                self._check_misses(cycle)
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

    def _check_misses(self, cycle: int) -> None:
        """Trip once when the consecutive misses reach the limit; ``>=``, since one stall adds many."""
        stats = self.stats
        if self._misses_tripped or stats.consecutive_misses < self.rt.max_consecutive_misses:
            return
        self._misses_tripped = True
        lost = f", {stats.lost} lost slots so far" if stats.lost else ""
        reason = (
            f"{stats.consecutive_misses} consecutive deadline misses (limit {self.rt.max_consecutive_misses}{lost})"
        )
        self.safety.add(SafetyEvent("deadline_miss", reason, cycle, trip=True))

    def _torque_tracking(self) -> tuple[TorqueTracking | None, frozenset[int]]:
        """The commanded-vs-measured torque monitor, or None where no TPDO maps 0x6077 (nothing to compare)."""
        where = self.layout.locate(Obj.TORQUE_ACTUAL)
        if where is None:
            return None, frozenset()
        pdo, pos = where
        bits = pdo.map.entries[pos].bits
        # A signed field pinned at either end of its range is a saturated (or failed) measurement.
        sentinels = frozenset({-(1 << (bits - 1)), (1 << (bits - 1)) - 1})
        lim, bus = self.cfg.limits, self.cfg.bus
        monitor = TorqueTracking(
            tolerance=lim.torque_tracking_tolerance,
            hold_time=lim.torque_tracking_time,
            lag_cycles=lim.torque_tracking_lag_cycles,
            max_torque=bus.max_torque_permille * bus.rated_torque / 1000.0,
        )
        return monitor, sentinels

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
