"""The cyclic loop: SYNC → TPDOs → counts to rad → controller → safety → RPDO, on absolute deadlines.

The loop only wires four parts together, one cycle at a time:

* the ``Pacer`` (``runtime/pacer.py``, ``runtime/kernel_sync.py``) yields the slot: it sleeps to the
  deadline ``t0 + k·T`` (wall clock), or starts at once (lockstep), or waits for the kernel's SYNC;
  it drains the frames that came since the last cycle and gets this slot's SYNC on the bus;
* the ``FeedbackSampler`` (``runtime/sampler.py``) waits at most ``tpdo_wait·T`` for the TPDOs of
  this SYNC, routes them and checks plausibility: one ``Sample``;
* the ``CyclePolicy`` (``runtime/policy.py``), pure of bus and clock, turns (sample, phase) into
  (controlword, torque, events): envelope, controller, clamp, torque tracking, the stop sequence;
* the RPDO goes out (the drive applies it at the next SYNC: one cycle of delay, as CiA-402
  synchronous PDOs define it); then the statistics, the heartbeat, and the ``Reporter``
  (``runtime/report.py``) with everything that is only for the record (recorder, ``--live`` view,
  status line), so none of that adds to SYNC→RPDO latency.

A cycle whose RPDO leaves after the next deadline is a miss; a loop that wakes more than a whole
period late skips the lost slots (each counted as a miss, with its true lateness and no latency
sample) instead of bursting SYNCs, and a stall of ``max_consecutive_misses`` slots or more stops
the run like as many single misses. In lockstep there are no deadlines: with the emulator in
lockstep the trajectory is deterministic.

Run-time checks beside the envelope: the drive's measured torque against the commanded one
(``TorqueTracking``), and SDO writes by any other client to an object the boot configured
(``SdoGuard``; the loop itself sends no SDO).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import can

from acrobot_hil.bus import Transport, TransportError
from acrobot_hil.bus.meter import BusMeter
from acrobot_hil.cia import NmtState, Obj, heartbeat_message
from acrobot_hil.cia.cob import Function, cob_id
from acrobot_hil.cia.sync import SyncCounter
from acrobot_hil.command import RpdoEncoder, TorqueScale
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control.base import Controller
from acrobot_hil.runtime.boot import configuration
from acrobot_hil.runtime.kernel_sync import KernelSyncPacer, kernel_sync_support
from acrobot_hil.runtime.layout import BusLayout
from acrobot_hil.runtime.pacer import LockstepPacer, LoopClock, MonotonicClock, Pacer, Slot, WallPacer, wall_s
from acrobot_hil.runtime.policy import CyclePolicy, state_name
from acrobot_hil.runtime.report import LogFn, Reporter, run_topics
from acrobot_hil.runtime.sampler import FeedbackSampler, joint_converter
from acrobot_hil.runtime.signals import StopRequest
from acrobot_hil.runtime.stats import CycleStats
from acrobot_hil.runtime.status import StatusLine, format_status
from acrobot_hil.runtime.stop import CW_DISABLE, Phase
from acrobot_hil.safety import SafetyEvent, SafetyLog, SdoGuard

__all__ = ["CyclicLoop", "LoopClock", "LoopResult", "joint_converter", "run_topics", "sdo_guard"]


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
        self.runtime = runtime = cfg.runtime
        self.lockstep, self.stop, self.dry_run, self.status = lockstep, stop, dry_run, status
        bus = cfg.bus
        self.period = bus.cycle_period
        self.period_ns = round(self.period * 1e9)
        self.safety = SafetyLog()
        self.reporter = Reporter(cfg, controller, self.safety, log, declared)
        self.sampler = FeedbackSampler(
            cfg, layout, transport, self.safety, sdo_guard(layout), self.reporter.on_truth, self.clock.now_ns, lockstep
        )
        self.policy = CyclePolicy(cfg, layout, controller, self.safety, stop, dry_run=dry_run)
        self.rpdo = RpdoEncoder(layout.drive_rpdo1.cob_id, layout.drive_rpdo1.map, TorqueScale(bus.rated_torque))
        self.sync_counter = SyncCounter(bus.sync_counter_overflow)
        stop_cycles = self.policy.stop_cycles
        self.stats = CycleStats(self.policy.duration_cycles + runtime.torque_off_cycles + 2 * stop_cycles + 16)
        self.hb_period = bus.heartbeat_producer_ms / 1000.0
        self._hb_msg = heartbeat_message(bus.controller_node_id, NmtState.OPERATIONAL)
        self._misses_tripped = False
        self.cycle = 0
        self.pacer_kind = ""  # which Pacer ran (WallPacer, LockstepPacer, KernelSyncPacer), once run() started
        self.meter = BusMeter(bus.bitrate, self.period)  # bits on the wire per cycle, counted after the RPDO

    # --- what the service and the tests use ------------------------------------------------------------

    def frame_tap(self, msg: can.Message, direction: str) -> None:
        self.reporter.frame_tap(msg, direction)

    def flush_frames(self, t: float) -> None:
        """Log the frames the tap has collected so far (used when boot fails before any cycle)."""
        self.reporter.flush_frames(t)

    def make_pacer(self) -> Pacer:
        """Lockstep; else kernel-timed SYNC where ``bus.sync_source`` asks for it and the bus has it; else
        user-space SYNC on the wall clock. Raises ``TransportError`` (one line) for kernel on a bus without it."""
        bus = self.cfg.bus
        if self.lockstep:
            return LockstepPacer(self.transport, self.sync_counter, self.clock, self.period_ns)
        if bus.sync_source != "user":
            start = kernel_sync_support(self.transport)
            if start is not None:
                # Without SYNC the run cannot go on; a stall of the host only queues SYNCs, so this is generous.
                timeout = max(2.0, 50 * self.period)
                return KernelSyncPacer(
                    self.transport, start, bus.sync_counter_overflow, self.clock, self.period_ns, timeout
                )
            if bus.sync_source == "kernel":
                raise TransportError(
                    f"bus.sync_source kernel: interface {bus.interface!r} has no kernel-timed periodic send "
                    "(CAN_BCM, socketcan only); use auto or user"
                )
        spin_ns = round(self.runtime.scheduling.spin * 1e9)
        return WallPacer(self.transport, self.sync_counter, self.clock, self.period_ns, spin_ns)

    # --- the pacer's hooks (SlotHooks) ------------------------------------------------------------------

    def begin(self, slot: Slot) -> None:
        if slot.lost:
            self.stats.record_lost(slot.lost_lateness_ns, slot.lost, self.period_ns)
            # A stall counts as many misses as slots it lost: it may reach the limit by itself.
            self._check_misses(self.cycle)

    def drain(self, now_s: float) -> None:
        self.sampler.drain(now_s)

    def stale(self, msg: can.Message, now_s: float) -> None:
        self.sampler.router.handle(msg, self.cycle, now_s, stale=True)

    # --- the cycle ---------------------------------------------------------------------------------------

    def run(self) -> LoopResult:
        pacer = self.make_pacer()
        self.pacer_kind = type(pacer).__name__
        try:
            return self._run(pacer)
        finally:
            pacer.close()  # a kernel SYNC task must never outlive the loop, however it ends

    def _run(self, pacer: Pacer) -> LoopResult:
        transport, period_ns, period = self.transport, self.period_ns, self.period
        stats, sampler, policy, reporter = self.stats, self.sampler, self.policy, self.reporter
        seq, mono_ns, lockstep = policy.sequence, self.clock.now_ns, self.lockstep
        done = Phase.DONE  # read once: an enum member's look-up costs ~0.2 µs
        # One RPDO frame, refilled in place each cycle: no can.Message built per cycle. Safe to reuse: the
        # buses copy or pack a frame inside send, and the taps' references are used up within the cycle.
        rpdo_msg = self.rpdo.message(CW_DISABLE, 0.0)[0]
        rpdo_msg.data = bytearray(rpdo_msg.data)
        payload_into, to_permille = self.rpdo.payload_into, self.rpdo.scale.to_permille
        rpdo_data = rpdo_msg.data
        # Only where ``send`` is the base class's (send, then taps) may the loop run its halves apart.
        split_send = type(transport).send is Transport.send
        self.controller.reset()
        transport.add_tap(self.meter.tap)  # from the first cycle on: the boot's frames are not a cycle's
        sampler.heartbeat.start(wall_s(pacer.start()))
        next_hb = 0.0
        peak = 0.0
        while seq.phase is not done:
            cycle = self.cycle
            sampler.cycle = cycle
            slot = pacer.next_slot(self)
            now_s = wall_s(slot.wake_ns)
            sample = sampler.read(slot.sync_ns, now_s, slot.k * period)
            decision = policy.step(sample)
            tau = decision.torque
            payload_into(rpdo_data, decision.controlword, to_permille(tau))  # in place: no bytes per cycle
            # ``Transport.send`` in its two halves: the frame leaves, the time is taken, and only then the taps
            # (wire meter, raw-frame record) see it; they are bookkeeping, not part of getting the RPDO out.
            if split_send:
                transport._send(rpdo_msg)
                t_rpdo = mono_ns()
                if transport._taps:
                    transport._run_taps(rpdo_msg, "tx")
            else:
                transport.send(rpdo_msg)
                t_rpdo = mono_ns()
            # Everything below waits until the RPDO is out.
            policy.after_rpdo(sample, tau)
            sampler.after_rpdo(now_s)
            jitter_ns = slot.jitter_ns
            latency_ns = t_rpdo - slot.sync_ns
            deadline = slot.deadline_ns
            miss = (not lockstep) and t_rpdo > deadline + period_ns
            t_in = sampler.t_tpdos_in
            stats.record(jitter_ns, latency_ns, miss, t_rpdo - t_in if t_in >= 0 else -1)
            if miss:
                self._check_misses(cycle)
            peak = max(peak, abs(tau))
            if self.hb_period > 0 and now_s >= next_hb:
                transport.send(self._hb_msg)
                next_hb = now_s + self.hb_period
            wire_bits = self.meter.take()
            stats.record_wire(wire_bits)
            reporter.wire = self.meter.fields(wire_bits)
            t = cycle * period
            reporter.cycle(t, sample, decision, sampler.fb, jitter_ns / 1e9, latency_ns / 1e9, miss)
            if self.status is not None and self.status.due():
                self._show_status(t, jitter_ns)
            self.cycle += 1
        if self.status is not None:
            self.status.finish()
        return self._result(peak)

    def _show_status(self, t: float, jitter_ns: int) -> None:
        assert self.status is not None
        d, s = self.policy.decision, self.sampler.sample
        self.status.show(
            format_status(
                t,
                self.policy.phase.value if not self.dry_run else "dry-run",
                state_name(s.drive_state),
                s.state.theta_p,
                s.state.theta_a,
                d.torque if not self.dry_run else d.torque_raw,
                jitter_ns / 1e9,
                self.stats.misses,
                sum(self.sampler.tpdo.missing.values()),
            )
        )

    def _result(self, peak: float) -> LoopResult:
        seq, tpdo = self.policy.sequence, self.sampler.tpdo
        names = tpdo.nodes
        return LoopResult(
            cycles=self.cycle,
            run_cycles=seq.history[0][1] if seq.history else self.cycle,
            stop_reason=self.policy.stop_reason,
            trip=self.safety.trip,
            stats=self.stats,
            missing_tpdos={names[c]: n for c, n in tpdo.missing.items()},
            late_tpdos={names[c]: n for c, n in tpdo.late.items()},
            bad_frames=self.sampler.router.bad_frames,
            clamped_cycles=self.policy.guard.clamped_cycles,
            peak_torque=peak,
            final_drive_state=state_name(self.sampler.sample.drive_state),
            phases=[(p.value, c) for p, c in seq.history],
            events=list(self.safety.events),
        )

    def _check_misses(self, cycle: int) -> None:
        """Trip once when the consecutive misses reach the limit; ``>=``, since one stall adds many."""
        stats = self.stats
        if self._misses_tripped or stats.consecutive_misses < self.runtime.max_consecutive_misses:
            return
        self._misses_tripped = True
        lost = f", {stats.lost} lost slots so far" if stats.lost else ""
        limit = self.runtime.max_consecutive_misses
        reason = f"{stats.consecutive_misses} consecutive deadline misses (limit {limit}{lost})"
        self.safety.add(SafetyEvent("deadline_miss", reason, cycle, trip=True))
