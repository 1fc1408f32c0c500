"""The identification side of ``adaptive-lqr`` (``control/adaptive.py``): the base parameters it learns, their
map to the upright's linear model, the regressor rows one control tick gives, and the recursive least squares.

A module of its own because it is the model, not the law: pure functions of the model and the measured
angles, and one small estimator class, with no settings, gains or timing in them. The law (the probe, the
learning phase, the guards, the gain blend) is in ``adaptive.py``; docs/adaptive.md describes both.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from acrobot_hil.dynamics import AcrobotModel
from acrobot_hil.sysid import regressor

FloatArray = NDArray[np.float64]

PARAMETERS: tuple[str, ...] = ("a_pp", "a_pa", "a_aa", "a_c", "k_p", "k_a", "v_p", "v_a")
"""What the law identifies: ``sysid.regressor.BASE_PARAMETERS`` without the Coulomb frictions."""
UPRIGHT: tuple[str, ...] = ("M_pp", "M_pa", "M_aa", "v_p", "v_a", "K_p", "K_a")
"""What the LQR needs: the linearisation at the upright (M at cos θ_a = 1, K_* = ∂(gravity torque)/∂θ)."""
# The upright constants the excitation test and the bounds apply to: the inertias and gravity constants (the
# viscous frictions are small, may be 0, and barely move the upright's poles).
PHYSICAL = np.array([0, 1, 2, 5, 6])
PHYSICAL_IDX = tuple(int(i) for i in PHYSICAL)


def base_parameters(m: AcrobotModel) -> FloatArray:
    """π of a model, in ``PARAMETERS`` order."""
    return np.asarray(regressor.base_parameters(m)[: len(PARAMETERS)])


def upright_map(g: float) -> FloatArray:
    """T with (upright constants, ``UPRIGHT`` order) = T π: linear, so P maps to T P Tᵀ."""
    T = np.zeros((len(UPRIGHT), len(PARAMETERS)))
    T[0, 0], T[0, 3] = 1.0, 2.0  # M_pp = a_pp + 2 a_c
    T[1, 1], T[1, 3] = 1.0, 1.0  # M_pa = a_pa + a_c
    T[2, 2] = 1.0
    T[3, 6] = T[4, 7] = 1.0
    T[5, 4] = T[5, 5] = g  # K_p = g (k_p + k_a)
    T[6, 5] = g
    return T


def upright_parameters(m: AcrobotModel) -> FloatArray:
    """The upright constants of a model, in ``UPRIGHT`` order (Coulomb friction has no slope at rest)."""
    return upright_map(m.g) @ base_parameters(m)


def linear_model(theta: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(A, B) of ẋ = A x + B τ_a, x = (θ_p, θ_a, θ̇_p, θ̇_a), for the upright constants ``theta``."""
    m_pp, m_pa, m_aa, v_p, v_a, k_p, k_a = (float(v) for v in theta)
    inv = np.linalg.inv(np.array([[m_pp, m_pa], [m_pa, m_aa]]))
    A = np.zeros((4, 4))
    A[0, 2] = A[1, 3] = 1.0
    A[2:, :2] = inv @ np.array([[k_p, k_a], [k_a, k_a]])
    A[2:, 2:] = -inv @ np.diag([v_p, v_a])
    B = np.zeros((4, 1))
    B[2:, 0] = inv[:, 1]
    return A, B


def raw_rows(q0: FloatArray, q1: FloatArray, q2: FloatArray, tau: float, dt: float, g: float) -> FloatArray:
    """The two rows of M(q) q̈ + c(q, q̇) + V q̇ − g(q) = (0, τ_a) at the middle of three consecutive samples.

    ``q*`` are angle pairs (θ_p, θ_a); velocity and acceleration are their central differences. Shape (2, 9):
    the eight regressor columns in ``PARAMETERS`` order, then the right-hand side. The full nonlinear rows, not
    the upright's linear ones: under the nominal gain a start 1° off sends θ_a 0.4 rad out (measured), where
    cos θ_a is 0.92 and the linear rows put M 50 % low."""
    p0, a0, p1, a1, p2, a2 = (float(v) for v in (q0[0], q0[1], q1[0], q1[1], q2[0], q2[1]))
    ap, aa, x_p, grav_p, grav_pa, wp, x_a, wa, tau = row_terms(p0, a0, p1, a1, p2, a2, tau, dt, g)
    return np.array(
        [
            [ap, aa, 0.0, x_p, grav_p, grav_pa, wp, 0.0, 0.0],
            [0.0, ap, aa, x_a, 0.0, grav_pa, 0.0, wa, tau],
        ]
    )


def row_terms(
    p0: float, a0: float, p1: float, a1: float, p2: float, a2: float, tau: float, dt: float, g: float
) -> list[float]:
    """The nine distinct entries of ``raw_rows``, on plain floats: (θ̈_p, θ̈_a, the passive row's a_c column,
    −g sin θ_p, −g sin(θ_p + θ_a), θ̇_p, the active row's a_c column, θ̇_a, τ). The rest are 0 or repeats, and
    stay so through the (linear, elementwise) filters, so the law's per tick path filters these nine only."""
    dt2 = dt * dt
    ap = (p2 - 2.0 * p1 + p0) / dt2
    aa = (a2 - 2.0 * a1 + a0) / dt2
    wp = (p2 - p0) / (2.0 * dt)
    wa = (a2 - a0) / (2.0 * dt)
    c, s = math.cos(a1), math.sin(a1)
    return [
        ap,
        aa,
        2.0 * c * ap + c * aa - s * (2.0 * wp * wa + wa * wa),
        -g * math.sin(p1),
        -g * math.sin(p1 + a1),
        wp,
        c * ap + s * wp * wp,
        wa,
        tau,
    ]


class RecursiveLeastSquares:
    """θ and its (normalised) covariance P, updated one row at a time; P0 from the prior's standard deviations.

    ``update`` and ``forget`` work in place on preallocated arrays: the same operations, in the same order, as
    ``P φ``, ``θ + k e``, ``P − k (P φ)ᵀ`` written as expressions, without their temporaries (tests/control/
    test_adaptive_fast.py holds the expression form and checks the law's torques against it). Not a block
    update of several rows at once (the matrix inversion lemma): P collapses from the prior by orders of
    magnitude within the first rows, the covariance form loses those digits, and a block form moved the law's
    torque by 1.9e-9 N·m on a seeded 1 s run at l_p × 0.875 (a scratch experiment), where this order moves it
    by 0."""

    def __init__(self, theta0: FloatArray, prior_std: FloatArray, noise: float, forgetting: float = 1.0) -> None:
        self.theta0 = np.asarray(theta0, dtype=float).copy()
        self.p0 = np.diag((np.asarray(prior_std, dtype=float) / noise) ** 2)
        self.forgetting = forgetting
        n = self.theta0.size
        self._p_phi = np.empty(n)
        self._gain = np.empty(n)
        self._step = np.empty(n)
        self._outer = np.empty((n, n))
        self.reset()

    def reset(self) -> None:
        self.theta = self.theta0.copy()
        self.P = self.p0.copy()

    def update(self, phi: FloatArray, y: float) -> None:
        p_phi, gain, step, outer = self._p_phi, self._gain, self._step, self._outer
        self.P.dot(phi, out=p_phi)
        np.divide(p_phi, 1.0 + phi.dot(p_phi), out=gain)
        np.multiply(gain, y - phi.dot(self.theta), out=step)
        self.theta += step
        # (A view made here, not kept: a deep copy, as torque_batch makes, would part a kept view from its base.)
        np.multiply(gain[:, None], p_phi, out=outer)
        self.P -= outer

    def forget(self) -> None:
        if self.forgetting < 1.0:
            self.P /= self.forgetting


__all__ = [
    "PARAMETERS",
    "PHYSICAL",
    "UPRIGHT",
    "RecursiveLeastSquares",
    "base_parameters",
    "linear_model",
    "raw_rows",
    "upright_map",
    "upright_parameters",
]
