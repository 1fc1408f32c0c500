"""The filter's scalar fast path and its predict/correct split against a straightforward reference filter.

The reference (``Reference`` below) is the textbook form kept here on purpose: a numpy state vector, the mass
matrix inverted by Cramer's rule as a 2×2, RK4 on whole vectors, and ``x⁺ = x⁻ + K·(z − H x⁻)`` as a matrix
product with the filter's own gain. It shares nothing with the fast path but the model's constants and the gain.
The input is a recorded sequence: quantised angles and the clamped torques of a seeded, swinging run through
θ_p = ±π (the wrap) with a constant push at both joints (the disturbance states move).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from acrobot_hil.config import AcrobotConfig
from acrobot_hil.config.estimator import EstimatorSettings
from acrobot_hil.config.loader import load_config
from acrobot_hil.control.base import Controller
from acrobot_hil.control.linearise import without_coulomb
from acrobot_hil.dynamics import JointState, accelerations, mass_matrix
from acrobot_hil.estimation import EstimatedController, KalmanEstimator

COUNTS = 131072
QUANTUM = 2.0 * math.pi / COUNTS
DT = 1e-3
TOL = 1e-12


class Reference:
    """Predict-then-correct, written the long way."""

    def __init__(self, est: KalmanEstimator) -> None:
        self.m, self.K, self.dt = est.model, np.array(est.gain), est.dt
        self.lim = est.settings.disturbance_limit
        self.x: np.ndarray | None = None

    def rate(self, x: np.ndarray, tau: float) -> np.ndarray:
        m = self.m
        tp, ta, wp, wa, dp, da = x
        m_pp, m_pa, m_aa = m.a_pp + 2 * m.a_c * math.cos(ta), m.a_pa + m.a_c * math.cos(ta), m.a_aa
        h = m.a_c * math.sin(ta)
        g = (m.grav_p * math.sin(tp) + m.grav_a * math.sin(tp + ta), m.grav_a * math.sin(tp + ta))
        b = (-h * (2 * wp * wa + wa * wa) - g[0], h * wp * wp - g[1])
        r = (dp - b[0] - m.viscous_p * wp, tau + da - b[1] - m.viscous_a * wa)  # generalised forces
        det = m_pp * m_aa - m_pa * m_pa  # M⁻¹ r by Cramer's rule
        return np.array([wp, wa, (m_aa * r[0] - m_pa * r[1]) / det, (m_pp * r[1] - m_pa * r[0]) / det, 0.0, 0.0])

    def step(self, zp: float, za: float, tau: float) -> np.ndarray:
        if self.x is None:
            self.x = np.array([zp, za, 0.0, 0.0, 0.0, 0.0])
            return self.x
        x, dt = self.x, self.dt
        k1 = self.rate(x, tau)
        k2 = self.rate(x + 0.5 * dt * k1, tau)
        k3 = self.rate(x + 0.5 * dt * k2, tau)
        k4 = self.rate(x + dt * k3, tau)
        prior = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        innov = np.array([zp - prior[0], za - prior[1]])
        innov = np.arctan2(np.sin(innov), np.cos(innov))  # the shortest way round, another way than floor-mod
        post = prior + self.K @ innov
        if self.lim is not None:
            post[4:] = np.clip(post[4:], -self.lim, self.lim)
        self.x = post
        return post


class Committed:
    """The filter as committed before the split (df7d113), copied: ``step`` = RK4 of ``derivative``, then the
    gain times the wrapped innovation. The fast path must give its outputs bit for bit."""

    def __init__(self, est: KalmanEstimator) -> None:
        self.m, self.dt, self.lim = est.model, est.dt, est.settings.disturbance_limit
        self.L = tuple(tuple(float(v) for v in row) for row in est.gain)
        self.x: tuple[float, ...] | None = None

    def derivative(self, x: tuple[float, ...], tau: float) -> tuple[float, ...]:
        tp, ta, wp, wa, dp, da = x
        ap, aa = accelerations(self.m, tp, ta, wp, wa, tau + da, xp=math)
        mm = mass_matrix(self.m, ta, xp=math)
        det = mm.m_pp * mm.m_aa - mm.m_pa * mm.m_pa
        return wp, wa, ap + mm.m_aa * dp / det, aa - mm.m_pa * dp / det, 0.0 * dp, 0.0 * da

    def step(self, zp: float, za: float, tau: float) -> tuple[float, ...]:
        if self.x is None:
            self.x = (zp, za, 0.0, 0.0, 0.0, 0.0)
            return self.x
        x, dt, f = self.x, self.dt, self.derivative
        k1 = f(x, tau)
        k2 = f(tuple(a + 0.5 * dt * b for a, b in zip(x, k1, strict=True)), tau)
        k3 = f(tuple(a + 0.5 * dt * b for a, b in zip(x, k2, strict=True)), tau)
        k4 = f(tuple(a + dt * b for a, b in zip(x, k3, strict=True)), tau)
        xp = tuple(
            a + dt / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4, strict=True)
        )
        ep = (zp - xp[0] + math.pi) % (2.0 * math.pi) - math.pi
        ea = (za - xp[1] + math.pi) % (2.0 * math.pi) - math.pi
        L = self.L
        post = tuple(xp[i] + L[i][0] * ep + L[i][1] * ea for i in range(6))
        if self.lim is not None:
            lim = self.lim
            post = (*post[:4], min(lim, max(-lim, post[4])), min(lim, max(-lim, post[5])))
        self.x = post
        return post


def recorded(cfg: AcrobotConfig, n: int = 4000) -> list[tuple[float, float, float]]:
    """(θ_p, θ_a) quantised and the torque held before them: a swing over the top, seeded noise, a push."""
    ref = Reference(
        KalmanEstimator(without_coulomb(cfg.controller_model), EstimatorSettings(kind="kalman"), DT, COUNTS)
    )
    rng = np.random.default_rng(7)
    x = np.array([math.pi - 0.05, 0.3, 4.0, -2.0, 0.3, -0.5])  # d_p, d_a: the push the filter must find
    out: list[tuple[float, float, float]] = []
    tau = 0.0
    for k in range(n):
        q = [round(float(v) / QUANTUM) * QUANTUM for v in x[:2]]
        out.append((q[0], q[1], tau))
        tau = float(np.clip(3.0 * math.sin(2 * math.pi * 0.9 * k * DT) + rng.normal(0.0, 0.2), -5.0, 5.0))
        for _ in range(4):  # the truth: Euler on a quarter step (any plant will do; the filters see the same)
            x = x + 0.25 * DT * ref.rate(x, tau)
    return out


@pytest.fixture(scope="module")
def cfg() -> AcrobotConfig:
    return load_config("configs/paper.yaml")


@pytest.fixture(scope="module")
def sequence(cfg: AcrobotConfig) -> list[tuple[float, float, float]]:
    seq = recorded(cfg)
    wrapped = [math.pi + math.remainder(a[0] - math.pi, 2 * math.pi) for a in seq]
    assert min(wrapped) < math.pi < max(wrapped)  # the swing crosses θ_p = π: the innovation's wrap is used
    return seq


@pytest.mark.parametrize("limit", [None, 0.4])
def test_fast_path_is_the_committed_filter_bit_for_bit(
    cfg: AcrobotConfig, sequence: list[tuple[float, float, float]], limit: float | None
) -> None:
    s = EstimatorSettings(kind="kalman", disturbance_limit=limit)
    fast = KalmanEstimator(without_coulomb(cfg.controller_model), s, DT, COUNTS)
    old = Committed(fast)
    clipped = 0
    for zp, za, tau in sequence:
        e = fast.step(zp, za, tau)
        got = (e.theta_p, e.theta_a, e.omega_p, e.omega_a, e.d_p, e.d_a)
        assert all(type(v) is float for v in got)  # the scalar path ran, not the generic one
        assert got == old.step(zp, za, tau)
        clipped += limit is not None and abs(e.d_a) == limit
    if limit is not None:
        assert clipped > 0  # the clip was exercised, not just configured


def test_fast_path_agrees_with_a_textbook_filter(
    cfg: AcrobotConfig, sequence: list[tuple[float, float, float]]
) -> None:
    """Against ``Reference`` (other arithmetic, other wrap): angles and rates to 1e-12 (relative where above 1).
    The disturbances integrate the innovation, so the two orders of rounding drift apart like a random walk
    over the 4000 steps: 1e-9 for them (measured 1.6e-11)."""
    fast = KalmanEstimator(without_coulomb(cfg.controller_model), EstimatorSettings(kind="kalman"), DT, COUNTS)
    ref = Reference(fast)
    worst = np.zeros(6)
    for zp, za, tau in sequence:
        e = fast.step(zp, za, tau)
        got = np.array([e.theta_p, e.theta_a, e.omega_p, e.omega_a, e.d_p, e.d_a])
        r = ref.step(zp, za, tau)
        worst = np.maximum(worst, np.abs(got - r) / np.maximum(1.0, np.abs(r)))
    assert worst[:4].max() <= TOL, worst
    assert worst[4:].max() <= 1e-9, worst
    assert np.abs(r[4:]).min() > 0.1  # the disturbances moved: the comparison covers their update


def test_scalar_path_is_the_generic_path_bit_for_bit(
    cfg: AcrobotConfig, sequence: list[tuple[float, float, float]]
) -> None:
    """The scalar path against the same filter run on 1-element arrays (the generic ``rk4``/``derivative``)."""
    s = EstimatorSettings(kind="kalman")
    scalar = KalmanEstimator(without_coulomb(cfg.controller_model), s, DT, COUNTS)
    generic = KalmanEstimator(without_coulomb(cfg.controller_model), s, DT, COUNTS)
    for zp, za, tau in sequence:
        a = scalar.step(zp, za, tau)
        b = generic.step(np.array([zp]), np.array([za]), np.array([tau]))
        assert (a.theta_p, a.theta_a, a.omega_p, a.omega_a, a.d_p, a.d_a) == tuple(
            float(v[0]) for v in (b.theta_p, b.theta_a, b.omega_p, b.omega_a, b.d_p, b.d_a)
        )


class Recording(Controller):
    """A law that returns the estimate's own state as torque (any change in the estimate shows)."""

    def torque(self, state: JointState, t: float) -> float:
        return 0.7 * state.theta_p - 0.3 * state.omega_a + 0.01 * state.omega_p


def test_prediction_after_the_command_gives_the_same_torques(
    cfg: AcrobotConfig, sequence: list[tuple[float, float, float]]
) -> None:
    """The bus loop's order (torque, RPDO, ``after_command``) against the simulator's (``torque`` only), with
    a cycle now and then whose law does not run (a dropped sample): the same torques, bit for bit."""
    split = EstimatedController(Recording(), cfg, DT)
    plain = EstimatedController(Recording(), cfg, DT)
    for k, (zp, za, _) in enumerate(sequence):
        if k % 97 != 13:
            state = JointState(zp, za, 0.0, 0.0)
            assert split.torque(state, k * DT) == plain.torque(state, k * DT)
            assert split.last_estimate == plain.last_estimate
        split.after_command()
        split.after_command()  # idempotent until the next torque


def test_after_command_moves_the_prior_not_the_reported_estimate(cfg: AcrobotConfig) -> None:
    ctrl = EstimatedController(Recording(), cfg, DT)
    ctrl.torque(JointState(0.1, 0.0, 0.0, 0.0), 0.0)
    ctrl.torque(JointState(0.1, 0.0, 0.0, 0.0), DT)
    before = ctrl.estimator.estimate
    ctrl.after_command()
    assert ctrl.estimator.estimate == before  # the log and the MPC read the posterior
    prior = ctrl.estimator._prior
    assert prior is not None and prior != tuple(vars(before).values())
