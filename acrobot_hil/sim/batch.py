"""Vectorised closed-loop simulation of many Acrobot cases at once.

One numpy array per state component holds every case of a chunk; each RK4 stage
is a handful of whole-array operations, so the Python interpreter runs once per
time step, not once per case. The controller is sampled at the control rate
through its ``torque_batch`` and held (zero-order hold) between samples, exactly
as the real loop and the scalar ``rk4_step`` simulation do.

Per-case variation (torque limit, noise levels, delays, plant friction, random
passive-joint torque pulses) lives in :class:`CaseParams`, whose arrays are sliced
with the initial states, so a whole robustness category can run as one batch.

Chunks are independent, so they are handed to any ``concurrent.futures.Executor``
(a ``ProcessPoolExecutor``, or Dask's ``Client.get_executor()`` to scale past
one machine); without one they run in this process.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, Future, as_completed
from dataclasses import dataclass, field, fields, replace
from enum import IntEnum
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from acrobot_hil.config.models import PlantParams, TipForce
from acrobot_hil.dynamics import AcrobotModel, JointState, tip_force_torques

FloatArray = NDArray[np.float64]


class BatchController(Protocol):
    """What the batch integrator needs from a controller (every ``Controller`` of this project)."""

    def torque_batch(self, state: JointState, t: float) -> Any: ...

    def reset(self) -> None: ...


ControllerFactory = Callable[[], BatchController]
"""Builds a fresh controller per chunk; must be picklable to run on a process or Dask executor."""


class Outcome(IntEnum):
    CONVERGED = 0
    DIVERGED = 1
    HELICOPTER = 2


@dataclass(frozen=True)
class BatchSettings:
    """Settings shared by every case of a batch (SI units)."""

    duration: float = 10.0
    step: float = 1e-3
    control_rate: float = 1000.0
    disturbances: tuple[TipForce, ...] = ()
    seed: int = 0
    chunk_size: int = 1024
    converge_angle: float = math.radians(2.0)
    converge_rate: float = 0.1
    helicopter_window: float = 2.0
    pulse_count: int = 0
    pulse_duration: float = 0.1
    pulse_window: tuple[float, float] = (1.0, 5.0)
    max_rate: float = 200.0
    record_every: int = 0

    @property
    def steps_per_control(self) -> int:
        ratio = 1.0 / (self.control_rate * self.step)
        n = round(ratio)
        if n < 1 or abs(ratio - n) > 1e-6:
            raise ValueError(f"control period 1/{self.control_rate} Hz is not a whole number of {self.step} s steps")
        return n

    @property
    def total_steps(self) -> int:
        return round(self.duration / self.step)


@dataclass(frozen=True)
class CaseParams:
    """Per-case arrays (length N). ``uniform`` builds them from scalars."""

    torque_limit: FloatArray
    angle_noise_std: FloatArray
    velocity_noise_std: FloatArray
    torque_noise_std: FloatArray
    measurement_delay_steps: NDArray[np.int64]
    command_delay_steps: NDArray[np.int64]
    viscous_p: FloatArray
    viscous_a: FloatArray
    coulomb_p: FloatArray
    coulomb_a: FloatArray
    pulse_amplitude: FloatArray

    @classmethod
    def uniform(
        cls,
        n: int,
        plant: PlantParams,
        settings: BatchSettings,
        *,
        torque_limit: float | None = None,
        angle_noise_std: float = 0.0,
        velocity_noise_std: float = 0.0,
        torque_noise_std: float = 0.0,
        measurement_delay: float = 0.0,
        command_delay: float = 0.0,
        pulse_amplitude: float = 0.0,
    ) -> CaseParams:
        f = plant.friction

        def full(v: float) -> FloatArray:
            return np.full(n, float(v))

        return cls(
            torque_limit=full(math.inf if torque_limit is None else torque_limit),
            angle_noise_std=full(angle_noise_std),
            velocity_noise_std=full(velocity_noise_std),
            torque_noise_std=full(torque_noise_std),
            measurement_delay_steps=np.full(n, round(measurement_delay / settings.step), dtype=np.int64),
            command_delay_steps=np.full(n, round(command_delay / settings.step), dtype=np.int64),
            viscous_p=full(f.viscous_p),
            viscous_a=full(f.viscous_a),
            coulomb_p=full(f.coulomb_p),
            coulomb_a=full(f.coulomb_a),
            pulse_amplitude=full(pulse_amplitude),
        )

    def __len__(self) -> int:
        return len(self.torque_limit)

    def take(self, idx: slice | NDArray[np.int64]) -> CaseParams:
        return CaseParams(**{f.name: getattr(self, f.name)[idx] for f in fields(self)})

    @staticmethod
    def concat(parts: Sequence[CaseParams]) -> CaseParams:
        return CaseParams(**{f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(CaseParams)})


@dataclass
class BatchResult:
    """Per-case outcome; ``trajectory`` is filled only when ``record_every`` > 0."""

    final: JointState
    outcome: NDArray[np.int8]
    peak_torque: FloatArray  # max |τ_a| applied to the plant (after limit and noise)
    peak_torque_raw: FloatArray  # max |τ_a| the controller asked for
    blown_up: NDArray[np.bool_]
    time: FloatArray = field(default_factory=lambda: np.zeros(0))
    trajectory: FloatArray = field(default_factory=lambda: np.zeros((0, 0, 5)))  # (T, N, [θp, θa, ωp, ωa, τ])

    def __len__(self) -> int:
        return len(self.outcome)

    def fractions(self) -> dict[str, float]:
        n = max(len(self.outcome), 1)
        return {o.name.lower(): float(np.count_nonzero(self.outcome == o)) / n for o in Outcome}

    @staticmethod
    def concat(parts: Sequence[BatchResult]) -> BatchResult:
        def cat(get: Callable[[BatchResult], Any], axis: int = 0) -> Any:
            return np.concatenate([get(p) for p in parts], axis=axis)

        recorded = all(p.trajectory.size for p in parts)
        return BatchResult(
            final=JointState(*(cat(lambda p, k=k: p.final[k]) for k in range(4))),  # type: ignore[misc]
            outcome=cat(lambda p: p.outcome),
            peak_torque=cat(lambda p: p.peak_torque),
            peak_torque_raw=cat(lambda p: p.peak_torque_raw),
            blown_up=cat(lambda p: p.blown_up),
            time=parts[0].time if recorded else np.zeros(0),
            trajectory=cat(lambda p: p.trajectory, axis=1) if recorded else np.zeros((0, 0, 5)),
        )


def wrap_angle(a: Any) -> Any:
    """Angle(s) wrapped to [−π, π)."""
    return (np.asarray(a) + math.pi) % (2.0 * math.pi) - math.pi


def classify(
    final: JointState,
    theta_a_window_start: FloatArray,
    blown_up: NDArray[np.bool_],
    settings: BatchSettings,
) -> NDArray[np.int8]:
    """Converged: within the angle and rate bands of upright at the end (angles modulo 2π).
    Helicopter: otherwise, if the active link made at least one full turn in the final window.
    Diverged: everything else (fell, folded, wandered, or blew up numerically)."""
    tp, ta, wp, wa = (np.asarray(v, dtype=float) for v in final)
    near = (
        (np.abs(wrap_angle(tp)) <= settings.converge_angle)
        & (np.abs(wrap_angle(ta)) <= settings.converge_angle)
        & (np.abs(wp) <= settings.converge_rate)
        & (np.abs(wa) <= settings.converge_rate)
    )
    spinning = np.abs(ta - theta_a_window_start) >= 2.0 * math.pi
    out = np.full(tp.shape, Outcome.DIVERGED, dtype=np.int8)
    out[spinning] = Outcome.HELICOPTER
    out[near] = Outcome.CONVERGED
    out[blown_up] = Outcome.DIVERGED
    return out


def _accelerations(
    m: AcrobotModel,
    tp: FloatArray,
    ta: FloatArray,
    wp: FloatArray,
    wa: FloatArray,
    tau_a: FloatArray,
    gen_p: FloatArray | float,
    cp: CaseParams | None,
    eps: float,
    fx: float,
    fy: float,
) -> tuple[FloatArray, FloatArray]:
    # dynamics.accelerations with its mass matrix and bias inlined (half the array
    # temporaries: this is the hot path), friction taken per case (``cp``; None = none)
    # and an extra generalised torque on the passive joint (the random pulses).
    s_a, c_a = np.sin(ta), np.cos(ta)
    s_pa = np.sin(tp + ta)
    h = m.a_c * s_a
    g_a = m.grav_a * s_pa
    m_pp = m.a_pp + 2.0 * m.a_c * c_a
    m_pa = m.a_pa + m.a_c * c_a
    r_p = h * (2.0 * wp + wa) * wa + m.grav_p * np.sin(tp) + g_a + gen_p
    r_a = tau_a - h * wp * wp + g_a
    if cp is not None:
        r_p = r_p - cp.viscous_p * wp - cp.coulomb_p * np.tanh(wp / eps)
        r_a = r_a - cp.viscous_a * wa - cp.coulomb_a * np.tanh(wa / eps)
    if fx != 0.0 or fy != 0.0:
        q_p, q_a = tip_force_torques(m, tp, ta, fx, fy, np)
        r_p = r_p + q_p
        r_a = r_a + q_a
    inv = 1.0 / (m_pp * m.a_aa - m_pa * m_pa)
    return (m.a_aa * r_p - m_pa * r_a) * inv, (m_pp * r_a - m_pa * r_p) * inv


def _tip_force(disturbances: Sequence[TipForce], t: float) -> tuple[float, float]:
    fx = fy = 0.0
    for d in disturbances:
        if d.t_start <= t < d.t_end:
            fx += d.fx
            fy += d.fy
    return fx, fy


def pulse_schedule(n: int, settings: BatchSettings, seed: int) -> tuple[FloatArray, FloatArray]:
    """Start times (N, K) and signs (N, K) of K passive-joint torque pulses per case."""
    rng = np.random.default_rng([seed, 0x50])
    lo, hi = settings.pulse_window
    starts = rng.uniform(lo, hi, size=(n, settings.pulse_count))
    signs = rng.choice([-1.0, 1.0], size=(n, settings.pulse_count))
    return starts, signs


def simulate_chunk(
    plant: PlantParams,
    factory: ControllerFactory,
    initial: JointState,
    cases: CaseParams,
    settings: BatchSettings,
    chunk_index: int = 0,
    pulses: tuple[FloatArray, FloatArray] | None = None,
    progress: Callable[[float], None] | None = None,
) -> BatchResult:
    """Simulate one chunk in this process. ``progress`` gets the fraction done, every ~1 %."""
    m = AcrobotModel.from_params(plant)
    eps = plant.friction.coulomb_smoothing
    n = len(cases)
    tp, ta, wp, wa = (np.array(v, dtype=float, copy=True).reshape(n) for v in initial)
    rng = np.random.default_rng([settings.seed, chunk_index])
    controller = factory()
    controller.reset()

    dt = settings.step
    n_sub = settings.steps_per_control
    n_steps = settings.total_steps
    window_step = max(0, n_steps - round(settings.helicopter_window / dt))
    idx = np.arange(n)

    # Ring buffers at plant-step resolution: the state the sensor sees d_m steps late,
    # and the torque the drive applies d_c steps after it was commanded.
    d_m, d_c = cases.measurement_delay_steps, cases.command_delay_steps
    len_m, len_c = int(d_m.max(initial=0)) + 1, int(d_c.max(initial=0)) + 1
    hist = np.empty((len_m, 4, n))
    hist[:] = np.stack([tp, ta, wp, wa])[None]
    cmd_hist = np.zeros((len_c, n))

    peak = np.zeros(n)
    peak_raw = np.zeros(n)
    dead = np.zeros(n, dtype=bool)
    ta_window = ta.copy()
    held = np.zeros(n)
    tau = held
    has_friction = any(bool(np.any(getattr(cases, k))) for k in ("viscous_p", "viscous_a", "coulomb_p", "coulomb_a"))
    fric: CaseParams | None = cases if has_friction else None
    noisy = bool(np.any(cases.angle_noise_std) or np.any(cases.velocity_noise_std))
    torque_noisy = bool(np.any(cases.torque_noise_std))
    if pulses is not None and settings.pulse_count:
        p_start, p_sign = pulses
        p_amp = cases.pulse_amplitude[:, None] * p_sign
    else:
        p_start = p_amp = np.zeros((n, 0))
    rec_t: list[float] = []
    rec: list[FloatArray] = []
    report_every = max(1, n_steps // 100)

    with np.errstate(all="ignore"):
        for j in range(n_steps):
            t = j * dt
            sample = j % n_sub == 0
            if len_m > 1:
                hist[j % len_m] = (tp, ta, wp, wa)
            if sample:
                if len_m > 1:
                    meas = hist[(j - d_m) % len_m, :, idx].T
                    mtp, mta, mwp, mwa = meas[0], meas[1], meas[2], meas[3]
                else:
                    mtp, mta, mwp, mwa = tp, ta, wp, wa
                if noisy:
                    mtp = mtp + rng.standard_normal(n) * cases.angle_noise_std
                    mta = mta + rng.standard_normal(n) * cases.angle_noise_std
                    mwp = mwp + rng.standard_normal(n) * cases.velocity_noise_std
                    mwa = mwa + rng.standard_normal(n) * cases.velocity_noise_std
                raw = np.asarray(controller.torque_batch(JointState(mtp, mta, mwp, mwa), t), dtype=float)
                raw = np.broadcast_to(raw, (n,))
                peak_raw = np.maximum(peak_raw, np.where(dead, 0.0, np.abs(raw)))
                held = np.clip(raw, -cases.torque_limit, cases.torque_limit)
                if torque_noisy:
                    held = held + rng.standard_normal(n) * cases.torque_noise_std
            if len_c > 1:
                cmd_hist[j % len_c] = held
                tau = np.where(dead, 0.0, np.nan_to_num(cmd_hist[(j - d_c) % len_c, idx], nan=0.0))
                peak = np.maximum(peak, np.abs(tau))
            elif sample:
                tau = np.where(dead, 0.0, np.nan_to_num(held, nan=0.0))
                peak = np.maximum(peak, np.abs(tau))
            fx, fy = _tip_force(settings.disturbances, t)
            gen_p: FloatArray | float = 0.0
            if p_amp.shape[1]:
                on = (p_start <= t) & (t < p_start + settings.pulse_duration)
                gen_p = np.sum(np.where(on, p_amp, 0.0), axis=1)
            tp, ta, wp, wa = _rk4(m, tp, ta, wp, wa, tau, gen_p, fric, eps, fx, fy, dt)
            if j % n_sub == n_sub - 1:
                bad = ~(np.isfinite(tp) & np.isfinite(ta) & (np.abs(wp) < settings.max_rate))
                bad |= ~(np.isfinite(wa) & (np.abs(wa) < settings.max_rate))
                if bad.any():
                    # Freeze blown-up cases at rest so they cannot poison the others' arithmetic.
                    dead |= bad
                    tp, ta, wp, wa = (np.where(dead, 0.0, v) for v in (tp, ta, wp, wa))
            if j + 1 == window_step:
                ta_window = ta.copy()
            if settings.record_every and j % settings.record_every == 0:
                rec_t.append(t)
                rec.append(np.stack([tp, ta, wp, wa, tau], axis=-1))
            if progress is not None and (j + 1) % report_every == 0:
                progress((j + 1) / n_steps)

    final = JointState(tp, ta, wp, wa)
    return BatchResult(
        final=final,
        outcome=classify(final, ta_window, dead, settings),
        peak_torque=peak,
        peak_torque_raw=peak_raw,
        blown_up=dead,
        time=np.array(rec_t),
        trajectory=np.stack(rec) if rec else np.zeros((0, 0, 5)),
    )


def _rk4(
    m: AcrobotModel,
    tp: FloatArray,
    ta: FloatArray,
    wp: FloatArray,
    wa: FloatArray,
    tau: FloatArray,
    gen_p: FloatArray | float,
    cp: CaseParams | None,
    eps: float,
    fx: float,
    fy: float,
    dt: float,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    # Same stages as dynamics.integrate.rk4_step (tested against it).
    h = 0.5 * dt
    a1p, a1a = _accelerations(m, tp, ta, wp, wa, tau, gen_p, cp, eps, fx, fy)
    w2p, w2a = wp + h * a1p, wa + h * a1a
    a2p, a2a = _accelerations(m, tp + h * wp, ta + h * wa, w2p, w2a, tau, gen_p, cp, eps, fx, fy)
    w3p, w3a = wp + h * a2p, wa + h * a2a
    a3p, a3a = _accelerations(m, tp + h * w2p, ta + h * w2a, w3p, w3a, tau, gen_p, cp, eps, fx, fy)
    w4p, w4a = wp + dt * a3p, wa + dt * a3a
    a4p, a4a = _accelerations(m, tp + dt * w3p, ta + dt * w3a, w4p, w4a, tau, gen_p, cp, eps, fx, fy)
    k = dt / 6.0
    return (
        tp + k * (wp + 2.0 * w2p + 2.0 * w3p + w4p),
        ta + k * (wa + 2.0 * w2a + 2.0 * w3a + w4a),
        wp + k * (a1p + 2.0 * a2p + 2.0 * a3p + a4p),
        wa + k * (a1a + 2.0 * a2a + 2.0 * a3a + a4a),
    )


def simulate_batch(
    plant: PlantParams,
    factory: ControllerFactory,
    initial: JointState,
    settings: BatchSettings,
    cases: CaseParams | None = None,
    *,
    executor: Executor | None = None,
    progress: Callable[[float], None] | None = None,
) -> BatchResult:
    """Simulate every case of ``initial`` (arrays of equal length) in chunks of ``settings.chunk_size``.

    With an ``executor`` each chunk is one submitted task (``plant``, ``factory`` and
    the arrays must pickle); ``progress`` then advances per finished chunk.
    """
    n = int(np.asarray(initial.theta_p).size)
    if cases is None:
        cases = CaseParams.uniform(n, plant, settings)
    if len(cases) != n:
        raise ValueError(f"{len(cases)} case parameter rows for {n} initial states")
    init = JointState(*(np.broadcast_to(np.asarray(v, dtype=float), (n,)) for v in initial))
    pulses = pulse_schedule(n, settings, settings.seed) if settings.pulse_count else None
    bounds = [(s, min(s + settings.chunk_size, n)) for s in range(0, n, max(1, settings.chunk_size))]

    def args(
        k: int,
    ) -> tuple[PlantParams, ControllerFactory, JointState, CaseParams, BatchSettings, int, Any]:
        lo, hi = bounds[k]
        part = JointState(*(v[lo:hi] for v in init))
        p = None if pulses is None else (pulses[0][lo:hi], pulses[1][lo:hi])
        return plant, factory, part, cases.take(slice(lo, hi)), settings, k, p

    results: list[BatchResult | None] = [None] * len(bounds)
    if executor is None:
        for k in range(len(bounds)):
            done_before = bounds[k][0] / n

            def chunk_progress(frac: float, k: int = k, base: float = done_before) -> None:
                if progress is not None:
                    progress(base + frac * (bounds[k][1] - bounds[k][0]) / n)

            results[k] = simulate_chunk(*args(k), chunk_progress)
    else:
        futures: dict[Future[BatchResult], int] = {
            executor.submit(simulate_chunk, *args(k)): k for k in range(len(bounds))
        }
        done = 0
        for fut in as_completed(futures):
            k = futures[fut]
            results[k] = fut.result()
            done += bounds[k][1] - bounds[k][0]
            if progress is not None:
                progress(done / n)
    return BatchResult.concat([r for r in results if r is not None])


def with_duration(settings: BatchSettings, duration: float) -> BatchSettings:
    return replace(settings, duration=duration)
