"""Independent verification of acrobot_hil.dynamics.

The reference is a Lagrangian derivation done here with sympy from the positions of the
bodies alone (link CoMs, link inertias, a geared rotor riding on the proximal link), so it
shares no algebra with the hand-written closed forms under test.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
import sympy as sp

from acrobot_hil.config.models import Friction, PlantParams
from acrobot_hil.dynamics import (
    AcrobotModel,
    JointState,
    accelerations,
    mass_matrix,
    rk4_step,
    tip_force_torques,
    total_energy,
)
from acrobot_hil.dynamics.model import friction_torques

PAPER = PlantParams()
DISTRIBUTED = PlantParams(com_p=0.42, com_a=0.31, inertia_p=0.35, inertia_a=0.12, rotor_inertia=2.0e-4, gear_ratio=30.0)
VARIANTS = {"point_mass": PAPER, "distributed": DISTRIBUTED}


def _random_states(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    angles = rng.uniform(-math.pi, math.pi, size=(n, 2))
    rates = rng.uniform(-6.0, 6.0, size=(n, 2))
    return np.hstack([angles, rates])


class Reference:
    """Sympy Lagrangian of the Acrobot for one PlantParams, lambdified to numpy."""

    def __init__(self, p: PlantParams) -> None:
        tp, ta, wp, wa, ap, aa, tau, fx, fy = sp.symbols("tp ta wp wa ap aa tau fx fy", real=True)
        t = sp.Symbol("t")
        qp, qa = sp.Function("qp")(t), sp.Function("qa")(t)
        lc_p = p.l_p if p.com_p is None else p.com_p
        lc_a = p.l_a if p.com_a is None else p.com_a
        elbow = sp.Matrix([-p.l_p * sp.sin(qp), p.l_p * sp.cos(qp)])
        c_p = sp.Matrix([-lc_p * sp.sin(qp), lc_p * sp.cos(qp)])
        c_a = elbow + sp.Matrix([-lc_a * sp.sin(qp + qa), lc_a * sp.cos(qp + qa)])
        tip = elbow + sp.Matrix([-p.l_a * sp.sin(qp + qa), p.l_a * sp.cos(qp + qa)])

        def speed2(r: sp.Matrix) -> Any:
            v = r.diff(t)
            return (v.T * v)[0]

        # The rotor's stator is fixed to the proximal link; the rotor turns N times per elbow turn.
        rotor_angle = qp + p.gear_ratio * qa
        kinetic = (
            sp.Rational(1, 2) * p.m_p * speed2(c_p)
            + sp.Rational(1, 2) * p.inertia_p * qp.diff(t) ** 2
            + sp.Rational(1, 2) * p.m_a * speed2(c_a)
            + sp.Rational(1, 2) * p.inertia_a * (qp + qa).diff(t) ** 2
            + sp.Rational(1, 2) * p.rotor_inertia * rotor_angle.diff(t) ** 2
        )
        potential = p.g * (p.m_p * c_p[1] + p.m_a * c_a[1])
        lag = kinetic - potential
        # Generalised forces of a tip force: virtual work F·δr_tip, and τ_a on the elbow.
        q_force = [fx * tip[0].diff(q) + fy * tip[1].diff(q) for q in (qp, qa)]
        q_force[1] = q_force[1] + tau
        subs = {
            qp.diff(t, 2): ap,
            qa.diff(t, 2): aa,
        }
        subs_v = {qp.diff(t): wp, qa.diff(t): wa}
        subs_q = {qp: tp, qa: ta}

        def plain(e: Any) -> Any:
            return e.subs(subs).subs(subs_v).subs(subs_q)

        eqs = [
            plain(lag.diff(q.diff(t)).diff(t) - lag.diff(q)) - plain(f) for q, f in zip((qp, qa), q_force, strict=True)
        ]
        M = sp.Matrix([[sp.diff(e, a) for a in (ap, aa)] for e in eqs])
        rest = sp.Matrix([e.subs({ap: 0, aa: 0}) for e in eqs])
        self.M = M
        args = (tp, ta, wp, wa, tau, fx, fy)
        self._mass: Callable[..., Any] = sp.lambdify((tp, ta), M, "numpy")
        self._rest: Callable[..., Any] = sp.lambdify(args, rest, "numpy")
        self._energy: Callable[..., Any] = sp.lambdify((tp, ta, wp, wa), plain(kinetic + potential), "numpy")

    def mass(self, tp: float, ta: float) -> np.ndarray:
        return np.array(self._mass(tp, ta), dtype=float)

    def accelerations(self, s: np.ndarray, tau: float, fx: float, fy: float) -> np.ndarray:
        rest = np.array(self._rest(*s, tau, fx, fy), dtype=float).reshape(2)
        return np.linalg.solve(self.mass(s[0], s[1]), -rest)

    def energy(self, s: np.ndarray) -> float:
        return float(self._energy(*s))


@pytest.fixture(scope="module", params=list(VARIANTS))
def variant(request: pytest.FixtureRequest) -> tuple[AcrobotModel, Reference]:
    p = VARIANTS[request.param]
    return AcrobotModel.from_params(p), Reference(p)


def test_mass_matrix_matches_lagrangian_and_is_spd(variant: tuple[AcrobotModel, Reference]) -> None:
    m, ref = variant
    for tp, ta, _, _ in _random_states(300, seed=1):
        mm = mass_matrix(m, ta)
        ours = np.array([[mm.m_pp, mm.m_pa], [mm.m_pa, mm.m_aa]])
        theirs = ref.mass(tp, ta)
        np.testing.assert_allclose(theirs, theirs.T, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ours, theirs, rtol=1e-12, atol=1e-12)
        assert np.all(np.linalg.eigvalsh(ours) > 0.0)


def test_accelerations_match_lagrangian_with_tip_force(variant: tuple[AcrobotModel, Reference]) -> None:
    m, ref = variant
    rng = np.random.default_rng(2)
    for s in _random_states(200, seed=3):
        tau, fx, fy = rng.uniform(-50.0, 50.0), rng.uniform(-20.0, 20.0), rng.uniform(-20.0, 20.0)
        ours = np.array(accelerations(m, *s, tau, fx, fy))
        theirs = ref.accelerations(s, tau, fx, fy)
        np.testing.assert_allclose(ours, theirs, rtol=1e-9, atol=1e-9 * np.abs(theirs).max())


def test_tip_force_torques_are_virtual_work(variant: tuple[AcrobotModel, Reference]) -> None:
    # Finite-difference virtual work of the tip position: independent of the Jacobian algebra.
    m, _ = variant
    rng = np.random.default_rng(4)
    h = 1e-6
    for tp, ta, _, _ in _random_states(50, seed=5):
        fx, fy = rng.uniform(-10, 10, size=2)

        def tip(tp_: float, ta_: float) -> np.ndarray:
            q = tp_ + ta_
            return np.array([-m.l_p * math.sin(tp_) - m.l_a * math.sin(q), m.l_p * math.cos(tp_) + m.l_a * math.cos(q)])

        dp = (tip(tp + h, ta) - tip(tp - h, ta)) / (2 * h)
        da = (tip(tp, ta + h) - tip(tp, ta - h)) / (2 * h)
        q_p, q_a = tip_force_torques(m, tp, ta, fx, fy)
        assert q_p == pytest.approx(fx * dp[0] + fy * dp[1], abs=1e-7)
        assert q_a == pytest.approx(fx * da[0] + fy * da[1], abs=1e-7)


def test_total_energy_matches_lagrangian(variant: tuple[AcrobotModel, Reference]) -> None:
    m, ref = variant
    for s in _random_states(100, seed=6):
        assert total_energy(m, *s) == pytest.approx(ref.energy(s), rel=1e-12, abs=1e-9)


def test_batch_evaluation_matches_scalar(variant: tuple[AcrobotModel, Reference]) -> None:
    m, _ = variant
    states = _random_states(64, seed=7)
    tau = np.linspace(-30, 30, 64)
    fx = np.linspace(-5, 5, 64)
    batch = np.array(accelerations(m, *states.T, tau, fx, -fx, xp=np))
    scalar = np.array(
        [accelerations(m, *s, float(u), float(f), float(-f)) for s, u, f in zip(states, tau, fx, strict=True)]
    ).T
    np.testing.assert_allclose(batch, scalar, rtol=1e-13, atol=1e-12)


@pytest.mark.parametrize("name", list(VARIANTS))
def test_energy_conserved_without_torque_or_friction(name: str) -> None:
    m = AcrobotModel.from_params(VARIANTS[name])
    s = JointState(1.0, -0.6, 1.5, -2.0)
    e0 = total_energy(m, *s)
    # Scale: the largest potential swing plus the initial kinetic energy (E itself may be near 0).
    scale = 2.0 * (m.grav_p + m.grav_a) + abs(e0)
    dt, n = 1e-4, 100_000  # 10 s
    worst = 0.0
    for k in range(n):
        s = rk4_step(m, s, 0.0, dt)
        if k % 100 == 99:
            worst = max(worst, abs(total_energy(m, *s) - e0))
    assert worst / scale < 1e-8
    # The trajectory really moved through the state space (not a trivially conserved rest).
    assert abs(s.theta_p - 1.0) > 0.1


def test_friction_dissipates_energy() -> None:
    p = DISTRIBUTED.model_copy(
        update={
            "friction": Friction(viscous_p=0.4, viscous_a=0.2, coulomb_p=0.3, coulomb_a=0.15, coulomb_smoothing=1e-2)
        }
    )
    m = AcrobotModel.from_params(p)
    s = JointState(0.8, -0.5, 2.0, -3.0)
    dt = 1e-4
    e_prev = total_energy(m, *s)
    e0 = e_prev
    dissipated = 0.0
    power_prev = sum(
        f * w for f, w in zip(friction_torques(m, s.omega_p, s.omega_a), (s.omega_p, s.omega_a), strict=True)
    )
    for _ in range(30_000):  # 3 s
        s = rk4_step(m, s, 0.0, dt)
        e = total_energy(m, *s)
        assert e <= e_prev + 1e-9
        power = sum(
            f * w for f, w in zip(friction_torques(m, s.omega_p, s.omega_a), (s.omega_p, s.omega_a), strict=True)
        )
        dissipated += 0.5 * dt * (power + power_prev)
        power_prev, e_prev = power, e
    # The energy lost is the work done by friction, and it is substantial.
    assert e0 - e_prev == pytest.approx(dissipated, rel=1e-4)
    assert dissipated > 1.0
