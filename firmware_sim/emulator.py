"""The emulator: drive node + encoder node + true plant behind one ``Transport``.

When the plant advances and what time the watchdogs count in is the plant clock's
(``firmware_sim.clock``: ``emulator.clock`` picks lockstep or wall once, here); this module only routes
frames and time to the nodes and the clock, and never branches on the mode.

Per SYNC k (both modes):
  1. plant advanced to SYNC k with the demand set at SYNC k-1 (``PlantClock.sync``: lockstep one period
     exactly, wall to tick j of its arrival);
  2. timed faults due at the new plant time fire;
  3. drive: RPDO deadline check, apply RPDOs received since SYNC k-1, ramps, new demand, sample;
  4. encoder: sample;
  5. TPDOs of both nodes (state at SYNC k), then ground truth.
An RPDO received between SYNC k and SYNC k+1 therefore acts on the plant from SYNC k+1 on: one
cycle of command delay, as on a real CST drive.

The true plant is ``acrobot_hil.config.emulator.true_plant(cfg)``: by default the realistic twin
(``emulator.twin``), whose drive and encoder report positions as quantised counts and velocities
differenced from them (``firmware_sim.sensors``, over ``emulator.sensing.velocity_sample_time`` on the
sub-step grid, in both clock modes), and whose motor has a current-loop lag and torque ripple
(``firmware_sim.motor``). ``twin.kind: perfect`` is the model itself with exact sensing and an ideal
motor: the emulator as it was before the twin, frame for frame.

Ground truth (always the TRUE state, never the measurement): ``Emulator.truth`` (the latest
``acrobot_hil.cia.truth.Truth``), the ``on_truth`` callback, and - with ``emulator.truth_frames`` - CAN
frames 0x7A0 (θ_p, θ_a float32 rad), 0x7A1 (ω_p, ω_a float32 rad/s), 0x7A2 (τ applied float32 N·m, ripple
included, SYNC count uint32), sent after the TPDOs of each SYNC (codec: ``acrobot_hil.cia.truth``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict
from typing import Any

import can

from acrobot_hil.bus import Transport
from acrobot_hil.cia import cob
from acrobot_hil.cia.cia402 import Obj, State
from acrobot_hil.cia.emcy import EmcyCode, ErrorRegister
from acrobot_hil.cia.nmt import decode_nmt
from acrobot_hil.cia.od import load_od
from acrobot_hil.cia.sync import decode_sync
from acrobot_hil.cia.truth import Truth, decode_truth, encode_truth
from acrobot_hil.config.emulator import emulator_step, sample_substeps, true_plant
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.dynamics import JointState
from firmware_sim.clock import PlantClock, plant_clock
from firmware_sim.counters import EmulatorCounters
from firmware_sim.drive import Cia402Drive
from firmware_sim.encoder import EncoderNode
from firmware_sim.faults import FaultInjector
from firmware_sim.motor import Motor
from firmware_sim.node import Node
from firmware_sim.output import Output
from firmware_sim.plant import Plant
from firmware_sim.runner import Runner
from firmware_sim.sensors import Sensors


class Emulator(Runner):
    """Drive (CiA 402) and encoder (CiA 406) nodes with the Acrobot behind them, on one transport.

    Drive it from a thread (``start``/``stop``, ``firmware_sim.runner``) or synchronously
    (``process_frame``/``poll``/``step``).
    ``clock`` is the wall-clock source (seconds, monotonic); ``plant_clock`` the strategy built on it.
    """

    def __init__(
        self,
        cfg: AcrobotConfig,
        transport: Transport,
        *,
        clock: Callable[[], float] = time.monotonic,
        on_truth: Callable[[Truth], None] | None = None,
    ) -> None:
        self.cfg = cfg
        self.transport = transport
        self.clock = clock
        self.on_truth = on_truth
        bus, emu = cfg.bus, cfg.emulator
        params = true_plant(cfg)
        ini = emu.initial if emu.initial is not None else cfg.sim.initial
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
        self.plant_clock: PlantClock = plant_clock(self.plant, self.motor, bus, emu, clock)
        self.faults = FaultInjector(emu.faults)
        self.counters = EmulatorCounters()
        self.output = Output(transport, self.counters)
        pc = self.plant_clock
        self.drive = Cia402Drive(
            load_od(bus.eds_path("drive"), bus.drive_node_id), self._send, bus, emu, self.plant, self.motor, pc
        )
        self.encoder = EncoderNode(
            load_od(bus.eds_path("encoder"), bus.encoder_node_id), self._send, bus, self.plant, pc
        )
        pc.period_us = lambda: self.drive.store.get_int(Obj.COMM_CYCLE_PERIOD)  # 0x1006 is the drive's
        self.nodes: tuple[Node, ...] = (self.drive, self.encoder)
        self._node_ids = {bus.drive_node_id, bus.encoder_node_id}
        self.truth: Truth | None = None
        Runner.__init__(self)

    @property
    def released(self) -> bool:
        """Whether the plant moves (``emulator.hold_until_enabled``: not before Operation enabled)."""
        return self.plant_clock.released

    # ---- output ------------------------------------------------------------------------------------------
    def _send(self, msg: can.Message, kind: str) -> None:
        if kind == "pdo" and self.faults.active:
            out, delay = self.faults.filter_tx(msg)
            if out is None:
                return
            if delay > 0.0:
                self.output.delay(self.clock() + delay, out)
                return
            msg = out
        self.output.transmit(msg)

    # ---- lifecycle ---------------------------------------------------------------------------------------
    def boot(self) -> None:
        """Power on both nodes: boot-up messages, PRE-OPERATIONAL."""
        now = self.clock()
        for node in self.nodes:
            node.boot(now)
        self.plant_clock.boot(now)
        self.booted = True

    # ---- time --------------------------------------------------------------------------------------------
    def idle(self, budget_s: float = 5e-5) -> int:
        """Idle work: the clock's work ahead (wall mode: plant ticks), for about ``budget_s`` of CPU at most
        (at least one tick when any is due). Returns the ticks computed: 0 = nothing left to do now."""
        pc = self.plant_clock
        if not pc.computes_ahead:
            return 0
        pc.now = self.clock()
        try:
            done = pc.idle(self.drive.demand, budget_s)
            if done:
                self._fire_events()
            return done
        except Exception as err:
            self._internal_error(err)
            return 0
        finally:
            pc.now = None

    def _wait_budget(self, cap: float) -> float:
        return self.plant_clock.wait_budget(cap)

    def _settle(self, now: float) -> None:
        if self.plant_clock.settle(now):
            self._fire_events()

    def poll(self) -> None:
        """Time-driven work: plant head to now (wall), heartbeats, watchdogs, SDO timeouts, delayed frames."""
        now = self.clock()
        pc = self.plant_clock
        pc.now = now
        try:
            self._settle(now)
            for node in self.nodes:
                node.poll(now)
        except Exception as err:
            self._internal_error(err)
        finally:
            pc.now = None
        self.output.release_due(now)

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
                self.drive.sensing.torque_actual_override = self.cfg.emulator.faults.torque_actual_raw

    def _internal_error(self, err: Exception) -> None:
        # Safety never depends on the happy path: an emulator bug trips the drive like a firmware fault.
        self.counters.internal_errors += 1
        self.last_error = f"{type(err).__name__}: {err}"
        try:
            self.drive.fault(EmcyCode.SOFTWARE, ErrorRegister.MANUFACTURER, immediate=True)
        except Exception:
            self.drive.cut_without_clock()  # the plant bookkeeping may be what failed: torque off regardless

    # ---- frames ------------------------------------------------------------------------------------------
    def process_frame(self, msg: can.Message) -> None:
        """Handle one received frame: every bad frame is counted, none raises."""
        now = self.clock()
        pc = self.plant_clock
        pc.now = now
        self.counters.frames_rx += 1
        try:
            if msg.arbitration_id != cob.SYNC_COB_ID or msg.is_extended_id:
                self._settle(now)  # a SYNC latches its own tick
            self._dispatch(msg, now)
        except Exception as err:
            self._internal_error(err)
        finally:
            pc.now = None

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
        self.output.begin_burst()
        try:
            tau_applied = self._sync_nodes(data, now)
        finally:
            self.output.end_burst()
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
        pc = self.plant_clock
        advanced = pc.sync(now, self.drive.demand)
        self.counters.sync_substeps += advanced.substeps
        self.drive.sensing.measured_torque = advanced.tau_measured
        if pc.released:
            self._fire_events()
        self.drive.on_sync(counter, now)
        self.encoder.on_sync(counter, now)
        if not pc.released and self.drive.state is State.OPERATION_ENABLED:
            pc.release(now)
        pc.sync_done(now)
        return advanced.tau_applied

    def _publish_truth(self, tau_applied: float) -> None:
        s = self.plant.state
        sample = Truth(s.theta_p, s.theta_a, s.omega_p, s.omega_a, tau_applied, self.counters.syncs, self.plant.t)
        self.truth = sample
        if self.on_truth is not None:
            self.on_truth(sample)
        if self.cfg.emulator.truth_frames:
            frames = encode_truth(s.theta_p, s.theta_a, s.omega_p, s.omega_a, tau_applied, sample.sync_count)
            self.output.send_burst([can.Message(arbitration_id=c, is_extended_id=False, data=p) for c, p in frames])

    # ---- diagnostics -------------------------------------------------------------------------------------
    def stats(self) -> dict[str, Any]:
        """Every counter: emulator, per node, faults."""
        return {
            "emulator": asdict(self.counters),
            "drive": asdict(self.drive.counters) | {"sdo_aborts": self.drive.sdo.aborts_sent},
            "encoder": asdict(self.encoder.counters) | {"sdo_aborts": self.encoder.sdo.aborts_sent},
            "faults": asdict(self.faults.counters),
        }


__all__ = ["Emulator", "EmulatorCounters", "Truth", "decode_truth"]
