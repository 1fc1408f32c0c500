"""Batch integrator: agreement with a scalar per-case loop, and classification of known fates."""

from __future__ import annotations

import math
from collections import deque
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from acrobot_hil.config.models import AcrobotConfig, Friction, PlantParams, TipForce
from acrobot_hil.control import make_controller
from acrobot_hil.control.batch import BatchController
from acrobot_hil.dynamics import AcrobotModel, JointState, rk4_step
from acrobot_hil.sim.batch import BatchSettings, CaseParams, Outcome, classify, simulate_batch

CFG = AcrobotConfig()


def seeded_states(n: int, seed: int, scale: float) -> JointState:
    rng = np.random.default_rng(seed)
    return JointState(*(rng.uniform(-scale, scale, n) for _ in range(4)))


def scalar_reference(
    plant: PlantParams,
    ctl: BatchController,
    s: JointState,
    settings: BatchSettings,
    limit: float,
    meas_delay_steps: int = 0,
) -> list[JointState]:
    """What a user would write: one case, floats, ``rk4_step`` with xp=math, ``torque`` at the control rate."""
    m = AcrobotModel.from_params(plant)
    ctl.reset()
    n_sub = settings.steps_per_control
    past: deque[JointState] = deque([s] * (meas_delay_steps + 1), maxlen=meas_delay_steps + 1)
    tau = 0.0
    out = []
    for j in range(settings.total_steps):
        t = j * settings.step
        past.append(s)
        if j % n_sub == 0:
            tau = min(limit, max(-limit, ctl.torque(past[0], t)))
        fx = fy = 0.0
        for d in settings.disturbances:
            if d.t_start <= t < d.t_end:
                fx, fy = fx + d.fx, fy + d.fy
        s = rk4_step(m, s, tau, settings.step, fx, fy)
        out.append(s)
    return out


@pytest.mark.parametrize("kind", ["lqr", "kapitza", "lqr-integral"])
def test_batch_matches_scalar_rk4_loop(kind: str) -> None:
    settings = BatchSettings(
        duration=0.3,
        step=2.5e-4,
        control_rate=1000.0,
        record_every=1,
        disturbances=(TipForce(t_start=0.05, t_end=0.2, fx=5.0, fy=-1.0),),
    )
    init = seeded_states(3, seed=7, scale=0.02)
    cases = CaseParams.uniform(3, CFG.plant, settings, torque_limit=60.0)
    res = simulate_batch(CFG.plant, lambda: make_controller(kind, CFG), init, settings, cases)
    for i in range(3):
        ref = scalar_reference(
            CFG.plant, make_controller(kind, CFG), JointState(*(float(v[i]) for v in init)), settings, 60.0
        )
        got = res.trajectory[:, i, :4]
        np.testing.assert_allclose(got, np.array(ref), rtol=1e-9, atol=1e-10)


def test_batch_matches_scalar_with_friction_and_measurement_delay() -> None:
    plant = CFG.plant.model_copy(
        update={"friction": Friction(viscous_p=0.3, viscous_a=0.2, coulomb_p=0.5, coulomb_a=0.4)}
    )
    settings = BatchSettings(duration=0.2, step=5e-4, control_rate=1000.0, record_every=1)
    init = seeded_states(3, seed=11, scale=0.02)
    cases = CaseParams.uniform(3, plant, settings, torque_limit=80.0, measurement_delay=0.003)
    assert int(cases.measurement_delay_steps[0]) == 6
    res = simulate_batch(plant, lambda: make_controller("lqr", CFG), init, settings, cases)
    for i in range(3):
        s0 = JointState(*(float(v[i]) for v in init))
        ref = scalar_reference(plant, make_controller("lqr", CFG), s0, settings, 80.0, meas_delay_steps=6)
        np.testing.assert_allclose(res.trajectory[:, i, :4], np.array(ref), rtol=1e-9, atol=1e-10)


def test_chunking_and_executor_do_not_change_results() -> None:
    init = seeded_states(10, seed=3, scale=0.05)
    base = BatchSettings(duration=0.5, step=1e-3, chunk_size=100)
    whole = simulate_batch(CFG.plant, lambda: make_controller("pfl", CFG), init, base)
    chunked = BatchSettings(duration=0.5, step=1e-3, chunk_size=3)
    with ThreadPoolExecutor(max_workers=2) as ex:
        split = simulate_batch(CFG.plant, lambda: make_controller("pfl", CFG), init, chunked, executor=ex)
    for a, b in zip(whole.final, split.final, strict=True):
        assert np.array_equal(a, b)
    assert np.array_equal(whole.outcome, split.outcome)


def test_known_fates_are_classified() -> None:
    settings = BatchSettings(duration=1.5, step=1e-3, helicopter_window=0.5)
    up = simulate_batch(CFG.plant, lambda: make_controller("lqr", CFG), JointState(*np.zeros((4, 1))), settings)
    assert up.outcome.tolist() == [Outcome.CONVERGED]
    fall = JointState(np.array([math.radians(30.0)]), *np.zeros((3, 1)))
    dropped = simulate_batch(CFG.plant, lambda: make_controller("none", CFG), fall, settings)
    assert dropped.outcome.tolist() == [Outcome.DIVERGED]
    assert dropped.peak_torque.tolist() == [0.0]


class Spinner(BatchController):
    """Drives the active joint at a constant 12 rad/s (the paper's 'helicopter' motion)."""

    def torque(self, state: JointState, t: float) -> float:
        return 40.0 * (12.0 - state.omega_a)

    def torque_batch(self, state: JointState, t: float) -> np.ndarray:
        return np.asarray(40.0 * (12.0 - np.asarray(state.omega_a)))


def test_spinning_active_link_is_helicopter() -> None:
    settings = BatchSettings(duration=2.0, step=1e-3, helicopter_window=1.0)
    res = simulate_batch(CFG.plant, Spinner, JointState(*np.zeros((4, 2))), settings)
    assert res.outcome.tolist() == [Outcome.HELICOPTER, Outcome.HELICOPTER]
    assert abs(float(res.final.theta_a[0])) > 4 * math.pi


def test_classify_wraps_theta_p_not_theta_a_and_respects_bands() -> None:
    s = BatchSettings()
    two_pi = 2.0 * math.pi
    final = JointState(
        np.array([0.0, two_pi, 0.0, math.radians(3.0), 0.0, 0.0]),
        np.array([0.0, 0.0, 0.0, 0.0, 0.0, -two_pi]),
        np.array([0.0, 0.0, 0.05, 0.0, 0.0, 0.0]),
        np.array([0.0, 0.0, 0.2, 0.0, 0.0, 0.0]),
    )
    start = final.theta_a.copy()
    out = classify(final, start, np.array([False, False, False, False, True, False]), s)
    # θ_p over the top is upright again; an elbow one full turn round (θ_a = −2π, unwrapped) is not.
    assert out.tolist() == [
        Outcome.CONVERGED,
        Outcome.CONVERGED,
        Outcome.DIVERGED,
        Outcome.DIVERGED,
        Outcome.DIVERGED,
        Outcome.DIVERGED,
    ]


def test_torque_limit_is_applied_per_case() -> None:
    settings = BatchSettings(duration=0.2, step=1e-3)
    init = JointState(np.full(2, 0.3), np.zeros(2), np.zeros(2), np.zeros(2))
    cases = CaseParams.uniform(2, CFG.plant, settings)
    cases = CaseParams(**{**cases.__dict__, "torque_limit": np.array([10.0, 100.0])})
    res = simulate_batch(CFG.plant, lambda: make_controller("lqr", CFG), init, settings, cases)
    assert res.peak_torque.tolist() == [10.0, 100.0]
    assert res.peak_torque_raw[0] > 100.0


def test_passive_joint_pulses_start_when_scheduled() -> None:
    settings = BatchSettings(
        duration=0.6, step=1e-3, pulse_count=1, pulse_duration=0.05, pulse_window=(0.2, 0.4), record_every=1
    )
    cases = CaseParams.uniform(3, CFG.plant, settings, pulse_amplitude=5.0)
    cases = CaseParams(**{**cases.__dict__, "pulse_amplitude": np.array([0.0, 5.0, 5.0])})
    res = simulate_batch(
        CFG.plant, lambda: make_controller("none", CFG), JointState(*np.zeros((4, 3))), settings, cases
    )
    assert not np.any(res.trajectory[:, 0, :4])  # no pulse: the upright equilibrium is kept exactly
    moved = np.flatnonzero(np.abs(res.trajectory[:, 1, 2]) > 0)
    assert 0.2 <= res.time[moved[0]] <= 0.4  # the first push arrives inside the pulse window
    assert abs(res.final.omega_p[1]) > 0.01


def test_noise_is_seeded() -> None:
    init = seeded_states(4, seed=2, scale=0.005)

    def run(seed: int) -> np.ndarray:
        st = BatchSettings(duration=0.2, step=1e-3, seed=seed)
        cases = CaseParams.uniform(4, CFG.plant, st, velocity_noise_std=0.05, torque_noise_std=1.0)
        return np.stack(simulate_batch(CFG.plant, lambda: make_controller("lqr", CFG), init, st, cases).final)

    assert np.array_equal(run(1), run(1))
    assert not np.array_equal(run(1), run(2))
