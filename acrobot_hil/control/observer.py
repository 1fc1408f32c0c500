"""Generalised-momentum disturbance observer: what is pushing the Acrobot, from joint state alone.

With p = M(q) q̇ the generalised momentum, the equations of motion M q̈ + b(q, q̇) = τ + d give

    ṗ = τ + d − b(q, q̇) + Ṁ(q, q̇) q̇,

where d = (d_p, d_a) is every generalised force the model does not know: a push at the tip,
unmodelled friction, a mass error. The observer integrates the right-hand side with its own
estimate d̂ and sets d̂ = K (p − p̂). That makes d̂ a first-order low-pass of the true d with
time constant 1/K, and it needs neither accelerations nor a numerical derivative, only the
measured angles and rates (the classic residual of De Luca and Mattone, 2003).

Works on floats (one run) and on numpy arrays (a batch of runs) alike; the arithmetic is the same.
"""

from __future__ import annotations

from types import ModuleType
from typing import Any

import numpy as np

from acrobot_hil.dynamics import AcrobotModel, JointState, bias, mass_matrix
from acrobot_hil.dynamics.model import friction_torques


def momentum(m: AcrobotModel, s: JointState, xp: ModuleType = np) -> tuple[Any, Any]:
    """Generalised momentum M(q) q̇ (N·m·s)."""
    mm = mass_matrix(m, s.theta_a, xp)
    return mm.m_pp * s.omega_p + mm.m_pa * s.omega_a, mm.m_pa * s.omega_p + mm.m_aa * s.omega_a


def momentum_rate_known(m: AcrobotModel, s: JointState, tau_a: Any, xp: ModuleType = np) -> tuple[Any, Any]:
    """The part of ṗ the model predicts: τ − b + Ṁ q̇ (minus modelled friction)."""
    b = bias(m, s.theta_p, s.theta_a, s.omega_p, s.omega_a, xp)
    # Only θ_a appears in M: dM_pp/dθ_a = −2 a_c sin θ_a, dM_pa/dθ_a = −a_c sin θ_a.
    ds = -m.a_c * xp.sin(s.theta_a) * s.omega_a
    mdot_p = 2.0 * ds * s.omega_p + ds * s.omega_a
    mdot_a = ds * s.omega_p
    r_p = -b.b_p + mdot_p
    r_a = tau_a - b.b_a + mdot_a
    if m.has_friction:
        f_p, f_a = friction_torques(m, s.omega_p, s.omega_a, xp)
        r_p, r_a = r_p - f_p, r_a - f_a
    return r_p, r_a


class MomentumObserver:
    """d̂ = K (p − p̂), p̂̇ = τ − b + Ṁ q̇ + d̂; call :meth:`update` once per control period."""

    def __init__(self, model: AcrobotModel, gain: float) -> None:
        self.model = model
        self.gain = gain
        self.reset()

    def reset(self) -> None:
        self._p_hat: tuple[Any, Any] | None = None
        self._last: tuple[JointState, Any, float] | None = None
        self.d_p: Any = 0.0
        self.d_a: Any = 0.0

    def update(self, s: JointState, t: float, xp: ModuleType = np) -> tuple[Any, Any]:
        """Fold in the state measured at ``t``; returns (d̂_p, d̂_a) in N·m."""
        p_p, p_a = momentum(self.model, s, xp)
        if self._p_hat is None or self._last is None:
            self._p_hat = (p_p, p_a)
        else:
            prev, tau, t_prev = self._last
            dt = max(0.0, t - t_prev)
            # Explicit Euler over one control period, using the torque that was held over it.
            k_p, k_a = momentum_rate_known(self.model, prev, tau, xp)
            h_p, h_a = self._p_hat
            self._p_hat = (h_p + dt * (k_p + self.d_p), h_a + dt * (k_a + self.d_a))
        self.d_p = self.gain * (p_p - self._p_hat[0])
        self.d_a = self.gain * (p_a - self._p_hat[1])
        self._pending = (s, t)
        return self.d_p, self.d_a

    def applied(self, tau_a: Any) -> None:
        """Record the torque commanded after the last :meth:`update` (held until the next one)."""
        s, t = self._pending
        self._last = (s, tau_a, t)
