"""LQR on the Acrobot linearised at upright.

The gain comes from the continuous-time ARE (``scipy.linalg.solve_continuous_are``) by default.
With ``lqr.discrete`` it comes from the discrete ARE of the zero-order-hold discretisation at
``sim.control_rate``; at 1 kHz the two gains differ by about 1 % for the section IV plant
(the closed-loop poles are ~100× slower than the sample rate), so the default is continuous.

With ``lqr.design: robust`` that gain is then re-optimised for the worst closed-loop transient over the model
±``lqr.robust_spread`` in each of m_p, m_a, l_p, l_a, the configured estimator in the loop
(``control.robust_gain``; docs/controllers.md has what it buys and what it does not).

``lqr.gain_factors`` then multiplies the gain entrywise: the factors that ``control.scenario_gain`` designs on
nonlinear simulations of the model levels, applied to the LQR gain of whatever model the controller is given.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm, solve_continuous_are, solve_discrete_are

from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control.batch import BatchController, wrap, wrap_array
from acrobot_hil.control.linearise import upright_linearisation
from acrobot_hil.dynamics import AcrobotModel
from acrobot_hil.dynamics.state import JointState


def lqr_gain(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, dt: float | None = None) -> np.ndarray:
    """State-feedback gain K (u = −K x); continuous if ``dt`` is None, else ZOH-discrete at ``dt``."""
    if dt is None:
        P = solve_continuous_are(A, B, Q, R)
        return np.asarray(np.linalg.solve(R, B.T @ P))
    n, k = B.shape
    big = np.zeros((n + k, n + k))
    big[:n, :n], big[:n, n:] = A, B
    phi = expm(big * dt)
    Ad, Bd = phi[:n, :n], phi[:n, n:]
    P = solve_discrete_are(Ad, Bd, Q, R)
    return np.asarray(np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad))


def design_robust(cfg: AcrobotConfig, k0: np.ndarray) -> np.ndarray:
    """``k0`` re-optimised by ``control.robust_gain`` on the controller's model, with the configured estimator
    (if any) in the loop at ``sim.control_rate``."""
    from acrobot_hil.control.robust_gain import robust_gain
    from acrobot_hil.estimation.stage import sensor_counts

    w = cfg.controller.lqr
    est = cfg.estimator if cfg.estimator.kind == "kalman" else None
    counts = sensor_counts(cfg)
    c_p, c_a = counts if isinstance(counts, tuple) else (counts, counts)
    quantum = (2.0 * math.pi / c_p if c_p else 0.0, 2.0 * math.pi / c_a if c_a else 0.0)
    return robust_gain(
        cfg.controller_model, k0, 1.0 / cfg.sim.control_rate, est, quantum, w.robust_spread, w.robust_gain_bound
    )


class LqrController(BatchController):
    """τ_a = −K (θ_p, θ_a, θ̇_p, θ̇_a), K from the controller model's upright linearisation."""

    name = "lqr"

    def __init__(self, cfg: AcrobotConfig) -> None:
        w = cfg.controller.lqr
        self.A, self.B = upright_linearisation(AcrobotModel.from_params(cfg.controller_model))
        dt = 1.0 / cfg.sim.control_rate if w.discrete else None
        self.K = lqr_gain(self.A, self.B, np.diag(w.q), np.array([[w.r]]), dt)
        if w.design == "robust":
            self.K = design_robust(cfg, self.K)
        if w.gain_factors is not None:
            self.K = self.K * np.asarray(w.gain_factors, dtype=float)[None, :]
        self._k = tuple(float(v) for v in self.K[0])

    def torque(self, state: JointState, t: float) -> float:
        k0, k1, k2, k3 = self._k
        return -(k0 * wrap(state[0]) + k1 * wrap(state[1]) + k2 * float(state[2]) + k3 * float(state[3]))

    def torque_batch(self, state: JointState, t: float) -> np.ndarray:
        k0, k1, k2, k3 = self._k
        tp, ta, wp, wa = (np.asarray(v, dtype=float) for v in state)
        return np.asarray(-(k0 * wrap_array(tp) + k1 * wrap_array(ta) + k2 * wp + k3 * wa))


__all__ = ["LqrController", "lqr_gain"]
