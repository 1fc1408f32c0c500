"""The emulator: drive node + encoder node + true plant behind one ``Transport``.

Clock modes
-----------
``lockstep``: the plant advances exactly one communication period (0x1006, default the bus
cycle period) per SYNC received, with RK4 sub-steps of ``emulator.step`` (at most
``plant.MAX_SUBSTEPS_PER_ADVANCE`` of them, so one SYNC's work is bounded whatever the period),
and *then* both nodes sample it. Nothing depends on the machine's speed, so a lockstep run is
a deterministic function of the frames received.

``wall``: the plant follows the wall clock on a fixed grid of ticks, one per RK4 sub-step h
(``emulator.step``): tick n is at wall time w0 + n·h and plant time n·h, w0 = the release
(below). Exact semantics:

* The torque input (drive demand, motor current) changes only at a SYNC or at an asynchronous
  event (SDO/NMT/asynchronous-RPDO controlword, watchdog, fault, wall-clock stop ramp, reset).
  One that happens at wall time w acts from tick j+1 on, j = floor((w - w0)/h): the step in
  progress at w finishes with the old input, as a drive takes a new set-point at its next
  current-loop tick. The motor's first-order lag is stepped per tick, from the latched demand.
* A SYNC arriving at w samples tick j: the state at plant time j·h, with w - h < w0 + j·h <= w,
  i.e. the state at the SYNC's arrival time to within one sub-step, older by less than h (a
  drive latching its inner loop's latest sample). ``TruthSample.t`` is j·h; its ``tau_applied``
  is the torque over the step that ended at tick j.
* Ticks are therefore fixed as soon as the last input change is known, and the emulator
  computes them *ahead*, in idle time (``idle``: slices of ~50 µs between frames, so a frame
  waits at most one slice): after SYNC k up to the nominal next SYNC (arrival + 0x1006 period,
  the period capped at 100 ms) plus two leads, and always at least a lead ahead of now
  (lead = max(h, period/10); when it has to wake up for that, it computes three leads ahead),
  so a late SYNC finds its ticks ready too. Two leads, not one: the wake-up for more idle work
  then falls a lead after the nominal SYNC instead of on it, where it would delay the reply to
  an on-time SYNC by a slice.
  A SYNC then only picks tick j; the ticks after j+1, computed with the old input, are
  dropped. If tick j+1 is not computed yet (a SYNC later than the lead, no idle time)
  the SYNC handler integrates the missing ticks itself (``counters.sync_substeps`` counts them).
  Either way the numbers are the same: results depend only on the arrival times of frames,
  not on how much idle work ran or how it was sliced.
* ``poll``/``idle`` move ``plant.state``/``plant.t`` to the last computed tick at or before
  now (``poll`` never integrates), so timed faults fire at the first poll at or after their
  plant time, as before, and an SDO (encoder preset) sees the state within one tick of now.
  ``plant.diverged`` is set when the first non-finite tick is computed, possibly ahead of now.

Per SYNC k (both modes):
  1. plant advanced to SYNC k with the demand set at SYNC k-1 (lockstep: one period exactly;
     wall: to tick j of its arrival, see above);
  2. timed faults due at the new plant time fire;
  3. drive: RPDO deadline check, apply RPDOs received since SYNC k-1, ramps, new demand, sample;
  4. encoder: sample;
  5. TPDOs of both nodes (state at SYNC k), then ground truth.
An RPDO received between SYNC k and SYNC k+1 therefore acts on the plant from SYNC k+1 on: one
cycle of command delay, as on a real CST drive.

With ``hold_until_enabled`` (default) the plant is held at its initial state - a hand holding
the pendulum - until the SYNC at which the drive first reaches Operation enabled; plant time
(and every ``*_at`` fault time) counts from that SYNC.

The true plant is ``acrobot_hil.config.emulator.true_plant(cfg)``: by default the realistic twin
(``emulator.twin``), whose drive and encoder report positions as quantised counts and velocities
differenced from them (``firmware_sim.sensors``, over ``emulator.sensing.velocity_sample_time`` on the
sub-step grid, in both clock modes), and whose motor has a current-loop lag and torque ripple
(``firmware_sim.motor``). ``twin.kind: perfect`` is the model itself with exact sensing and an ideal
motor: the emulator as it was before the twin, frame for frame.

Ground truth (always the TRUE state, never the measurement): ``Emulator.truth`` (latest
``TruthSample``), the ``on_truth`` callback, and - with ``emulator.truth_frames`` - CAN frames 0x7A0
(θ_p, θ_a float32 rad), 0x7A1 (ω_p, ω_a float32 rad/s), 0x7A2 (τ applied float32 N·m, ripple
included, SYNC count uint32), sent after the TPDOs of each SYNC (codec: ``acrobot_hil.cia.truth``).
"""

from __future__ import annotations

import heapq
import itertools
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import can

from acrobot_hil.bus import Transport, TransportError
from acrobot_hil.cia import cob
from acrobot_hil.cia.cia402 import Obj, State
from acrobot_hil.cia.emcy import EmcyCode, ErrorRegister
from acrobot_hil.cia.nmt import decode_nmt
from acrobot_hil.cia.od import load_od
from acrobot_hil.cia.sync import decode_sync
from acrobot_hil.cia.truth import decode_truth, encode_truth
from acrobot_hil.config.emulator import emulator_step, sample_substeps, true_plant
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.dynamics import JointState
from firmware_sim.drive import Cia402Drive
from firmware_sim.encoder import EncoderNode
from firmware_sim.faults import FaultInjector
from firmware_sim.motor import Motor
from firmware_sim.node import COMM_CYCLE_MAX_US, Node
from firmware_sim.plant import Plant
from firmware_sim.sensors import Sensors
from firmware_sim.ticks import TickIntegrator

_CHUNK_LEADS = 3  # idle work, once woken, runs this many leads ahead of now
_SYNC_LEADS = 2  # after a SYNC, idle work runs this many leads past the nominal next one
_RX_RETRY_S = 0.01  # pause after a failed receive; the watchdogs still run on every retry


@dataclass(frozen=True, slots=True)
class TruthSample:
    """Ground truth at a SYNC: plant time (s), SYNC count, joint state (rad, rad/s), torque applied (N·m)."""

    t: float
    sync: int
    theta_p: float
    theta_a: float
    omega_p: float
    omega_a: float
    tau_applied: float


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


class Emulator:
    """Drive (CiA 402) and encoder (CiA 406) nodes with the Acrobot behind them, on one transport.

    Drive it from a thread (``start``/``stop``) or synchronously (``process_frame``/``poll``/``step``).
    ``clock`` is the wall-clock source (seconds, monotonic) for heartbeats and watchdogs.
    """

    def __init__(
        self,
        cfg: AcrobotConfig,
        transport: Transport,
        *,
        clock: Callable[[], float] = time.monotonic,
        on_truth: Callable[[TruthSample], None] | None = None,
    ) -> None:
        self.cfg = cfg
        self.transport = transport
        self.clock = clock
        self.on_truth = on_truth
        bus, emu = cfg.bus, cfg.emulator
        params = true_plant(cfg)
        ini = emu.initial if emu.initial is not None else cfg.sim.initial
        self.lockstep = emu.clock == "lockstep"
        pushes = emu.disturbances if emu.disturbances is not None else cfg.sim.disturbances
        step = emulator_step(cfg)
        # Realistic twin: the firmware's sensing (the config holds the sample time to whole steps).
        sensors = (
            None if emu.twin.kind == "perfect" else Sensors(bus, emu.sensing, sample_substeps(cfg), emu.faults.seed)
        )
        self.plant = Plant(
            params, JointState(ini.theta_p, ini.theta_a, ini.omega_p, ini.omega_a), step, pushes, sensors
        )
        self.motor = Motor(emu.resolved_motor(), params.gear_ratio, step)
        self.faults = FaultInjector(emu.faults)
        self.counters = EmulatorCounters()
        self.drive = Cia402Drive(
            load_od(bus.eds_path("drive"), bus.drive_node_id), self._send, bus, emu, self.plant, self.motor
        )
        self.encoder = EncoderNode(load_od(bus.eds_path("encoder"), bus.encoder_node_id), self._send, bus, self.plant)
        self.nodes: tuple[Node, ...] = (self.drive, self.encoder)
        self._node_ids = {bus.drive_node_id, bus.encoder_node_id}
        self.truth: TruthSample | None = None
        self.released = not emu.hold_until_enabled
        self._ticks = TickIntegrator(self.plant, self.motor)
        self._now: float | None = None  # wall time of the frame or poll being handled
        self._next_sync_wall: float | None = None
        self._in_fallback = False
        self.drive.before_torque_change = self._before_torque_change
        self.motor.before_cut = self._before_torque_change
        self._delayed: list[tuple[float, int, can.Message]] = []
        # While a SYNC is handled, frames collect here and leave as one burst (Transport.send_many).
        self._burst: list[can.Message] | None = None
        self._seq = itertools.count()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.last_error: str | None = None
        self.booted = False

    # ---- output ------------------------------------------------------------------------------------------
    def _transmit(self, msg: can.Message) -> None:
        if self._burst is not None:
            self._burst.append(msg)
            return
        try:
            self.transport.send(msg)
        except TransportError:
            self.counters.tx_errors += 1

    def _send_burst(self, msgs: list[can.Message]) -> None:
        try:
            self.transport.send_many(msgs)
        except TransportError:
            self.counters.tx_errors += len(msgs)

    def _send(self, msg: can.Message, kind: str) -> None:
        if kind == "pdo" and self.faults.active:
            out, delay = self.faults.filter_tx(msg)
            if out is None:
                return
            if delay > 0.0:
                heapq.heappush(self._delayed, (self.clock() + delay, next(self._seq), out))
                return
            msg = out
        self._transmit(msg)

    # ---- lifecycle ---------------------------------------------------------------------------------------
    def boot(self) -> None:
        """Power on both nodes: boot-up messages, PRE-OPERATIONAL."""
        now = self.clock()
        for node in self.nodes:
            node.boot(now)
        if self.released and not self.lockstep and not self._ticks.started:
            self._ticks.start(now)
        self.booted = True

    def start(self) -> None:
        """Boot (if needed) and run in a daemon thread until ``stop``."""
        if self._thread is not None:
            return
        if not self.booted:
            self.boot()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="firmware-sim", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None

    def __enter__(self) -> Emulator:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.step(self._wait_budget(0.0005))
            except TransportError as err:
                # step() has already run the watchdogs for this iteration (its finally): a dead bus
                # (peer gone, socket closed) never stops the torque cut.
                self.last_error = str(err)
                self._pause_working(_RX_RETRY_S)  # a failed bus read must not spin
            except Exception as err:  # never let the emulator thread die silently with torque on
                self._internal_error(err)
                self._pause_working(_RX_RETRY_S)

    def _pause_working(self, seconds: float) -> None:
        """Wait ``seconds`` without receiving, but with the time-driven work going on: watchdogs and
        heartbeats (``poll``) and, in wall mode, the plant's ticks (``idle``). A plain sleep here let the
        wall-clock plant fall a whole watchdog time behind, so the torque cut itself first had to
        integrate that backlog (0.6 s of CPU seen after a SIGKILLed peer)."""
        end = time.monotonic() + seconds
        while not self._stop.is_set():
            self.poll()
            done = self.idle()
            left = end - time.monotonic()
            if left <= 0.0:
                return
            if not done:  # nothing computable now: sleep until idle work is due (never spin)
                self._stop.wait(min(left, max(1e-4, self._wait_budget(0.0005))))

    def step(self, timeout: float) -> bool:
        """Receive at most one frame (waiting up to ``timeout`` s), process it, poll, then one slice of
        idle work. True if a frame came.

        ``poll`` (heartbeats, watchdogs, the torque cut they cause) runs even when the receive raises
        ``TransportError``, which then propagates (counted in ``counters.rx_errors``): the drive's
        safety reactions never depend on the bus still delivering frames.
        """
        msg: can.Message | None = None
        try:
            msg = self.transport.recv(timeout)
        except TransportError:
            self.counters.rx_errors += 1
            raise
        else:
            if msg is not None:
                self.process_frame(msg)  # never raises
        finally:
            self.poll()
            self.idle()
        return msg is not None

    # ---- time --------------------------------------------------------------------------------------------
    @property
    def _wall_ticks(self) -> bool:
        """Wall mode with the plant running: the tick grid is in use."""
        return not self.lockstep and self.released and self._ticks.started

    def _period(self) -> float:
        """The nominal SYNC period for wall mode's look-ahead (s), capped at the top of the 0x1006 range:
        idle work never computes (and keeps) more than ~0.1 s of ticks ahead, whatever the period."""
        period_us = self.drive.store.get_int(Obj.COMM_CYCLE_PERIOD) or self.cfg.bus.cycle_period_us
        return min(period_us, COMM_CYCLE_MAX_US) * 1e-6

    def _lead(self) -> float:
        return max(self.plant.step, 0.1 * self._period())

    def _target_tick(self, now: float, ahead_of_now: float) -> int:
        """The frontier idle work aims at: a SYNC up to the horizon finds its ticks j and j+1 ready."""
        horizon = now + ahead_of_now
        if self._next_sync_wall is not None:
            horizon = max(horizon, self._next_sync_wall + _SYNC_LEADS * self._lead())
        return self._ticks.tick_at(horizon) + 1

    def idle(self, budget_s: float = 5e-5) -> int:
        """Idle work: compute plant ticks ahead (wall mode), for about ``budget_s`` of CPU at most
        (at least one tick when any is due). Returns the ticks computed: 0 = nothing left to do now."""
        if not self._wall_ticks:
            return 0
        now = self.clock()
        self._now = now
        try:
            # Past the nominal SYNC, work in chunks of a few ticks: one wake-up per tick would cost more
            # than the tick itself on a loaded machine.
            target = self._target_tick(now, _CHUNK_LEADS * self._lead())
            done = self._ticks.extend(self.drive.demand, target - self._ticks.frontier, budget_s)
            if done:
                self._settle(now)
            return done
        except Exception as err:
            self._internal_error(err)
            return 0
        finally:
            self._now = None

    def _wait_budget(self, cap: float) -> float:
        """How long the thread may block in ``recv`` before idle work is due (0 when it is due now)."""
        if not self._wall_ticks:
            return cap
        now = self.clock()
        if self._target_tick(now, self._lead()) > self._ticks.frontier:
            return 0.0
        due = self._ticks.wall_of(self._ticks.frontier) - self._lead()
        return max(0.0, min(cap, due - now))

    def _before_torque_change(self) -> None:
        # The change acts from the next tick on: ticks computed ahead with the old input past it go.
        if not self._wall_ticks or self._in_fallback:
            return
        now = self._now if self._now is not None else self.clock()
        self._ticks.latch(now, self.drive.demand)

    def _settle(self, now: float) -> None:
        if not self.lockstep and self.released:
            if not self._ticks.started:
                self._ticks.start(now)
            self._ticks.settle(now)
            self._fire_events()

    def poll(self) -> None:
        """Time-driven work: plant head to now (wall), heartbeats, watchdogs, SDO timeouts, delayed frames."""
        now = self.clock()
        self._now = now
        try:
            self._settle(now)
            for node in self.nodes:
                node.poll(now)
        except Exception as err:
            self._internal_error(err)
        finally:
            self._now = None
        while self._delayed and self._delayed[0][0] <= now:
            self._transmit(heapq.heappop(self._delayed)[2])

    def _fire_events(self) -> None:
        for event in self.faults.due_events(self.plant.t):
            if event == "encoder_glitch":
                self.encoder.glitch_counts = self.cfg.emulator.faults.encoder_glitch_counts
            elif event == "overcurrent":
                self.drive.fault(EmcyCode.CONTINUOUS_OVERCURRENT, ErrorRegister.CURRENT, immediate=True)
            elif event == "heartbeat_loss":
                for node in self.nodes:
                    node.heartbeat_enabled = False
            elif event == "torque_actual":
                self.drive.torque_actual_override = self.cfg.emulator.faults.torque_actual_raw

    def _internal_error(self, err: Exception) -> None:
        # Safety never depends on the happy path: an emulator bug trips the drive like a firmware fault.
        self.counters.internal_errors += 1
        self.last_error = f"{type(err).__name__}: {err}"
        try:
            self.drive.fault(EmcyCode.SOFTWARE, ErrorRegister.MANUFACTURER, immediate=True)
        except Exception:
            self._in_fallback = True  # the plant bookkeeping may be what failed: torque off regardless
            try:
                self.drive.demand = 0.0
                self.motor.cut()
            finally:
                self._in_fallback = False

    # ---- frames ------------------------------------------------------------------------------------------
    def process_frame(self, msg: can.Message) -> None:
        """Handle one received frame: every bad frame is counted, none raises."""
        now = self.clock()
        self._now = now
        self.counters.frames_rx += 1
        try:
            if msg.arbitration_id != cob.SYNC_COB_ID or msg.is_extended_id:
                self._settle(now)  # a SYNC latches its own tick
            self._dispatch(msg, now)
        except Exception as err:
            self._internal_error(err)
        finally:
            self._now = None

    def _dispatch(self, msg: can.Message, now: float) -> None:
        if msg.is_error_frame or msg.is_remote_frame:
            self.counters.malformed += 1  # RTR is not used by this network; error frames carry nothing
            return
        if msg.is_extended_id:
            self.counters.unknown_cob_id += 1
            return
        can_id = msg.arbitration_id
        if can_id == cob.NMT_COB_ID:
            req = decode_nmt(bytes(msg.data))
            if req is None:
                self.counters.malformed += 1
                return
            for node in self.nodes:
                if req.node_id in (0, node.node_id):
                    node.on_nmt(req.command, now)
            return
        if can_id == cob.SYNC_COB_ID:
            self._on_sync(bytes(msg.data), now)
            return
        if self.faults.active and can_id in self.drive.pdo.rpdos:
            filtered = self.faults.filter_rx(msg)
            if filtered is None:
                return
            msg = filtered
        for node in self.nodes:
            if node.handle(msg, now):
                return
        kind = cob.classify(can_id)
        if kind.function in ("OTHER", "LSS") or kind.node_id in self._node_ids:
            self.counters.unknown_cob_id += 1
        else:
            self.counters.foreign += 1

    def _on_sync(self, data: bytes, now: float) -> None:
        # The nodes' replies (TPDOs, anything else they send at this SYNC) leave in one burst, then
        # the ground truth in a second one, so the truth frames add nothing to the TPDOs' latency.
        self._burst = []
        try:
            tau_applied = self._sync_nodes(data, now)
        finally:
            burst, self._burst = self._burst, None
            if burst:
                self._send_burst(burst)
        if tau_applied is not None:
            self._publish_truth(tau_applied)

    def _sync_nodes(self, data: bytes, now: float) -> float | None:
        """Steps 1-4 of the module docstring; the torque applied over the cycle just ended, or None
        when the SYNC is not one (or is ignored by fault injection)."""
        ok, counter = decode_sync(data)
        expects_counter = self.drive.store.get_int(Obj.SYNC_COUNTER_OVERFLOW) > 1
        if not ok or (counter is not None) != expects_counter:
            self.counters.malformed += 1
            for node in self.nodes:
                node.emcy(EmcyCode.SYNC_LENGTH, ErrorRegister.COMMUNICATION)
            if not ok:
                return None  # DLC >= 2: not a SYNC at all
        self.counters.syncs += 1
        if self.faults.sync_ignored(self.counters.syncs):
            return None
        if self.lockstep and self.released:
            period_us = self.drive.store.get_int(Obj.COMM_CYCLE_PERIOD) or self.cfg.bus.cycle_period_us
            self.plant.advance(period_us * 1e-6, self.motor, self.drive.demand)
        if not self.lockstep and self.released:
            if not self._ticks.started:
                self._ticks.start(now)
            self.counters.sync_substeps += self._ticks.latch(now, self.drive.demand)
            # The torque that acted over the cycle just ended (before this SYNC's commands change it).
            head = self._ticks.head
            tau_applied, tau_measured = head.tau, self.motor.kt_joint * head.current
        elif self.lockstep and self.released:
            tau_applied, tau_measured = self.plant.last_tau, self.motor.torque
        else:
            tau_applied = tau_measured = self.motor.torque
        self.drive.measured_torque = tau_measured
        if self.released:
            self._fire_events()
        self.drive.on_sync(counter, now)
        self.encoder.on_sync(counter, now)
        if not self.released and self.drive.state is State.OPERATION_ENABLED:
            self.released = True
            if not self.lockstep:
                self._ticks.start(now)
        if not self.lockstep:
            self._next_sync_wall = now + self._period()
        return tau_applied

    def _publish_truth(self, tau_applied: float) -> None:
        s = self.plant.state
        sample = TruthSample(self.plant.t, self.counters.syncs, s.theta_p, s.theta_a, s.omega_p, s.omega_a, tau_applied)
        self.truth = sample
        if self.on_truth is not None:
            self.on_truth(sample)
        if self.cfg.emulator.truth_frames:
            frames = encode_truth(s.theta_p, s.theta_a, s.omega_p, s.omega_a, tau_applied, sample.sync)
            self._send_burst([can.Message(arbitration_id=c, is_extended_id=False, data=p) for c, p in frames])

    # ---- diagnostics -------------------------------------------------------------------------------------
    def stats(self) -> dict[str, Any]:
        """Every counter: emulator, per node, faults."""
        return {
            "emulator": asdict(self.counters),
            "drive": asdict(self.drive.counters) | {"sdo_aborts": self.drive.sdo.aborts_sent},
            "encoder": asdict(self.encoder.counters) | {"sdo_aborts": self.encoder.sdo.aborts_sent},
            "faults": asdict(self.faults.counters),
        }


__all__ = ["Emulator", "EmulatorCounters", "TruthSample", "decode_truth"]
