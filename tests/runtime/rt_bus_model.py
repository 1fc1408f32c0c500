"""The closed loop as the bus defines it, without a bus: the reference for lockstep on-bus runs.

Built on the closed-loop core (``acrobot_hil.closedloop``), so the twin it models is the one ``sim`` and the
emulator model: the true plant ``true_plant(cfg)`` (realistic by default) stepped by ``PlantStep``, the
firmware's sensing by ``Sensor`` (positions quantised to the drive's and the encoder's counts, velocity
differenced over ``emulator.sensing.velocity_sample_time`` through its low-pass; exact with the perfect twin),
the motor by the core's ``Actuator`` (command delay, hold, current-loop lag, ripple). The controller is
``make_controller`` at the bus period, so the configured estimator (Kalman by default) runs in it as in ``run``.

Cycle k: the controller sees what the drive and the encoder send at SYNC k, decoded as the host decodes it; its
torque, clamped to ``limits.torque`` by the host, is quantised to per-mille of rated torque, and acts on the
plant from SYNC k+1 to SYNC k+2: the core's command delay of one period (zero torque in the first cycle).

What the bus adds on top of the core, and so this module models by hand, is the wire's integer encoding:

* The sensor hands counts out as ``counts·(2π/cpr)``; the drive sends the integer counts and the host decodes
  ``counts·2π/cpr``, a different rounding. The count is recovered from the sensor's angle (exact: an integer
  below 2**53, within a few ulps) and decoded as the host decodes it.
* Velocities travel as integer counts/s (``DeviceUnits``), positions of the perfect twin as the firmware's own
  ``floor(x + 0.5)`` rounding of the exact angle.
* The drive lags its current, not its torque: the demand is divided by the torque constant, saturated at the
  current limit, lagged, and multiplied back before the ripple (``firmware_sim.motor``): the same expressions
  as the core's ``Actuator`` in ampere, which ``_DriveActuator`` applies.
* The RK4 sub-step is the period split into whole steps (``period/round(period/step)``), and plant time
  accumulates period by period, as the emulator's ``Plant.advance`` does.

Not modelled (the caller must not configure them; ``bus_reference`` refuses): encoder noise (the emulator
draws it per tick from its own stream), faults, a coarsened advance, a twin whose sample time is not a whole
number of sub-steps, the MPC's background solves (lockstep solves inline).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from acrobot_hil.cia.scaling import DeviceUnits
from acrobot_hil.closedloop.actuation import Actuator, ripple
from acrobot_hil.closedloop.core import PlantStep, Sensor, SensorSpec, realistic_sensing
from acrobot_hil.closedloop.sensing import quantise
from acrobot_hil.config.emulator import emulator_step, sample_substeps, true_plant
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control import make_controller
from acrobot_hil.dynamics import AcrobotModel, JointState


class _DriveActuator(Actuator):
    """The core's actuator in the drive's units: commanded in ampere, torque = k_t·N·current, then ripple."""

    def __init__(
        self, kt_joint: float, current_limit: float, lag: float, substep: float, ripple_: tuple[float, int]
    ) -> None:
        # An RPDO received after SYNC k is applied at SYNC k+1: a command delay of one period.
        super().__init__(
            limit=current_limit,
            delay_periods=1,
            lag_time_constant=lag,
            substep=substep,
            ripple_fraction=ripple_[0],
            ripple_per_rev=ripple_[1],
        )
        self.kt_joint = kt_joint

    def torque(self, theta_a: float) -> float:
        tau: float = self.kt_joint * self.lag.update(self.hold.value)
        out: float = ripple(tau, theta_a, self.ripple_fraction, self.ripple_per_rev)
        return out


@dataclass(frozen=True)
class BusTrace:
    """Per cycle k < cycles: the true state at SYNC k, what the host decoded at SYNC k, the torque the
    controller asked for at k (raw, before the host's clamp), and the joint torque over the last sub-step
    before SYNC k (what ``/emulator/truth`` reports as ``tau_applied``)."""

    truth: np.ndarray
    measured: np.ndarray
    tau_raw: np.ndarray
    tau_applied: np.ndarray


def _wire_view(sc: DeviceUnits, cfg: AcrobotConfig, read: JointState, realistic: bool) -> JointState:
    """What the host decodes from the drive's and the encoder's TPDOs, given the sensor's reading."""
    enc_cpr, drv_cpr = cfg.bus.encoder_counts_per_rev, cfg.bus.drive_counts_per_rev
    if realistic:
        c_p, c_a = int(quantise(read.theta_p, enc_cpr)), int(quantise(read.theta_a, drv_cpr))
        theta_p = sc.encoder_counts_to_rad(c_p & 0xFFFFFFFF)
        theta_a = sc.drive_counts_to_rad((c_a + 0x80000000) % 0x100000000 - 0x80000000)
    else:  # the perfect twin's firmware rounds the exact angle itself
        theta_p = sc.encoder_counts_to_rad(sc.rad_to_encoder_counts(read.theta_p))
        theta_a = sc.drive_counts_to_rad(sc.rad_to_drive_counts(read.theta_a))
    return JointState(
        theta_p,
        theta_a,
        sc.encoder_speed_to_rad_s(sc.rad_s_to_encoder_speed(read.omega_p)),
        sc.drive_velocity_to_rad_s(sc.rad_s_to_drive_velocity(read.omega_a)),
    )


def bus_reference(cfg: AcrobotConfig, cycles: int) -> BusTrace:
    """The lockstep bus run of ``cfg`` for ``cycles`` cycles, modelled on the closed-loop core."""
    emu = cfg.emulator
    assert emu.clock == "lockstep", "the reference models the lockstep clock"
    assert emu.sensing.angle_noise_counts == 0.0, "the emulator's encoder noise is its own stream: not modelled"
    realistic = realistic_sensing(cfg)
    sc = DeviceUnits.from_bus(cfg.bus)
    params = true_plant(cfg)
    period = cfg.bus.cycle_period_us * 1e-6  # what the drive reads from 0x1006
    n_sub = max(1, round(period / emulator_step(cfg)))
    h = period / n_sub
    assert n_sub <= 1000, "a coarsened advance is not modelled"
    pushes = emu.disturbances if emu.disturbances is not None else cfg.sim.disturbances
    plant = PlantStep(AcrobotModel.from_params(params), h, disturbances=pushes)
    spec = SensorSpec(
        counts_p=cfg.bus.encoder_counts_per_rev if realistic else 0,
        counts_a=cfg.bus.drive_counts_per_rev if realistic else 0,
        difference_velocity=realistic,
        velocity_sample_steps=sample_substeps(cfg) if realistic else 1,
        velocity_filter_tau=emu.sensing.velocity_filter_tau if realistic else 0.0,
    )
    sensor = Sensor(spec, h)
    motor = emu.resolved_motor()
    assert motor.torque_time_constant is not None and motor.ripple_fraction is not None
    kt = motor.torque_constant * params.gear_ratio
    act = _DriveActuator(
        kt, motor.current_limit, motor.torque_time_constant, h, (motor.ripple_fraction, motor.ripple_per_rev)
    )
    ini = emu.initial if emu.initial is not None else cfg.sim.initial
    x = JointState(ini.theta_p, ini.theta_a, ini.omega_p, ini.omega_a)
    ctrl = make_controller(cfg.controller.kind, cfg, period=cfg.bus.cycle_period)
    ctrl.reset()
    limit = cfg.limits.torque
    sensor.observe(0, x)
    last_tau = [0.0]

    def on_substep(_j: int, _t: float, _s: JointState, tau: float) -> None:
        last_tau[0] = tau

    truth, measured, raw, applied = [], [], [], []
    t = 0.0  # plant time, accumulated per period as the emulator's plant does
    for k in range(cycles):
        seen = _wire_view(sc, cfg, sensor.read(), realistic)
        tau = ctrl.torque(seen, k * cfg.bus.cycle_period)
        truth.append(list(x))
        measured.append(list(seen))
        raw.append(tau)
        applied.append(last_tau[0])
        host = 0.0 if not math.isfinite(tau) else max(-limit, min(limit, tau))
        act.command(sc.permille_to_torque(sc.torque_to_permille(host)) / kt)
        x = plant.period(x, act, sensor, [t + j * h for j in range(n_sub)], k * n_sub, on_substep=on_substep)
        t += period
    return BusTrace(np.array(truth), np.array(measured), np.array(raw), np.array(applied))
