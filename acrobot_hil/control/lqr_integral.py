"""LQR with integral action on the passive angle: balance that holds against a steady push.

Why plain state feedback loses a sustained push. The active torque is internal to the
Acrobot, so the angular momentum about the base obeys exactly

    L̇ = m_s g r_s sin θ_s + τ_ext,

where τ_ext is the external torque about the base (for a tip force F, the moment r_tip × F).
The only way to stop L from growing is to lean the CoM until m_s g r_s sin θ_s = −τ_ext.
A law that regulates θ_s → 0 (the paper's, eq. 8) never leans, so L grows for as long as the
push lasts. Plain LQR does lean, but only in proportion to its state error, so it settles
at a posture offset that grows with the push; under a torque limit that offset, plus the
momentum gathered on the way there, can exceed what the limit can bring back.

The integral of θ_p removes that offset: in steady state θ_p must be zero, so the law itself
finds the posture (θ_a) whose CoM lean cancels the push. Anti-windup: the integrator is
clamped and frozen while the unsaturated command exceeds the torque limit.

The gain comes from the continuous-time Riccati equation (scipy) on the model linearised at
upright (central differences of the same equations the plant uses), augmented with ∫θ_p dt.
Angles are wrapped to [−π, π) first: a link that turned a full revolution is upright again.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import solve_continuous_are

from acrobot_hil.config.models import AcrobotConfig, PlantParams
from acrobot_hil.control.batch import BatchController
from acrobot_hil.control.torque_bound import design_torque_limit
from acrobot_hil.dynamics import AcrobotModel, JointState, accelerations

_TWO_PI = 2.0 * math.pi


def linearise(params: PlantParams, eps: float = 1e-6) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(A, B) of ẋ = A x + B τ_a at upright, x = (θ_p, θ_a, θ̇_p, θ̇_a)."""
    m = AcrobotModel.from_params(params)

    def f(x: NDArray[np.float64], u: float) -> NDArray[np.float64]:
        ap, aa = accelerations(m, float(x[0]), float(x[1]), float(x[2]), float(x[3]), u)
        return np.array([x[2], x[3], ap, aa])

    a = np.zeros((4, 4))
    for i in range(4):
        dx = np.zeros(4)
        dx[i] = eps
        a[:, i] = (f(dx, 0.0) - f(-dx, 0.0)) / (2.0 * eps)
    b = ((f(np.zeros(4), eps) - f(np.zeros(4), -eps)) / (2.0 * eps)).reshape(4, 1)
    return a, b


def lqr_integral_gain(params: PlantParams, q: tuple[float, ...], q_integral: float, r: float) -> NDArray[np.float64]:
    """Row gain K (1×5) on (θ_p, θ_a, θ̇_p, θ̇_a, ∫θ_p dt); τ_a = −K z."""
    a, b = linearise(params)
    a_aug = np.zeros((5, 5))
    a_aug[:4, :4] = a
    a_aug[4, 0] = 1.0
    b_aug = np.vstack([b, [[0.0]]])
    p = solve_continuous_are(a_aug, b_aug, np.diag([*q, q_integral]), np.array([[r]]))
    return np.asarray((b_aug.T @ p) / r).reshape(5)


def _wrap(a: Any) -> Any:
    return (a + math.pi) % _TWO_PI - math.pi


class LqrIntegralController(BatchController):
    """``kind: lqr-integral``. Holds one integrator per case, so it is stateful: ``reset()`` between runs."""

    name = "lqr-integral"

    def __init__(self, cfg: AcrobotConfig) -> None:
        g = cfg.controller.lqr_integral
        self.gain = lqr_integral_gain(cfg.controller_model, g.q, g.q_integral, g.r)
        self.k = tuple(float(v) for v in self.gain)
        self.integral_limit = g.integral_limit
        self.torque_limit = design_torque_limit(g.torque_limit, cfg.limits.torque)
        self._z: Any = 0.0
        self._t_last: float | None = None

    def reset(self) -> None:
        self._z = 0.0
        self._t_last = None

    def _dt(self, t: float) -> float:
        dt = 0.0 if self._t_last is None else max(0.0, t - self._t_last)
        self._t_last = t
        return dt

    def torque(self, state: JointState, t: float) -> float:
        k0, k1, k2, k3, k4 = self.k
        tp = (state.theta_p + math.pi) % _TWO_PI - math.pi
        ta = (state.theta_a + math.pi) % _TWO_PI - math.pi
        z = float(self._z) if isinstance(self._z, float) else 0.0
        u = -(k0 * tp + k1 * ta + k2 * state.omega_p + k3 * state.omega_a + k4 * z)
        dt = self._dt(t)
        if abs(u) <= self.torque_limit:
            z = min(self.integral_limit, max(-self.integral_limit, z + tp * dt))
        self._z = z
        return float(u)

    def torque_batch(self, state: JointState, t: float) -> NDArray[np.float64]:
        k0, k1, k2, k3, k4 = self.k
        tp = _wrap(np.asarray(state.theta_p, dtype=float))
        ta = _wrap(np.asarray(state.theta_a, dtype=float))
        z = self._z if isinstance(self._z, np.ndarray) and self._z.shape == tp.shape else np.zeros_like(tp)
        u: NDArray[np.float64] = -(k0 * tp + k1 * ta + k2 * state.omega_p + k3 * state.omega_a + k4 * z)
        dt = self._dt(t)
        z = np.where(np.abs(u) <= self.torque_limit, np.clip(z + tp * dt, -self.integral_limit, self.integral_limit), z)
        self._z = z
        return u
