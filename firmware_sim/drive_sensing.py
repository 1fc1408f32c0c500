"""What the drive measures and reports at SYNC: 0x6064 position, 0x606C velocity, 0x6077 torque, 0x6078 current.

With the realistic twin the position is the counts the firmware reads and the velocity is differenced from
them (``firmware_sim.sensors``), never the true ω; with the perfect twin both are exact. The torque is that
of the motor current (the drive measures current), so the motor's lag shows in it and its ripple does not.
"""

from __future__ import annotations

from acrobot_hil.cia.cia402 import Obj
from acrobot_hil.cia.scaling import DeviceUnits
from firmware_sim.motor import Motor
from firmware_sim.plant import Plant
from firmware_sim.sensors import wrap_i32
from firmware_sim.store import ObjectStore


class DriveSensing:
    def __init__(self, store: ObjectStore, plant: Plant, motor: Motor, scaling: DeviceUnits) -> None:
        self.store, self.plant, self.motor, self.scaling = store, plant, motor, scaling
        # Torque of the motor current over the last cycle (set by the emulator at SYNC): what 0x6077 reports.
        self.measured_torque = 0.0
        # Fault injection (faults.torque_actual_at): 0x6077 reports this raw value from then on, while the
        # torque applied to the plant (and the truth frames) stay what they are: a broken torque sensor.
        self.torque_actual_override: int | None = None
        self._sample = (0, 0, 0, 0)  # position counts, velocity counts/s, torque ‰, current ‰
        r = store.read_hooks
        r[(Obj.POSITION_ACTUAL, 0)] = lambda: self._sample[0]
        r[(Obj.VELOCITY_ACTUAL, 0)] = lambda: self._sample[1]
        r[(Obj.TORQUE_ACTUAL, 0)] = lambda: self._sample[2]
        r[(Obj.CURRENT_ACTUAL, 0)] = lambda: self._sample[3]

    def sample(self) -> None:
        plant, sc = self.plant, self.scaling
        s = plant.state
        tau = self.measured_torque
        rated_current = self.store.get_int(Obj.RATED_CURRENT) / 1000.0 or 1.0
        override = self.torque_actual_override
        if plant.sensors is None or plant.filters is None:  # perfect twin: exact position and velocity
            position, velocity = sc.rad_to_drive_counts(s.theta_a), sc.rad_s_to_drive_velocity(s.omega_a)
        else:  # the firmware's: the counts it reads, and the velocity differenced from them (never ω)
            position = wrap_i32(plant.sensors.counts(plant.n, s)[0])
            velocity = sc.rad_s_to_drive_velocity(plant.filters.drive.velocity)
        self._sample = (
            position,
            velocity,
            sc.torque_to_permille(tau) if override is None else override,
            max(-32768, min(32767, round(tau / self.motor.kt_joint / rated_current * 1000.0))),
        )
