"""Offline closed-loop simulation: the closed-loop core's true plant and sensing, a sampled controller.

The plant is the one ``acrobot-hil run``'s emulator simulates, ``config.emulator.true_plant(cfg)`` (the
realistic twin by default; ``emulator: {twin: {kind: perfect}}`` for the model itself), and the sensor and
actuator are the drive/encoder firmware's (``closedloop.core.sensor_spec``/``actuator``): angles quantised to
the bus's counts, velocities differenced and filtered, the motor's lag and ripple. The controller is built by
the caller, normally from ``cfg.plant`` (the model).

Timing model (the same one the bus adds, so offline and on-bus runs compare): the controller is sampled
every ``1/control_rate`` s; it sees the state measured ``measurement_delay`` s earlier (rounded to whole plant
steps), through the sensor and with seeded Gaussian noise; its torque is clamped to ``limits.torque`` (when
``torque_saturation``) and held until the next sample. The tip-force schedule is evaluated at every plant step.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from acrobot_hil.closedloop.core import PlantStep, Sensor, actuator, sensor_spec
from acrobot_hil.closedloop.success import Settling, is_upright
from acrobot_hil.config.emulator import true_plant
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control.base import Controller
from acrobot_hil.dynamics import AcrobotModel, JointState
from acrobot_hil.dynamics.angles import wrap_angle
from acrobot_hil.dynamics.disturbance import tip_force_at

__all__ = ["Sample", "SimResult", "is_upright", "simulate", "wrap_angle"]


@dataclass(frozen=True)
class Sample:
    """One control tick: what the controller saw, what it asked for, what was applied.

    ``tau_a`` is the demand the drive holds (saturated, with torque noise, after any command delay); the
    motor's lag and ripple act on it per sub-step."""

    t: float
    true: JointState
    measured: JointState
    tau_raw: float
    tau_a: float
    fx: float
    fy: float


@dataclass(frozen=True)
class SimResult:
    samples: tuple[Sample, ...]
    converged: bool
    settling_time: float | None
    peak_torque: float
    final: JointState
    diverged: bool

    def arrays(self) -> dict[str, np.ndarray]:
        """Column arrays for plotting and tests."""
        return {
            "t": np.array([s.t for s in self.samples]),
            "theta_p": np.array([s.true.theta_p for s in self.samples]),
            "theta_a": np.array([s.true.theta_a for s in self.samples]),
            "omega_p": np.array([s.true.omega_p for s in self.samples]),
            "omega_a": np.array([s.true.omega_a for s in self.samples]),
            "tau_a": np.array([s.tau_a for s in self.samples]),
            "fx": np.array([s.fx for s in self.samples]),
        }


SampleSink = Callable[[Sample, Controller], None]


def simulate(
    cfg: AcrobotConfig,
    controller: Controller,
    *,
    sink: SampleSink | None = None,
    divergence_angle: float = 50.0,
) -> SimResult:
    """Run ``cfg.sim`` with ``controller`` on the true plant ``true_plant(cfg)``.

    ``sink`` is called once per control tick (e.g. to log). The run stops early when
    the state becomes non-finite or an angle exceeds ``divergence_angle`` rad (a
    runaway spin), and is then reported as diverged. Converged: ``closedloop.success``.
    """
    s = cfg.sim
    h = s.step
    plant = PlantStep(AcrobotModel.from_params(true_plant(cfg)), h, disturbances=s.disturbances)
    sub = round(1.0 / (s.control_rate * h))
    n_ticks = round(s.duration * s.control_rate)
    spec = sensor_spec(cfg, h)
    sensor = Sensor(
        spec,
        h,
        rng=np.random.default_rng(s.seed),
        encoder_rng=np.random.default_rng([cfg.emulator.faults.seed, 0xE7C]) if spec.encoder_noise_counts else None,
    )
    act = actuator(cfg, h, np.random.default_rng(s.seed + 1))

    init = s.initial
    state = JointState(init.theta_p, init.theta_a, init.omega_p, init.omega_a)
    controller.reset()
    samples: list[Sample] = []
    peak = 0.0
    settling = Settling()
    diverged = False
    sensor.observe(0, state)
    ticks_run = 0
    for k in range(n_ticks):
        t = k / s.control_rate
        measured = sensor.read()
        tau_raw = controller.torque(measured, t)
        tau = act.command(tau_raw)
        fx, fy = tip_force_at(s.disturbances, t)
        sample = Sample(t, state, measured, tau_raw, tau, fx, fy)
        samples.append(sample)
        if sink is not None:
            sink(sample, controller)
        peak = max(peak, abs(tau))
        settling.update(t, state)
        state = plant.period(state, act, sensor, [t + j * h for j in range(sub)], k * sub)
        ticks_run = k + 1
        if not all(map(math.isfinite, state)) or max(abs(state.theta_p), abs(state.theta_a)) > divergence_angle:
            diverged = True
            break
    final = state
    converged = not diverged and bool(settling.converged(ticks_run / s.control_rate, final))
    return SimResult(
        samples=tuple(samples),
        converged=converged,
        settling_time=settling.since if converged else None,
        peak_torque=peak,
        final=final,
        diverged=diverged,
    )
