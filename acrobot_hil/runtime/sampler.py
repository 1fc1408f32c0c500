"""The feedback sampler: drain, wait for this SYNC's TPDOs, route, plausibility → one ``Sample``.

Frames go through ``FrameRouter`` (feedback slots, heartbeats, EMCY, the SDO guard, truth frames);
the comm monitors (``TpdoWatch``, ``HeartbeatWatch``) and the encoder-glitch check add their events
to the run's ``SafetyLog``. The ``Sample`` is the only thing the policy sees of the bus. The heartbeat
consumer's check runs after the RPDO (``after_rpdo``): nothing the command depends on.

Waiting (wall clock): at most ``tpdo_wait·T`` after the SYNC; with ``scheduling.poll_tpdos`` the
socket is polled instead of slept on. In lockstep the wait is no deadline: up to
``lockstep_tpdo_wait`` for the first TPDO and ``lockstep_tpdo_gap`` between them, and only the gap
once the feedback is known to be gone, so a stopping loop does not wait a second per cycle.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from acrobot_hil.bus import Transport
from acrobot_hil.cia import State, decode_statusword
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.dynamics import JointState
from acrobot_hil.joint import JointConverter, JointScale
from acrobot_hil.runtime.feedback import Feedback, FrameRouter, Truth
from acrobot_hil.runtime.layout import BusLayout
from acrobot_hil.safety import HeartbeatWatch, SafetyEvent, SafetyLog, SdoGuard, TpdoWatch


def joint_converter(cfg: AcrobotConfig) -> JointConverter:
    bus, runtime = cfg.bus, cfg.runtime
    return JointConverter(
        JointScale.from_config(bus.encoder_counts_per_rev, runtime.proximal),
        JointScale.from_config(bus.drive_counts_per_rev, runtime.active),
    )


_NO_STATE = JointState(math.nan, math.nan, math.nan, math.nan)  # before the first accepted sample


@dataclass(slots=True)
class Sample:
    """What this cycle's feedback says. One object, refilled every cycle (no allocation per cycle)."""

    cycle: int = 0
    state: JointState = _NO_STATE  # last accepted state (immutable: shared default is safe)
    fresh: bool = False  # every TPDO of this SYNC came in time
    usable: bool = False  # fresh, plausible, and the statusword is known: the controller may use it
    drive_state: State | None = None
    statusword: int | None = None
    torque_actual: int = 0  # 0x6077, raw per-mille of rated torque
    comms_lost: bool = False  # TpdoWatch says the feedback is gone
    t_grid: float = 0.0  # the slot's place on the grid (s): the torque-tracking monitor's clock


class FeedbackSampler:
    def __init__(
        self,
        cfg: AcrobotConfig,
        layout: BusLayout,
        transport: Transport,
        log: SafetyLog,
        sdo_guard: SdoGuard,
        on_truth: Callable[[Truth], None],
        now_ns: Callable[[], int],
        lockstep: bool,
    ) -> None:
        runtime, bus = cfg.runtime, cfg.bus
        self.runtime, self.log, self.transport, self.lockstep = runtime, log, transport, lockstep
        self._now_ns = now_ns
        self.period = bus.cycle_period
        self.period_ns = round(self.period * 1e9)
        self.tpdo = TpdoWatch({p.cob_id: p.name for p in layout.tpdos}, runtime.tpdo_timeout_cycles)
        consumer = bus.heartbeat_consumer_ms / 1000.0
        self.heartbeat = HeartbeatWatch({n: consumer for n in layout.nodes}, layout.nodes)
        self.router = FrameRouter(layout, self.tpdo, self.heartbeat, log, on_truth=on_truth, sdo_guard=sdo_guard)
        self.converter = conv = joint_converter(cfg)
        # ``conv.state``'s arithmetic with its constants read once: (sign, rad per count, offset) per joint.
        p, a = conv.proximal, conv.active
        self._scale = (p.sign, p.rad_per_count, p.offset, a.sign, a.rad_per_count, a.offset)
        self.max_step = runtime.max_angle_step
        self._poll = runtime.scheduling.poll_tpdos and not lockstep  # lockstep waits are not deadlines
        self._wait_ns = round(runtime.tpdo_wait * self.period_ns)
        self._lockstep_wait_ns = round(runtime.lockstep_tpdo_wait * 1e9)
        self._lockstep_gap_ns = round(runtime.lockstep_tpdo_gap * 1e9)
        self.cycle = 0  # the cycle frames are routed for; the loop sets it before each slot
        self.t_tpdos_in = -1  # monotonic ns when the last TPDO of this cycle came in; -1 = not all came
        self.comms_lost = False
        self._open_cycle = -1  # a cycle whose TPDOs all came and whose close waits for after_rpdo; -1: none
        self._prev: JointState | None = None
        self._prev_cycle = 0
        self._glitch_run = 0
        self.glitches = 0
        self.sample = Sample()
        self._states: dict[int, State | None] = {}

    @property
    def fb(self) -> Feedback:
        return self.router.fb

    def drain(self, now_s: float) -> None:
        """Frames that arrived since the last cycle closed: heartbeats, EMCY, and late TPDOs (counted, unused)."""
        recv, handle, cycle = self.transport.recv, self.router.handle, self.cycle
        while True:
            msg = recv(0.0)
            if msg is None:
                return
            handle(msg, cycle, now_s, stale=True)

    def read(self, sync_ns: int, now_s: float, t_grid: float) -> Sample:
        """Wait for this SYNC's TPDOs, run the comm monitors, decode and check the feedback."""
        cycle = self.cycle
        tpdo, log = self.tpdo, self.log
        self._close_cycle()  # a driver that skipped ``after_rpdo``: the last cycle is closed before this one
        if self._receive_tpdos(sync_ns):
            # Every TPDO came: closing the cycle (``TpdoWatch.end_cycle``) only zeroes the runs of misses and can
            # trip nothing, so it waits until the RPDO is out (``after_rpdo``); nothing is lost either.
            fresh = True
            self._open_cycle = cycle
            self.comms_lost = False
        else:
            fresh = tpdo.end_cycle(cycle, log)
            # Without feedback nothing can be confirmed: stop waiting for it, and stop at the shortest.
            self.comms_lost = tpdo.lost()
        s = self.sample
        s.cycle, s.fresh, s.comms_lost, s.t_grid = cycle, fresh, self.comms_lost, t_grid
        self._decode(s)
        return s

    def after_rpdo(self, now_s: float) -> None:
        """The checks that can wait until the RPDO is out: the heartbeat consumer (a loss found here stops
        the run from the next cycle on, one period later than before the RPDO: nothing next to a
        consumer time of hundreds of ms). Before it, the close of a cycle whose TPDOs all came (``read``)."""
        self._close_cycle()
        self.heartbeat.check(now_s, self.cycle, self.log)

    def _close_cycle(self) -> None:
        cycle = self._open_cycle
        if cycle >= 0:
            self._open_cycle = -1
            self.tpdo.end_cycle(cycle, self.log)

    def _receive_tpdos(self, t_sync: int) -> bool:
        """Route frames until every TPDO of this SYNC is in or the wait is over; True when all came."""
        now_s = t_sync / 1e9  # heartbeats that come in while waiting: on the SYNC's time
        transport, router, tpdo, mono_ns, cycle = self.transport, self.router, self.tpdo, self._now_ns, self.cycle
        gap_ns = 0
        if self.lockstep:
            gap_ns = self._lockstep_gap_ns
            first = gap_ns if self.comms_lost else self._lockstep_wait_ns
            deadline = mono_ns() + first
        else:
            deadline = t_sync + self._wait_ns
        last_in = -1
        poll = self._poll
        # Only a fresh TPDO (``handle`` True) changes what ``all_fresh`` says: asked once per fresh TPDO.
        complete = tpdo.all_fresh()
        while not complete:
            left = deadline - mono_ns()
            if left <= 0:
                break
            msg = transport.recv(0.0 if poll else left / 1e9)
            if msg is None:
                if poll:
                    continue
                break
            t_in = mono_ns()
            if router.handle(msg, cycle, now_s):
                last_in = t_in
                if gap_ns:
                    deadline = min(deadline, t_in + gap_ns)
                complete = tpdo.all_fresh()
        self.t_tpdos_in = last_in if complete else -1
        return complete

    def _decode(self, s: Sample) -> None:
        """Counts to SI; ``usable`` False when the controller must not use it (missing or implausible)."""
        fb, cycle = self.router.fb, s.cycle
        fresh = s.fresh
        if fresh:
            pos_p = fb.pos_p - 0x100000000 if fb.pos_p & 0x80000000 else fb.pos_p  # 0x6004 is u32 on the bus
            # ``JointConverter.state`` written out (``JointScale.angle``/``rate``: the same operations in the
            # same order, so the same bits; tests/runtime/test_sampler_decode.py holds the two together).
            sp, rp, op, sa, ra, oa = self._scale
            measured = JointState(sp * pos_p * rp - op, sa * fb.pos_a * ra - oa, sp * fb.vel_p * rp, sa * fb.vel_a * ra)
            if self.plausible(measured, cycle):
                s.state = self._prev = measured
                self._prev_cycle = cycle
            else:
                fresh = False
        s.statusword, s.torque_actual = fb.statusword, fb.torque_actual
        if fb.statusword is None:
            s.drive_state, s.usable = None, False
            return
        sw, cache = fb.statusword, self._states  # ``_drive_state``'s cache, read without its call
        s.drive_state = cache[sw] if sw in cache else self._drive_state(sw)
        s.usable = fresh

    def _drive_state(self, statusword: int) -> State | None:
        """``decode_statusword``, remembered per value (at most 2^16 of them; a run sees a handful)."""
        cache = self._states
        if statusword in cache:
            return cache[statusword]
        try:
            state: State | None = decode_statusword(statusword)
        except ValueError:
            state = None
        cache[statusword] = state
        return state

    def plausible(self, new: JointState, cycle: int) -> bool:
        """Reject a sample whose angle jumped further than its rate explains (an encoder glitch)."""
        prev = self._prev
        if prev is None:
            return True
        # Judge against the last *accepted* sample over the time since it, not one period: after a
        # missed TPDO or a rejected sample, a fast-moving link is legitimately further away, and a
        # one-period test would reject every later sample while the last torque is held unchecked.
        gap = cycle - self._prev_cycle
        if gap < 1:
            gap = 1
        T = gap * self.period
        limit = self.max_step * gap
        tp, ta, wp, wa = new
        jump_p = abs(tp - prev[0] - 0.5 * (wp + prev[2]) * T)
        jump_a = abs(ta - prev[1] - 0.5 * (wa + prev[3]) * T)
        if jump_p <= limit and jump_a <= limit:
            self._glitch_run = 0
            return True
        self.glitches += 1
        self._glitch_run += 1
        joint = "θ_p" if jump_p > limit else "θ_a"
        span = "one cycle" if gap == 1 else f"{gap} cycles"
        reason = f"{joint} jumped {max(jump_p, jump_a):.3f} rad in {span}; sample not used"
        trip = self._glitch_run >= self.runtime.tpdo_timeout_cycles
        self.log.add(SafetyEvent("encoder_glitch", reason, cycle, trip=trip))
        return False
