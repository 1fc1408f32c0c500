"""Offline closed-loop simulation: RK4 plant, sampled controller with zero-order hold.

Timing model (the same one the bus adds, so offline and on-bus runs compare):
the controller is sampled every ``1/control_rate`` s; it sees the state measured
``measurement_delay`` s earlier (rounded to whole plant steps), quantised to the
encoder resolution and with seeded Gaussian noise; its torque is clamped to
``limits.torque`` (when ``torque_saturation``) and held until the next sample.
The tip-force schedule is evaluated at every plant step.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control.base import Controller
from acrobot_hil.dynamics import AcrobotModel, JointState, rk4_step
from acrobot_hil.dynamics.disturbance import tip_force_at

UPRIGHT_ANGLE_TOL = math.radians(2.0)
UPRIGHT_RATE_TOL = 0.1


def wrap_angle(a: float) -> float:
    """Wrap to (−π, π]: a link that spun a full turn is upright again."""
    return math.atan2(math.sin(a), math.cos(a))


def is_upright(s: JointState) -> bool:
    return (
        abs(wrap_angle(s.theta_p)) <= UPRIGHT_ANGLE_TOL
        and abs(wrap_angle(s.theta_a)) <= UPRIGHT_ANGLE_TOL
        and abs(s.omega_p) <= UPRIGHT_RATE_TOL
        and abs(s.omega_a) <= UPRIGHT_RATE_TOL
    )


@dataclass(frozen=True)
class Sample:
    """One control tick: what the controller saw, what it asked for, what was applied."""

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


class _Measurement:
    """Delay line, quantisation and noise between the true state and the controller."""

    def __init__(self, cfg: AcrobotConfig, delay_steps: int) -> None:
        s = cfg.sim
        self._rng = np.random.default_rng(s.seed)
        self._history: deque[JointState] = deque(maxlen=delay_steps + 1)
        self._quantum = 2.0 * math.pi / s.encoder_counts_per_rev if s.encoder_counts_per_rev else 0.0
        self._angle_std = s.angle_noise_std
        self._rate_std = s.velocity_noise_std

    def push(self, true: JointState) -> None:
        self._history.append(true)

    def read(self) -> JointState:
        s = self._history[0]  # oldest retained = delayed by ``delay_steps``
        tp, ta, wp, wa = s
        if self._quantum:
            tp = round(tp / self._quantum) * self._quantum
            ta = round(ta / self._quantum) * self._quantum
        if self._angle_std:
            tp += float(self._rng.normal(0.0, self._angle_std))
            ta += float(self._rng.normal(0.0, self._angle_std))
        if self._rate_std:
            wp += float(self._rng.normal(0.0, self._rate_std))
            wa += float(self._rng.normal(0.0, self._rate_std))
        return JointState(tp, ta, wp, wa)


def simulate(
    cfg: AcrobotConfig,
    controller: Controller,
    *,
    sink: SampleSink | None = None,
    divergence_angle: float = 50.0,
) -> SimResult:
    """Run ``cfg.sim`` with ``controller`` on the plant ``cfg.plant``.

    ``sink`` is called once per control tick (e.g. to log). The run stops early when
    the state becomes non-finite or an angle exceeds ``divergence_angle`` rad (a
    runaway spin), and is then reported as diverged.
    """
    s = cfg.sim
    plant = AcrobotModel.from_params(cfg.plant)
    h = s.step
    sub = round(1.0 / (s.control_rate * h))
    n_ticks = round(s.duration * s.control_rate)
    delay_steps = round(s.measurement_delay / h)
    meas = _Measurement(cfg, delay_steps)
    rng_tau = np.random.default_rng(s.seed + 1)
    limit = cfg.limits.torque

    init = s.initial
    state = JointState(init.theta_p, init.theta_a, init.omega_p, init.omega_a)
    controller.reset()
    samples: list[Sample] = []
    peak = 0.0
    settle_from: float | None = None
    diverged = False
    t = 0.0
    meas.push(state)
    for k in range(n_ticks):
        t = k / s.control_rate
        measured = meas.read()
        tau_raw = controller.torque(measured, t)
        tau = tau_raw if math.isfinite(tau_raw) else 0.0
        if s.torque_saturation:
            tau = min(max(tau, -limit), limit)
        if s.torque_noise_std:
            tau += float(rng_tau.normal(0.0, s.torque_noise_std))
        fx, fy = tip_force_at(s.disturbances, t)
        sample = Sample(t, state, measured, tau_raw, tau, fx, fy)
        samples.append(sample)
        if sink is not None:
            sink(sample, controller)
        peak = max(peak, abs(tau))
        if is_upright(state):
            if settle_from is None:
                settle_from = t
        else:
            settle_from = None
        for j in range(sub):
            tj = t + j * h
            fx, fy = tip_force_at(s.disturbances, tj) if s.disturbances else (0.0, 0.0)
            state = rk4_step(plant, state, tau, h, fx, fy)
            meas.push(state)
        if not all(map(math.isfinite, state)) or max(abs(state.theta_p), abs(state.theta_a)) > divergence_angle:
            diverged = True
            break
    final = state
    converged = not diverged and is_upright(final) and settle_from is not None
    return SimResult(
        samples=tuple(samples),
        converged=converged,
        settling_time=settle_from if converged else None,
        peak_torque=peak,
        final=final,
        diverged=diverged,
    )
