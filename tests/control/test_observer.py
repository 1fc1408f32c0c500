"""Momentum observer: it finds a tip push from joint states alone, knows the torque it was told of, resets."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from acrobot_hil.config import load_config
from acrobot_hil.control.observer import MomentumObserver
from acrobot_hil.dynamics import AcrobotModel, JointState, accelerations, mass_matrix, rk4_step, tip_force_torques

CFG = load_config(Path(__file__).resolve().parents[2] / "configs" / "paper.yaml")
MODEL = AcrobotModel.from_params(CFG.plant)
GAIN = CFG.controller.mpc.observer_gain  # 1/s; the estimate's time constant is 1/GAIN
PERIOD = 1e-3  # s, the control period at 1 kHz
SUBSTEPS = 10  # plant RK4 steps per control period, as the offline simulator takes them
PUSH = (5.0, 0.0)  # N at the tip: the paper's Fig. 4 push
NEAR_UPRIGHT = JointState(0.02, -0.03, 0.0, 0.0)


def _torque(t: float) -> float:
    # A torque the observer is told of: if it mistook it for a disturbance, d̂_a would follow it.
    return 2.0 * math.sin(5.0 * t)


def _run(
    obs: MomentumObserver,
    force: tuple[float, float],
    duration: float,
    start: JointState = NEAR_UPRIGHT,
    torque: Callable[[float], float] = _torque,
) -> tuple[list[tuple[float, float]], list[tuple[float, float]], list[JointState]]:
    """Plant under ``force`` and ``torque``; per control period: d̂, the true J_tipᵀF and the state."""
    x = start
    est, true, states = [], [], []
    for k in range(round(duration / PERIOD)):
        t = k * PERIOD
        est.append(obs.update(x, t, xp=math))
        true.append(tip_force_torques(MODEL, x.theta_p, x.theta_a, force[0], force[1]))
        states.append(x)
        tau = torque(t)
        obs.applied(tau)
        for _ in range(SUBSTEPS):
            x = rk4_step(MODEL, x, tau, PERIOD / SUBSTEPS, force[0], force[1])
    return est, true, states


def _pushed_equilibrium(fx: float) -> tuple[JointState, float]:
    """The straight (θ_a = 0) lean and elbow torque at which gravity holds a horizontal tip force fx."""
    theta_p = math.atan2((MODEL.l_p + MODEL.l_a) * fx, MODEL.grav_p + MODEL.grav_a)
    _, q_a = tip_force_torques(MODEL, theta_p, 0.0, fx, 0.0)
    return JointState(theta_p, 0.0, 0.0, 0.0), -q_a - MODEL.grav_a * math.sin(theta_p)


def test_estimate_of_a_constant_tip_push_converges_to_the_generalised_force() -> None:
    # Held still at the posture that balances the push, J_tipᵀF is constant: the estimate must reach it.
    start, tau = _pushed_equilibrium(PUSH[0])
    ap, aa = accelerations(MODEL, *start, tau, *PUSH)
    assert abs(ap) < 1e-12 and abs(aa) < 1e-12
    obs = MomentumObserver(MODEL, GAIN)
    est, true, states = _run(obs, PUSH, 8.0 / GAIN, start, lambda _t: tau)
    assert max(abs(s.theta_p - start.theta_p) for s in states) < 1e-6  # it did stay put
    d_true = np.array(true[-1])
    assert abs(d_true[0]) > 5.0  # |J_tipᵀF| ≈ (l_p + l_a)·5 N
    # The discrete observer's error shrinks by (1 − K·PERIOD) per period: after 8 time constants it is
    # e⁻⁸ ≈ 3.4e-4 of |d|. 1e-3 of |d| leaves room for that and fails for any wrong term.
    np.testing.assert_allclose(est[-1], d_true, rtol=0, atol=1e-3 * float(np.abs(d_true).max()))
    # A first-order low-pass: one time constant in, 1 − e⁻¹ of the way there.
    one_tau = est[round(1.0 / (GAIN * PERIOD))]
    assert one_tau[0] / d_true[0] == pytest.approx(1.0 - math.exp(-1.0), abs=0.01)


def _euler_bound(states: list[JointState]) -> np.ndarray:
    """Per joint, what the observer's explicit-Euler step of p̂ leaves in d̂ with no disturbance at all.

    p̂ advances by PERIOD times the momentum rate at the start of the period, the true p by its mean
    over the period: each period p − p̂ grows by PERIOD·Δṗ/2 and d̂ = K(p − p̂) decays at K, so d̂
    settles near Δṗ/2, Δṗ being how much ṗ = d(M q̇)/dt changes in one period. Computed here from the
    run's own momenta (M from the dynamics), independently of the observer's formula for ṗ."""
    mm = [mass_matrix(MODEL, s.theta_a) for s in states]
    p = np.array(
        [
            [m.m_pp * s.omega_p + m.m_pa * s.omega_a, m.m_pa * s.omega_p + m.m_aa * s.omega_a]
            for m, s in zip(mm, states, strict=True)
        ]
    )
    rate = np.diff(p, axis=0) / PERIOD
    return np.asarray(0.5 * np.abs(np.diff(rate, axis=0)).max(axis=0))


@pytest.mark.parametrize("start", [NEAR_UPRIGHT, JointState(0.0, 0.8, 0.0, 3.0)], ids=["near-upright", "swinging"])
def test_no_disturbance_keeps_the_estimate_at_zero(start: JointState) -> None:
    obs = MomentumObserver(MODEL, GAIN)
    est, _, states = _run(obs, (0.0, 0.0), 0.3, start)
    worst = np.abs(np.array(est)).max(axis=0)
    # Measured: worst/bound is 0.2–0.95 over a range of starts. A missed torque would put ±2 N·m into
    # d̂_a (bound ≈ 5 mN·m near upright), a missed Ṁq̇ term tens of N·m while swinging (bound ≈ 0.4).
    assert np.all(worst <= 1.2 * _euler_bound(states) + 1e-4), (worst, _euler_bound(states))


def test_reset_clears_the_estimate_and_history() -> None:
    obs = MomentumObserver(MODEL, GAIN)
    first, _, _ = _run(obs, PUSH, duration=0.1)
    assert abs(first[-1][0]) > 1.0  # it has learnt something to forget
    obs.reset()
    assert (obs.d_p, obs.d_a) == (0.0, 0.0)
    again, _, _ = _run(obs, PUSH, duration=0.1)
    assert again == first  # exactly as a fresh observer: no momentum or torque left over


def test_numpy_batch_path_equals_the_float_path() -> None:
    rng = np.random.default_rng(7)
    starts = [JointState(*map(float, rng.uniform(-0.2, 0.2, 4))) for _ in range(3)]
    forces = [(5.0, 0.0), (-2.0, 1.0), (0.0, 0.0)]
    singles = [MomentumObserver(MODEL, GAIN) for _ in starts]
    batch = MomentumObserver(MODEL, GAIN)
    xs = list(starts)
    for k in range(100):
        t = k * PERIOD
        tau = np.array([_torque(t + i) for i in range(3)])
        b_p, b_a = batch.update(JointState(*(np.array(v) for v in zip(*xs, strict=True))), t, xp=np)
        batch.applied(tau)
        for i, (obs, x) in enumerate(zip(singles, xs, strict=True)):
            d_p, d_a = obs.update(x, t, xp=math)
            obs.applied(float(tau[i]))
            assert (d_p, d_a) == pytest.approx((b_p[i], b_a[i]), rel=0, abs=1e-12)
        xs = [rk4_step(MODEL, x, float(tau[i]), PERIOD, *forces[i]) for i, x in enumerate(xs)]
    assert float(np.abs(b_p).max()) > 1.0  # the comparison covered a non-trivial estimate
