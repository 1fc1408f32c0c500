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

Num = Any
Matrix = NDArray[np.float64]
_TWO_PI = 2.0 * math.pi
_FD = 1e-6


def _wrap(a: Num) -> Num:
    # Innovation of an angle: the shortest way round (works for floats and arrays alike).
    return (a + math.pi) % _TWO_PI - math.pi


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
    """Constant-gain Kalman filter with a nonlinear prediction; ``step`` once per control period."""

    name = "kalman"

    def __init__(
        self, model: PlantParams, s: EstimatorSettings, dt: float, counts_per_rev: int | tuple[int, int] | None
    ) -> None:
        """``counts_per_rev``: the angle sensors' resolution, one for both joints or (θ_p's, θ_a's); None = exact."""
        self.settings = s
        self.model = AcrobotModel.from_params(model)
        self.dt = dt
        counts = counts_per_rev if isinstance(counts_per_rev, tuple) else (counts_per_rev, counts_per_rev)
        quantum = (_TWO_PI / counts[0] if counts[0] else 0.0, _TWO_PI / counts[1] if counts[1] else 0.0)
        self.gain = steady_gain(self.model, s, dt, quantum)
        self._L = tuple(tuple(float(v) for v in row) for row in self.gain)
        self._x: tuple[Num, ...] | None = None

    def reset(self) -> None:
        self._x = None

    @property
    def estimate(self) -> Estimate | None:
        return None if self._x is None else Estimate(*self._x)

    def step(self, theta_p: Num, theta_a: Num, tau_prev: Num) -> Estimate:
        """Predict over one period with the torque held since the last step, then correct with the angles."""
        if self._x is None or np.shape(self._x[0]) != np.shape(theta_p):
            # First call, or a batch of another shape (a new sweep): start at the measured angles, at rest.
            z = 0.0 * theta_p
            self._x = (theta_p, theta_a, z, z, z, z)
            return Estimate(*self._x)
        xp = rk4(self.model, self._x, tau_prev, self.dt)
        ep = _wrap(theta_p - xp[0])
        ea = _wrap(theta_a - xp[1])
        L = self._L
        x = tuple(xp[i] + L[i][0] * ep + L[i][1] * ea for i in range(6))
        if self.settings.disturbance_limit is not None:
            lim = self.settings.disturbance_limit
            x = (*x[:4], _clip(x[4], lim), _clip(x[5], lim))
        self._x = x
        return Estimate(*x)


def _clip(v: Num, lim: float) -> Num:
    return np.clip(v, -lim, lim) if isinstance(v, np.ndarray) else min(lim, max(-lim, v))


__all__ = ["Estimate", "KalmanEstimator", "derivative", "linearisation", "steady_gain"]
