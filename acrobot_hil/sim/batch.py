"""Vectorised closed-loop simulation of many Acrobot cases at once.

One numpy array per state component holds every case of a chunk; each RK4 stage
is a handful of whole-array operations, so the Python interpreter runs once per
time step, not once per case. The plant step, the sensor and the actuator are the
closed-loop core's (``acrobot_hil.closedloop``) with ``xp=numpy``, the same
expressions the offline simulator runs with floats. The controller is sampled at
the control rate through its ``torque_batch`` and held (zero-order hold) between
samples, exactly as the real loop and the scalar ``rk4_step`` simulation do.

Per-case variation (torque limit, noise levels, delays, plant friction, random
passive-joint torque pulses) lives in :class:`CaseParams` (``sim.cases``), whose arrays
are sliced with the initial states, so a whole robustness category can run as one batch;
the outcomes are ``sim.outcome``'s. This module is the integrator and the chunk driver.

Chunks are independent, so they are handed to any ``concurrent.futures.Executor``
(a ``ProcessPoolExecutor``, or Dask's ``Client.get_executor()`` to scale past
one machine); without one they run in this process.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Executor, Future, as_completed
from dataclasses import replace
from typing import Any

import numpy as np

from acrobot_hil.closedloop.actuation import Actuator
from acrobot_hil.closedloop.core import PlantStep, Sensor, SensorSpec
from acrobot_hil.closedloop.success import Settling
from acrobot_hil.config.models import PlantParams
from acrobot_hil.control.batch import BatchLaw
from acrobot_hil.dynamics import AcrobotModel, JointState
from acrobot_hil.sim.cases import BatchSettings, CaseParams, FloatArray, pulse_schedule
from acrobot_hil.sim.outcome import BatchResult, Outcome, classify

ControllerFactory = Callable[[], BatchLaw]
"""Builds a fresh controller per chunk; must be picklable to run on a process or Dask executor."""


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
    n = len(cases)
    tp, ta, wp, wa = (np.array(v, dtype=float, copy=True).reshape(n) for v in initial)
    rng = np.random.default_rng([settings.seed, chunk_index])
    controller = factory()
    controller.reset()

    dt = settings.step
    n_sub = settings.steps_per_control
    n_steps = settings.total_steps
    n_periods = -(-n_steps // n_sub)
    window_step = max(0, n_steps - round(settings.helicopter_window / dt))

    if any(bool(np.any(getattr(cases, k))) for k in ("viscous_p", "viscous_a", "coulomb_p", "coulomb_a")):
        # Friction per case: the model's friction fields become arrays (dynamics.model computes them as given).
        per_case: dict[str, Any] = {k: getattr(cases, k) for k in ("viscous_p", "viscous_a", "coulomb_p", "coulomb_a")}
        m = replace(m, **per_case)
    noisy = bool(np.any(cases.angle_noise_std) or np.any(cases.velocity_noise_std))
    sensor = Sensor(
        SensorSpec(
            counts_p=cases.counts_per_rev,
            counts_a=cases.counts_per_rev,
            difference_velocity=cases.difference_velocity,
            velocity_sample_steps=settings.velocity_sample_steps if np.any(cases.difference_velocity) else 1,
            velocity_filter_tau=settings.velocity_filter_tau,
            delay_steps=cases.measurement_delay_steps if np.any(cases.measurement_delay_steps) else 0,
            angle_noise_std=cases.angle_noise_std,
            velocity_noise_std=cases.velocity_noise_std,
        ),
        dt,
        rng=rng if noisy else None,
        always_draw=True,  # every channel once any is noisy: the sweeps' seeded stream since they exist
        xp=np,
    )
    d_c = cases.command_delay_periods
    act = Actuator(
        limit=cases.torque_limit,
        delay_periods=d_c if np.any(d_c) else 0,
        substep=dt,
        noise_std=cases.torque_noise_std,
        rng=rng if np.any(cases.torque_noise_std) else None,
        initial=np.zeros(n),
        xp=np,
    )

    if pulses is not None and settings.pulse_count:
        p_start, p_sign = pulses
        p_amp = cases.pulse_amplitude[:, None] * p_sign
        p_end = p_start + settings.pulse_duration

        def passive_torque(t: float) -> Any:
            return np.sum(np.where((p_start <= t) & (t < p_end), p_amp, 0.0), axis=1)

        step = PlantStep(m, dt, disturbances=settings.disturbances, passive_torque=passive_torque, xp=np)
    else:
        step = PlantStep(m, dt, disturbances=settings.disturbances, xp=np)

    peak = np.zeros(n)
    peak_raw = np.zeros(n)
    dead = np.zeros(n, dtype=bool)
    settling = Settling(n, angle_tol=settings.converge_angle, rate_tol=settings.converge_rate)
    ta_window = ta.copy()
    rec_t: list[float] = []
    rec: list[FloatArray] = []
    report_every = max(1, n_steps // 100)
    live_peak = [peak]

    def gate(tau: Any) -> Any:
        tau = np.where(dead, 0.0, tau)
        live_peak[0] = np.maximum(live_peak[0], np.abs(tau))
        return tau

    window = [ta_window]

    def freeze_blown_up(s: JointState) -> JointState:
        tp, ta, wp, wa = s
        bad = ~(np.isfinite(tp) & np.isfinite(ta) & (np.abs(wp) < settings.max_rate))
        bad |= ~(np.isfinite(wa) & (np.abs(wa) < settings.max_rate))
        if not bad.any():
            return s
        # Freeze blown-up cases at rest so they cannot poison the others' arithmetic (nor the controller's).
        dead[:] |= bad
        return JointState(*(np.where(dead, 0.0, v) for v in s))

    def on_substep(j: int, t: float, s: JointState, tau: Any) -> None:
        if j + 1 == window_step:
            window[0] = s.theta_a.copy()
        if settings.record_every and j % settings.record_every == 0:
            rec_t.append(t)
            rec.append(np.stack([s.theta_p, s.theta_a, s.omega_p, s.omega_a, tau], axis=-1))
        if progress is not None and (j + 1) % report_every == 0:
            progress((j + 1) / n_steps)

    with np.errstate(all="ignore"):
        state = JointState(tp, ta, wp, wa)
        sensor.observe(0, state)
        for k in range(n_periods):
            j0 = k * n_sub
            t = j0 * dt
            settling.update(t, state)  # the success criterion's clock, every control tick as in ``simulate``
            raw = np.asarray(controller.torque_batch(sensor.read(), t), dtype=float)
            raw = np.broadcast_to(raw, (n,))
            peak_raw = np.maximum(peak_raw, np.where(dead, 0.0, np.abs(raw)))
            act.command(raw)
            times = [j * dt for j in range(j0, min(j0 + n_sub, n_steps))]
            state = step.period(
                state, act, sensor, times, j0, gate=gate, on_substep=on_substep, end_of_period=freeze_blown_up
            )

    final = state
    return BatchResult(
        final=final,
        outcome=classify(final, window[0], dead, settings, settling.since),
        peak_torque=live_peak[0],
        peak_torque_raw=peak_raw,
        blown_up=dead,
        time=np.array(rec_t),
        trajectory=np.stack(rec) if rec else np.zeros((0, 0, 5)),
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


__all__ = [
    "BatchLaw",
    "BatchResult",
    "BatchSettings",
    "CaseParams",
    "ControllerFactory",
    "FloatArray",
    "Outcome",
    "classify",
    "pulse_schedule",
    "simulate_batch",
    "simulate_chunk",
]
