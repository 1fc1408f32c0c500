"""Emulated CiA 402 servo drive (cyclic synchronous torque) on the active joint.

Cycle semantics (one SYNC = one cycle, see ``firmware_sim.emulator``):
  1. the emulator has advanced the plant to this SYNC with the torque demand of the last cycle;
  2. ``sync_begin``: RPDO deadline check (no RPDO since the last SYNC counts one missed cycle);
  3. the RPDOs received since the last SYNC are applied (controlword → state machine, target torque);
  4. ``sync_end``: quick-stop / fault-reaction ramps advance one cycle, the torque demand for the
     next cycle is computed, and the inputs are sampled for the TPDOs sent right after.
So a command received between SYNC k and k+1 takes effect at SYNC k+1; TPDOs sent at SYNC k carry
the state at SYNC k and the torque applied during the cycle that ended there. Every change of
``demand`` and every cut of the motor current first tells the plant clock (``PlantClock.input_changing``):
a wall clock then pins the plant's precomputed ticks at that moment (the change acts from the next tick),
which is what lets it integrate ahead between SYNCs.

Torque flows only in Operation enabled with mode CST (10). Quick stop and the fault reaction ramp
the demand linearly to zero over ``stop_ramp_cycles`` cycles; disable voltage, shutdown and
disable operation cut it at once. The drive's watchdogs (RPDO deadline, SYNC loss) are
``firmware_sim.watchdogs``; its heartbeat consumer (EMCY 0x8130) is the node's. The drive never knows the
clock mode: what differs is a question to the clock.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from acrobot_hil.cia.cia402 import (
    SW,
    AbortConnectionOption,
    Command,
    Mode,
    Obj,
    QuickStopOption,
    State,
    apply_command,
    decode_controlword,
    quick_stop_stays,
    state_bits,
    supported_modes_bits,
)
from acrobot_hil.cia.cob import rpdo_cob_id, tpdo_cob_id
from acrobot_hil.cia.emcy import EmcyCode, ErrorRegister, emcy_name
from acrobot_hil.cia.nmt import heartbeat_consumer_entry
from acrobot_hil.cia.od import pdo_entry
from acrobot_hil.cia.pdo import COB_ID_INVALID, parse_entry_spec
from acrobot_hil.cia.scaling import DeviceUnits
from acrobot_hil.cia.sdo import SdoAbortCode
from acrobot_hil.config.bus import BusConfig
from acrobot_hil.config.emulator import EmulatorConfig
from firmware_sim.drive_sensing import DriveSensing
from firmware_sim.motor import Motor
from firmware_sim.node import Node, SendFn
from firmware_sim.plant import Plant
from firmware_sim.store import SdoRefusedError, Value
from firmware_sim.watchdogs import DriveWatchdogs

if TYPE_CHECKING:
    from firmware_sim.clock import PlantClock

SUPPORTED_MODES = (Mode.CYCLIC_SYNC_TORQUE,)
_TORQUE_STATES = (State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE, State.FAULT_REACTION_ACTIVE)


class Cia402Drive(Node):
    def __init__(
        self,
        od: Any,
        send: SendFn,
        bus: BusConfig,
        emu: EmulatorConfig,
        plant: Plant,
        motor: Motor,
        clock: PlantClock,
    ) -> None:
        super().__init__(bus.drive_node_id, od, send, clock)
        self.bus, self.emu = bus, emu
        self.plant, self.motor = plant, motor
        self.scaling = DeviceUnits.from_bus(bus)
        self.state = State.NOT_READY_TO_SWITCH_ON
        self.transitions: list[tuple[State, State, tuple[int, ...]]] = []
        self._demand = 0.0  # torque demand (N·m) held over the next cycle
        self.sensing = DriveSensing(self.store, plant, motor, self.scaling)  # 0x6064/0x606C/0x6077/0x6078
        self.limit_active = False
        self.error_code = 0
        self.error_register = 0
        self._prev_cw = 0
        self._ramp_from = 0.0
        self._ramp_step = 0
        self.watchdogs = DriveWatchdogs(self, clock, bus.rpdo_timeout_cycles)
        self.watchdog_events: list[tuple[str, int]] = []  # (kind, sync count) for diagnostics and tests
        self.sync_count = 0
        r, h = self.store.read_hooks, self.store.write_hooks
        r[(Obj.STATUSWORD, 0)] = self.statusword
        r[(Obj.ERROR_CODE, 0)] = lambda: self.error_code
        r[(Obj.ERROR_REGISTER, 0)] = lambda: self.error_register
        h[Obj.CONTROLWORD] = self._controlword_hook
        h[Obj.MODES_OF_OPERATION] = self._mode_hook
        h[Obj.RPDO_COMM] = self._rpdo1_comm_hook
        h[Obj.MAX_TORQUE] = self._max_torque_hook

    @property
    def demand(self) -> float:
        """Torque demand (N·m) held over the next cycle."""
        return self._demand

    @demand.setter
    def demand(self, value: float) -> None:
        if value != self._demand:
            self.clock.input_changing(self._demand)
        self._demand = value

    def _cut(self) -> None:
        """Power stage off: no current at once."""
        self.clock.input_changing(self._demand)
        self.motor.cut()

    def cut_without_clock(self) -> None:
        """Torque off without telling the clock: the emulator's last resort when the plant bookkeeping
        may be what failed (the clock's tick grid then no longer describes what the plant got)."""
        self._demand = 0.0
        self.motor.cut()

    # ---- deployment values (what a commissioned drive has stored) ----------------------------------------
    def apply_deployment(self) -> None:
        b, s = self.bus, self.store
        s.set(Obj.COMM_CYCLE_PERIOD, 0, b.cycle_period_us)
        s.set(Obj.HEARTBEAT_PRODUCER, 0, b.heartbeat_producer_ms)
        s.set(Obj.HEARTBEAT_CONSUMER, 1, heartbeat_consumer_entry(b.controller_node_id, b.heartbeat_consumer_ms))
        s.set(Obj.SYNC_COUNTER_OVERFLOW, 0, b.sync_counter_overflow)
        layout = b.pdo
        od = self.store.od
        for kind, n, specs in (
            ("rpdo", 1, layout.drive_rpdo1),
            ("tpdo", 1, layout.drive_tpdo1),
            ("tpdo", 2, layout.drive_tpdo2),
        ):
            entries = [pdo_entry(od, *parse_entry_spec(spec)) for spec in specs]
            cob = rpdo_cob_id(n, self.node_id) if kind == "rpdo" else tpdo_cob_id(n, self.node_id)
            self.pdo.configure(kind, n, cob if entries else cob | COB_ID_INVALID, entries)
        period_ms = b.cycle_period_us / 1000.0
        s.set(Obj.RPDO_COMM, 5, max(1, math.ceil(b.rpdo_timeout_cycles * period_ms - 1e-9)))
        self.watchdogs.rpdo_timeout_cycles = b.rpdo_timeout_cycles

    def on_reset_application(self) -> None:
        b, e, s = self.bus, self.emu, self.store
        s.set(Obj.ABORT_CONNECTION_OPTION, 0, e.abort_connection_option)
        s.set(Obj.QUICK_STOP_OPTION, 0, e.quick_stop_option)
        s.set(Obj.MAX_TORQUE, 0, b.max_torque_permille)
        s.set(Obj.RATED_TORQUE, 0, round(b.rated_torque * 1000))
        s.set(Obj.RATED_CURRENT, 0, round(b.rated_torque / self.motor.kt_joint * 1000))
        s.set(Obj.SUPPORTED_MODES, 0, supported_modes_bits(list(SUPPORTED_MODES)))
        self.state = State.NOT_READY_TO_SWITCH_ON
        self.transitions.append((State.NOT_READY_TO_SWITCH_ON, State.NOT_READY_TO_SWITCH_ON, (0,)))
        self.demand = 0.0
        self._cut()
        self.error_code = self.error_register = 0
        self._prev_cw = 0
        self._enter(State.SWITCH_ON_DISABLED, (1,))  # initialisation done

    # ---- object hooks ------------------------------------------------------------------------------------
    def _controlword_hook(self, index: int, sub: int, value: Value) -> None:
        assert isinstance(value, int)
        self.controlword(value)

    def _mode_hook(self, index: int, sub: int, value: Value) -> None:
        if value != Mode.NO_MODE and value not in SUPPORTED_MODES:
            raise SdoRefusedError(SdoAbortCode.INVALID_VALUE)  # 0x6061 keeps showing the active mode
        self.store.set(Obj.MODES_DISPLAY, 0, value)

    def _max_torque_hook(self, index: int, sub: int, value: Value) -> None:
        # Like a real drive, 0x6072 cannot be raised past the hardware's own rating, whoever writes it
        # (SDO or a PDO mapping it): the configured limit is the host's business, this one the drive's.
        assert isinstance(value, int)
        if self.scaling.permille_to_torque(value) > self.emu.peak_torque * (1.0 + 1e-12):
            raise SdoRefusedError(SdoAbortCode.INVALID_VALUE)  # 0x06090030 value range exceeded

    def _rpdo1_comm_hook(self, index: int, sub: int, value: Value) -> None:
        self.pdo._comm_hook(index, sub, value)
        if sub == 5:
            assert isinstance(value, int)
            period_ms = self.store.get_int(Obj.COMM_CYCLE_PERIOD) / 1000.0 or self.bus.cycle_period_us / 1000.0
            self.watchdogs.rpdo_timeout_cycles = 0 if value == 0 else max(1, math.ceil(value / period_ms - 1e-9))

    # ---- state machine -----------------------------------------------------------------------------------
    @property
    def mode_display(self) -> int:
        return self.store.get_int(Obj.MODES_DISPLAY)

    def statusword(self) -> int:
        sw = state_bits(self.state) | SW.REMOTE
        if self.state in (State.READY_TO_SWITCH_ON, State.SWITCHED_ON, *_TORQUE_STATES):
            sw |= SW.VOLTAGE_ENABLED
        if self.state is State.OPERATION_ENABLED and self.mode_display == Mode.CYCLIC_SYNC_TORQUE:
            sw |= SW.FOLLOWS_COMMAND
        if self.limit_active:
            sw |= SW.INTERNAL_LIMIT
        return sw

    def _enter(self, new: State, numbers: tuple[int, ...]) -> None:
        old = self.state
        self.state = new
        self.transitions.append((old, new, numbers))
        if new is State.OPERATION_ENABLED:
            self.watchdogs.arm()
        elif new in (State.QUICK_STOP_ACTIVE, State.FAULT_REACTION_ACTIVE):
            self._ramp_from, self._ramp_step = self.demand, 0
        else:
            self.demand = 0.0  # voltage/operation disabled: power stage off at once
            self._cut()

    def controlword(self, cw: int) -> None:
        """Process a controlword (from SDO at once, from a synchronous RPDO at SYNC)."""
        cmd = decode_controlword(cw)
        edge = bool(cw & 0x80) and not self._prev_cw & 0x80
        self._prev_cw = cw
        option = self.store.get_int(Obj.QUICK_STOP_OPTION)
        tr = apply_command(self.state, cmd, edge, quick_stop_stays(option))
        if not tr.numbers:
            return
        if 15 in tr.numbers:
            self.error_code, self.error_register = 0, 0
            self.emcy(EmcyCode.NO_ERROR, 0)
        self._enter(tr.state, tr.numbers)
        if tr.state is State.QUICK_STOP_ACTIVE and option == QuickStopOption.DISABLE_DRIVE:
            self._enter(State.SWITCH_ON_DISABLED, (12,))
        if cmd is Command.ENABLE_OPERATION and self.state is State.OPERATION_ENABLED:
            self.demand = self._commanded_torque()

    def fault(self, code: int, register_bits: int, immediate: bool = False) -> None:
        """Device fault: EMCY, fault reaction (ramp, or at once), then Fault until a fault reset."""
        self.emcy(code, register_bits)
        if self.state in (State.FAULT, State.FAULT_REACTION_ACTIVE):
            return
        self.error_code, self.error_register = code, register_bits | ErrorRegister.GENERIC
        self._enter(State.FAULT_REACTION_ACTIVE, (13,))
        if immediate or self.emu.stop_ramp_cycles == 0:
            self._finish_fault_reaction()

    def _finish_fault_reaction(self) -> None:
        self.demand = 0.0
        self._cut()
        self._enter(State.FAULT, (14,))

    def abort_connection(self, code: int, immediate: bool) -> None:
        """Loss of the controller: EMCY ``code`` and the 0x6007 reaction (while torque can flow)."""
        self.watchdog_events.append((emcy_name(code), self.sync_count))
        option = self.store.get_int(Obj.ABORT_CONNECTION_OPTION)
        if self.state not in (State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE) or option == 0:
            self.emcy(code, ErrorRegister.COMMUNICATION)
            return
        if option == AbortConnectionOption.FAULT:
            self.fault(code, ErrorRegister.COMMUNICATION, immediate)
            return
        self.emcy(code, ErrorRegister.COMMUNICATION)
        if option == AbortConnectionOption.DISABLE_VOLTAGE:
            self._enter(State.SWITCH_ON_DISABLED, (9,) if self.state is State.OPERATION_ENABLED else (12,))
        elif option == AbortConnectionOption.QUICK_STOP and self.state is State.OPERATION_ENABLED:
            self._enter(State.QUICK_STOP_ACTIVE, (11,))
            qs = self.store.get_int(Obj.QUICK_STOP_OPTION)
            if immediate or qs == QuickStopOption.DISABLE_DRIVE:
                self._enter(State.SWITCH_ON_DISABLED, (12,))

    # ---- torque ------------------------------------------------------------------------------------------
    def _commanded_torque(self) -> float:
        if self.mode_display != Mode.CYCLIC_SYNC_TORQUE:
            return 0.0
        raw = self.store.get_int(Obj.TARGET_TORQUE)
        limit = self.store.get_int(Obj.MAX_TORQUE)
        clamped = max(-limit, min(limit, raw))
        tau = self.scaling.permille_to_torque(clamped)
        self.limit_active = clamped != raw or abs(tau) > self.motor.torque_limit
        return tau

    def cycle(self) -> None:
        """One drive cycle: ramps, automatic transitions, the torque demand for the next cycle."""
        if self.state in (State.QUICK_STOP_ACTIVE, State.FAULT_REACTION_ACTIVE):
            self._ramp_step += 1
            n = self.emu.stop_ramp_cycles
            frac = 0.0 if n == 0 else max(0.0, 1.0 - self._ramp_step / n)
            self.demand = self._ramp_from * frac
            if frac == 0.0:
                self.demand = 0.0
                if self.state is State.FAULT_REACTION_ACTIVE:
                    self._finish_fault_reaction()
                elif not quick_stop_stays(self.store.get_int(Obj.QUICK_STOP_OPTION)):
                    self._enter(State.SWITCH_ON_DISABLED, (12,))
        elif self.state is State.OPERATION_ENABLED:
            self.demand = self._commanded_torque()
        else:
            self.demand = 0.0
            self.limit_active = False

    # ---- SYNC --------------------------------------------------------------------------------------------
    def sync_begin(self, counter: int | None, now: float) -> None:
        self.sync_count += 1
        self.watchdogs.at_sync(now, self.rpdo_since_sync)

    def sync_end(self, counter: int | None, now: float) -> None:
        self.cycle()
        self.watchdogs.cycled(now)
        self.sensing.sample()

    # ---- controller loss -----------------------------------------------------------------------------------
    def heartbeat_lost(self, node_id: int, now: float) -> None:
        self.abort_connection(EmcyCode.HEARTBEAT, immediate=self.clock.cuts_at_once)

    def poll(self, now: float) -> None:
        self.watchdogs.between_syncs(now)
        super().poll(now)  # after the watchdogs, so their EMCYs leave in this same poll

    def on_leave_operational(self) -> None:
        if self.state in (State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE):
            self.abort_connection(EmcyCode.COMMUNICATION, immediate=True)
