"""A Kalman filter on the model: angles (quantised) in; angles, rates and joint disturbances out.

State x = (θ_p, θ_a, θ̇_p, θ̇_a, d_p, d_a): the joint state plus a generalised disturbance torque at each
joint (N·m), modelled as a random walk. d absorbs what the model lacks and changes slowly: friction, a steady
push, a constant model error. The measurement is the two angles.

Why a constant gain. At 1 kHz the filter's job is kinematic (rates from positions) plus a slow disturbance
integrator; the gain that the discrete Riccati equation gives at the upright linearisation is close to the
time-varying one everywhere the Acrobot is balanced, and a constant gain costs a handful of multiplications per
cycle instead of 6×6 matrix products. The *prediction* is the full nonlinear model (one RK4 step of
``dynamics.model.accelerations`` with the held torque), so only the correction is linearised.

Written against plain arithmetic like ``dynamics/model.py``: the same ``step`` advances one float state for
the real-time loop or arrays of states for batch sweeps.

Tuning (``EstimatorSettings``): the measurement noise defaults to the encoder's quantisation (q²/12); the
process noise is an acceleration noise (rad/s², white) and a disturbance random walk (N·m/√s). Larger
``accel_noise`` tracks faster and passes more quantisation noise into the rates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm, solve_discrete_are

from acrobot_hil.config.estimator import EstimatorSettings
from acrobot_hil.config.models import PlantParams
from acrobot_hil.dynamics import AcrobotModel, accelerations, mass_matrix
from acrobot_hil.dynamics.angles import wrap_angle

Num = Any
Matrix = NDArray[np.float64]
_TWO_PI = 2.0 * math.pi
_PI = math.pi
_FD = 1e-6


def derivative(m: AcrobotModel, x: tuple[Num, ...], tau: Num) -> tuple[Num, ...]:
    """ẋ of the filter's model: the plant with generalised disturbance torques (d_p, d_a) at the joints."""
    tp, ta, wp, wa, dp, da = x
    ap, aa = accelerations(m, tp, ta, wp, wa, tau + da, xp=np if isinstance(tp, np.ndarray) else math)
    # d_p at the passive joint: M⁻¹ (d_p, 0), which ``accelerations`` has no input for.
    mm = mass_matrix(m, ta, xp=np if isinstance(ta, np.ndarray) else math)
    det = mm.m_pp * mm.m_aa - mm.m_pa * mm.m_pa
    return wp, wa, ap + mm.m_aa * dp / det, aa - mm.m_pa * dp / det, 0.0 * dp, 0.0 * da


def rk4(m: AcrobotModel, x: tuple[Num, ...], tau: Num, dt: float) -> tuple[Num, ...]:
    k1 = derivative(m, x, tau)
    k2 = derivative(m, tuple(a + 0.5 * dt * b for a, b in zip(x, k1, strict=True)), tau)
    k3 = derivative(m, tuple(a + 0.5 * dt * b for a, b in zip(x, k2, strict=True)), tau)
    k4 = derivative(m, tuple(a + dt * b for a, b in zip(x, k3, strict=True)), tau)
    return tuple(
        a + dt / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4, strict=True)
    )


def linearisation(m: AcrobotModel, dt: float) -> tuple[Matrix, Matrix]:
    """(F, G): the one-step map's Jacobians at the upright (state, torque), by central differences."""
    x0 = np.zeros(6)
    F = np.zeros((6, 6))
    for i in range(6):
        e = np.zeros(6)
        e[i] = _FD
        up = np.array(rk4(m, tuple(float(v) for v in x0 + e), 0.0, dt), dtype=float)
        dn = np.array(rk4(m, tuple(float(v) for v in x0 - e), 0.0, dt), dtype=float)
        F[:, i] = (up - dn) / (2.0 * _FD)
    G = (np.array(rk4(m, (0.0,) * 6, _FD, dt)) - np.array(rk4(m, (0.0,) * 6, -_FD, dt))) / (2.0 * _FD)
    return F, G.reshape(6, 1)


def process_noise(F_cont: Matrix, qc: Matrix, dt: float) -> Matrix:
    """Discrete Q of continuous white noise qc (Van Loan), so the tuning does not depend on the rate."""
    n = F_cont.shape[0]
    big = np.zeros((2 * n, 2 * n))
    big[:n, :n] = -F_cont
    big[:n, n:] = qc
    big[n:, n:] = F_cont.T
    phi = expm(big * dt)
    Fd = phi[n:, n:].T
    return np.asarray(Fd @ phi[:n, n:])


def steady_gain(m: AcrobotModel, s: EstimatorSettings, dt: float, quantum: float | tuple[float, float]) -> Matrix:
    """The 6×2 Kalman gain of the upright linearisation (filter form: correct after predict).

    ``quantum``: the angle step (rad) of the sensors, one for both joints or (θ_p's, θ_a's)."""
    F, _ = linearisation(m, dt)
    F_cont = np.asarray(np.real(_logm_or_diff(F, dt)))
    qc = np.diag([0.0, 0.0, s.accel_noise**2, s.accel_noise**2, s.disturbance_walk**2, s.disturbance_walk**2])
    Q = process_noise(F_cont, qc, dt) + 1e-18 * np.eye(6)
    q_p, q_a = quantum if isinstance(quantum, tuple) else (quantum, quantum)
    R = np.diag([max(s.angle_noise**2 + q * q / 12.0, 1e-16) for q in (q_p, q_a)])
    H = np.zeros((2, 6))
    H[0, 0] = H[1, 1] = 1.0
    Q = 0.5 * (Q + Q.T)  # Van Loan's product is symmetric only to rounding; the Riccati solver checks it exactly
    try:
        P = solve_discrete_are(F.T, H.T, Q, R)  # a-priori covariance
        K = np.asarray(P @ H.T @ np.linalg.inv(H @ P @ H.T + R))
    except (ValueError, np.linalg.LinAlgError) as err:
        raise ValueError(
            f"estimator: no steady Kalman gain for accel_noise={s.accel_noise:g}, "
            f"disturbance_walk={s.disturbance_walk:g} ({str(err).splitlines()[0]})"
        ) from None
    if not np.all(np.isfinite(K)):
        raise ValueError(
            f"estimator: the Kalman gain for accel_noise={s.accel_noise:g}, "
            f"disturbance_walk={s.disturbance_walk:g} is not finite"
        )
    return K


def _logm_or_diff(F: Matrix, dt: float) -> Matrix:
    # The continuous Jacobian for Van Loan: (F − I)/dt is first-order accurate, enough for a noise model.
    return (F - np.eye(F.shape[0])) / dt


@dataclass
class Estimate:
    """What the filter believes now."""

    theta_p: Num
    theta_a: Num
    omega_p: Num
    omega_a: Num
    d_p: Num
    d_a: Num


class KalmanEstimator:
    """Constant-gain Kalman filter with a nonlinear prediction, in two halves a bus cycle runs apart.

    ``correct`` (the measurement update: a dozen multiply-adds) is what the torque needs now and runs between
    the last TPDO and the RPDO; ``predict`` (one RK4 step over the period with the torque just commanded) runs
    after the RPDO is out, ready for the next cycle's correction. ``step`` is the two in the order one
    period needs them (predict with the torque held since the last step, then correct), for drivers with no
    RPDO to wait for: the offline simulator and the batch sweeps (arrays of states).

    A float state takes a scalar path (``_predict_scalar``, the scalar branch of ``update``): the same arithmetic as the
    generic ``rk4``/``derivative`` in the same order, with the model's constants read once, so its results are
    those of the generic path (``tests/estimation/test_kalman_fast.py`` holds both to a reference filter)."""

    name = "kalman"

    def __init__(
        self, model: PlantParams, s: EstimatorSettings, dt: float, counts_per_rev: int | tuple[int, int] | None
    ) -> None:
        """``counts_per_rev``: the angle sensors' resolution, one for both joints or (θ_p's, θ_a's); None = exact."""
        self.settings = s
        self.model = m = AcrobotModel.from_params(model)
        self.dt = dt
        counts = counts_per_rev if isinstance(counts_per_rev, tuple) else (counts_per_rev, counts_per_rev)
        quantum = (_TWO_PI / counts[0] if counts[0] else 0.0, _TWO_PI / counts[1] if counts[1] else 0.0)
        self.gain = steady_gain(self.model, s, dt, quantum)
        self._L = tuple(tuple(float(v) for v in row) for row in self.gain)
        # The scalar path's constants, flat: attribute look-ups on the model cost more than the arithmetic.
        self._gain_flat = tuple(v for row in self._L for v in row)
        lim = s.disturbance_limit
        self._limit = float(lim) if lim is not None else math.inf
        self._consts = (
            m.a_pp, m.a_pa, m.a_aa, m.a_c, m.grav_p, m.grav_a,
            m.viscous_p, m.viscous_a, m.coulomb_p, m.coulomb_a, m.coulomb_eps, m.has_friction,
        )  # fmt: skip
        self._x: tuple[Num, ...] | None = None  # the posterior: what ``estimate`` reports
        self._prior: tuple[Num, ...] | None = None  # ``predict``'s result, waiting for ``correct``

    def reset(self) -> None:
        self._x = None
        self._prior = None

    @property
    def estimate(self) -> Estimate | None:
        return None if self._x is None else Estimate(*self._x)

    def step(self, theta_p: Num, theta_a: Num, tau_prev: Num) -> Estimate:
        """Predict over one period with the torque held since the last step, then correct with the angles."""
        self.predict(tau_prev)
        return self.correct(theta_p, theta_a)

    def predict(self, tau: Num) -> None:
        """The prior for the next ``correct``: one period of the model from the posterior under ``tau``.

        No-op before the first ``correct`` (the filter starts at the first measurement)."""
        x = self._x
        if x is None:
            self._prior = None
        elif type(x[0]) is float and type(tau) is float:
            self._prior = self._predict_scalar(x, tau)
        else:
            self._prior = rk4(self.model, x, tau, self.dt)

    def correct(self, theta_p: Num, theta_a: Num) -> Estimate:
        """The posterior from the prior and the measured angles (the measurement update)."""
        return Estimate(*self.update(theta_p, theta_a))

    def update(self, theta_p: Num, theta_a: Num) -> tuple[Num, ...]:
        """``correct`` without the ``Estimate``: the posterior as the tuple (θ_p, θ_a, θ̇_p, θ̇_a, d_p, d_a).

        What the bus loop's law calls between the last TPDO and the RPDO: building the ``Estimate`` for the log
        can wait until the RPDO is out (``EstimatedController.last_estimate`` builds it when asked)."""
        xp = self._prior
        self._prior = None
        if xp is not None and type(xp[0]) is float and type(theta_p) is float and type(theta_a) is float:
            # The scalar path, written out here rather than called: it runs between the last TPDO and the RPDO.
            # wrap_angle written out (the same floor modulo): a call per angle is a fifth of this branch.
            ep = (theta_p - xp[0] + _PI) % _TWO_PI - _PI
            ea = (theta_a - xp[1] + _PI) % _TWO_PI - _PI
            l00, l01, l10, l11, l20, l21, l30, l31, l40, l41, l50, l51 = self._gain_flat
            lim = self._limit
            d_p = xp[4] + l40 * ep + l41 * ea
            d_a = xp[5] + l50 * ep + l51 * ea
            if lim != math.inf:
                d_p = min(lim, max(-lim, d_p))
                d_a = min(lim, max(-lim, d_a))
            self._x = x = (
                xp[0] + l00 * ep + l01 * ea,
                xp[1] + l10 * ep + l11 * ea,
                xp[2] + l20 * ep + l21 * ea,
                xp[3] + l30 * ep + l31 * ea,
                d_p,
                d_a,
            )
            return x
        if xp is None or np.shape(xp[0]) != np.shape(theta_p):
            # First call, or a batch of another shape (a new sweep): start at the measured angles, at rest.
            z = 0.0 * theta_p
            self._x = x = (theta_p, theta_a, z, z, z, z)
            return x
        ep = wrap_angle(theta_p - xp[0])
        ea = wrap_angle(theta_a - xp[1])
        L = self._L
        x = tuple(xp[i] + L[i][0] * ep + L[i][1] * ea for i in range(6))
        if self.settings.disturbance_limit is not None:
            lim = self.settings.disturbance_limit
            x = (*x[:4], _clip(x[4], lim), _clip(x[5], lim))
        self._x = x
        return x

    def _predict_scalar(self, x: tuple[float, ...], tau: float) -> tuple[float, ...]:
        # ``rk4`` of ``derivative`` for one float state, unrolled. The disturbances are constant over the step
        # (their rate is 0), so only the joint state moves; every expression keeps the generic path's order
        # of operations, which makes the two agree to the last bit where no Coulomb term is in the model.
        a_pp, a_pa, a_aa, a_c, g_p, g_a, v_p, v_a, c_p, c_a, eps, fric = self._consts
        coul = fric and (c_p != 0.0 or c_a != 0.0)
        sin, cos, tanh = math.sin, math.cos, math.tanh
        dt = self.dt
        half = 0.5 * dt
        sixth = dt / 6.0
        tp, ta, wp, wa, dp, da = x
        u = tau + da

        def rate(tp: float, ta: float, wp: float, wa: float) -> tuple[float, float]:
            ca = cos(ta)
            m_pp = a_pp + 2.0 * a_c * ca
            m_pa = a_pa + a_c * ca
            m_aa = a_aa + 0.0 * ca
            h = a_c * sin(ta)
            s_pa = sin(tp + ta)
            b_p = -h * (2.0 * wp * wa + wa * wa) - g_p * sin(tp) - g_a * s_pa
            b_a = h * wp * wp - g_a * s_pa
            r_p = -b_p
            r_a = u - b_a
            if fric:
                if coul:
                    r_p = r_p - (v_p * wp + c_p * tanh(wp / eps))
                    r_a = r_a - (v_a * wa + c_a * tanh(wa / eps))
                else:
                    r_p = r_p - v_p * wp
                    r_a = r_a - v_a * wa
            det = m_pp * m_aa - m_pa * m_pa
            return (m_aa * r_p - m_pa * r_a) / det + m_aa * dp / det, (m_pp * r_a - m_pa * r_p) / det - m_pa * dp / det

        a1p, a1a = rate(tp, ta, wp, wa)
        a2p, a2a = rate(tp + half * wp, ta + half * wa, wp + half * a1p, wa + half * a1a)
        w2p, w2a = wp + half * a1p, wa + half * a1a
        a3p, a3a = rate(tp + half * w2p, ta + half * w2a, wp + half * a2p, wa + half * a2a)
        w3p, w3a = wp + half * a2p, wa + half * a2a
        a4p, a4a = rate(tp + dt * w3p, ta + dt * w3a, wp + dt * a3p, wa + dt * a3a)
        w4p, w4a = wp + dt * a3p, wa + dt * a3a
        return (
            tp + sixth * (wp + 2.0 * w2p + 2.0 * w3p + w4p),
            ta + sixth * (wa + 2.0 * w2a + 2.0 * w3a + w4a),
            wp + sixth * (a1p + 2.0 * a2p + 2.0 * a3p + a4p),
            wa + sixth * (a1a + 2.0 * a2a + 2.0 * a3a + a4a),
            dp,
            da,
        )


def _clip(v: Num, lim: float) -> Num:
    return np.clip(v, -lim, lim) if isinstance(v, np.ndarray) else min(lim, max(-lim, v))


__all__ = ["Estimate", "KalmanEstimator", "derivative", "linearisation", "steady_gain"]
