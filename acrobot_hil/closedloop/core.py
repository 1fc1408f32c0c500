"""The closed-loop core: the true plant's step and the sensor between it and the controller.

One control period of the plant is (``PlantStep.period``), per RK4 sub-step of ``step`` seconds:

    actuation (``closedloop.actuation.Actuator.torque``: held demand → motor lag → ripple)
      → RK4 (``dynamics.integrate.rk4_step``; friction and rotor inertia from the true ``PlantParams``
        through ``dynamics.model``; tip forces and an optional passive-joint torque)
      → sensing (``Sensor.observe``: delay line, quantisation and velocity differencing on their grid).

Between periods the driver reads the sensor (``Sensor.read``: what the controller sees), asks its controller
and hands the command to the actuator (``Actuator.command``). The offline simulator (``sim.offline``) drives
it with floats (``xp=math``), the batch sweeps (``sim.batch``, hence ``roa`` and ``robust``) with one numpy
array element per case (``xp=numpy``): the same expressions, so a batch case equals its scalar run.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np

from acrobot_hil.closedloop.actuation import Actuator
from acrobot_hil.closedloop.sensing import DelayLine, DifferenceVelocity, add_noise, counts_to_angle, quantise
from acrobot_hil.config.models import AcrobotConfig, TipForce
from acrobot_hil.dynamics.disturbance import tip_force_at
from acrobot_hil.dynamics.integrate import rk4_step
from acrobot_hil.dynamics.model import AcrobotModel
from acrobot_hil.dynamics.state import JointState

Num = Any


@dataclass(frozen=True)
class SensorSpec:
    """What the sensor does. Fields may be per-case arrays (batch) where noted.

    ``counts_p``/``counts_a``: counts per revolution the angle is quantised to (0 = exact; per case).
    ``difference_velocity``: the velocity is the firmware's count difference over ``velocity_sample_steps``
    plant steps through a low-pass of ``velocity_filter_tau`` s (needs counts > 0), else the true velocity
    (per case). ``delay_steps``: plant steps between the plant and the controller's view (per case).
    ``angle_noise_std``/``velocity_noise_std``: Gaussian noise (rad, rad/s) added to what the controller
    reads (per case). ``encoder_noise_counts``: Gaussian noise (counts) on the position before it is
    quantised, so it reaches the differenced velocity too.
    """

    counts_p: Num = 0
    counts_a: Num = 0
    difference_velocity: Num = False
    velocity_sample_steps: int = 1
    velocity_filter_tau: float = 0.0
    delay_steps: Num = 0
    angle_noise_std: Num = 0.0
    velocity_noise_std: Num = 0.0
    encoder_noise_counts: float = 0.0

    @property
    def quantised(self) -> bool:
        return bool(np.any(self.counts_p) or np.any(self.counts_a))


class Sensor:
    """The measurement pipeline of one run (floats) or one batch (arrays of ``n`` cases).

    ``observe(j, s)`` with the true state at every plant step ``j`` (0 = the initial state);
    ``read()`` at a control tick returns the state the controller sees. Noise draws are seeded by ``rng``
    (``always_draw``: every channel is drawn once any is noisy, the batch sweeps' historical stream) and
    ``encoder_rng`` (encoder counts noise).
    """

    def __init__(
        self,
        spec: SensorSpec,
        step: float,
        *,
        rng: np.random.Generator | None = None,
        encoder_rng: np.random.Generator | None = None,
        always_draw: bool = False,
        xp: ModuleType = math,
    ) -> None:
        self.spec = spec
        self.xp = xp
        self.rng = rng
        self.encoder_rng = encoder_rng
        self.always_draw = always_draw
        self._batch = xp is not math
        self._quantised = spec.quantised
        self._difference = bool(np.any(spec.difference_velocity))
        if self._difference and not self._quantised:
            raise ValueError("a differenced velocity needs quantised positions (counts per revolution > 0)")
        self._per_case_delay = np.ndim(spec.delay_steps) > 0
        t_s = spec.velocity_sample_steps * step
        self._vel: tuple[DifferenceVelocity, DifferenceVelocity] | None = None
        if self._difference:
            self._vel = (
                DifferenceVelocity(self._safe(spec.counts_p), t_s, spec.velocity_filter_tau, xp),
                DifferenceVelocity(self._safe(spec.counts_a), t_s, spec.velocity_filter_tau, xp),
            )
        self._delay: DelayLine | None = None
        self._now: JointState = JointState(0.0, 0.0, 0.0, 0.0)
        self._counts: tuple[Num, Num] = (0.0, 0.0)
        self._counts_step = -1

    def _safe(self, counts: Num) -> Num:
        """Counts per revolution with 0 (exact) replaced by 1, so per-case arithmetic stays finite."""
        if self._batch:
            return np.where(np.asarray(counts) > 0, counts, 1)
        return counts if counts else 1

    def _pick(self, mask: Num, a: Num, b: Num) -> Num:
        """``a`` where ``mask`` else ``b``, per case (floats: plain branch)."""
        if self._batch:
            return np.where(mask, a, b)
        return a if mask else b

    def _sample_counts(self, j: int, s: JointState) -> tuple[Num, Num]:
        """The quantised positions at plant step ``j`` (cached: one sample per step, one noise draw)."""
        if self._counts_step != j:
            tp, ta = s.theta_p, s.theta_a
            c_p, c_a = self._safe(self.spec.counts_p), self._safe(self.spec.counts_a)
            if self.spec.encoder_noise_counts and self.encoder_rng is not None:
                q_p, q_a = 2.0 * math.pi / c_p, 2.0 * math.pi / c_a
                tp = add_noise(tp, self.spec.encoder_noise_counts * q_p, self.encoder_rng, self.xp)
                ta = add_noise(ta, self.spec.encoder_noise_counts * q_a, self.encoder_rng, self.xp)
            self._counts = (quantise(tp, c_p, self.xp), quantise(ta, c_a, self.xp))
            self._counts_step = j
        return self._counts

    def observe(self, j: int, s: JointState) -> None:
        if j == 0:
            init: Any = np.stack(s) if self._per_case_delay else s
            self._delay = DelayLine(self.spec.delay_steps, init)
        assert self._delay is not None
        delayed = self._delay.push(np.stack(s) if self._per_case_delay else s)
        self._now = JointState(*delayed) if self._per_case_delay else delayed
        if self._vel is not None and j % self.spec.velocity_sample_steps == 0:
            c_p, c_a = self._sample_counts(j, self._now)
            if j == 0:
                # The firmware has been running: its filter starts at the initial rate, not at a jump.
                self._vel[0].reset(c_p, self._now.omega_p)
                self._vel[1].reset(c_a, self._now.omega_a)
            else:
                self._vel[0].update(c_p)
                self._vel[1].update(c_a)
        self._j = j

    def read(self) -> JointState:
        tp, ta, wp, wa = self._now
        if self._quantised:
            c_p, c_a = self._sample_counts(self._j, self._now)
            cp, ca = self.spec.counts_p, self.spec.counts_a
            tp = self._pick(np.asarray(cp) > 0, counts_to_angle(c_p, self._safe(cp)), tp) if np.any(cp) else tp
            ta = self._pick(np.asarray(ca) > 0, counts_to_angle(c_a, self._safe(ca)), ta) if np.any(ca) else ta
        if self._vel is not None:
            mask = self.spec.difference_velocity
            wp = self._pick(mask, self._vel[0].velocity, wp)
            wa = self._pick(mask, self._vel[1].velocity, wa)
        sp, sv, rng, xp, always = (
            self.spec.angle_noise_std,
            self.spec.velocity_noise_std,
            self.rng,
            self.xp,
            self.always_draw,
        )
        tp = add_noise(tp, sp, rng, xp, always=always)
        ta = add_noise(ta, sp, rng, xp, always=always)
        wp = add_noise(wp, sv, rng, xp, always=always)
        wa = add_noise(wa, sv, rng, xp, always=always)
        return JointState(tp, ta, wp, wa)


class PlantStep:
    """The true plant over one control period: per sub-step actuation → RK4 → sensing.

    ``passive_torque(t)``: an external torque on the passive joint (the sweeps' pulses); ``gate(tau)``
    post-processes the joint torque per sub-step (the batch zeroes blown-up cases); ``on_substep(j, t, s,
    tau)`` sees every sub-step (the batch records, takes peaks).
    """

    def __init__(
        self,
        model: AcrobotModel,
        step: float,
        *,
        disturbances: Sequence[TipForce] = (),
        passive_torque: Callable[[float], Num] | None = None,
        xp: ModuleType = math,
    ) -> None:
        self.model = model
        self.step = step
        self.disturbances = tuple(disturbances)
        self.passive_torque = passive_torque
        self.xp = xp

    def period(
        self,
        state: JointState,
        actuator: Actuator,
        sensor: Sensor | None,
        times: Sequence[float],
        first_step: int,
        *,
        gate: Callable[[Num], Num] | None = None,
        on_substep: Callable[[int, float, JointState, Num], None] | None = None,
        end_of_period: Callable[[JointState], JointState] | None = None,
    ) -> JointState:
        """Integrate one sub-step per entry of ``times`` (their start times, s), from plant step ``first_step``.

        ``end_of_period`` may replace the state after the last sub-step, before the sensor sees it (the batch
        freezes blown-up cases at rest there, so no NaN reaches a controller)."""
        h, m, xp = self.step, self.model, self.xp
        last = len(times) - 1
        for i, t in enumerate(times):
            j = first_step + i
            fx, fy = tip_force_at(self.disturbances, t) if self.disturbances else (0.0, 0.0)
            tau = actuator.torque(state.theta_a)
            if gate is not None:
                tau = gate(tau)
            tau_p = self.passive_torque(t) if self.passive_torque is not None else 0.0
            state = rk4_step(m, state, tau, h, fx, fy, xp, tau_p=tau_p)
            if i == last and end_of_period is not None:
                state = end_of_period(state)
            if on_substep is not None:
                on_substep(j, t, state, tau)
            if sensor is not None:
                sensor.observe(j + 1, state)
        return state


# -- from a config: what ``sim`` uses (the same true plant and sensing as ``run``'s emulator) ----------------


def velocity_sample_steps(cfg: AcrobotConfig, step: float) -> int:
    """Plant steps per velocity sample; ValueError when ``sensing.velocity_sample_time`` is not a whole number."""
    t_s = cfg.emulator.sensing.velocity_sample_time
    ratio = t_s / step
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-6 * max(1.0, ratio):
        raise ValueError(
            f"emulator.sensing.velocity_sample_time={t_s} s must be a whole number of plant steps ({step} s)"
        )
    return n


def realistic_sensing(cfg: AcrobotConfig) -> bool:
    """The drive/encoder firmware's sensing applies (``twin.kind: realistic``); ``perfect``: exact."""
    return cfg.emulator.twin.kind == "realistic"


def sensor_spec(cfg: AcrobotConfig, step: float) -> SensorSpec:
    """The sensor of ``acrobot-hil sim``: with the realistic twin the firmware's (angles quantised to the bus's
    encoder (θ_p) and drive (θ_a) counts, velocity differenced and filtered as ``emulator.sensing`` says, encoder
    noise); with the perfect twin exact. The ``sim`` imperfection knobs compose with either:
    ``sim.encoder_counts_per_rev`` (when set, the counts of both joints), ``measurement_delay`` and the noises."""
    s = cfg.sim
    real = realistic_sensing(cfg)
    counts_p = cfg.bus.encoder_counts_per_rev if real else 0
    counts_a = cfg.bus.drive_counts_per_rev if real else 0
    if s.encoder_counts_per_rev:
        counts_p = counts_a = s.encoder_counts_per_rev
    sens = cfg.emulator.sensing
    return SensorSpec(
        counts_p=counts_p,
        counts_a=counts_a,
        difference_velocity=real,
        velocity_sample_steps=velocity_sample_steps(cfg, step) if real else 1,
        velocity_filter_tau=sens.velocity_filter_tau if real else 0.0,
        delay_steps=round(s.measurement_delay / step),
        angle_noise_std=s.angle_noise_std,
        velocity_noise_std=s.velocity_noise_std,
        encoder_noise_counts=sens.angle_noise_counts if real else 0.0,
    )


def _resolved(value: float | None) -> float:
    if value is None:  # resolved_motor() fills every twin default; None here is a bug, not a config
        raise ValueError("unresolved motor parameter")
    return value


def actuator(cfg: AcrobotConfig, step: float, rng: np.random.Generator | None = None) -> Actuator:
    """The actuator of ``acrobot-hil sim``: ``limits.torque`` (when ``sim.torque_saturation``), seeded torque noise
    (``sim.torque_noise_std``), and the emulator motor's lag and ripple (0 with the perfect twin unless set)."""
    s, motor = cfg.sim, cfg.emulator.resolved_motor()
    return Actuator(
        limit=cfg.limits.torque if s.torque_saturation else math.inf,
        lag_time_constant=_resolved(motor.torque_time_constant),
        substep=step,
        ripple_fraction=_resolved(motor.ripple_fraction),
        ripple_per_rev=motor.ripple_per_rev,
        noise_std=s.torque_noise_std,
        rng=rng if s.torque_noise_std else None,
    )
