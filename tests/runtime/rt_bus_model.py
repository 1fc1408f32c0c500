"""The closed loop as the bus defines it, without a bus: the reference for on-bus runs.

Cycle k: the controller sees the state at SYNC k quantised to encoder counts (drive and
encoder resolutions, their rounding), its torque is quantised to per-mille of rated torque,
and it acts on the plant from SYNC k+1 to SYNC k+2 (one cycle of delay; zero torque in the
first cycle). The plant is ``acrobot_hil.dynamics.advance`` with the emulator's RK4 step.
"""

from __future__ import annotations

import math

from acrobot_hil.cia.scaling import Scaling
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control import make_controller
from acrobot_hil.dynamics import AcrobotModel, JointState, advance


def bus_reference(cfg: AcrobotConfig, cycles: int) -> list[tuple[JointState, float]]:
    """(true state at SYNC k, torque applied over the cycle ending at SYNC k+1) for k < cycles."""
    # This reference has no twin, no firmware velocity and no estimator: refuse a config it does not model.
    assert cfg.emulator.twin.kind == "perfect", "bus_reference models the perfect twin only"
    assert cfg.estimator.kind == "none", "bus_reference hands the measurement to the law as is"
    sc = Scaling.from_bus(cfg.bus)
    plant = AcrobotModel.from_params(cfg.emulator.plant or cfg.plant)
    ini = cfg.emulator.initial or cfg.sim.initial
    x = JointState(ini.theta_p, ini.theta_a, ini.omega_p, ini.omega_a)
    ctrl = make_controller(cfg.controller.kind, cfg)
    ctrl.reset()
    period = cfg.bus.cycle_period
    step = cfg.emulator.step or cfg.sim.step
    limit = cfg.limits.torque
    applied = 0.0
    out: list[tuple[JointState, float]] = []
    for k in range(cycles):
        measured = JointState(
            sc.encoder_counts_to_rad(sc.rad_to_encoder_counts(x.theta_p)),
            sc.drive_counts_to_rad(sc.rad_to_drive_counts(x.theta_a)),
            sc.encoder_speed_to_rad_s(sc.rad_s_to_encoder_speed(x.omega_p)),
            sc.drive_velocity_to_rad_s(sc.rad_s_to_drive_velocity(x.omega_a)),
        )
        tau = ctrl.torque(measured, k * period)
        tau = 0.0 if not math.isfinite(tau) else max(-limit, min(limit, tau))
        out.append((x, applied))
        x = advance(plant, x, applied, period, step)
        applied = sc.permille_to_torque(sc.torque_to_permille(tau))
    return out
