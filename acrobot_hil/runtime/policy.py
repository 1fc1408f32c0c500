"""The per-cycle policy: (sample, phase) → (controlword, torque, events), with no bus and no clock.

Everything the loop decides once the feedback is in: whether the drive is still enabled, the
envelope, the controller's torque and its clamp, whether to stop (a trip, a stop request, the end
of the run), and the stop state machine's command while stopping. Inputs are the ``Sample`` and
the stop request; outputs are the ``Decision`` and the events added to the run's ``SafetyLog``
(the same monitors the sampler feeds, so the first trip of a cycle is one ``log.trip``). The
run-time torque-tracking check waits until the RPDO is out (``after_rpdo``). Tests call ``step``
directly with hand-made samples.

The policy keeps state, as the laws and monitors it holds do (the stop sequence's phase, the
clamp count, the last torque held through a dropped sample); it reads no time but the cycle
number and the sample's grid time.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from acrobot_hil.cia import Obj, State
from acrobot_hil.command import TorqueScale
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control.base import Controller
from acrobot_hil.dynamics import AcrobotModel
from acrobot_hil.runtime.layout import BusLayout
from acrobot_hil.runtime.sampler import Sample
from acrobot_hil.runtime.signals import StopRequest
from acrobot_hil.runtime.stop import CW_ENABLE, Phase, StopSequence
from acrobot_hil.safety import Envelope, SafetyEvent, SafetyLog, TorqueGuard, TorqueTracking

_NO_EVENTS: tuple[SafetyEvent, ...] = ()
# Enum members read once: ``Phase.RUN`` is a class-attribute look-up through the enum's metaclass (~0.2 µs
# each on CPython 3.11), and ``step`` runs before every RPDO.
_RUN, _DISABLE, _OP_ENABLED = Phase.RUN, Phase.DISABLE, State.OPERATION_ENABLED


def state_name(s: State | None) -> str:
    return s.value if s is not None else "unknown"


@dataclass(slots=True)
class Decision:
    """This cycle's command. One object, refilled every cycle."""

    controlword: int = CW_ENABLE
    torque: float = 0.0  # what the RPDO carries (N·m)
    torque_raw: float = 0.0  # the law's last output before the clamp (N·m)
    events: tuple[SafetyEvent, ...] | list[SafetyEvent] = _NO_EVENTS  # what this step added to the log


def torque_tracking(cfg: AcrobotConfig, layout: BusLayout) -> tuple[TorqueTracking | None, frozenset[int]]:
    """The commanded-vs-measured torque monitor, or None where no TPDO maps 0x6077 (nothing to compare)."""
    where = layout.locate(Obj.TORQUE_ACTUAL)
    if where is None:
        return None, frozenset()
    pdo, pos = where
    bits = pdo.map.entries[pos].bits
    # A signed field pinned at either end of its range is a saturated (or failed) measurement.
    sentinels = frozenset({-(1 << (bits - 1)), (1 << (bits - 1)) - 1})
    lim, bus = cfg.limits, cfg.bus
    monitor = TorqueTracking(
        tolerance=lim.torque_tracking_tolerance,
        hold_time=lim.torque_tracking_time,
        lag_cycles=lim.torque_tracking_lag_cycles,
        max_torque=bus.max_torque_permille * bus.rated_torque / 1000.0,
    )
    return monitor, sentinels


class CyclePolicy:
    def __init__(
        self,
        cfg: AcrobotConfig,
        layout: BusLayout,
        controller: Controller,
        log: SafetyLog,
        stop: StopRequest,
        *,
        dry_run: bool = False,
    ) -> None:
        runtime, bus = cfg.runtime, cfg.bus
        self.controller, self.log, self.stop, self.dry_run = controller, log, stop, dry_run
        self.period = bus.cycle_period
        self.duration_cycles = round(runtime.duration / self.period)
        self.guard = TorqueGuard(cfg.limits.torque)
        self.envelope = Envelope(cfg.limits, AcrobotModel.from_params(cfg.controller_model))
        self.torque_scale = TorqueScale(bus.rated_torque)
        self.tracking, self._sentinels = torque_tracking(cfg, layout)
        stop_cycles = StopSequence.cycles_for(runtime.stop_timeout, self.period)
        self.stop_cycles = stop_cycles
        self.sequence = StopSequence(runtime.torque_off_cycles, stop_cycles)
        self.stop_reason = "end"  # "end", "signal", or the tripping event's kind
        self._dry_kinds: set[str] = set()
        self._track = False  # this cycle's sample is one the torque-tracking monitor judges
        # What the law defers until the RPDO is out (the Kalman stage's prediction): a bound method, read once.
        self._after_command: Callable[[], None] = controller.after_command
        self.decision = Decision()

    @property
    def phase(self) -> Phase:
        return self.sequence.phase

    def step(self, s: Sample) -> Decision:
        log, seq, d = self.log, self.sequence, self.decision
        n0 = len(log.events)
        cycle = s.cycle
        urgent = self.stop.urgent or s.comms_lost
        # Only a drive in Operation enabled is expected to deliver the command (else drive_fault trips);
        # judged on the phase this cycle began in, checked after the RPDO (``after_rpdo``).
        phase = seq.phase
        self._track = s.fresh and phase is _RUN and s.drive_state is _OP_ENABLED
        if phase is _RUN:
            tau = self._run_phase(s)
            # The common cycle (no trip, no stop request, within the run) asks ``_stop_reason`` nothing.
            stop = self.stop
            if log.trip is None and stop.reason is None and cycle < self.duration_cycles:
                reason = None
            else:
                reason = self._stop_reason(cycle)
            if reason is not None:
                self.stop_reason = reason
                seq.begin(cycle, s.drive_state, urgent)
                log.add(SafetyEvent("torque_off", f"stopping ({reason}): torque to 0", cycle))
                cw, tau = seq.step(cycle, s.drive_state, urgent)
            else:
                cw = CW_ENABLE
        else:
            previous = seq.phase
            cw, tau = seq.step(cycle, s.drive_state, urgent)
            if seq.phase is _DISABLE and previous is not _DISABLE:
                log.add(SafetyEvent("quick_stop", f"drive {state_name(s.drive_state)}", cycle))
        d.controlword, d.torque = cw, tau
        d.events = log.events[n0:] if len(log.events) > n0 else _NO_EVENTS
        return d

    def after_rpdo(self, s: Sample, tau: float) -> None:
        """Once the RPDO is out: the torque-tracking check on this cycle's sample, then the torque just sent
        as what the drive must deliver. A tracking trip found here stops the run from the next cycle on
        (the monitor's hold time is tens of cycles: one more is nothing). First the law's deferred work
        (``after_command``: the estimator's prediction for the next cycle)."""
        self._after_command()
        tracking = self.tracking
        if tracking is None:
            return
        if self._track:
            raw = s.torque_actual
            measured = self.torque_scale.to_newton_metre(raw)
            tracking.check(measured, s.t_grid, s.cycle, self.log, saturated=raw in self._sentinels)
        tracking.commanded(tau)

    def _run_phase(self, s: Sample) -> float:
        """The RUN phase's torque for this cycle; may trip the stop."""
        log, d, cycle = self.log, self.decision, s.cycle
        if s.drive_state is not _OP_ENABLED and s.statusword is not None and s.usable:
            reason = f"drive left operation_enabled: {state_name(s.drive_state)} (statusword 0x{s.statusword:04X})"
            log.add(SafetyEvent("drive_fault", reason, cycle, trip=True))
            return 0.0
        if not s.usable:
            # Missing feedback this cycle: hold the last command (a dropped sample), until TpdoWatch trips.
            return d.torque
        if self.dry_run:
            # Commissioning moves the links by hand: report each kind of violation once, never stop.
            scratch = SafetyLog()
            self.envelope.check(s.state, cycle, scratch, trip=False)
            for event in scratch.events:
                if event.kind not in self._dry_kinds:
                    self._dry_kinds.add(event.kind)
                    log.add(event)
        elif not self.envelope.check(s.state, cycle, log):
            return 0.0
        d.torque_raw = self.controller.torque(s.state, cycle * self.period)
        tau = self.guard.apply(d.torque_raw, cycle, log)
        return 0.0 if self.dry_run else tau

    def _stop_reason(self, cycle: int) -> str | None:
        trip = self.log.trip
        if trip is not None:
            return trip.kind
        if self.stop.requested:
            self.log.add(SafetyEvent("signal", self.stop.reason or "stop requested", cycle))
            return "signal"
        if cycle >= self.duration_cycles:
            return "end"
        return None
