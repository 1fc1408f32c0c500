"""Fixed-step RK4 for the Acrobot, for one state (floats) or a batch (numpy arrays)."""

from __future__ import annotations

import math
from types import ModuleType

from acrobot_hil.dynamics.model import AcrobotModel, Num, accelerations
from acrobot_hil.dynamics.state import JointState


def rk4_step(
    m: AcrobotModel,
    s: JointState,
    tau_a: Num,
    dt: float,
    fx: Num = 0.0,
    fy: Num = 0.0,
    xp: ModuleType = math,
    *,
    tau_p: Num = 0.0,
) -> JointState:
    """Advance one step of ``dt`` seconds with τ_a, the tip force and an external passive-joint torque
    ``tau_p`` held constant (zero-order hold). Friction and rotor inertia come with the model ``m``."""
    tp, ta, wp, wa = s
    a1p, a1a = accelerations(m, tp, ta, wp, wa, tau_a, fx, fy, xp, tau_p=tau_p)
    h = 0.5 * dt
    w2p, w2a = wp + h * a1p, wa + h * a1a
    a2p, a2a = accelerations(m, tp + h * wp, ta + h * wa, w2p, w2a, tau_a, fx, fy, xp, tau_p=tau_p)
    w3p, w3a = wp + h * a2p, wa + h * a2a
    a3p, a3a = accelerations(m, tp + h * w2p, ta + h * w2a, w3p, w3a, tau_a, fx, fy, xp, tau_p=tau_p)
    w4p, w4a = wp + dt * a3p, wa + dt * a3a
    a4p, a4a = accelerations(m, tp + dt * w3p, ta + dt * w3a, w4p, w4a, tau_a, fx, fy, xp, tau_p=tau_p)
    k = dt / 6.0
    return JointState(
        tp + k * (wp + 2.0 * w2p + 2.0 * w3p + w4p),
        ta + k * (wa + 2.0 * w2a + 2.0 * w3a + w4a),
        wp + k * (a1p + 2.0 * a2p + 2.0 * a3p + a4p),
        wa + k * (a1a + 2.0 * a2a + 2.0 * a3a + a4a),
    )


def advance(
    m: AcrobotModel,
    s: JointState,
    tau_a: Num,
    duration: float,
    step: float,
    fx: Num = 0.0,
    fy: Num = 0.0,
    xp: ModuleType = math,
) -> JointState:
    """Hold τ_a for ``duration`` seconds, integrating with RK4 sub-steps of at most ``step``."""
    n = max(1, round(duration / step))
    dt = duration / n
    for _ in range(n):
        s = rk4_step(m, s, tau_a, dt, fx, fy, xp)
    return s
