"""Emulated CiA 406 rotary encoder on the passive joint.

Objects: 0x6001 measuring units per revolution (resolution, writable), 0x6002 total measuring
range (2^32: the UNSIGNED32 position wraps and is read as two's-complement signed), 0x6003
preset value (writing it makes the current position read as the preset), 0x6004 position value
(UNSIGNED32 counts), 0x6030:01 speed value (INTEGER32 counts/s, the project's documented
unit; CiA 406 leaves the speed unit to the device). Position and speed are sampled at SYNC.

With the realistic twin (``emulator.twin``) the position is the sensor's quantised counts (noise
optional) and the speed is differenced from them over ``emulator.sensing.velocity_sample_time``
(``firmware_sim.sensors``); with the perfect twin both come from the exact state.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from acrobot_hil.cia.cia402 import Obj
from acrobot_hil.cia.cob import tpdo_cob_id
from acrobot_hil.cia.od import pdo_entry
from acrobot_hil.cia.pdo import COB_ID_INVALID, parse_entry_spec
from acrobot_hil.config.bus import BusConfig
from firmware_sim.node import Node, SendFn
from firmware_sim.plant import Plant
from firmware_sim.store import SdoRefusedError, Value

if TYPE_CHECKING:
    from firmware_sim.clock import PlantClock

_TWO_PI = 2.0 * math.pi


class EncoderNode(Node):
    def __init__(self, od: Any, send: SendFn, bus: BusConfig, plant: Plant, clock: PlantClock) -> None:
        super().__init__(bus.encoder_node_id, od, send, clock)
        self.bus, self.plant = bus, plant
        self.offset = 0  # counts added by the preset
        self.glitch_counts = 0  # added to the next sample only (fault injection)
        self._sample = (0, 0)
        self.store.read_hooks[(Obj.ENC_POSITION, 0)] = lambda: self._sample[0]
        self.store.read_hooks[(Obj.ENC_SPEED, 1)] = lambda: self._sample[1]
        self.store.write_hooks[Obj.ENC_RESOLUTION] = self._resolution_hook
        self.store.write_hooks[Obj.ENC_PRESET] = self._preset_hook

    @property
    def resolution(self) -> int:
        return self.store.get_int(Obj.ENC_RESOLUTION) or 1

    def apply_deployment(self) -> None:
        b, s = self.bus, self.store
        s.set(Obj.COMM_CYCLE_PERIOD, 0, b.cycle_period_us)
        s.set(Obj.HEARTBEAT_PRODUCER, 0, b.heartbeat_producer_ms)
        s.set(Obj.SYNC_COUNTER_OVERFLOW, 0, b.sync_counter_overflow)
        entries = [pdo_entry(s.od, *parse_entry_spec(spec)) for spec in b.pdo.encoder_tpdo1]
        cob = tpdo_cob_id(1, self.node_id)
        self.pdo.configure("tpdo", 1, cob if entries else cob | COB_ID_INVALID, entries)

    def on_reset_application(self) -> None:
        self.store.set(Obj.ENC_RESOLUTION, 0, self.bus.encoder_counts_per_rev)
        self.store.set(0x6501, 0, self.bus.encoder_counts_per_rev)
        self.offset = 0

    def _resolution_hook(self, index: int, sub: int, value: Value) -> None:
        if not isinstance(value, int) or value <= 0:
            raise SdoRefusedError(0x06090030)
        self.store.set(0x6501, 0, value)

    def _raw_counts(self) -> int:
        plant = self.plant
        if plant.sensors is None:  # perfect twin: the exact angle, quantised at the set resolution
            theta: float = plant.state.theta_p
            return math.floor(theta * self.resolution / _TWO_PI + 0.5)
        # The sensor's own counts (bus.encoder_counts_per_rev), scaled to the resolution set in 0x6001.
        counts = int(plant.sensors.counts(plant.n, plant.state)[1])
        physical = plant.sensors.cpr_p
        return counts if self.resolution == physical else math.floor(counts * self.resolution / physical + 0.5)

    def _speed(self) -> float:
        """Speed (rad/s): exact (perfect twin) or differenced from the sensor's counts (realistic)."""
        plant = self.plant
        if plant.sensors is None or plant.filters is None:
            omega: float = plant.state.omega_p
            return omega
        velocity: float = plant.filters.encoder.velocity
        return velocity

    def _preset_hook(self, index: int, sub: int, value: Value) -> None:
        assert isinstance(value, int)
        self.offset = value - self._raw_counts()
        self.sample()

    def sync_end(self, counter: int | None, now: float) -> None:
        self.sample()

    def sample(self) -> None:
        pos = (self._raw_counts() + self.offset + self.glitch_counts) & 0xFFFFFFFF
        self.glitch_counts = 0
        speed = math.floor(self._speed() * self.resolution / _TWO_PI + 0.5)
        self._sample = (pos, max(-0x80000000, min(0x7FFFFFFF, speed)))
